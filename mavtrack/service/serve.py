"""``mavtrack serve``: the tracker service, an asyncio process.

Receives MAVLink 2 on one link (the UAV's ownship positions and target measurements; UDP, TCP
or serial, see :mod:`mavtrack.service.links`),
runs the pipeline, sends every estimate (MAVTRACK_TRACK_ESTIMATE and ADSB_VEHICLE) on another,
and says HEARTBEAT on both once a second as an onboard computer. What comes back on the output
link (the station's HEARTBEATs) is read, counted by message type (``out_received``) and dropped,
so that link's receive queue never fills. What is queued on the input link is processed as
one batch (at most ``YIELD_EVERY`` frames) whose estimates go out together at its end: a lone
measurement's at once. Tasks run in one TaskGroup;
SIGINT and SIGTERM stop it cleanly: what is queued is processed, the tlog is closed on a record
boundary, and the counters are printed. Every ``counters_interval_s`` the counters go out as a
JSON line on stderr and as MAVTRACK_SERVICE_COUNTERS on both links; rejections and track events
are logged on stderr, at most one line per reason per ``log_interval_s``.
"""

from __future__ import annotations

import asyncio
import json
import signal
import sys
import time
from collections import Counter
from collections.abc import Callable
from pathlib import Path
from typing import Any

from mavtrack.config import TrackerConfig
from mavtrack.mavlink import Codec, Frame, Message, TlogWriter, dialect
from mavtrack.mavlink.signing import SigningKey
from mavtrack.mavlink.signing_state import SigningStateStore, open_store, save_and_log

from .binding import Address
from .clock import wall_usec
from .heartbeat import heartbeat, send_heartbeats
from .links import Link, describe_open, open_option_link
from .pipeline import TrackerPipeline

YIELD_EVERY = 64  # frames (or datagrams of junk) between yields to the loop (heartbeats, ...)
# at the stop, what waits in the input socket's kernel buffer is read and processed too, up to
# this many datagrams: a 4 MiB buffer holds a few thousand; a flood that goes on cannot hold
# the stop for longer than this many datagrams' work
STOP_READ_DATAGRAMS = 65_536


class RateLimitedLog:
    """One line per key per interval, with how many were held back (monotonic clock)."""

    def __init__(self, interval_s: float) -> None:
        self.interval_s = interval_s
        self._last: dict[str, float] = {}
        self._held: dict[str, int] = {}

    def log(self, key: str, line: str, now_s: float) -> bool:
        last = self._last.get(key)
        if last is not None and now_s - last < self.interval_s:
            self._held[key] = self._held.get(key, 0) + 1
            return False
        held = self._held.pop(key, 0)
        suffix = f" (+{held} more since the last line)" if held else ""
        print(f"{line}{suffix}", file=sys.stderr, flush=True)
        self._last[key] = now_s
        return True


class TrackerService:
    """The pipeline between two links, with its tlog (received and sent packets)."""

    def __init__(
        self,
        cfg: TrackerConfig,
        tlog: TlogWriter | None = None,
        signing_key: SigningKey | None = None,
        clock_s: Callable[[], float] | None = None,
    ) -> None:
        self.cfg = cfg
        self.codec = Codec(
            cfg.service.system_id,
            cfg.service.component_id,
            signing_key=signing_key,
            clock_usec=wall_usec,
        )
        self.pipeline = TrackerPipeline(cfg)
        self.tlog = tlog
        self.datagrams = 0
        self.encode_errors: Counter[str] = Counter()  # messages that could not be sent, by type
        self.log = RateLimitedLog(cfg.service.log_interval_s)
        # monotonic: the rate limits, the uptime and the source bindings must not jump with
        # the wall clock (an NTP step would free every binding at once or freeze them)
        self._clock_s: Callable[[], float] = clock_s if clock_s is not None else time.monotonic
        self.tlog_errors = 0
        self.started_s = self._clock_s()
        # what comes back on the output link: decoded by a codec of its own (the input's
        # counters and signing streams stay the input's), counted, dropped; not verified, as
        # nothing in it is acted on
        self._out_codec = Codec(cfg.service.system_id, cfg.service.component_id)
        self.out_packets = 0
        self.out_messages: Counter[str] = Counter()
        # while a batch of received frames is processed (see _receive), what it sends waits
        # here, in order, and goes out at the batch's end: see flush()
        self._outbox: list[tuple[Link, bytes]] | None = None

    def encode(self, message: Message) -> bytes:
        raw = self.codec.encode(message)
        self.record(raw)
        return raw

    def record(self, raw: bytes) -> None:
        """Into the tlog; a write that fails (a full disk) is counted and logged, not raised."""
        if self.tlog is None:
            return
        try:
            self.tlog.write(wall_usec(), raw)
        except OSError as exc:
            self.tlog_errors += 1
            self.log.log("tlog", f"cannot write the tlog: {exc}", self._clock_s())

    def answer(self, link: Link, address: Address) -> None:
        """Let a ``udpin`` link answer ``address``, the sender of a fused frame: the last one
        the tracker believed (a stranger's junk, or any frame it did not fuse, never moves it;
        what only signing protects against: a stranger's own vehicle, fused, does)."""
        link.answer(address)

    def send(self, message: Message, out: Link) -> None:
        """Encode and send one message; one that cannot be encoded is counted, never raised."""
        try:
            raw = self.encode(message)
        except (ValueError, IndexError) as exc:  # a field beyond its type, an array too short
            name = str(message.get_type())
            self.encode_errors[name] += 1
            self.log.log(f"encode:{name}", f"cannot send {name}: {exc}", self._clock_s())
            return
        outbox = self._outbox
        if outbox is not None:
            outbox.append((out, raw))
        else:
            out.send(raw)

    def hold_sends(self) -> None:
        """From now until :meth:`flush`, estimates are encoded (and recorded) at once but sent
        at the flush, in order. A send that wakes a process asleep on the other end of a
        loopback costs tens of microseconds on a small VM, a send to one already awake a few:
        sent together, a batch's estimates wake their reader once."""
        if self._outbox is None:
            self._outbox = []

    def flush(self) -> None:
        """Send what :meth:`hold_sends` held, in order, and send at once again from now."""
        held, self._outbox = self._outbox, None
        for link, raw in held or ():
            link.send(raw)

    def decode(self, data: bytes) -> tuple[Frame, ...]:
        """One datagram's frames; what the codec refused is counted and logged (rate limited)."""
        self.datagrams += 1
        result = self.codec.decode(data)
        if result.rejected.frames or result.rejected.junk_bytes:
            now_s = self._clock_s()
            for reason, n in result.rejected.nonzero().items():
                self.log.log(f"decode:{reason}", f"rejected {n} x {reason} (decode)", now_s)
        return result.frames

    def discard_output_packet(self, data: bytes) -> None:
        """One packet that came back on the output link: counted by message type, dropped."""
        self.out_packets += 1
        self.out_messages.update(f.name for f in self._out_codec.decode(data).frames)

    def process_frame(self, frame: Frame, address: Address | None, out: Link) -> bool:
        """Run one frame through the pipeline and send what it gives; True if it was fused
        (its sender is one a ``udpin`` link may answer)."""
        now_s = self._clock_s()
        self.record(frame.raw)
        decision = self.pipeline.handle(frame, address, now_s)
        if decision.messages:
            send = self.send
            for message in decision.messages:
                send(message, out)
        why = decision.rejection
        if why is not None:
            src = f"{frame.system_id}/{frame.component_id}"
            self.log.log(why, f"rejected {frame.name} from {src}: {why}", now_s)
        if decision.events:
            for event in decision.events:  # one line per kind per interval
                self.log.log(f"event:{event.kind}", f"event {event}", now_s)
        return decision.fused

    def process_datagram(self, data: bytes, out: Link, address: Address | None = None) -> bool:
        """Every frame of one datagram; True if any was fused."""
        answered = False
        for frame in self.decode(data):
            answered = self.process_frame(frame, address, out) or answered
        return answered

    def counters(self, links: dict[str, Link]) -> dict[str, Any]:
        for link in links.values():
            link.refresh_kernel_drops()
        return {
            "datagrams": self.datagrams,
            "frames": self.codec.frames_total,
            "decode_rejected": self.codec.rejected_total.nonzero(),
            "encode_errors": dict(sorted(self.encode_errors.items())),
            "tlog_errors": self.tlog_errors,
            "out_received": {
                "packets": self.out_packets,
                "messages": dict(sorted(self.out_messages.items())),
                "decode_rejected": self._out_codec.rejected_total.nonzero(),
            },
            **self.pipeline.counters(),
            "links": {name: vars(link.counters) for name, link in links.items()},
        }

    def counters_message(self, links: dict[str, Link]) -> Message:
        totals = self.pipeline.totals()
        return dialect.MAVLink_mavtrack_service_counters_message(
            uptime_ms=int((self._clock_s() - self.started_s) * 1000) & 0xFFFFFFFF,
            datagrams_received=links["in"].counters.datagrams_received & 0xFFFFFFFF,
            datagrams_dropped=links["in"].counters.datagrams_dropped_overflow & 0xFFFFFFFF,
            decode_rejected=self.codec.rejected_total.frames & 0xFFFFFFFF,
            frames=self.codec.frames_total & 0xFFFFFFFF,
            fused=totals["fused"] & 0xFFFFFFFF,
            rejected=totals["rejected"] & 0xFFFFFFFF,
            ignored=totals["ignored"] & 0xFFFFFFFF,
            estimates_sent=self.pipeline.estimates_sent & 0xFFFFFFFF,
            tracks=min(self.pipeline.track_count, 0xFFFF),
        )


async def _receive(service: TrackerService, inbound: Link, outbound: Link) -> None:
    """Frames in, estimates out; the loop is given back every ``YIELD_EVERY`` frames, so that
    a datagram packed with frames cannot hold it (heartbeats, signals) for longer than that.

    What is queued is processed as one batch (at most ``YIELD_EVERY`` frames): its estimates
    go out together when the queue is empty or the loop is given back (:meth:`hold_sends`),
    so an estimate waits at most for the rest of its batch, and a lone measurement's estimate
    is sent as soon as it is made."""
    n = 0
    try:
        while True:
            if not inbound.pending():
                service.flush()  # nothing more queued: the batch's estimates go now
            data, address = await inbound.recv()
            service.hold_sends()
            answered = False
            frames = service.decode(data)
            for i, frame in enumerate(frames):
                answered = service.process_frame(frame, address, outbound) or answered
                n += 1
                if n % YIELD_EVERY == 0:
                    service.flush()
                    try:
                        await asyncio.sleep(0)  # stay responsive under a flood: heartbeats, ...
                    except asyncio.CancelledError:
                        # the stop: this datagram is off the queue, so the stop's drain of the
                        # queue never sees the rest of its frames: they are processed here
                        for rest in frames[i + 1 :]:
                            answered = service.process_frame(rest, address, outbound) or answered
                        if answered:
                            service.answer(inbound, address)
                        raise
                    service.hold_sends()
            n += 1  # a datagram of junk is work too
            if answered:
                service.answer(inbound, address)  # the sender of a fused frame, not a stranger
            if n % YIELD_EVERY == 0:
                service.flush()
                await asyncio.sleep(0)
    finally:
        service.flush()  # cancelled mid-batch (the stop): what was made still goes


async def _drain(service: TrackerService, outbound: Link) -> None:
    """Read what comes back on the output link (the station's HEARTBEATs), count and drop it:
    unread, it would fill the link's queue and count as ``datagrams_dropped_overflow``."""
    n = 0
    while True:
        data, _ = await outbound.recv()
        service.discard_output_packet(data)
        n += 1
        if n % YIELD_EVERY == 0:
            await asyncio.sleep(0)  # a flood on it cannot hold the loop either


async def _report(service: TrackerService, links: dict[str, Link], interval_s: float) -> None:
    while True:
        await asyncio.sleep(interval_s)
        print(f"counters {json.dumps(service.counters(links))}", file=sys.stderr, flush=True)
        raw = service.encode(service.counters_message(links))
        for link in links.values():
            link.send(raw)


def _log(line: str) -> None:
    print(line, file=sys.stderr, flush=True)


def _save_signing_state(store: SigningStateStore, service: TrackerService) -> None:
    """Save if the streams changed; a failure is logged (rate limited), never raised."""
    save_and_log(store, service.codec, asyncio.get_running_loop().time(), _log)


async def _save_signing_state_every(
    store: SigningStateStore, service: TrackerService, interval_s: float
) -> None:
    while True:
        await asyncio.sleep(interval_s)
        _save_signing_state(store, service)


async def run_service(
    cfg: TrackerConfig,
    listen: str,
    send_to: str,
    *,
    tlog_path: Path | None = None,
    signing_key: SigningKey | None = None,
    signing_state: Path | None = None,
    stop: asyncio.Event | None = None,
    ready: asyncio.Future[int] | None = None,
) -> dict[str, Any]:
    """Serve until ``stop`` is set (or the task is cancelled); return the final counters.

    ``ready`` gets the bound port once the service listens. ``signing_state`` (with a key) is
    the file of the signing streams' last timestamps: loaded at start, saved every
    ``counters_interval_s`` when changed and at the stop (see mavtrack.mavlink.signing_state).
    """
    stop = stop or asyncio.Event()
    tlog = TlogWriter(tlog_path) if tlog_path is not None else None
    try:
        # an OptionError naming --in or --out for a link that cannot work (a port in use, a
        # host that does not resolve, a udpin output: the tracker sends first on it)
        inbound = await open_option_link("--in", listen, queue_size=cfg.service.queue_size)
        async with inbound, await open_option_link("--out", send_to, sends_first=True) as outbound:
            service = TrackerService(cfg, tlog, signing_key)
            # before the first datagram is decoded; a corrupt file raises SigningStateError
            store = open_store(signing_state, service.codec, cfg.service.log_interval_s, _log)
            links = {"in": inbound, "out": outbound}
            port = inbound.local_address[1]
            print(describe_open(inbound, listen), file=sys.stderr, flush=True)
            if signing_key is not None:
                print(f"signing with key {signing_key.fingerprint}", file=sys.stderr, flush=True)
            if ready is not None:
                ready.set_result(int(port))

            def send_both(raw: bytes) -> list[bool]:
                return [outbound.send(raw), inbound.send(raw)]

            hb = heartbeat(dialect.MAV_TYPE_ONBOARD_CONTROLLER)
            try:
                async with asyncio.TaskGroup() as tg:
                    tasks = [
                        tg.create_task(_receive(service, inbound, outbound)),
                        tg.create_task(_drain(service, outbound)),
                        tg.create_task(
                            send_heartbeats(
                                service.encode, hb, send_both, cfg.service.heartbeat_interval_s
                            )
                        ),
                        tg.create_task(_report(service, links, cfg.service.counters_interval_s)),
                    ]
                    if store is not None:
                        interval_s = cfg.service.counters_interval_s
                        saver = _save_signing_state_every(store, service, interval_s)
                        tasks.append(tg.create_task(saver))
                    await stop.wait()
                    for task in tasks:
                        task.cancel()
            finally:
                # what is already queued is still processed, and what the kernel already holds
                # for the socket (up to STOP_READ_DATAGRAMS, should a flood go on): nothing
                # that had reached the host before the stop is lost
                budget = STOP_READ_DATAGRAMS
                while True:
                    while inbound.pending():
                        data, address = await inbound.recv()
                        service.process_datagram(data, outbound, address)
                    got = inbound.take_waiting(budget) if budget > 0 else 0
                    if not got:
                        break
                    budget -= got
                while outbound.pending():
                    data, _ = await outbound.recv()
                    service.discard_output_packet(data)
                if store is not None:  # after the last queued datagram: nothing accepted is lost
                    _save_signing_state(store, service)
            return service.counters(links)
    finally:
        if tlog is not None:
            try:
                tlog.close()
            except OSError as exc:  # what the full disk kept: reported, the counters still go
                print(f"cannot close the tlog: {exc}", file=sys.stderr, flush=True)


def main(
    cfg: TrackerConfig,
    listen: str,
    send_to: str,
    tlog_path: Path | None = None,
    signing_key: SigningKey | None = None,
    signing_state: Path | None = None,
) -> int:
    """Run under asyncio with SIGINT/SIGTERM stopping it; print the final counters as JSON."""

    async def _main() -> dict[str, Any]:
        stop = asyncio.Event()
        loop = asyncio.get_running_loop()
        for sig in (signal.SIGINT, signal.SIGTERM):
            loop.add_signal_handler(sig, stop.set)
        return await run_service(
            cfg,
            listen,
            send_to,
            tlog_path=tlog_path,
            signing_key=signing_key,
            signing_state=signing_state,
            stop=stop,
        )

    counters = asyncio.run(_main())
    print(json.dumps({"process": "serve", "counters": counters}), flush=True)
    return 0
