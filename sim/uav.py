"""The simulated UAV process, behind ``mavtrack sim``: a planned flight sent over MAVLink.

:func:`run_uav` sends the messages of :func:`sim.uav_plan.plan` (whose docstring says what is on
the wire: clock, frames, heights, the exact GPS, the noise) over a ``udpout`` link paced in real
time divided by ``speed``, with a HEARTBEAT at 1 Hz from its own task, and records every packet
it sends in a tlog. :func:`main` is ``mavtrack sim``: plan, fly until the end or a signal, print
one JSON line of counters.
"""

from __future__ import annotations

import asyncio
import contextlib
import json
import math
import signal
import sys
from collections import Counter
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from mavtrack.config import ScenarioConfig
from mavtrack.errors import OptionError
from mavtrack.mavlink import Codec, Message, TlogWriter, dialect
from mavtrack.mavlink.signing import SigningKey
from mavtrack.progress import ProgressLine
from mavtrack.service.clock import wall_usec
from mavtrack.service.heartbeat import heartbeat as service_heartbeat
from mavtrack.service.links import Link, open_option_link

from .ownship_tlog import OwnshipRecording, read_ownship_tlog
from .truth_csv import write_truth_csv
from .uav_plan import UavPlan, plan

__all__ = ["UavStatus", "heartbeat", "main", "run_uav"]


def heartbeat() -> Message:
    """The UAV's HEARTBEAT: a generic fixed-wing, active."""
    return service_heartbeat(dialect.MAV_TYPE_FIXED_WING, dialect.MAV_AUTOPILOT_GENERIC)


# -- running (asyncio, UDP) ---------------------------------------------------------------


@dataclass
class _Sender:
    """Encodes, sends (one packet per datagram) and logs; counts what went out."""

    codec: Codec
    link: Link
    tlog: TlogWriter | None
    sent: Counter[str] = field(default_factory=Counter)

    def send(self, message: Message) -> bool:
        packet = self.codec.encode(message)
        if not self.link.send(packet):
            return False  # counted by the link (send_errors, send_without_peer, ...)
        self.sent[str(message.get_type())] += 1
        if self.tlog is not None:
            self.tlog.write(wall_usec(), packet)
        return True


@dataclass
class _Progress:
    events_sent: int = 0  # events handed to the sender (sent or failed)
    sim_time_s: float = 0.0  # sim time of the last of them


async def _send_events(
    events: Sequence[tuple[float, Message]],
    sender: _Sender,
    start: float,
    speed: float,
    progress: _Progress,
) -> None:
    """Send each event at ``start + t / speed`` on the loop clock.

    Each due time is computed from the start, never from the previous send, so lateness does
    not accumulate. A late event is sent at once; ``sleep(0)`` then only yields to the loop (no
    wall time is spent) so the heartbeat and any receiver keep running during a catch-up.
    """
    loop = asyncio.get_running_loop()
    for t, message in events:
        delay = start + t / speed - loop.time()
        await asyncio.sleep(max(delay, 0.0))
        sender.send(message)
        progress.events_sent += 1
        progress.sim_time_s = t


async def _heartbeats(sender: _Sender, start: float, interval_s: float) -> None:
    """HEARTBEAT at ``start``, ``start + interval``, ... of wall time until cancelled."""
    loop = asyncio.get_running_loop()
    k = 0
    while True:
        await asyncio.sleep(max(start + k * interval_s - loop.time(), 0.0))
        sender.send(heartbeat())
        k += 1


@dataclass(frozen=True)
class UavStatus:
    """Where a flight is, for a progress line: sim time flown of the plan's, what went out."""

    sim_time_s: float
    duration_s: float
    messages_sent: int


def _status_reporter(
    plan: UavPlan,
    sender: _Sender,
    start: float,
    speed: float,
    on_progress: Callable[[UavStatus], None],
) -> Callable[[], None]:
    """A call that gives ``on_progress`` the flight's status at the loop's time."""
    loop = asyncio.get_running_loop()
    duration_s = plan.events[-1][0] if plan.events else 0.0

    def report() -> None:
        flown_s = min(max((loop.time() - start) * speed, 0.0), duration_s)
        on_progress(UavStatus(flown_s, duration_s, sum(sender.sent.values())))

    return report


async def _every(interval_s: float, call: Callable[[], None]) -> None:
    """``call()`` now and every ``interval_s`` of loop time until cancelled."""
    while True:
        call()
        await asyncio.sleep(interval_s)


async def run_uav(
    plan: UavPlan,
    out: str,
    speed: float,
    *,
    tlog_path: Path | None = None,
    truth_path: Path | None = None,
    system_id: int = 1,
    component_id: int = 1,
    heartbeat_interval_s: float = 1.0,
    stop: asyncio.Event | None = None,
    signing_key: SigningKey | None = None,
    on_progress: Callable[[UavStatus], None] | None = None,
    progress_interval_s: float = 0.25,
) -> dict[str, Any]:
    """Fly ``plan`` over the link ``out`` (e.g. ``udpout:127.0.0.1:14560``); counters back.

    Sim time ``t`` is sent at wall ``start + t / speed``. HEARTBEATs go out every
    ``heartbeat_interval_s`` of wall time from their own task, and once more after the last
    event, which ends the run. Setting ``stop`` ends it early, cleanly (the final heartbeat
    is still sent and the counters say ``"stopped": true``). The link is opened first (a
    :class:`mavtrack.errors.OptionError` for ``--out`` if it cannot work), then the truth CSV
    is written, before anything is sent; the tlog records every packet the link accepted,
    stamped with the wall clock, and is closed on every way out, cancellation included.
    ``on_progress`` (the command's progress line) is called every ``progress_interval_s`` of
    wall time with a :class:`UavStatus`.
    """
    if not (math.isfinite(speed) and speed > 0):
        raise ValueError(f"speed must be a finite number > 0, got {speed}")
    if not (math.isfinite(heartbeat_interval_s) and heartbeat_interval_s > 0):
        raise ValueError(f"heartbeat_interval_s must be > 0, got {heartbeat_interval_s}")
    # checks the ids before any file or socket; with a key, every packet is signed
    codec = Codec(system_id, component_id, signing_key=signing_key, clock_usec=wall_usec)
    loop = asyncio.get_running_loop()
    stop_event = stop if stop is not None else asyncio.Event()
    # an OptionError naming --out for a link that cannot work (a udpin, a host that does not
    # resolve), before any file is written
    link = await open_option_link("--out", out, sends_first=True)
    tlog: TlogWriter | None = None
    try:
        if truth_path is not None:
            write_truth_csv(truth_path, plan.truth)
        if tlog_path is not None:
            Path(tlog_path).parent.mkdir(parents=True, exist_ok=True)
            tlog = TlogWriter(tlog_path)
        sender = _Sender(codec, link, tlog)
        progress = _Progress()
        start = loop.time()
        async with asyncio.TaskGroup() as tg:
            sending = tg.create_task(_send_events(plan.events, sender, start, speed, progress))
            beating = tg.create_task(_heartbeats(sender, start, heartbeat_interval_s))
            stopping = tg.create_task(stop_event.wait())
            tasks = [sending, beating, stopping]
            if on_progress is not None:
                status = _status_reporter(plan, sender, start, speed, on_progress)
                tasks.append(tg.create_task(_every(progress_interval_s, status)))
            await asyncio.wait((sending, stopping), return_when=asyncio.FIRST_COMPLETED)
            stopped = not sending.done()
            for task in tasks:
                task.cancel()  # a cancelled child does not fail the group
        sender.send(heartbeat())  # the final heartbeat
        wall_duration_s = loop.time() - start
    finally:
        try:
            await link.aclose()  # TCP, serial: what was written goes out before it closes
        finally:
            if tlog is not None:
                tlog.close()
    lc = link.counters
    return {
        "messages_sent": dict(sorted(sender.sent.items())),
        "datagrams_sent": lc.datagrams_sent,
        "bytes_sent": lc.bytes_sent,
        "send_errors": lc.send_errors,
        "send_without_peer": lc.send_without_peer,
        # a tcpin with no client drops what is sent (the other links have no such counter)
        "frames_dropped_no_client": getattr(lc, "frames_dropped_no_client", 0),
        "tlog_records": tlog.records_written if tlog is not None else 0,
        "events_planned": len(plan.events),
        "events_sent": progress.events_sent,
        "stopped": stopped,
        "speed": speed,
        "wall_duration_s": wall_duration_s,
        "sim_duration_s": progress.sim_time_s,
    }


def main(
    cfg: ScenarioConfig,
    out: str,
    speed: float,
    seed: int,
    tlog_path: str | Path | None = None,
    truth_path: str | Path | None = None,
    signing_key: SigningKey | None = None,
    ownship_tlog: str | Path | None = None,
    sensor_messages: str = "mavtrack",
) -> int:
    """``mavtrack sim``: plan, fly until the end or SIGINT/SIGTERM, print one JSON line; 0.

    With ``ownship_tlog`` the observer flies the GLOBAL_POSITION_INT track of that recording
    (see :func:`plan`); what was read from it is on stderr and in the counters.
    """
    if not (math.isfinite(speed) and speed > 0):
        raise ValueError(f"speed must be a finite number > 0, got {speed}")
    recording = _ownship_recording(ownship_tlog) if ownship_tlog is not None else None
    flight = plan(cfg, seed, ownship=recording, sensor_messages=sensor_messages)
    if recording is not None:
        print(f"observer path: {_describe_recording(recording)}", file=sys.stderr, flush=True)

    async def fly_until_stopped() -> dict[str, Any]:
        loop = asyncio.get_running_loop()
        stop = asyncio.Event()
        signals = (signal.SIGINT, signal.SIGTERM)
        for sig in signals:
            with contextlib.suppress(NotImplementedError):  # not on Windows' event loop
                loop.add_signal_handler(sig, stop.set)
        # a line a second on a terminal's stderr, from the first second on
        progress = ProgressLine(sys.stderr, loop.time(), delay_s=1.0, interval_s=1.0)

        def show(status: UavStatus) -> None:
            progress.update(loop.time(), lambda: status_line(status, speed))

        try:
            return await run_uav(
                flight,
                out,
                speed,
                tlog_path=Path(tlog_path) if tlog_path is not None else None,
                truth_path=Path(truth_path) if truth_path is not None else None,
                stop=stop,
                signing_key=signing_key,
                on_progress=show if progress.enabled else None,
            )
        finally:
            progress.close()
            for sig in signals:
                with contextlib.suppress(NotImplementedError):
                    loop.remove_signal_handler(sig)

    counters = asyncio.run(fly_until_stopped())
    if recording is not None:
        counters["ownship_recording"] = _recording_summary(recording)
    print(json.dumps({"process": "uav", "counters": counters}), flush=True)
    return 0


def _ownship_recording(path: str | Path) -> OwnshipRecording:
    """--ownship-tlog read; what makes it unflyable is an OptionError naming the option."""
    try:
        return read_ownship_tlog(path)
    except ValueError as exc:
        raise OptionError("--ownship-tlog", path, str(exc).removeprefix(f"{path}: ")) from exc


def status_line(status: UavStatus, speed: float) -> str:
    """``sim 12/600 s (2%) at 1x, 1234 messages sent``: the progress line of ``mavtrack sim``."""
    share = status.sim_time_s / status.duration_s if status.duration_s > 0 else 1.0
    return (
        f"sim {status.sim_time_s:.0f}/{status.duration_s:.0f} s ({share:.0%}) at {speed:g}x, "
        f"{status.messages_sent} messages sent"
    )


def _recording_summary(recording: OwnshipRecording) -> dict[str, Any]:
    o = recording.origin
    return {
        "path": recording.path,
        "source": f"{recording.system_id}/{recording.component_id}",
        "span_s": recording.span_s,
        "first_fix": [o.latitude_deg, o.longitude_deg, o.altitude_m],
        "gaps_over_2s": [[round(a, 3), round(b, 3)] for a, b in recording.gaps(2.0)],
        **recording.counts,
    }


def _describe_recording(recording: OwnshipRecording) -> str:
    o, c = recording.origin, recording.counts
    gaps = recording.gaps(2.0)
    return (
        f"{recording.path}: {c['fixes_used']} GLOBAL_POSITION_INT fixes of "
        f"{recording.system_id}/{recording.component_id} over {recording.span_s:.1f} s from "
        f"{o.latitude_deg:.7f}, {o.longitude_deg:.7f}, {o.altitude_m:.2f} m (the scenario's "
        f"origin); {len(gaps)} gaps over 2 s (longest {max((g for _, g in gaps), default=0):.1f}"
        " s) bridged by interpolation"
    )
