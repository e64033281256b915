"""``mavtrack station``: the receiver as an asyncio process, and its command line."""

from __future__ import annotations

import asyncio
import contextlib
import ipaddress
import json
import signal
import sys
import time
from collections.abc import Callable, Sequence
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
from mavtrack.mavlink.signing_state import (
    DEFAULT_SAVE_INTERVAL_S,
    SigningStateError,
    SigningStateStore,
)
from mavtrack.service.binding import FixedAddress, SourceKey, parse_source
from mavtrack.service.clock import wall_usec
from mavtrack.service.udp import Address, UdpLink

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
from .scoring import TargetScore, score_targets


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
        self.answered = asyncio.Event()  # the link has a peer: a sender of the tracker's frames
        # the first datagram, then the last with a frame of the tracker's: a stranger's traffic
        # cannot keep the station from its idle exit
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
            data, addr = await self.link.recv()  # returns at once: the queue is not empty
            self._ingest(data, addr)

    async def _receive(self) -> None:
        while True:
            data, addr = await self.link.recv()
            self._ingest(data, addr)

    async def _heartbeat(self) -> None:
        await self.answered.wait()  # udpin has nobody to send to before that
        while True:
            if self.link.send(self.station.heartbeat()):
                self.heartbeats_sent += 1
            await asyncio.sleep(HEARTBEAT_INTERVAL_S)

    async def _idle_watch(self, idle_exit_s: float, stop: asyncio.Event) -> None:
        await self.first_datagram.wait()
        while (remaining := self.last_datagram_monotonic + idle_exit_s - time.monotonic()) > 0:
            await asyncio.sleep(remaining)
        print(
            f"station: no datagram for {idle_exit_s:g} s, exiting (only the tracker's count)",
            file=sys.stderr,
            flush=True,
        )
        stop.set()

    def _ingest(self, datagram: bytes, addr: Address) -> None:
        now_usec, now_s = wall_usec(), time.monotonic()
        if not self.first_datagram.is_set():
            self.last_datagram_monotonic = now_s
            self.first_datagram.set()
        result = self.station.receive(datagram, now_usec, addr, now_s)
        if result.from_tracker:  # a valid (with a key: verified) frame of the tracker's
            self.last_datagram_monotonic = now_s
            self.link.answer(addr)  # heartbeats go to it, never to a stranger
            self.answered.set()
        if self.tlog is not None:
            for frame in result.frames:
                self.tlog.write(now_usec, frame.raw)
        for gap in result.gaps:
            print(format_gap(gap), flush=True)
        for est in result.estimates:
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


def _load_signing_state(path: str | Path | None, codec: Codec) -> SigningStateStore | None:
    """The state file's streams into the codec, before the first datagram is decoded; a
    corrupt file raises SigningStateError (the station does not start)."""
    if path is None:
        return None
    store = SigningStateStore(path)
    n = store.load_into(codec)
    print(f"signing state {path}: {n} streams loaded", file=sys.stderr, flush=True)
    return store


def _save_signing_state(store: SigningStateStore, codec: Codec) -> None:
    line = store.try_save(codec, time.monotonic())  # never raises; rate limited
    if line is not None:
        print(f"station: {line}", file=sys.stderr, flush=True)


async def _serve_saving_signing_state(
    session: _Session,
    stop: asyncio.Event,
    idle_exit_s: float | None,
    store: SigningStateStore | None,
    interval_s: float,
) -> None:
    """``session.serve``, with the signing state saved every ``interval_s`` (when it changed)
    and once more after the last queued datagram."""
    if store is None:
        await session.serve(stop, idle_exit_s)
        return

    async def save_every() -> None:
        while True:
            await asyncio.sleep(interval_s)
            _save_signing_state(store, session.station.codec)

    try:
        async with asyncio.TaskGroup() as tg:
            saver = tg.create_task(save_every(), name="station-signing-state")
            await session.serve(stop, idle_exit_s)
            saver.cancel()
    finally:
        _save_signing_state(store, session.station.codec)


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
    trackers: Sequence[str] = (),
    target_id: int | None = None,
    on_listening: Callable[[str], None] | None = None,
    signing_key: SigningKey | None = None,
    signing_state: str | Path | None = None,
    signing_state_interval_s: float = DEFAULT_SAVE_INTERVAL_S,
) -> dict[str, Any]:
    """Receive until ``stop`` is set or ``idle_exit_s`` pass without a datagram (after the
    first); then close the files and, with a truth file, score and report.

    Returns ``{"counters": {...}}``, plus ``"report"`` (the ``mavtrack scenario`` JSON) and
    ``"scored"`` (what was aligned) when scored, or ``"score_error"`` (a message) when scoring
    or the figures failed (the truth file is read only then: the simulated UAV may write it
    after the station started). A bad ``listen`` string raises ValueError, a port in use
    OSError.
    ``on_listening`` is called with the bound endpoint (``udpin:HOST:PORT``) once listening.
    ``trackers`` (``SYS/COMP[@HOST[:PORT]]``, HOST an IP address; a bad one raises
    ValueError): the only sources whose estimates are recorded; none: the first source heard
    with a valid estimate. ``target_id``: score that target; without it every target with
    estimates on truth times is scored, the one with the most is the ``"report"`` and the
    others are listed in ``"other_targets"``. Only our own failures are a ``"score_error"``
    (no truth file, a named target with nothing to score, nothing scoreable at all): a target
    that cannot be scored is listed with its error.
    ``signing_state`` (with a key): the signing streams' last timestamps, loaded before the
    first datagram (a corrupt file raises SigningStateError, a ValueError), saved every
    ``signing_state_interval_s`` when changed and after the last datagram.
    """
    if idle_exit_s is not None and not idle_exit_s > 0.0:
        raise ValueError(f"idle_exit_s must be > 0, got {idle_exit_s}")
    if not show_interval_s >= 0.0:
        raise ValueError(f"show_interval_s must be >= 0, got {show_interval_s}")
    stop = stop if stop is not None else asyncio.Event()
    codec = Codec(
        STATION_SYSTEM_ID, STATION_COMPONENT_ID, signing_key=signing_key, clock_usec=wall_usec
    )  # with a key: only signed, genuine, fresh frames are taken; our own are signed
    if target_id is not None and not 0 <= target_id <= 0xFFFF_FFFF:
        raise ValueError(f"target_id must be a uint32, got {target_id}")
    station = Station(gap_s=gap_s, codec=codec, trackers=_parse_trackers(trackers))
    store = _load_signing_state(signing_state, codec)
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
        interval_s = signing_state_interval_s
        await _serve_saving_signing_state(session, stop, idle_exit_s, store, interval_s)
    counters = session.counters()
    outcome: dict[str, Any] = {"counters": counters}
    if truth_path is None:
        if json_path is not None:
            _write_json(Path(json_path), {"station": counters})
        return outcome
    try:
        # read at the end: the simulated UAV may write it after the station has started
        truth = read_truth_csv(truth_path)
        main, *others = score_targets(station.estimates, truth, target_id)
        result = main.result
        if result is None:  # not so: the first always has one (a named target's error raises)
            raise ValueError(f"target {main.target_id}: {main.error}")
    except (OSError, ValueError) as exc:
        (message,) = _leaf_messages(exc)
        outcome["score_error"] = message
        if json_path is not None:
            _write_json(Path(json_path), {"station": counters, "score_error": message})
        return outcome
    report = to_json(result)
    scored = {
        "target_id": main.target_id,
        "truth_steps": int(truth.times_s.shape[0]),
        "estimates_scored": main.on_truth_times,
        "estimates_off_truth_times": main.estimates - main.on_truth_times,
    }
    other_targets = [_brief(s) for s in others]
    outcome["report"] = report
    outcome["scored"] = scored
    outcome["other_targets"] = other_targets
    print(format_table(report), flush=True)
    for s, brief in zip(others, other_targets, strict=True):
        print(_brief_line(s, brief), flush=True)
    if json_path is not None:
        station_json = {**counters, "scored": scored, "other_targets": other_targets}
        _write_json(Path(json_path), {**report, "station": station_json})
    if plots_dir is not None:
        from mavtrack.evaluation.plots import write_figures  # matplotlib is optional

        try:
            write_figures(result, Path(plots_dir))
        except RuntimeError as exc:  # matplotlib not installed
            outcome["score_error"] = f"cannot write the figures: {exc}"
    return outcome


def _parse_trackers(trackers: Sequence[str]) -> dict[SourceKey, FixedAddress | None]:
    """``--tracker`` values; HOST must be an IP address (frames come from one, not a name)."""
    parsed: dict[SourceKey, FixedAddress | None] = {}
    for text in trackers:
        key, fixed = parse_source(text)
        if fixed is not None:
            try:  # in the socket's form: "::1", not "0::1"
                fixed = FixedAddress(str(ipaddress.ip_address(fixed.host)), fixed.port)
            except ValueError:
                raise ValueError(f"{text!r}: the host must be an IP address") from None
        parsed[key] = fixed
    return parsed


def _brief(s: TargetScore) -> dict[str, Any]:
    """A target other than the main one, in a few numbers (or why it has none)."""
    brief: dict[str, Any] = {
        "target_id": s.target_id,
        "estimates_scored": s.on_truth_times,
        "estimates_off_truth_times": s.estimates - s.on_truth_times,
    }
    if s.result is None:
        return {**brief, "error": s.error}
    convergence = to_json(s.result)["convergence"]
    totals = {f"{seg}_total_s": convergence[seg]["total"]["median_s"] for seg in convergence}
    return {**brief, **totals}


def _brief_line(s: TargetScore, brief: dict[str, Any]) -> str:
    head = f"target {s.target_id}: {s.on_truth_times} estimates on truth times"
    if s.result is None:
        return f"{head}, not scored: {s.error}"
    totals = [f"{k.removesuffix('_total_s')} {v}" for k, v in brief.items() if "_total" in k]
    return f"{head}, total convergence (s): {', '.join(totals)}"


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
    signing_state: str | Path | None = None,
    trackers: Sequence[str] = (),
    target_id: int | None = None,
) -> int:
    """``mavtrack station``: run until SIGINT/SIGTERM or idle; 0 on success, 1 on failure,
    2 when the signing state file is corrupt (the station refuses to start).

    The last line on stdout is always ``{"process": "station", "counters": {...}}`` (empty
    counters when the station could not start). Failures (scoring, including a truth file that
    cannot be read; a port in use, a bad connection string or ``--tracker``, a file that
    cannot be written) are explained on stderr. What others sent is never a failure: a target
    that cannot be scored is reported, and ``trackers``/``target_id`` are as in
    :func:`run_station`.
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
                signing_state=signing_state,
                trackers=trackers,
                target_id=target_id,
            )
        )
    except SigningStateError as exc:  # safer not to start than to accept replays
        print(f"station: {exc}", file=sys.stderr, flush=True)
        code = 2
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
