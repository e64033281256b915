"""Clear errors at start (issue 14): the real CLI in a subprocess, exit code 2 and one line,
``mavtrack COMMAND: --option VALUE: what is wrong``, for an option whose value cannot work;
a station that hears nothing at all and stops after ``--idle-exit``; the demo saying what a
child that failed said."""

from __future__ import annotations

import json
import os
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest

from mavtrack.mavlink import Codec, TlogWriter
from mavtrack.progress import FORCE_ENV
from mavtrack.sim.uav import heartbeat
from tests.conftest import ROOT

DEADLINE_S = 60.0  # every process here ends by itself well before; a hang fails the test
RESOLVE = "'no.such.host.invalid' ("  # the resolver's own words follow (they vary by libc)


def mavtrack(*args: str) -> subprocess.CompletedProcess[str]:
    env = {k: v for k, v in os.environ.items() if k != FORCE_ENV}
    return subprocess.run(
        [sys.executable, "-m", "mavtrack", *args],
        cwd=ROOT,
        env=env,
        capture_output=True,
        text=True,
        timeout=DEADLINE_S,
    )


def last_line(stderr: str) -> str:
    return stderr.strip().splitlines()[-1]


def tlog(path: Path) -> Path:
    """A tlog of two HEARTBEATs."""
    codec = Codec(1, 1)
    with TlogWriter(path) as writer:
        for t_usec in (1_000_000, 2_000_000):
            writer.write(t_usec, codec.encode(heartbeat()))
    return path


# -- a host that does not resolve ------------------------------------------------------------


@pytest.mark.parametrize(
    "command",
    [
        ["sim", "--out", "udpout:no.such.host.invalid:14550"],
        ["serve", "--in", "udpin:127.0.0.1:0", "--out", "udpout:no.such.host.invalid:14550"],
        ["serve", "--in", "udpin:127.0.0.1:0", "--out", "tcp:no.such.host.invalid:14550"],
    ],
    ids=["sim_udpout", "serve_udpout", "serve_tcp"],
)
def test_a_host_that_does_not_resolve(command: list[str], tmp_path: Path) -> None:
    truth = tmp_path / "truth.csv"
    extra = ["--truth", str(truth)] if command[0] == "sim" else []
    r = mavtrack(*command, *extra)
    assert r.returncode == 2, r.stderr
    name, value = command[0], command[-1]
    assert last_line(r.stderr).startswith(
        f"mavtrack {name}: --out {value}: cannot resolve host {RESOLVE}"
    )
    assert not truth.exists()  # found before anything was written


# -- an address in use -----------------------------------------------------------------------


@pytest.mark.parametrize("command", ["serve", "station"])
def test_a_udp_port_in_use_names_the_address(command: str) -> None:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as holder:
        holder.bind(("127.0.0.1", 0))
        port = holder.getsockname()[1]
        r = mavtrack(command, "--in", f"udpin:127.0.0.1:{port}")
    assert r.returncode == 2, r.stderr
    assert last_line(r.stderr) == (
        f"mavtrack {command}: --in udpin:127.0.0.1:{port}: cannot listen on 127.0.0.1:{port}: "
        "the address is in use (another socket is bound to it)"
    )


def test_a_tcp_port_in_use_names_the_address() -> None:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as holder:
        holder.bind(("127.0.0.1", 0))
        holder.listen()
        port = holder.getsockname()[1]
        r = mavtrack("serve", "--in", f"tcpin:127.0.0.1:{port}")
    assert r.returncode == 2, r.stderr
    assert last_line(r.stderr) == (
        f"mavtrack serve: --in tcpin:127.0.0.1:{port}: cannot listen on 127.0.0.1:{port}: "
        "the address is in use (another socket is bound to it)"
    )


# -- a listening endpoint where the command must send first ----------------------------------

SENDS_FIRST = (
    "a udpin link listens and only answers a peer that sent to it first, but here this command "
    "sends first (nothing would ever go out): use udpout:127.0.0.1:14550"
)


@pytest.mark.parametrize(
    ("command", "option", "value"),
    [
        (["sim"], "--out", "udpin:127.0.0.1:14550"),
        (["sim"], "--out", "udp:127.0.0.1:14550"),  # mavutil's name for udpin
        (["serve", "--in", "udpin:127.0.0.1:0"], "--out", "udpin:127.0.0.1:14550"),
        (["replay", "TLOG"], "--to", "udpin:127.0.0.1:14550"),
    ],
    ids=["sim", "sim_udp", "serve", "replay_to"],
)
def test_a_listener_where_the_command_sends_first(
    command: list[str], option: str, value: str, tmp_path: Path
) -> None:
    command = [str(tlog(tmp_path / "a.tlog")) if a == "TLOG" else a for a in command]
    r = mavtrack(*command, option, value)
    assert r.returncode == 2, r.stderr
    assert last_line(r.stderr) == f"mavtrack {command[0]}: {option} {value}: {SENDS_FIRST}"


# -- mavtrack replay of a file that is not a tlog --------------------------------------------

NOT_RECORDS = (
    "is a MAVLink record (a tlog holds records of an 8-byte timestamp and a MAVLink packet)"
)


@pytest.mark.parametrize("resend", [False, True], ids=["replay", "replay_to"])
def test_replay_of_a_text_file(tmp_path: Path, resend: bool) -> None:
    text = tmp_path / "notes.txt"
    text.write_text("this is a text file,\nnot a telemetry log\n")
    to = ["--to", "udpout:127.0.0.1:9"] if resend else []
    r = mavtrack("replay", str(text), *to)
    assert r.returncode == 2, r.stderr
    assert last_line(r.stderr) == (
        f"mavtrack replay: {text}: a text file, not a tlog: none of its 41 bytes {NOT_RECORDS}"
    )
    assert r.stdout == ""  # no summary of nothing


def test_replay_of_binary_bytes_that_hold_no_record(tmp_path: Path) -> None:
    junk = tmp_path / "image.bin"
    junk.write_bytes(bytes(range(200)) * 5)  # no MAVLink magic byte (0xFD, 0xFE) anywhere
    r = mavtrack("replay", str(junk))
    assert r.returncode == 2, r.stderr
    assert last_line(r.stderr) == (
        f"mavtrack replay: {junk}: not a tlog: none of its 1000 bytes {NOT_RECORDS}"
    )


def test_replay_of_a_missing_file_or_a_directory(tmp_path: Path) -> None:
    r = mavtrack("replay", str(tmp_path / "nothing.tlog"))
    assert (r.returncode, last_line(r.stderr)) == (
        2,
        f"mavtrack replay: {tmp_path / 'nothing.tlog'}: no such file",
    )
    r = mavtrack("replay", str(tmp_path))
    assert (r.returncode, last_line(r.stderr)) == (
        2,
        f"mavtrack replay: {tmp_path}: not a regular file (a tlog is one)",
    )


def test_replay_of_an_empty_file_or_a_tlog_is_no_error(tmp_path: Path) -> None:
    empty = tmp_path / "empty.tlog"
    empty.write_bytes(b"")  # a recorder that stopped before its first record
    r = mavtrack("replay", str(empty))
    assert r.returncode == 0 and json.loads(r.stdout)["records"] == 0
    r = mavtrack("replay", str(tlog(tmp_path / "a.tlog")))
    assert r.returncode == 0 and json.loads(r.stdout)["records"] == 2


# -- mavtrack station --truth, checked at start ----------------------------------------------


def test_station_truth_that_is_not_a_truth_file_stops_the_start(tmp_path: Path) -> None:
    truth = tmp_path / "truth.csv"
    truth.write_text("time_s,x\n0,1\n")
    # no --idle-exit: a station that started would run until the deadline fails the test
    r = mavtrack("station", "--in", "udpin:127.0.0.1:0", "--truth", str(truth))
    assert r.returncode == 2, r.stderr
    assert r.stderr.strip() == (
        f"mavtrack station: --truth {truth}: not a mavtrack truth file (first line is not "
        "'# mavtrack truth v1')"
    )  # the one line: not "listening on", nothing after a run
    assert json.loads(r.stdout.splitlines()[-1]) == {"process": "station", "counters": {}}


def test_station_truth_that_is_a_directory_stops_the_start(tmp_path: Path) -> None:
    r = mavtrack("station", "--in", "udpin:127.0.0.1:0", "--truth", str(tmp_path))
    assert r.returncode == 2, r.stderr
    assert r.stderr.strip() == (
        f"mavtrack station: --truth {tmp_path}: a directory, not a truth file"
    )


def test_station_truth_not_there_yet_is_said_at_start(tmp_path: Path) -> None:
    """Not an error at start: the simulated UAV writes it after the station started (the
    demo, the README's three terminals); said first, and at the end it fails the score."""
    truth = tmp_path / "truth.csv"
    r = mavtrack(
        "station", "--in", "udpin:127.0.0.1:0", "--truth", str(truth), "--idle-exit", "0.2"
    )
    lines = r.stderr.strip().splitlines()
    assert lines[0] == (
        f"station: --truth {truth}: not there yet; it is read when the station stops "
        "('mavtrack sim --truth' writes it)"
    )
    assert lines[1].startswith("listening on udpin:127.0.0.1:")
    assert r.returncode == 1
    assert lines[-1] == (
        f"station: scoring failed: --truth {truth}: no such file (not written during the run "
        "either; 'mavtrack sim --truth' writes it)"
    )


def test_replay_truth_is_checked_before_the_replay(tmp_path: Path) -> None:
    """Offline, nothing will write it: missing is an error too, before any record is read."""
    recording, truth = tlog(tmp_path / "a.tlog"), tmp_path / "truth.csv"
    r = mavtrack("replay", str(recording), "--truth", str(truth))
    assert (r.returncode, r.stdout) == (2, "")
    assert last_line(r.stderr) == f"mavtrack replay: --truth {truth}: no such file"


# -- mavtrack station --idle-exit that never hears anything ----------------------------------


def test_station_that_hears_nothing_at_all_exits_after_idle_exit() -> None:
    t0 = time.monotonic()
    r = mavtrack("station", "--in", "udpin:127.0.0.1:0", "--idle-exit", "0.5")
    assert time.monotonic() - t0 >= 0.5  # not before (an upper bound is the deadline's)
    assert r.returncode == 0, r.stderr
    assert "station: no datagram from a tracker in 0.5 s since the start, exiting" in r.stderr
    counters = json.loads(r.stdout.splitlines()[-1])["counters"]
    assert counters["datagrams"] == 0 and counters["estimates"] == 0


# -- mavtrack demo: a child that fails -------------------------------------------------------


@pytest.mark.slow
def test_demo_shows_what_a_failed_child_said_and_fails(tmp_path: Path) -> None:
    notes = tmp_path / "notes.txt"
    notes.write_text("not a flight\n" * 10)
    outdir = tmp_path / "demo"
    r = mavtrack("demo", "--ownship-tlog", str(notes), "--outdir", str(outdir))
    assert r.returncode == 1, r.stderr
    err = r.stderr.splitlines()
    assert "demo: sim exited 2" in err
    said = err.index(f"demo: sim said (the end of {outdir / 'sim.stderr.log'}):")
    assert err[said + 1] == (
        f"  mavtrack sim: --ownship-tlog {notes}: no GLOBAL_POSITION_INT in this recording"
    )
    assert "'sim': 2" in r.stdout  # the exit codes, and the others stopped: the demo ended
