"""The servers the service figures time: ``mavtrack serve`` and the bare pymavlink loop, each a
separate OS process on 127.0.0.1 on a port the OS picks, started and stopped with a bound.
"""

from __future__ import annotations

import contextlib
import json
import os
import signal
import subprocess
import sys
import tempfile
import time
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

PROJECT_ROOT = Path(__file__).resolve().parents[2]
START_TIMEOUT_S = 30.0
STOP_TIMEOUT_S = 20.0


@dataclass
class Server:
    """A server process, its port, and where its output goes."""

    process: subprocess.Popen[bytes]
    port: int
    stdout_path: Path
    stderr_path: Path

    def peak_rss_kb(self) -> int:
        """VmHWM: the peak resident set size so far, from /proc (Linux)."""
        for line in Path(f"/proc/{self.process.pid}/status").read_text().splitlines():
            if line.startswith("VmHWM:"):
                return int(line.split()[1])
        raise OSError("no VmHWM in /proc/PID/status")

    def stop(self) -> dict[str, Any]:
        """SIGINT, wait, and the JSON line it printed at exit (empty if none)."""
        if self.process.poll() is None:
            self.process.send_signal(signal.SIGINT)
            try:
                self.process.wait(STOP_TIMEOUT_S)
            except subprocess.TimeoutExpired:
                self.process.kill()
                self.process.wait()
        for line in reversed(self.stdout_path.read_text(errors="replace").splitlines()):
            with contextlib.suppress(ValueError):
                result: dict[str, Any] = json.loads(line)
                return result
        return {}


@contextlib.contextmanager
def server(module_args: Sequence[str], reply_port: int) -> Iterator[Server]:
    """Start ``python -m ...`` and wait for its ``listening on udpin:HOST:PORT`` line."""
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join(
        p for p in (str(PROJECT_ROOT), env.get("PYTHONPATH", "")) if p
    )
    with tempfile.TemporaryDirectory(prefix="mavtrack-bench-") as tmp:
        out_path, err_path = Path(tmp) / "stdout", Path(tmp) / "stderr"
        with open(out_path, "wb") as out, open(err_path, "wb") as err:
            args = [a.replace("{reply_port}", str(reply_port)) for a in module_args]
            proc = subprocess.Popen(
                [sys.executable, "-m", *args], stdout=out, stderr=err, env=env, cwd=tmp
            )
        srv: Server | None = None
        try:
            deadline = time.monotonic() + START_TIMEOUT_S
            while srv is None:
                for line in err_path.read_text(errors="replace").splitlines():
                    if line.startswith("listening on udpin:"):
                        srv = Server(proc, int(line.rsplit(":", 1)[1]), out_path, err_path)
                        break
                if srv is None:
                    if proc.poll() is not None or time.monotonic() > deadline:
                        raise RuntimeError(
                            f"{' '.join(args)} did not start: {err_path.read_text()[-2000:]}"
                        )
                    time.sleep(0.02)
            yield srv
        finally:
            if srv is not None:
                srv.stop()
            elif proc.poll() is None:
                proc.kill()
                proc.wait()


def serve_args() -> list[str]:
    return [
        "mavtrack",
        "serve",
        "--in",
        "udpin:127.0.0.1:0",
        "--out",
        "udpout:127.0.0.1:{reply_port}",
    ]


def bare_args() -> list[str]:
    return ["mavtrack.bench.bare", "{reply_port}"]
