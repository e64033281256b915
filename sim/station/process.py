"""``mavtrack station``: the receiver as an asyncio process, and its command line."""

from __future__ import annotations

import asyncio
import contextlib
import json
import signal
import sys
import time
from collections.abc import Callable
from dataclasses import asdict
from pathlib import Path
from typing import Any

from mavtrack.evaluation.report import format_table, to_json
from mavtrack.mavlink import (
    Codec,
    TlogWriter,
)
from mavtrack.mavlink.endpoints import UdpEndpoint
from mavtrack.mavlink.signing import SigningKey
from mavtrack.service.clock import wall_usec
from mavtrack.service.udp import UdpLink

from ..truth_csv import read_truth_csv
from .csv_out import EstimateCsvWriter
from .receiver import (
    DEFAULT_GAP_S,
    HEARTBEAT_INTERVAL_S,
    STATION_COMPONENT_ID,
    STATION_SYSTEM_ID,
    Station,
    StationEstimate,
    format_estimate,
    format_gap,
)
from .scoring import score


class _Session:
    """One run of the station: the link, the station and its outputs, and the three tasks."""

    def __init__(
        self,
        link: UdpLink,
        station: Station,
        csv_writer: EstimateCsvWriter | None,
        tlog: TlogWriter | None,
        show_interval_s: float,
    ) -> None:
        self.link = link
        self.station = station
        self.csv_writer = csv_writer
        self.tlog = tlog
        self.show_interval_s = show_interval_s
        self.first_datagram = asyncio.Event()
        self.last_datagram_monotonic = 0.0
        self.heartbeats_sent = 0
        self._last_shown: dict[int, float] = {}  # target -> monotonic time of its last line

    async def serve(self, stop: asyncio.Event, idle_exit_s: float | None) -> None:
        async with asyncio.TaskGroup() as tg:
            tasks = [
                tg.create_task(self._receive(), name="station-receive"),
                tg.create_task(self._heartbeat(), name="station-heartbeat"),
            ]
            if idle_exit_s is not None:
                tasks.append(tg.create_task(self._idle_watch(idle_exit_s, stop), name="idle"))
            await stop.wait()
            for task in tasks:
                task.cancel()
        while self.link.pending():  # what arrived before the stop is still recorded
            data, _ = await self.link.recv()  # returns at once: the queue is not empty
            self._ingest(data)

    async def _receive(self) -> None:
        while True:
            data, _ = await self.link.recv()
            self._ingest(data)

    async def _heartbeat(self) -> None:
        await self.first_datagram.wait()  # udpin has nobody to send to before that
        while True:
            if self.link.send(self.station.heartbeat()):
                self.heartbeats_sent += 1
            await asyncio.sleep(HEARTBEAT_INTERVAL_S)

    async def _idle_watch(self, idle_exit_s: float, stop: asyncio.Event) -> None:
        await self.first_datagram.wait()
        while (remaining := self.last_datagram_monotonic + idle_exit_s - time.monotonic()) > 0:
            await asyncio.sleep(remaining)
        print(f"station: no datagram for {idle_exit_s:g} s, exiting", file=sys.stderr, flush=True)
        stop.set()

    def _ingest(self, datagram: bytes) -> None:
        now_usec = wall_usec()
        self.last_datagram_monotonic = time.monotonic()
        self.first_datagram.set()
        station = self.station
        kept, gaps = len(station.estimates), len(station.gaps)
        result = station.receive(datagram, now_usec)
        if self.tlog is not None:
            for frame in result.frames:
                self.tlog.write(now_usec, frame.raw)
        for gap in station.gaps[gaps:]:
            print(format_gap(gap), flush=True)
        for est in station.estimates[kept:]:
            if self.csv_writer is not None:
                self.csv_writer.write(est)
            self._show(est)

    def _show(self, est: StationEstimate) -> None:
        now = time.monotonic()
        last = self._last_shown.get(est.target_id)
        if last is None or now - last >= self.show_interval_s:
            self._last_shown[est.target_id] = now
            print(format_estimate(est), flush=True)

    def counters(self) -> dict[str, Any]:
        link = asdict(self.link.counters)
        return {
            **self.station.counters(),
            "heartbeats_sent": self.heartbeats_sent,
            "csv_rows": 0 if self.csv_writer is None else self.csv_writer.rows_written,
            "tlog_records": 0 if self.tlog is None else self.tlog.records_written,
            "link": link,
        }


def _bound_endpoint(link: UdpLink) -> str:
    host, port = link.local_address[:2]
    return str(UdpEndpoint("udpin", str(host), int(port)))


def _write_json(path: Path, content: dict[str, Any]) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(content, indent=1) + "\n", encoding="utf-8")


async def run_station(
    listen: str,
    *,
    csv_path: str | Path | None = None,
    truth_path: str | Path | None = None,
    tlog_path: str | Path | None = None,
    idle_exit_s: float | None = None,
    json_path: str | Path | None = None,
    plots_dir: str | Path | None = None,
    show_interval_s: float = 1.0,
    stop: asyncio.Event | None = None,
    gap_s: float = DEFAULT_GAP_S,
    on_listening: Callable[[str], None] | None = None,
    signing_key: SigningKey | None = None,
) -> dict[str, Any]:
    """Receive until ``stop`` is set or ``idle_exit_s`` pass without a datagram (after the
    first); then close the files and, with a truth file, score and report.

    Returns ``{"counters": {...}}``, plus ``"report"`` (the ``mavtrack scenario`` JSON) and
    ``"scored"`` (what was aligned) when scored, or ``"score_error"`` (a message) when scoring
    or the figures failed (the truth file is read only then: the simulated UAV may write it
    after the station started). A bad ``listen`` string raises ValueError, a port in use
    OSError.
    ``on_listening`` is called with the bound endpoint (``udpin:HOST:PORT``) once listening.
    """
    if idle_exit_s is not None and not idle_exit_s > 0.0:
        raise ValueError(f"idle_exit_s must be > 0, got {idle_exit_s}")
    if not show_interval_s >= 0.0:
        raise ValueError(f"show_interval_s must be >= 0, got {show_interval_s}")
    stop = stop if stop is not None else asyncio.Event()
    codec = Codec(
        STATION_SYSTEM_ID, STATION_COMPONENT_ID, signing_key=signing_key, clock_usec=wall_usec
    )  # with a key: only signed, genuine, fresh frames are taken; our own are signed
    station = Station(gap_s=gap_s, codec=codec)
    with contextlib.ExitStack() as files:
        csv_writer = (
            files.enter_context(EstimateCsvWriter(csv_path)) if csv_path is not None else None
        )
        tlog = None
        if tlog_path is not None:
            Path(tlog_path).parent.mkdir(parents=True, exist_ok=True)
            tlog = files.enter_context(TlogWriter(tlog_path))
        link = await UdpLink.open(listen)
        files.callback(link.close)
        session = _Session(link, station, csv_writer, tlog, show_interval_s)
        bound = _bound_endpoint(link)
        print(f"listening on {bound}", file=sys.stderr, flush=True)
        if on_listening is not None:
            on_listening(bound)
        await session.serve(stop, idle_exit_s)
    counters = session.counters()
    outcome: dict[str, Any] = {"counters": counters}
    if truth_path is None:
        if json_path is not None:
            _write_json(Path(json_path), {"station": counters})
        return outcome
    try:
        # read at the end: the simulated UAV may write it after the station has started
        truth = read_truth_csv(truth_path)
        result = score(station.estimates, truth)
    except (OSError, ValueError) as exc:
        (message,) = _leaf_messages(exc)
        outcome["score_error"] = message
        if json_path is not None:
            _write_json(Path(json_path), {"station": counters, "score_error": message})
        return outcome
    report = to_json(result)
    scored_target = min(e.target_id for e in station.estimates)
    n_scored = int(result.filtered.accepted.sum())
    scored = {
        "target_id": scored_target,
        "truth_steps": int(truth.times_s.shape[0]),
        "estimates_scored": n_scored,
        "estimates_off_truth_times": station.targets[scored_target].estimates - n_scored,
    }
    outcome["report"] = report
    outcome["scored"] = scored
    print(format_table(report), flush=True)
    if json_path is not None:
        _write_json(Path(json_path), {**report, "station": {**counters, "scored": scored}})
    if plots_dir is not None:
        from mavtrack.evaluation.plots import write_figures  # matplotlib is optional

        try:
            write_figures(result, Path(plots_dir))
        except RuntimeError as exc:  # matplotlib not installed
            outcome["score_error"] = f"cannot write the figures: {exc}"
    return outcome


# -- the command line ----------------------------------------------------------------------------


async def _run_with_signals(**kwargs: Any) -> dict[str, Any]:
    stop = asyncio.Event()
    loop = asyncio.get_running_loop()
    installed = []
    for sig in (signal.SIGINT, signal.SIGTERM):
        with contextlib.suppress(NotImplementedError, RuntimeError):  # not on every platform
            loop.add_signal_handler(sig, stop.set)
            installed.append(sig)
    try:
        return await run_station(stop=stop, **kwargs)
    finally:
        for sig in installed:
            loop.remove_signal_handler(sig)


def _leaf_messages(exc: BaseException) -> list[str]:
    if isinstance(exc, BaseExceptionGroup):
        return [m for e in exc.exceptions for m in _leaf_messages(e)]
    return [f"{type(exc).__name__}: {exc}" if isinstance(exc, OSError) else str(exc)]


def main(
    listen: str,
    csv_path: str | Path | None = None,
    truth_path: str | Path | None = None,
    tlog_path: str | Path | None = None,
    idle_exit_s: float | None = None,
    json_path: str | Path | None = None,
    plots_dir: str | Path | None = None,
    signing_key: SigningKey | None = None,
) -> int:
    """``mavtrack station``: run until SIGINT/SIGTERM or idle; 0 on success, 1 on failure.

    The last line on stdout is always ``{"process": "station", "counters": {...}}`` (empty
    counters when the station could not start). Failures (scoring, including a truth file that
    cannot be read; a port in use, a bad connection string, a file that cannot be written)
    are explained on stderr.
    """
    counters: dict[str, Any] = {}
    code = 0
    try:
        outcome = asyncio.run(
            _run_with_signals(
                listen=listen,
                csv_path=csv_path,
                truth_path=truth_path,
                tlog_path=tlog_path,
                idle_exit_s=idle_exit_s,
                json_path=json_path,
                plots_dir=plots_dir,
                signing_key=signing_key,
            )
        )
    except (OSError, ValueError) as exc:
        print(f"station: {_leaf_messages(exc)[0]}", file=sys.stderr, flush=True)
        code = 1
    except ExceptionGroup as group:  # a task failed: a write error on the CSV or the tlog
        expected, unexpected = group.split((OSError, ValueError))
        if unexpected is not None or expected is None:
            raise
        for message in _leaf_messages(expected):
            print(f"station: {message}", file=sys.stderr, flush=True)
        code = 1
    else:
        counters = outcome["counters"]
        if "score_error" in outcome:
            print(f"station: scoring failed: {outcome['score_error']}", file=sys.stderr)
            code = 1
    print(json.dumps({"process": "station", "counters": counters}), flush=True)
    return code
