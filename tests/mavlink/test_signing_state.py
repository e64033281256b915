"""The signing state file: its format, its safe writing, its bounds, and the restore it feeds
(a frame not newer than its stream's restored timestamp is a replay)."""

from __future__ import annotations

import json
import os
import stat
from pathlib import Path

import pytest

from mavtrack.mavlink import Codec
from mavtrack.mavlink.signing import NEW_STREAM_MAX_AGE, SignatureVerifier, signing_timestamp
from mavtrack.mavlink.signing_state import (
    MAX_FILE_BYTES,
    MAX_STREAMS,
    SigningStateError,
    SigningStateStore,
    read_state,
    write_state,
)
from tests.mavlink.test_signing import NOW_USEC, hb, key

MAX_TS = 2**48 - 1


def stamp(raw: bytes) -> int:
    return int.from_bytes(raw[-12:-6], "little")


# -- the file ------------------------------------------------------------------------------------


def test_round_trip_and_the_format(tmp_path: Path) -> None:
    path = tmp_path / "state.json"
    streams = {(0, 1, 1): 123_456, (3, 255, 0): MAX_TS, (255, 0, 255): 0}
    write_state(path, streams)
    assert read_state(path) == streams
    doc = json.loads(path.read_text())
    assert doc["version"] == 1
    assert doc["streams"][0] == {"link_id": 0, "system_id": 1, "component_id": 1,
                                 "timestamp": 123_456}  # fmt: skip
    assert len(doc["streams"]) == 3
    assert stat.S_IMODE(path.stat().st_mode) == 0o600
    write_state(path, {})
    assert read_state(path) == {} and json.loads(path.read_text()) == {"version": 1, "streams": []}


def test_a_missing_file_is_an_empty_state(tmp_path: Path) -> None:
    assert read_state(tmp_path / "none.json") == {}


def test_the_replace_is_atomic_and_durable(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    path = tmp_path / "state.json"
    path.write_text("old")
    path.chmod(0o644)
    synced: list[str] = []
    real_fsync = os.fsync

    def fsync(fd: int) -> None:
        synced.append(os.readlink(f"/proc/self/fd/{fd}"))
        real_fsync(fd)

    monkeypatch.setattr(os, "fsync", fsync)
    write_state(path, {(0, 1, 1): 5})
    assert os.listdir(tmp_path) == ["state.json"]  # no temporary file left
    assert stat.S_IMODE(path.stat().st_mode) == 0o600  # not the old file's mode
    # the temporary file (then renamed), then the folder
    assert len(synced) == 2 and synced[0].startswith(str(tmp_path / ".state.json."))
    assert synced[1] == str(tmp_path)

    def fail(src: object, dst: object) -> None:
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(os, "replace", fail)
    with pytest.raises(OSError, match="No space"):
        write_state(path, {(0, 1, 1): 6})
    assert os.listdir(tmp_path) == ["state.json"] and read_state(path) == {(0, 1, 1): 5}


@pytest.mark.parametrize(
    ("content", "why"),
    [
        (b"", "corrupt"),
        (b'{"version": 1, "streams": [', "corrupt"),  # cut short
        (b"\xff\xfe", "corrupt"),
        (b"[" * 100_000, "corrupt"),  # nesting beyond the parser
        (b"[]", "exactly"),
        (b'{"version": 2, "streams": []}', "version 2"),
        (b'{"version": true, "streams": []}', "version True"),
        (b'{"version": 1, "streams": [], "more": 1}', "exactly"),
        (b'{"version": 1, "streams": {}}', "not a list"),
        (b'{"version": 1, "streams": [1]}', "stream 0"),
    ],
)
def test_a_corrupt_file_names_itself(tmp_path: Path, content: bytes, why: str) -> None:
    path = tmp_path / "state.json"
    path.write_bytes(content)
    with pytest.raises(SigningStateError, match=why) as info:
        read_state(path)
    assert str(path) in str(info.value) and isinstance(info.value, ValueError)


GOOD = {"link_id": 0, "system_id": 1, "component_id": 1, "timestamp": 5}


@pytest.mark.parametrize(
    ("field", "value"),
    [
        ("link_id", 256),
        ("link_id", -1),
        ("system_id", 1.0),
        ("component_id", True),
        ("component_id", "1"),
        ("timestamp", 2**48),
        ("timestamp", -1),
        ("timestamp", None),
        ("timestamp", "HUGE"),  # 5000 digits: beyond Python's int parsing limit
    ],
)
def test_every_value_is_checked(tmp_path: Path, field: str, value: object) -> None:
    path = tmp_path / "state.json"
    entry: dict[str, object] = {**GOOD, field: value}
    text = json.dumps({"version": 1, "streams": [GOOD, entry]})
    path.write_text(text.replace('"HUGE"', "9" * 5000))
    with pytest.raises(SigningStateError, match=r"stream 1|corrupt") as info:
        read_state(path)
    assert str(path) in str(info.value)


def test_missing_and_extra_keys_are_refused(tmp_path: Path) -> None:
    path = tmp_path / "state.json"
    for entry in ({k: v for k, v in GOOD.items() if k != "link_id"}, {**GOOD, "key": 1}):
        path.write_text(json.dumps({"version": 1, "streams": [entry]}))
        with pytest.raises(SigningStateError, match="stream 0: expected exactly"):
            read_state(path)


def test_a_stream_listed_twice_keeps_the_later_timestamp(tmp_path: Path) -> None:
    path = tmp_path / "state.json"
    entries = [GOOD, {**GOOD, "timestamp": 9}, {**GOOD, "timestamp": 7}]
    path.write_text(json.dumps({"version": 1, "streams": entries}))
    assert read_state(path) == {(0, 1, 1): 9}


def test_the_bounds(tmp_path: Path) -> None:
    # the largest state it writes (every stream's values at their widest) reads back
    path = tmp_path / "state.json"
    ids = range(100, 256)  # three digits each
    widest = {(a, b, c): MAX_TS for a in ids for b in ids for c in ids[:3]}
    widest = dict(list(widest.items())[:MAX_STREAMS])
    assert len(widest) == MAX_STREAMS
    write_state(path, widest)
    assert path.stat().st_size < MAX_FILE_BYTES
    assert read_state(path) == widest
    # more streams than that: the most recent are kept
    more = {**widest, (0, 0, 0): MAX_TS - 1, (0, 0, 1): 5}
    write_state(path, more)
    assert read_state(path) == widest
    # and such files are refused when they come from elsewhere
    entries = [{**GOOD, "system_id": i % 256, "link_id": i // 256} for i in range(MAX_STREAMS + 1)]
    path.write_text(json.dumps({"version": 1, "streams": entries}))
    with pytest.raises(SigningStateError, match="65537 streams"):
        read_state(path)
    path.write_bytes(b" " * (MAX_FILE_BYTES + 1))
    with pytest.raises(SigningStateError, match="over"):
        read_state(path)


def test_unreadable_and_odd_files(tmp_path: Path) -> None:
    with pytest.raises(SigningStateError, match=r"not a regular file|cannot read"):
        read_state(tmp_path)  # a folder
    fifo = tmp_path / "fifo"
    os.mkfifo(fifo)
    fd = os.open(fifo, os.O_RDWR | os.O_NONBLOCK)  # a writer, so that opening does not block
    try:
        with pytest.raises(SigningStateError, match="not a regular file"):
            read_state(fifo)
    finally:
        os.close(fd)
    if os.geteuid() != 0:  # root reads anything
        locked = tmp_path / "locked.json"
        write_state(locked, {})
        locked.chmod(0)
        with pytest.raises(SigningStateError, match="cannot read"):
            read_state(locked)


# -- the verifier and the codec ------------------------------------------------------------------


def test_restored_streams_make_old_frames_replays() -> None:
    sender = Codec(1, 1, signing_key=key("k"))
    frames = [sender.encode(hb(), NOW_USEC + i * 1000) for i in range(3)]
    rx = Codec(2, 1, signing_key=key("k"))
    assert all(len(rx.decode(f, NOW_USEC).frames) == 1 for f in frames)
    saved = rx.signing_streams()
    assert saved == {(0, 1, 1): stamp(frames[-1])}
    again = Codec(2, 1, signing_key=key("k"))  # the restarted receiver
    fresh = Codec(2, 1, signing_key=key("k"))  # one that forgot
    again.restore_signing_streams(saved)
    for f in frames:  # every one, the last (timestamp == the restored one) included
        assert again.decode(f, NOW_USEC).rejected.replayed == 1
    assert [len(fresh.decode(f, NOW_USEC).frames) for f in frames] == [1, 1, 1]  # the bug
    later = sender.encode(hb(), NOW_USEC + 5000)
    assert len(again.decode(later, NOW_USEC).frames) == 1  # the sender is not locked out


def test_restore_keeps_the_later_timestamp() -> None:
    v = SignatureVerifier(key("k"))
    v.restore({(0, 1, 1): 100, (0, 2, 1): 50})
    v.restore({(0, 1, 1): 80, (0, 2, 1): 70, (1, 1, 1): 5})
    assert v.streams() == {(0, 1, 1): 100, (0, 2, 1): 70, (1, 1, 1): 5}
    out = v.streams()
    out[(0, 1, 1)] = 0  # a copy
    assert v.streams()[(0, 1, 1)] == 100


def test_restore_refuses_bad_values_and_loads_nothing() -> None:
    v = SignatureVerifier(key("k"))
    for bad in ({(0, 1, 256): 1}, {(0, 1, 1): 2**48}, {(0, 1, 1): -1}, {(0, 1): 1}):
        with pytest.raises(ValueError):
            v.restore({(0, 9, 9): 1, **bad})  # type: ignore[dict-item]
    assert v.streams() == {}
    with pytest.raises(ValueError, match="signing key"):
        Codec(1, 1).restore_signing_streams({})
    assert Codec(1, 1).signing_streams() == {}


def test_a_restored_stream_is_still_new_for_the_one_minute_rule() -> None:
    """Loading a state never accepts what a fresh start refuses: a frame newer than the saved
    timestamp (sent after the last save) but over a minute old is still refused, until the
    stream's first genuine frame since the restore."""
    sender = Codec(1, 1, signing_key=key("k"))
    saved = sender.encode(hb(), NOW_USEC)
    after_save = sender.encode(hb(), NOW_USEC + 1_000_000)
    now_usec = NOW_USEC + 120_000_000  # two minutes on
    rx = Codec(2, 1, signing_key=key("k"))
    rx.restore_signing_streams({(0, 1, 1): stamp(saved)})
    assert rx.decode(after_save, now_usec).rejected.replayed == 1
    assert stamp(after_save) + NEW_STREAM_MAX_AGE < signing_timestamp(now_usec)
    live = sender.encode(hb(), now_usec)
    assert len(rx.decode(live, now_usec).frames) == 1
    later = sender.encode(hb(), now_usec + 1000)
    # once confirmed, the stream is held to "newer than the last", as any known stream
    assert len(rx.decode(later, now_usec + 100 * 60_000_000).frames) == 1


# -- the store -----------------------------------------------------------------------------------


def test_the_store_writes_only_when_something_changed(tmp_path: Path) -> None:
    path = tmp_path / "state.json"
    sender = Codec(1, 1, signing_key=key("k"))
    rx = Codec(2, 1, signing_key=key("k"))
    store = SigningStateStore(path)
    assert store.load_into(rx) == 0
    assert store.save_from(rx) is True  # a missing file is written once, even empty
    assert read_state(path) == {}
    assert store.save_from(rx) is False
    rx.decode(sender.encode(hb(), NOW_USEC), NOW_USEC)
    assert store.save_from(rx) is True and store.save_from(rx) is False
    assert store.saves == 2 and read_state(path) == rx.signing_streams()
    # a restart: the loaded state is what the file holds, so nothing to write
    rx2 = Codec(2, 1, signing_key=key("k"))
    store2 = SigningStateStore(path)
    assert store2.load_into(rx2) == 1 and rx2.signing_streams() == rx.signing_streams()
    mtime = path.stat().st_mtime_ns
    assert store2.save_from(rx2) is False and path.stat().st_mtime_ns == mtime


def test_a_failing_save_is_logged_rate_limited_and_retried(tmp_path: Path) -> None:
    path = tmp_path / "missing-folder" / "state.json"
    rx = Codec(2, 1, signing_key=key("k"))
    store = SigningStateStore(path, log_interval_s=10.0)
    store.load_into(rx)
    lines = [store.try_save(rx, now_s) for now_s in (0.0, 1.0, 2.0, 11.0, 12.0)]
    assert lines[0] is not None and str(path) in lines[0]
    assert lines[1:3] == [None, None] and lines[4] is None
    assert lines[3] is not None and "(+2 more since the last line)" in lines[3]
    assert store.failures == 5 and store.saves == 0
    path.parent.mkdir()
    back = store.try_save(rx, 13.0)
    assert back is not None and "again" in back and path.exists()
    assert store.try_save(rx, 14.0) is None


def test_a_corrupt_state_is_not_loaded(tmp_path: Path) -> None:
    path = tmp_path / "state.json"
    path.write_text('{"version": 1, "streams": [{"link_id": 0}]}')
    rx = Codec(2, 1, signing_key=key("k"))
    with pytest.raises(SigningStateError, match=str(path)):
        SigningStateStore(path).load_into(rx)
    assert rx.signing_streams() == {}
