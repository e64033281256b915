"""One run of the station: the link, the station and its outputs, and the tasks that serve them."""

from __future__ import annotations

import asyncio
import sys
import time
from dataclasses import asdict
from typing import Any

from mavtrack.mavlink import TlogWriter
from mavtrack.mavlink.signing_state import (
    DEFAULT_SAVE_INTERVAL_S,
    SigningStateStore,
    save_and_log,
)
from mavtrack.service.clock import wall_usec
from mavtrack.service.links import Link
from mavtrack.service.udp import Address

from .csv_out import EstimateCsvWriter
from .estimate import StationEstimate, format_estimate
from .receiver import HEARTBEAT_INTERVAL_S, Station
from .tables import format_gap


def log(line: str) -> None:
    """A line of the station's on stderr."""
    print(f"station: {line}", file=sys.stderr, flush=True)


class Session:
    """The receive task, the 1 Hz HEARTBEAT, the idle watch and the signing-state saver.

    Only a frame of the tracker's from its address (``Received.from_tracker``) names the
    link's peer (so HEARTBEATs go to the tracker, never to a stranger) and restarts the idle
    clock, which starts with the session: until the tracker is heard, the station answers no
    one, and a station that hears only strangers stops as one that hears nothing, ``idle_exit_s``
    after its start.
    """

    def __init__(
        self,
        link: Link,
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
        self.tracker_heard = asyncio.Event()  # the link has a peer: the tracker's address
        # monotonic time of the last datagram with a tracker's frame (the start, before one)
        self.last_tracker_s = 0.0
        self.heartbeats_sent = 0
        self._last_shown: dict[int, float] = {}  # target -> monotonic time of its last line

    async def serve(
        self,
        stop: asyncio.Event,
        idle_exit_s: float | None,
        store: SigningStateStore | None = None,
        save_interval_s: float = DEFAULT_SAVE_INTERVAL_S,
    ) -> None:
        """Until ``stop`` is set (or ``idle_exit_s`` pass without the tracker: since its last
        frame, or since the start if it was never heard); what arrived before is still
        recorded. With a ``store``, the signing state is saved
        every ``save_interval_s`` (when it changed) and once more after the last datagram."""
        self.last_tracker_s = time.monotonic()  # the idle clock starts now
        try:
            async with asyncio.TaskGroup() as tg:
                tasks = [
                    tg.create_task(self._receive(), name="station-receive"),
                    tg.create_task(self._heartbeat(), name="station-heartbeat"),
                ]
                if idle_exit_s is not None:
                    tasks.append(tg.create_task(self._idle_watch(idle_exit_s, stop), name="idle"))
                if store is not None:
                    saver = self._save_every(store, save_interval_s)
                    tasks.append(tg.create_task(saver, name="station-signing-state"))
                await stop.wait()
                for task in tasks:
                    task.cancel()
            while self.link.pending():  # returns at once: the queue is not empty
                data, addr = await self.link.recv()
                self._ingest(data, addr)
        finally:
            if store is not None:  # after the last datagram: nothing accepted is lost
                save_and_log(store, self.station.codec, time.monotonic(), log)

    async def _receive(self) -> None:
        while True:
            data, addr = await self.link.recv()
            self._ingest(data, addr)

    async def _heartbeat(self) -> None:
        await self.tracker_heard.wait()  # udpin has nobody to send to before that
        while True:
            if self.link.send(self.station.heartbeat()):
                self.heartbeats_sent += 1
            await asyncio.sleep(HEARTBEAT_INTERVAL_S)

    async def _idle_watch(self, idle_exit_s: float, stop: asyncio.Event) -> None:
        while (remaining := self.last_tracker_s + idle_exit_s - time.monotonic()) > 0:
            await asyncio.sleep(remaining)
        if self.tracker_heard.is_set():
            log(f"no datagram for {idle_exit_s:g} s, exiting (only the tracker's count)")
        else:
            log(f"no datagram from a tracker in {idle_exit_s:g} s since the start, exiting")
        stop.set()

    async def _save_every(self, store: SigningStateStore, interval_s: float) -> None:
        while True:
            await asyncio.sleep(interval_s)
            save_and_log(store, self.station.codec, time.monotonic(), log)

    def _ingest(self, datagram: bytes, addr: Address) -> None:
        now_usec, now_s = wall_usec(), time.monotonic()
        result = self.station.receive(datagram, now_usec, addr, now_s)
        if result.from_tracker:  # a valid (with a key: verified) frame of the tracker's
            self.last_tracker_s = now_s
            self.link.answer(addr)  # heartbeats go to it, never to a stranger
            self.tracker_heard.set()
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
        return {
            **self.station.counters(),
            "heartbeats_sent": self.heartbeats_sent,
            "csv_rows": 0 if self.csv_writer is None else self.csv_writer.rows_written,
            "tlog_records": 0 if self.tlog is None else self.tlog.records_written,
            "link": asdict(self.link.counters),
        }
