"""The replay and junk figures' inputs: what they hold, and that the bench needs no shared data.

Times are the bench's to report, never asserted here.
"""

from __future__ import annotations

from pathlib import Path

import pytest

from mavtrack.bench import junk
from mavtrack.bench import replay as bench_replay
from mavtrack.config import TrackerConfig
from mavtrack.mavlink import Codec
from mavtrack.replay import replay


def test_the_generated_foreign_log_is_mostly_types_the_tracker_does_not_use(
    tmp_path: Path,
) -> None:
    path = bench_replay.write_foreign_like(tmp_path / "f.tlog", seconds=20)
    result = replay(path, TrackerConfig())
    per_second = len(bench_replay._FOREIGN_TYPES) + len(bench_replay._ARDUPILOT_ONLY)
    assert bench_replay.bare_parse(path) == 20 * per_second  # every record, the bare parse too
    assert result.records == 20 * len(bench_replay._FOREIGN_TYPES)
    assert sum(result.unknown_ids.values()) == 20 * len(bench_replay._ARDUPILOT_ONLY)
    fused = result.counters["sources"]["1/1"]["fused_by"]
    assert fused["GLOBAL_POSITION_INT"] == 20  # the ownship: a flight path
    assert sum(fused.values()) < per_second * 20 / 5


def test_the_foreign_figure_generates_its_log_where_the_shared_data_is_absent(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setattr(bench_replay, "SHARED_FOREIGN_TLOG", tmp_path / "absent.tlog")
    log = bench_replay.foreign_log(tmp_path, seconds=10)
    assert log.source == "generated" and log.path.parent == tmp_path and log.records == 280
    figure = bench_replay.foreign_json(bench_replay.run_foreign_figure(log, repeats=1))
    assert figure["tlog"]["source"] == "generated" and figure["unit"] == "records/s"
    assert 0 < figure["unpacked_share"] < 0.2  # ATTITUDE and GLOBAL_POSITION_INT, 2 of 28
    assert set(figure["median"]) == {"replay", "bare_pymavlink"}


@pytest.mark.parametrize("kind", junk.KINDS)
def test_junk_is_refused_by_both_parsers_and_counted(kind: str) -> None:
    datagrams = junk.junk_datagrams(kind, 200)
    assert datagrams == junk.junk_datagrams(kind, 200)  # seeded
    codec = Codec(1, 1)
    for d in datagrams:
        assert codec.decode(d).frames == ()
    rejected = codec.rejected_total
    assert rejected.junk_bytes > 0
    if kind == "text":
        assert all(b not in d for d in datagrams for b in (0xFD, 0xFE))
        assert rejected.frames == 0 and rejected.junk_bytes == sum(map(len, datagrams))
    else:  # frame starts that fail: CRC, truncation, unknown ids, flags
        assert rejected.frames > 0
    if kind == "magic":
        assert rejected.bad_crc and rejected.truncated and rejected.unknown_message_id
        assert rejected.malformed
    assert junk._ours(datagrams) == 0 and junk._pymavlink(datagrams) == 0


def test_the_junk_figure_reports_every_kind() -> None:
    figure = junk.junk_json(junk.run_junk_figure(count=10, repeats=1))
    assert figure["unit"] == "datagrams/s" and set(figure["by_kind"]) == set(junk.KINDS)
    assert figure["ratio"]["pymavlink"] == pytest.approx(
        figure["median"]["mavtrack"] / figure["median"]["pymavlink"]
    )
