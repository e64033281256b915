"""Each command imports only what it uses: ``mavtrack --help`` none of numpy, pydantic or the
dialect; ``mavtrack serve`` no scipy, plotting, simulation, evaluation or bench (issue 15's
footprint). Every check runs in a fresh interpreter and reads its ``sys.modules``."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap

import pytest

import mavtrack.bench
import mavtrack.mavlink
from mavtrack.bench.harness import FIGURES
from mavtrack.cli import BENCH_FIGURES, SENSOR_MESSAGES
from mavtrack.sim.sensor_messages import SENSOR_MESSAGES as SIM_SENSOR_MESSAGES
from tests.conftest import ROOT

# what neither the parser nor the service may load (the service needs numpy and pydantic)
NOT_FOR_SERVE = (
    "scipy",
    "scipy.stats",
    "matplotlib",
    "mavtrack.sim",
    "sim",
    "mavtrack.evaluation",
    "mavtrack.bench",
    "mavtrack.scenario_runs",
    "mavtrack.demo",
    "filterpy",
    "stonesoup",
)
NOT_FOR_HELP = (
    *NOT_FOR_SERVE,
    "numpy",
    "pydantic",
    "asyncio",
    "mavtrack.config",
    "mavtrack.filter",
    "mavtrack.mavlink.generated.mavtrack",
)


def loaded(code: str, names: tuple[str, ...], timeout_s: float = 120.0) -> list[str]:
    """Which of ``names`` a fresh interpreter has imported after running ``code``."""
    probe = f"\nimport sys\nprint(sorted(set({list(names)!r}) & set(sys.modules)))\n"
    env = os.environ | {"PYTHONPATH": str(ROOT)}
    out = subprocess.run(
        [sys.executable, "-c", textwrap.dedent(code) + probe],
        env=env, capture_output=True, text=True, timeout=timeout_s, check=True,
    )  # fmt: skip
    result: list[str] = json.loads(out.stdout.strip().splitlines()[-1].replace("'", '"'))
    return result


def test_the_probe_sees_an_import() -> None:
    assert loaded("import numpy", ("numpy", "pydantic")) == ["numpy"]


@pytest.mark.parametrize("argv", [["--help"], ["serve", "--help"], ["sim", "--help"]])
def test_help_imports_no_numpy_pydantic_or_dialect(argv: list[str]) -> None:
    code = f"""
        import contextlib, io
        from mavtrack.cli import main
        with contextlib.redirect_stdout(io.StringIO()), contextlib.suppress(SystemExit):
            main({argv!r})
    """
    assert loaded(code, NOT_FOR_HELP) == []


def test_the_serve_module_imports_nothing_it_does_not_use() -> None:
    assert loaded("import mavtrack.service.serve", NOT_FOR_SERVE) == []


def test_a_running_serve_imports_nothing_it_does_not_use() -> None:
    """``mavtrack serve`` run by the CLI in the probed interpreter, stopped (SIGINT) once its
    first datagram, a HEARTBEAT, has reached the socket its ``--out`` names."""
    code = """
        import contextlib, io, os, signal, socket, threading
        from mavtrack.cli import main

        out = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        out.bind(("127.0.0.1", 0))
        out.settimeout(60.0)

        def stop_at_first_datagram():
            out.recv(65535)
            os.kill(os.getpid(), signal.SIGINT)

        threading.Thread(target=stop_at_first_datagram, daemon=True).start()
        argv = ["serve", "--in", "udpin:127.0.0.1:0", "--out"]
        with contextlib.redirect_stdout(io.StringIO()):
            assert main([*argv, f"udpout:127.0.0.1:{out.getsockname()[1]}"]) == 0
    """
    assert loaded(code, NOT_FOR_SERVE) == []


def test_the_bench_bare_peers_import_no_harness() -> None:
    """``python -m mavtrack.bench.bare_idle`` holds the dialect, a socket and nothing else."""
    harness = ("numpy", "pydantic", "asyncio", "mavtrack.config", "mavtrack.bench.harness")
    assert loaded("import mavtrack.bench.bare", harness) == []
    wire = ("mavtrack.mavlink.codec", "mavtrack.mavlink.generated.mavtrack")
    assert loaded("import mavtrack.bench.bare_idle", (*harness, *wire)) == [wire[1]]


def test_a_wire_module_loads_only_what_it_imports() -> None:
    names = ("numpy", "mavtrack.mavlink.codec", "mavtrack.mavlink.generated.mavtrack")
    assert loaded("import mavtrack.mavlink", names) == []
    assert loaded("import mavtrack.mavlink.endpoints", names) == []
    assert "numpy" in loaded("from mavtrack.mavlink import covariance_to_upper_triangle", names)


@pytest.mark.parametrize("package", [mavtrack.mavlink, mavtrack.bench])
def test_a_lazy_package_gives_every_exported_name_from_its_module(package: object) -> None:
    exported = set(package.__all__)  # type: ignore[attr-defined]
    assert set(package._FROM) | ({"dialect"} & exported) == exported  # type: ignore[attr-defined]
    for name in exported:
        value = getattr(package, name)
        if name != "dialect":
            module = sys.modules[package._FROM[name]]  # type: ignore[attr-defined]
            assert value is getattr(module, name), name
    assert set(dir(package)) >= exported
    with pytest.raises(AttributeError, match="no attribute 'nothing'"):
        package.nothing  # type: ignore[attr-defined]  # noqa: B018


def test_the_cli_knows_every_sensor_message_form() -> None:
    assert SENSOR_MESSAGES == SIM_SENSOR_MESSAGES
    assert BENCH_FIGURES == FIGURES
