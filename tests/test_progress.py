"""The progress line (mavtrack.progress) with a fake clock and a fake terminal, what the runs
report to it, and ``mavtrack sim`` end to end with a pseudo-terminal as its stderr."""

from __future__ import annotations

import io
import json
import os
import re
import select
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest

from mavtrack.config import ScenarioConfig, TrackerConfig
from mavtrack.progress import FORCE_ENV, ProgressLine, wanted
from mavtrack.replay import replay
from mavtrack.scenario_runs import DRAW, METHODS, compare, run_scenario
from tests.conftest import ROOT

REPLAY_TLOG = ROOT / "tests" / "data" / "replay_regression.tlog"
DEADLINE_S = 60.0


class FakeTty(io.StringIO):
    """What a terminal's stderr looks like to the line: ``isatty()`` True."""

    def isatty(self) -> bool:
        return True


def test_nothing_before_the_delay_then_a_line_a_interval_rewritten_in_place() -> None:
    tty = FakeTty()
    line = ProgressLine(tty, start_s=100.0, delay_s=2.0, interval_s=1.0, width=80)
    assert line.enabled
    assert not line.update(100.0, "a") and not line.update(101.999, "b")
    assert tty.getvalue() == ""  # a run shorter than the delay shows nothing
    assert line.update(102.0, "runs 3/10")
    assert tty.getvalue() == "\rruns 3/10"
    assert not line.update(102.5, "runs 4/10")  # not due yet: nothing written
    assert tty.getvalue() == "\rruns 3/10"
    assert line.update(103.0, "run 5")  # shorter: padded over what was there
    assert tty.getvalue() == "\rruns 3/10\rrun 5    "
    line.clear()
    assert tty.getvalue().endswith("\r" + " " * 5 + "\r")
    line.clear()  # nothing shown: nothing written
    assert tty.getvalue().endswith("\r" + " " * 5 + "\r") and line.lines_written == 2


def test_the_text_is_made_only_when_a_line_is_due() -> None:
    tty, made = FakeTty(), []

    def text() -> str:
        made.append(1)
        return "x"

    line = ProgressLine(tty, 0.0, delay_s=1.0, interval_s=1.0, width=80)
    for i in range(100):  # a record of a replay at a time, 10 ms apart
        line.update(i * 0.01, text)
    assert made == [] and tty.getvalue() == ""
    assert line.update(1.0, text) and made == [1]


def test_elapsed_seconds_cut_to_the_width_and_close_clears() -> None:
    tty = FakeTty()
    with ProgressLine(tty, 10.0, delay_s=0.0, width=12, elapsed=True) as line:
        line.update(13.4, "abc")
        assert tty.getvalue() == "\rabc [3 s]"
        line.update(20.0, "a much longer line than the terminal")
        assert tty.getvalue().endswith("\ra much long")  # width - 1: it never wraps
    assert tty.getvalue().endswith("\r" + " " * 11 + "\r")


def test_nothing_at_all_when_the_stream_is_not_a_terminal() -> None:
    plain = io.StringIO()  # a file, a pipe, a test's captured output
    with ProgressLine(plain, 0.0, delay_s=0.0) as line:
        assert not line.enabled
        assert not line.update(5.0, "x") and not line.update(50.0, "y")
        line.clear()
    assert plain.getvalue() == ""


def test_forced_on_or_off_by_the_environment() -> None:
    assert wanted(FakeTty(), {}) and not wanted(io.StringIO(), {})
    assert wanted(io.StringIO(), {FORCE_ENV: "1"}) and not wanted(FakeTty(), {FORCE_ENV: "0"})
    assert wanted(FakeTty(), {FORCE_ENV: "yes"})  # anything else: the terminal decides
    forced = io.StringIO()
    line = ProgressLine(forced, 0.0, delay_s=0.0, enabled=True, width=80)
    assert line.update(0.0, "x") and forced.getvalue() == "\rx"


def test_a_bad_schedule_is_refused() -> None:
    with pytest.raises(ValueError, match="delay_s >= 0 and interval_s > 0"):
        ProgressLine(FakeTty(), 0.0, interval_s=0.0)


# -- what the runs report --------------------------------------------------------------------


def test_a_monte_carlo_run_reports_its_draws_then_its_steps(scenario2: ScenarioConfig) -> None:
    calls: list[tuple[str, int, int]] = []
    result = run_scenario(scenario2, 3, 1, on_step=lambda *a: calls.append(a))
    steps = result.truth.times_s.shape[0]
    assert calls[:3] == [(DRAW, 1, 3), (DRAW, 2, 3), (DRAW, 3, 3)]
    method = calls[3][0]
    assert method == scenario2.filter.method and calls[-1] == (method, steps, steps)
    assert [c[1] for c in calls[3:]] == list(range(calls[3][1], steps + 1))  # every step once


def test_compare_reports_every_method_after_one_draw(scenario2: ScenarioConfig) -> None:
    calls: list[tuple[str, int, int]] = []
    compare(scenario2, 2, 1, on_step=lambda *a: calls.append(a))
    stages = list(dict.fromkeys(stage for stage, _, _ in calls))
    assert stages == [DRAW, *METHODS]  # in turn, each to its end
    for stage in stages:
        _, done, total = [c for c in calls if c[0] == stage][-1]
        assert done == total


def test_a_replay_reports_records_and_bytes() -> None:
    calls: list[tuple[int, int, int]] = []
    result = replay(REPLAY_TLOG, TrackerConfig(), on_record=lambda *a: calls.append(a))
    size = REPLAY_TLOG.stat().st_size
    assert len(calls) == result.records > 0
    assert [c[0] for c in calls] == list(range(result.records))  # records before this one
    read = [c[1] for c in calls]
    assert read == sorted(read) and 0 < read[-1] <= size and {c[2] for c in calls} == {size}


# -- mavtrack sim on a terminal ----------------------------------------------------------------

PROGRESS = re.compile(r"\rsim (\d+)/600 s \(\d+%\) at 1x, (\d+) messages sent")


def _read_until(fd: int, pattern: re.Pattern[str], deadline: float) -> str:
    """What ``fd`` gives until ``pattern`` is in it, or the deadline, or the end."""
    seen = b""
    while time.monotonic() < deadline:
        ready, _, _ = select.select([fd], [], [], max(deadline - time.monotonic(), 0.0))
        if not ready:
            break
        try:
            chunk = os.read(fd, 4096)
        except OSError:  # EIO: the child closed its end
            break
        if not chunk:
            break
        seen += chunk
        if pattern.search(seen.decode(errors="replace")):
            break
    return seen.decode(errors="replace")


@pytest.mark.slow
def test_sim_shows_a_progress_line_on_a_terminal_and_none_on_stdout(tmp_path: Path) -> None:
    env = {k: v for k, v in os.environ.items() if k != FORCE_ENV}
    master, slave = os.openpty()
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sink:
        sink.bind(("127.0.0.1", 0))  # where the UAV sends (nobody reads: no ICMP errors either)
        port = sink.getsockname()[1]
        proc = subprocess.Popen(
            [sys.executable, "-m", "mavtrack", "sim", "--out", f"udpout:127.0.0.1:{port}"],
            cwd=ROOT,
            env=env,
            stdout=subprocess.PIPE,
            stderr=slave,
            text=True,
        )
        os.close(slave)
        try:
            err = _read_until(master, PROGRESS, time.monotonic() + DEADLINE_S)
            assert PROGRESS.search(err), err
            proc.send_signal(signal.SIGINT)  # the flight is 600 s: the line was what we wanted
            err += _read_until(master, re.compile(r"(?!)"), time.monotonic() + DEADLINE_S)
            out, _ = proc.communicate(timeout=DEADLINE_S)
        finally:
            if proc.poll() is None:
                proc.kill()
                proc.wait()
            os.close(master)
    assert proc.returncode == 0
    shown = PROGRESS.search(err)
    assert shown is not None and int(shown[2]) > 0
    assert err.rstrip(" ").endswith("\r")  # cleared at the end: the JSON line starts clean
    assert "\r" not in out and json.loads(out.splitlines()[-1])["process"] == "uav"
