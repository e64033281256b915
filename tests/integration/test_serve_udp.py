"""The tracker service on real UDP sockets (loopback), and its tlog replayed bit for bit."""

from __future__ import annotations

import asyncio
from collections import Counter
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from mavtrack.config import FilterConfig, TrackerConfig
from mavtrack.mavlink import Codec, TlogReader
from mavtrack.replay import replay
from mavtrack.service import serve
from mavtrack.service.links import Link, open_option_link
from mavtrack.service.serve import run_service
from mavtrack.service.udp import UdpLink
from tests.service.conftest import measurement_frame, ownship_frame
from tests.service.test_stream_links import heartbeat, until

SECONDS = 40


async def exercise(tlog: Path) -> tuple[Counter[str], dict, list]:
    cfg = TrackerConfig()
    stop = asyncio.Event()
    ready: asyncio.Future[int] = asyncio.get_running_loop().create_future()
    async with await UdpLink.open("udpin:127.0.0.1:0") as station:
        station_port = station.local_address[1]
        service = asyncio.create_task(
            run_service(cfg, "udpin:127.0.0.1:0", f"udpout:127.0.0.1:{station_port}",
                        tlog_path=tlog, stop=stop, ready=ready)
        )  # fmt: skip
        port = await asyncio.wait_for(ready, 5)
        uav = Codec(1, 1)
        rng = np.random.default_rng(5)
        async with await UdpLink.open(f"udpout:127.0.0.1:{port}") as sender:
            for k in range(SECONDS * 5 + 1):
                t = k / 5
                sender.send(ownship_frame(uav, t))
                if k % 5 == 0:
                    sender.send(measurement_frame(uav, t, rng))
                    sender.send(b"\x00garbage\xfd\x09")  # junk between good datagrams
                await asyncio.sleep(0.001)
            received: Counter[str] = Counter()
            estimates = []
            replies = Counter()
            deadline = asyncio.get_running_loop().time() + 5.0
            station_codec = Codec(255, 190)
            while received["MAVTRACK_TRACK_ESTIMATE"] < SECONDS + 1:
                timeout = deadline - asyncio.get_running_loop().time()
                data, _ = await asyncio.wait_for(station.recv(), max(timeout, 0.01))
                for f in station_codec.decode(data).frames:
                    received[f.name] += 1
                    if f.name == "MAVTRACK_TRACK_ESTIMATE":
                        estimates.append(f.message)
                        assert f.raw[0] == 0xFD and (f.system_id, f.component_id) == (1, 191)
            await asyncio.sleep(1.1)  # a heartbeat comes back to the UAV's link too
            while sender.pending():
                data, _ = await sender.recv()
                for f in Codec(0, 0).decode(data).frames:
                    replies[f.name] += 1
        stop.set()
        counters = await asyncio.wait_for(service, 5)
        while station.pending():
            data, _ = await station.recv()
            for f in Codec(0, 0).decode(data).frames:
                received[f.name] += 1
    counters["replies_to_uav"] = dict(replies)
    return received, counters, estimates


def test_serve_over_udp_and_replay_equals_live(tmp_path: Path) -> None:
    tlog = tmp_path / "tracker.tlog"
    received, counters, estimates = asyncio.run(exercise(tlog))
    n = SECONDS + 1
    assert received["MAVTRACK_TRACK_ESTIMATE"] == n and received["ADSB_VEHICLE"] == n
    assert received["HEARTBEAT"] >= 1
    assert counters["replies_to_uav"].get("HEARTBEAT", 0) >= 1
    assert counters["estimates_sent"] == n
    src = counters["sources"]["1/1"]
    assert src["received"] == n + SECONDS * 5 + 1 and src["rejected"] == {}
    assert counters["decode_rejected"]["junk_bytes"] > 0
    assert counters["datagrams"] == 2 * n + SECONDS * 5 + 1
    assert estimates[-1].status == 1 and estimates[-1].update_count == n
    # the tlog holds what came in and what went out, readable by the project's reader
    types = Counter(r.message.get_type() for r in TlogReader(tlog))
    assert types["MAVTRACK_TARGET_MEASUREMENT"] == n and types["MAVTRACK_TRACK_ESTIMATE"] == n
    # replay: the same pipeline over the recording gives the live estimates, bit for bit
    result = replay(tlog, TrackerConfig())
    assert result.matches_recording is True
    assert len(result.estimates) == n
    assert result.estimates[-1]["lat"] == estimates[-1].lat
    assert result.estimates[-1]["covariance"] == list(estimates[-1].covariance)
    # and the comparison can tell: another filter setting does not match the recording
    other = TrackerConfig(filter=FilterConfig(sigma_w_mps2=0.2))
    assert replay(tlog, other).matches_recording is False


# -- what comes back on the output link is read, counted and dropped --------------------------


async def _station_talks_back(monkeypatch: pytest.MonkeyPatch) -> tuple[dict[str, Any], int, int]:
    """A station that sends serve's output link more HEARTBEATs than its receive queue holds,
    a burst at a time, each burst let in (the link counted it) before the next: the kernel
    never drops, so only the service's reading decides whether the queue overflows."""
    opened: list[Link] = []

    async def recording(option: str, endpoint: str, **kwargs: Any) -> Link:
        link = await open_option_link(option, endpoint, **kwargs)
        opened.append(link)
        return link

    monkeypatch.setattr(serve, "open_option_link", recording)
    stop = asyncio.Event()
    ready: asyncio.Future[int] = asyncio.get_running_loop().create_future()
    async with await UdpLink.open("udpin:127.0.0.1:0") as station:
        out = f"udpout:127.0.0.1:{station.local_address[1]}"
        service = asyncio.create_task(
            run_service(TrackerConfig(), "udpin:127.0.0.1:0", out, stop=stop, ready=ready)
        )
        await asyncio.wait_for(ready, 5)
        outbound = opened[1]
        bound = outbound._queue_size  # type: ignore[attr-defined]  # the receive queue's
        _, sender = await asyncio.wait_for(station.recv(), 5)  # the service's first HEARTBEAT
        station.answer(sender)  # the output link's socket: the station answers it
        codec, n, burst = Codec(255, 190), bound + 1000, 100
        sent = 0
        while sent < n:
            for _ in range(min(burst, n - sent)):
                assert station.send(heartbeat(codec))
                sent += 1
            await until(lambda s=sent: outbound.counters.datagrams_received == s, "the burst")
        stop.set()
        counters = await asyncio.wait_for(service, 5)
    return counters, n, bound


def test_serve_reads_what_comes_back_on_its_output_link(monkeypatch: pytest.MonkeyPatch) -> None:
    counters, n, bound = asyncio.run(_station_talks_back(monkeypatch))
    assert n > bound
    out = counters["links"]["out"]
    assert out["datagrams_received"] == n
    assert out["datagrams_dropped_overflow"] == 0  # read as it came, never left to pile up
    assert out["datagrams_dropped_kernel"] in (0, None)  # None where /proc/net/udp is not
    assert counters["out_received"] == {
        "packets": n,
        "messages": {"HEARTBEAT": n},
        "decode_rejected": {},
    }
    # and none of it is taken for the tracker's input
    assert counters["datagrams"] == 0 and counters["frames"] == 0
