"""``mavtrack station``: the receiver as an asyncio process, and its command line."""

from __future__ import annotations

import asyncio
import contextlib
import json
import signal
import sys
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any, Final

from mavtrack.errors import OptionError
from mavtrack.mavlink import Codec, TlogWriter
from mavtrack.mavlink.signing import SigningKey
from mavtrack.mavlink.signing_state import DEFAULT_SAVE_INTERVAL_S, SigningStateError, open_store
from mavtrack.service.binding import FixedAddress, SourceKey, parse_source
from mavtrack.service.clock import wall_usec
from mavtrack.service.links import describe_bound, describe_open, open_option_link
from mavtrack.service.stream_links import os_error_reason

from ..truth_csv import read_truth_csv
from .csv_out import EstimateCsvWriter
from .outcome import final_outcome, leaf_messages
from .receiver import DEFAULT_GAP_S, STATION_COMPONENT_ID, STATION_SYSTEM_ID, Station
from .session import Session, log

# at most one line a reason per 10 s: a failing disk does not fill the log
SIGNING_STATE_LOG_INTERVAL_S: Final = 10.0


async def run_station(
    listen: str,
    *,
    csv_path: str | Path | None = None,
    truth_path: str | Path | None = None,
    tlog_path: str | Path | None = None,
    idle_exit_s: float | None = None,
    json_path: str | Path | None = None,
    plots_dir: str | Path | None = None,
    map_path: str | Path | None = None,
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
    """Receive until ``stop`` is set or ``idle_exit_s`` pass without a frame of the tracker's
    (counted from the start until its first: a station that hears nothing, or only strangers,
    stops too; strangers never reset the clock); then close the files and, with a truth file,
    score and report.

    Returns ``{"counters": {...}}``, plus ``"report"`` (the ``mavtrack scenario`` JSON) and
    ``"scored"`` (what was aligned) when scored, or ``"score_error"`` (a message) when scoring
    or the figures failed (the truth file is scored only then: the simulated UAV may write it
    after the station started; one that is there at the start must be a truth file, see
    :func:`check_truth_at_start`). A bad ``listen`` string raises ValueError; a link that cannot
    be opened (a port in use, a host that does not resolve) an OptionError naming ``--in``.
    ``on_listening`` is called with the bound endpoint (``udpin:HOST:PORT``) once the link is
    open (listening, or for ``tcp:`` connecting in the background).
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
    ``map_path``: on exit, every estimate kept (and the truth's path, when the truth file
    can be read) as a map, GeoJSON or KML by its extension (:mod:`.map_file`).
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
    if truth_path is not None:
        check_truth_at_start(truth_path)
    store = open_store(signing_state, codec, SIGNING_STATE_LOG_INTERVAL_S, log)
    async with contextlib.AsyncExitStack() as files:
        csv_writer = (
            files.enter_context(EstimateCsvWriter(csv_path)) if csv_path is not None else None
        )
        tlog = None
        if tlog_path is not None:
            Path(tlog_path).parent.mkdir(parents=True, exist_ok=True)
            tlog = files.enter_context(TlogWriter(tlog_path))
        link = await open_option_link("--in", listen)  # an OptionError: a port in use, ...
        files.push_async_callback(link.aclose)  # TCP, serial: what was written goes out
        session = Session(link, station, csv_writer, tlog, show_interval_s)
        bound = describe_bound(link, listen)
        print(describe_open(link, listen), file=sys.stderr, flush=True)
        if on_listening is not None:
            on_listening(bound)
        await session.serve(stop, idle_exit_s, store, signing_state_interval_s)
    return final_outcome(
        session.counters(),
        station.estimates,
        truth_path=truth_path,
        target_id=target_id,
        json_path=json_path,
        plots_dir=plots_dir,
        map_path=map_path,
    )


def check_truth_at_start(truth_path: str | Path, *, may_come: bool = True) -> None:
    """``--truth`` as far as it can be checked before the run: a file that is there must be a
    truth file (an OptionError otherwise: a directory, a CSV of something else, a file that
    cannot be read). A file not there yet is said on stderr and waited for (``may_come``, the
    station's case: the simulated UAV writes it when it starts, which is usually after the
    station; it is read at the end), or an OptionError too (a replay's: nothing will write it)."""
    path = Path(truth_path)
    if not path.exists() and not may_come:
        raise OptionError("--truth", path, "no such file")
    if not path.exists():
        log(
            f"--truth {path}: not there yet; it is read when the station stops "
            "('mavtrack sim --truth' writes it)"
        )
        return
    try:
        read_truth_csv(path)
    except (OSError, ValueError) as exc:
        if isinstance(exc, IsADirectoryError):
            problem = "a directory, not a truth file"
        else:
            problem = os_error_reason(exc) if isinstance(exc, OSError) else str(exc)
        raise OptionError("--truth", path, problem.removeprefix(f"{path}: ")) from exc


def _parse_trackers(trackers: Sequence[str]) -> dict[SourceKey, FixedAddress | None]:
    """``--tracker`` values (:func:`parse_source`: HOST an IP address, in the socket's form)."""
    return dict(parse_source(text) for text in trackers)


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
    map_path: str | Path | None = None,
) -> int:
    """``mavtrack station``: run until SIGINT/SIGTERM or idle; 0 on success, 1 on failure,
    2 when the signing state file is corrupt (the station refuses to start). An option that
    cannot work (``--in`` a port in use, ``--truth`` not a truth file) is raised as an
    OptionError after the JSON line, for the CLI to say (exit 2).

    The last line on stdout is always ``{"process": "station", "counters": {...}}`` (empty
    counters when the station could not start). Failures (scoring, including a truth file that
    cannot be read; a bad connection string or ``--tracker``, a file that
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
                map_path=map_path,
            )
        )
    except SigningStateError as exc:  # safer not to start than to accept replays
        log(str(exc))
        code = 2
    except OptionError:  # an option that cannot work (a port in use, ...): the CLI says it, 2
        print(json.dumps({"process": "station", "counters": counters}), flush=True)
        raise
    except (OSError, ValueError) as exc:
        log(leaf_messages(exc)[0])
        code = 1
    except ExceptionGroup as group:  # a task failed: a write error on the CSV or the tlog
        expected, unexpected = group.split((OSError, ValueError))
        if unexpected is not None or expected is None:
            raise
        for message in leaf_messages(expected):
            log(message)
        code = 1
    else:
        counters = outcome["counters"]
        if "score_error" in outcome:
            print(f"station: scoring failed: {outcome['score_error']}", file=sys.stderr)
            code = 1
    print(json.dumps({"process": "station", "counters": counters}), flush=True)
    return code
