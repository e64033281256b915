"""The station on real loopback UDP: counters, CSV, tlog, HEARTBEAT back, idle exit, stop,
scoring, and the process under SIGINT/SIGTERM."""

from __future__ import annotations

import asyncio
import csv
import json
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import pytest

from mavtrack.config import ScenarioConfig
from mavtrack.errors import OptionError
from mavtrack.mavlink import Codec, Message, TlogReader
from mavtrack.service.udp import UdpLink
from mavtrack.sim.station import CSV_COLUMNS, run_station
from mavtrack.sim.truth_csv import write_truth_csv
from tests.conftest import ROOT, without_maneuver
from tests.sim.test_station import adsb, estimate, heartbeat, truth_estimates, truth_record

TIMEOUT_S = 10.0


def _port(endpoint: str) -> int:
    return int(endpoint.rsplit(":", 1)[1])


async def _station_heartbeat(link: UdpLink) -> Message:
    """The first HEARTBEAT from the station's ids (255/190) arriving at ``link``."""
    codec = Codec(1, 191)
    while True:
        data, _ = await link.recv()
        for frame in codec.decode(data).frames:
            if frame.name == "HEARTBEAT" and (frame.system_id, frame.component_id) == (255, 190):
                return frame.message


def _csv_rows(path: Path) -> list[dict[str, str]]:
    with path.open(newline="") as f:
        return list(csv.DictReader(f))


async def _exchange(tmp_path: Path) -> dict[str, Any]:
    listening: asyncio.Future[str] = asyncio.get_running_loop().create_future()
    t_start = time.time_ns() // 1000
    station = asyncio.create_task(
        run_station(
            "udpin:127.0.0.1:0",
            csv_path=tmp_path / "estimates.csv",
            tlog_path=tmp_path / "station.tlog",
            idle_exit_s=0.5,
            show_interval_s=0.0,
            on_listening=listening.set_result,
        )
    )
    port = _port(await asyncio.wait_for(listening, TIMEOUT_S))
    codec = Codec(1, 191)  # as the tracker sends
    good: list[bytes] = []  # every frame the station should decode, in order

    async with await UdpLink.open(f"udpout:127.0.0.1:{port}") as tracker:

        def send(*frames: bytes) -> None:
            tracker.send(b"".join(frames))

        first = codec.encode(estimate(time_usec=1_000_000))
        send(first)  # a valid estimate: the station answers its sender from now on
        good.append(first)
        reply = await asyncio.wait_for(_station_heartbeat(tracker), TIMEOUT_S)
        hb, traffic = codec.encode(heartbeat()), codec.encode(adsb())  # the estimate as ADS-B
        send(hb)
        send(traffic)
        good += [hb, traffic]
        for k in (2, 3):
            est, traffic = codec.encode(estimate(time_usec=k * 1_000_000)), codec.encode(adsb())
            send(est)
            send(traffic)
            good += [est, traffic]
        pair = [codec.encode(estimate(time_usec=t)) for t in (4_000_000, 5_000_000)]
        send(*pair)  # two frames in one datagram
        good += pair
        duplicate = codec.encode(estimate(time_usec=2_000_000, lat=-350000000))
        send(duplicate)
        good.append(duplicate)
        send(b"\x00junk that is not mavlink\x00")
        bad_crc = bytearray(codec.encode(estimate(time_usec=6_000_000)))
        bad_crc[-2] ^= 0x5A
        send(bytes(bad_crc))
        late = codec.encode(estimate(time_usec=3_500_000))  # out of order
        gap = codec.encode(estimate(time_usec=20_000_000))  # 15 s after the last: a gap
        send(late)
        send(gap)
        good += [late, gap]
        t_last_send = time.monotonic()
        outcome = await asyncio.wait_for(station, TIMEOUT_S)
        idle_s = time.monotonic() - t_last_send
    return {
        "outcome": outcome,
        "reply": reply,
        "good": good,
        "idle_s": idle_s,
        "t_start": t_start,
        "t_end": time.time_ns() // 1000,
    }


def test_station_over_udp(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    r = asyncio.run(_exchange(tmp_path))
    c = r["outcome"]["counters"]
    assert "report" not in r["outcome"]

    assert r["reply"].type == 6  # MAV_TYPE_GCS, back at the sender
    assert c["heartbeats_sent"] >= 1 and c["link"]["datagrams_sent"] == c["heartbeats_sent"]
    assert 0.5 <= r["idle_s"] < 5.0  # idle exit: 0.5 s after the last datagram

    assert c["datagrams"] == 13 and c["link"]["datagrams_received"] == 13
    assert c["frames"] == 12 == len(r["good"])
    assert c["rejected"]["bad_crc"] == 1
    assert c["rejected"]["junk_bytes"] == len(b"\x00junk that is not mavlink\x00")
    assert c["messages"] == {"ADSB_VEHICLE": 3, "HEARTBEAT": 1, "MAVTRACK_TRACK_ESTIMATE": 8}
    assert c["sources"] == {
        "1/191": {"ADSB_VEHICLE": 3, "HEARTBEAT": 1, "MAVTRACK_TRACK_ESTIMATE": 8}
    }
    assert c["estimates"] == 7 and c["estimates_by_target"] == {"1": 7}
    assert c["duplicates"] == 1 and c["out_of_order"] == 1 and c["gaps"] == 1
    (gap,) = c["targets"]["1"]["gaps"]
    assert (gap["start_time_usec"], gap["end_time_usec"]) == (5_000_000, 20_000_000)

    rows = _csv_rows(tmp_path / "estimates.csv")
    assert tuple(rows[0]) == CSV_COLUMNS and c["csv_rows"] == 7
    assert [int(row["time_usec"]) for row in rows] == [
        *(k * 1_000_000 for k in range(1, 6)),
        3_500_000,
        20_000_000,
    ]
    assert rows[1]["lat_deg"] == "-35.3632610"  # the first of the duplicates was kept
    assert all(r["t_start"] <= int(row["wall_time_usec"]) <= r["t_end"] for row in rows)

    reader = TlogReader(tmp_path / "station.tlog")
    records = list(reader)
    assert reader.defect is None and c["tlog_records"] == 12
    assert [rec.raw for rec in records] == r["good"]  # every decoded packet, byte for byte
    stamps = [rec.timestamp_usec for rec in records]
    assert stamps == sorted(stamps) and r["t_start"] <= stamps[0] <= stamps[-1] <= r["t_end"]

    out = capsys.readouterr()
    assert "listening on udpin:127.0.0.1:" in out.err
    assert "target 1 TRACKING t=1.0s lat=-35.36326 lon=149.16523" in out.out
    assert "target 1 GAP of 15.0s" in out.out


async def _scored(tmp_path: Path, messages: list[Message]) -> dict[str, Any]:
    listening: asyncio.Future[str] = asyncio.get_running_loop().create_future()
    stop = asyncio.Event()
    station = asyncio.create_task(
        run_station(
            "udpin:127.0.0.1:0",
            csv_path=tmp_path / "estimates.csv",
            truth_path=tmp_path / "truth.csv",
            json_path=tmp_path / "out" / "station.json",
            plots_dir=tmp_path / "figures",
            stop=stop,
            on_listening=listening.set_result,
        )
    )
    port = _port(await asyncio.wait_for(listening, TIMEOUT_S))
    codec = Codec(1, 191)
    async with await UdpLink.open(f"udpout:127.0.0.1:{port}") as tracker:
        for m in messages:
            tracker.send(codec.encode(m))
        deadline = time.monotonic() + TIMEOUT_S
        while len(_csv_rows(tmp_path / "estimates.csv")) < len(messages):
            assert time.monotonic() < deadline, "the station did not record every estimate"
            await asyncio.sleep(0.02)
    stop.set()  # the shutdown path, as SIGINT takes it
    outcome: dict[str, Any] = await asyncio.wait_for(station, 60.0)
    return outcome


@pytest.mark.slow
def test_station_scores_against_the_truth(
    tmp_path: Path, scenario2: ScenarioConfig, capsys: pytest.CaptureFixture[str]
) -> None:
    straight = without_maneuver(scenario2, 0.0)
    cfg = straight.model_copy(update={"run": straight.run.model_copy(update={"duration_s": 30.0})})
    record = truth_record(cfg, seed=11)
    write_truth_csv(tmp_path / "truth.csv", record)
    outcome = asyncio.run(_scored(tmp_path, truth_estimates(record)))

    assert "score_error" not in outcome
    conv = outcome["report"]["convergence"]["before"]
    for q in ("course", "speed", "elevation", "total"):
        assert conv[q]["median_s"] == 1.0 and conv[q]["converged_fraction"] == 1.0
    assert outcome["scored"] == {
        "target_id": 1,
        "truth_steps": 31,
        "estimates_scored": 30,
        "estimates_off_truth_times": 0,
    }
    written = json.loads((tmp_path / "out" / "station.json").read_text())
    assert written["scenario"] == "scenario2" and written["runs"] == 1 and written["seed"] == 11
    assert written["convergence"] == outcome["report"]["convergence"]
    assert written["station"]["estimates"] == 30 and written["station"]["scored"]["truth_steps"]
    assert sorted(p.name for p in (tmp_path / "figures").iterdir()) == sorted(
        f"{n}.png" for n in ("paths", "speed", "course", "elevation", "maneuver", "rmse")
    )
    out = capsys.readouterr().out
    assert "scenario2: 1 run, seed 11" in out
    assert "before   course" in out


@pytest.mark.slow
def test_station_without_matplotlib_scores_and_says_so(
    tmp_path: Path,
    scenario2: ScenarioConfig,
    capsys: pytest.CaptureFixture[str],
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    for name in ("matplotlib", "matplotlib.figure"):  # as if not installed (the plots extra)
        monkeypatch.setitem(sys.modules, name, None)
    straight = without_maneuver(scenario2, 0.0)
    cfg = straight.model_copy(update={"run": straight.run.model_copy(update={"duration_s": 30.0})})
    record = truth_record(cfg, seed=11)
    write_truth_csv(tmp_path / "truth.csv", record)
    outcome = asyncio.run(_scored(tmp_path, truth_estimates(record)))

    assert "score_error" not in outcome and outcome["scored"]["estimates_scored"] == 30
    assert (tmp_path / "out" / "station.json").is_file()
    assert not (tmp_path / "figures").exists()
    err = [line for line in capsys.readouterr().err.splitlines() if "matplotlib" in line]
    assert err == [
        "station: --plots skipped: matplotlib is not installed (pip install matplotlib, "
        "or the extra mavtrack[plots])"
    ]


def test_stop_before_any_datagram_and_a_failed_score(
    tmp_path: Path, scenario2: ScenarioConfig
) -> None:
    write_truth_csv(tmp_path / "truth.csv", truth_record(scenario2))

    async def go() -> dict[str, Any]:
        stop = asyncio.Event()
        stop.set()
        return await run_station(
            "udpin:127.0.0.1:0",
            truth_path=tmp_path / "truth.csv",
            json_path=tmp_path / "s.json",
            stop=stop,
            idle_exit_s=30.0,
        )

    outcome = asyncio.run(go())
    assert outcome["counters"]["datagrams"] == 0 and outcome["counters"]["heartbeats_sent"] == 0
    assert "no estimates were received" in outcome["score_error"]
    assert "report" not in outcome
    assert "no estimates" in json.loads((tmp_path / "s.json").read_text())["score_error"]


def test_a_bad_truth_file_stops_the_start_and_a_missing_one_is_a_score_error(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    bad = tmp_path / "truth.csv"
    bad.write_text("time_s\n0\n")

    async def go(truth_path: Path) -> dict[str, Any]:
        stop = asyncio.Event()
        stop.set()
        return await run_station("udpin:127.0.0.1:0", truth_path=truth_path, stop=stop)

    with pytest.raises(OptionError, match=f"--truth {bad}: not a mavtrack truth file") as raised:
        asyncio.run(go(bad))  # there at the start: checked then, before the link is opened
    assert raised.value.option == "--truth"
    assert "listening on" not in capsys.readouterr().err
    missing = tmp_path / "missing.csv"  # not there yet: said at the start, an error at the end
    error = asyncio.run(go(missing))["score_error"]
    assert error.startswith(f"--truth {missing}: no such file (not written during the run")
    assert f"station: --truth {missing}: not there yet" in capsys.readouterr().err


# -- the process: main() under signals ---------------------------------------------------------


def _start(*args: str) -> tuple[subprocess.Popen[str], int]:
    code = (
        "import json, sys; from mavtrack.sim.station import main; "
        "sys.exit(main(sys.argv[1], **json.loads(sys.argv[2])))"
    )
    proc = subprocess.Popen(
        [sys.executable, "-c", code, *args],
        cwd=ROOT,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    assert proc.stderr is not None
    line = proc.stderr.readline()  # the first thing it says
    assert line.startswith("listening on udpin:127.0.0.1:"), line
    return proc, _port(line.strip())


def _send_and_hear(port: int, *datagrams: bytes) -> bytes:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
        sock.settimeout(TIMEOUT_S)
        for d in datagrams:
            sock.sendto(d, ("127.0.0.1", port))
        reply, _ = sock.recvfrom(65536)  # the station's HEARTBEAT
        return reply


@pytest.mark.slow
@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_main_stops_cleanly_on_a_signal(tmp_path: Path, sig: signal.Signals) -> None:
    csv_path = tmp_path / "e.csv"
    proc, port = _start("udpin:127.0.0.1:0", json.dumps({"csv_path": str(csv_path)}))
    codec = Codec(1, 191)
    reply = _send_and_hear(port, codec.encode(estimate()), codec.encode(estimate(time_usec=2)))
    assert Codec(0, 0).decode(reply).frames[0].name == "HEARTBEAT"
    deadline = time.monotonic() + TIMEOUT_S
    while len(_csv_rows(csv_path)) < 2 and time.monotonic() < deadline:
        time.sleep(0.02)
    proc.send_signal(sig)
    out, err = proc.communicate(timeout=TIMEOUT_S)
    assert proc.returncode == 0, err
    final = json.loads(out.strip().splitlines()[-1])
    assert final["process"] == "station"
    assert final["counters"]["estimates"] == 2 and final["counters"]["csv_rows"] == 2
    assert len(_csv_rows(csv_path)) == 2


@pytest.mark.slow
def test_main_exits_1_when_scoring_fails(tmp_path: Path, scenario2: ScenarioConfig) -> None:
    write_truth_csv(tmp_path / "truth.csv", truth_record(scenario2))
    options = {"truth_path": str(tmp_path / "truth.csv"), "idle_exit_s": 0.3}
    proc, port = _start("udpin:127.0.0.1:0", json.dumps(options))
    codec = Codec(1, 191)  # an estimate off every truth time: the tracker, but nothing to score
    _send_and_hear(port, codec.encode(heartbeat()), codec.encode(estimate(time_usec=1_500_000)))
    out, err = proc.communicate(timeout=TIMEOUT_S)
    assert proc.returncode == 1
    assert "scoring failed: none of the 1 estimates of target 1" in err
    assert "no datagram for 0.3 s, exiting" in err
    final = json.loads(out.strip().splitlines()[-1])
    assert final == {"process": "station", "counters": final["counters"]}
    assert final["counters"]["messages"] == {"HEARTBEAT": 1, "MAVTRACK_TRACK_ESTIMATE": 1}


def test_main_exits_1_on_a_bad_connection_string(capsys: pytest.CaptureFixture[str]) -> None:
    from mavtrack.sim.station import main

    assert main("ftp:127.0.0.1:1") == 1  # (tcp: is a link now)
    out, err = capsys.readouterr()
    assert "bad connection string" in err
    assert json.loads(out.strip().splitlines()[-1]) == {"process": "station", "counters": {}}
