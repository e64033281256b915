"""The signing state through the pair every process shares (``open_store``, ``save_and_log``),
and the station's lines about it, under its own name."""

from __future__ import annotations

import asyncio
from pathlib import Path

import pytest

from mavtrack.mavlink import Codec
from mavtrack.mavlink.signing_state import open_store, read_state, save_and_log
from mavtrack.sim.station import STATION_COMPONENT_ID, STATION_SYSTEM_ID, run_station
from tests.mavlink.test_signing import NOW_USEC, key
from tests.sim.test_station import estimate

KEY = key("station")


def _station_codec() -> Codec:
    return Codec(STATION_SYSTEM_ID, STATION_COMPONENT_ID, signing_key=KEY)


def test_the_shared_pair_loads_saves_and_logs(tmp_path: Path) -> None:
    path = tmp_path / "state.json"
    lines: list[str] = []
    rx = _station_codec()
    assert open_store(None, rx, 10.0, lines.append) is None and lines == []
    store = open_store(path, rx, 10.0, lines.append)
    assert store is not None and lines == [f"signing state {path}: 0 streams loaded"]
    tracker = Codec(1, 191, signing_key=KEY)
    assert len(rx.decode(tracker.encode(estimate(), NOW_USEC), NOW_USEC).frames) == 1
    save_and_log(store, rx, 0.0, lines.append)
    assert read_state(path) == rx.signing_streams() != {} and len(lines) == 1  # saved quietly
    assert open_store(path, _station_codec(), 10.0, lines.append) is not None
    assert lines[-1] == f"signing state {path}: 1 streams loaded"

    failing_path = tmp_path / "missing-folder" / "state.json"
    failing = open_store(failing_path, rx, 10.0, lines.append)
    assert failing is not None
    del lines[:]
    for now_s in (0.0, 1.0, 2.0, 11.0):  # one line per 10 s, with how many were held back
        save_and_log(failing, rx, now_s, lines.append)
    assert len(lines) == 2 and all(str(failing_path) in line for line in lines)
    assert "(+2 more since the last line)" in lines[1]


def test_the_station_says_what_it_did_with_its_signing_state(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    state = tmp_path / "missing-folder" / "station.state.json"

    async def go() -> None:
        stop = asyncio.Event()
        stop.set()  # at once: the state is loaded, then saved after the last datagram
        await run_station("udpin:127.0.0.1:0", signing_key=KEY, signing_state=state, stop=stop)

    asyncio.run(go())
    err = capsys.readouterr().err
    assert f"station: signing state {state}: 0 streams loaded" in err
    assert f"station: cannot save the signing state to {state}" in err
