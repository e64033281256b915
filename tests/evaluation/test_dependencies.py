"""Dependencies point one way: the simulator (``sim/``, imported as ``mavtrack.sim``) uses
``mavtrack``, never the reverse (design.md).

Only the composition roots that start processes and tools may import the simulator: ``cli``,
``demo``, ``bench`` and ``scenario_runs`` (the Monte Carlo runs they share). Every import
counts, at module level or inside a function: a lazy import is still a dependency.
"""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

from tests.conftest import ROOT

MAVTRACK = ROOT / "mavtrack"
SIM_DIR = ROOT / "sim"  # installed as mavtrack/sim (a symlink in the tree)
SIM = "mavtrack.sim"
COMPOSITION_ROOTS = ("__main__.py", "cli.py", "demo.py", "scenario_runs.py", "bench/")


IMPORT_CALLS = ("__import__", "import_module")


def module_name(path: Path) -> str:
    parts = path.relative_to(ROOT).with_suffix("").parts
    if parts[0] == "sim":  # imported as mavtrack.sim
        parts = ("mavtrack", *parts)
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def imported_modules(source: str, module: str, is_package: bool = False) -> set[str]:
    """Every module ``source`` (the text of ``module``) imports, relative imports resolved."""
    package = module if is_package else module.rpartition(".")[0]
    out: set[str] = set()
    for node in ast.walk(ast.parse(source)):
        # importlib.import_module("sim.x") and __import__("sim.x") import too
        if (
            isinstance(node, ast.Call)
            and node.args
            and isinstance(node.args[0], ast.Constant)
            and isinstance(node.args[0].value, str)
            and (
                (
                    isinstance(node.func, ast.Name)
                    and node.func.id in ("__import__", "import_module")
                )
                or (isinstance(node.func, ast.Attribute) and node.func.attr == "import_module")
            )
        ):
            out.add(node.args[0].value)
        if isinstance(node, ast.Import):
            out.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")
                base = base[: len(base) - (node.level - 1)]
                prefix = ".".join(base)
                target = f"{prefix}.{node.module}" if node.module else prefix
            else:
                target = node.module or ""
            out.add(target)
            out.update(f"{target}.{alias.name}" for alias in node.names)  # a submodule, maybe
    return out


def imports_sim(modules: set[str]) -> set[str]:
    return {m for m in modules if m in (SIM, "sim") or m.startswith((f"{SIM}.", "sim."))}


def _graph() -> dict[str, set[str]]:
    """Module -> the project modules it imports, for mavtrack/ and sim/."""
    files = [*MAVTRACK.rglob("*.py"), *SIM_DIR.rglob("*.py")]  # rglob does not follow links
    files = [f for f in files if "generated" not in f.parts]
    graph = {}
    for f in files:
        name = module_name(f)
        deps = imported_modules(f.read_text(encoding="utf-8"), name, f.name == "__init__.py")
        graph[name] = {d for d in deps if d.split(".")[0] == "mavtrack"}
    known = set(graph)
    # "from .x import name" adds "pkg.x.name": keep only what is a module
    return {m: {d for d in deps if d in known} for m, deps in graph.items()}


def test_the_checker_sees_every_form_of_import() -> None:
    """The rule below can fail: each form of importing sim is seen, relative ones resolved."""
    for source in (
        "import mavtrack.sim",
        "import mavtrack.sim.scenario as s",
        "from mavtrack.sim.scenario import truth",
        "from mavtrack.sim import scenario",
        "from mavtrack import sim",
        "from .. import sim",
        "def f():\n    from mavtrack.sim.station import score\n",
        "import importlib\nimportlib.import_module('mavtrack.sim.scenario')",
        "__import__('mavtrack.sim.truth')",
        "import sim.scenario",  # the tree's own path to it, never to be used
    ):
        assert imports_sim(imported_modules(source, "mavtrack.evaluation.x")), source
    assert not imports_sim(imported_modules("from .simulation import x", "mavtrack.evaluation.x"))
    assert imported_modules("from ..config import A", "mavtrack.evaluation.x") >= {
        "mavtrack.config",
        "mavtrack.config.A",
    }


def test_mavtrack_imports_sim_only_in_composition_roots() -> None:
    offenders = {}
    for path in sorted(MAVTRACK.rglob("*.py")):
        rel = path.relative_to(MAVTRACK).as_posix()
        if "generated" in path.parts or rel.startswith(COMPOSITION_ROOTS):
            continue
        source = path.read_text(encoding="utf-8")
        found = imports_sim(imported_modules(source, module_name(path), path.name == "__init__.py"))
        if found:
            offenders[rel] = sorted(found)
    assert offenders == {}, "mavtrack must not import sim outside cli, demo, bench, scenario_runs"


def test_no_module_but_a_root_reaches_sim_and_sim_reaches_evaluation() -> None:
    """No import cycle and no way round the rule: nothing a module outside the composition
    roots imports (transitively, through any mavtrack module) is sim or a composition root;
    sim imports evaluation."""
    graph = _graph()
    roots = {
        m for m in graph
        if m.startswith("mavtrack.bench")
        or (m.removeprefix("mavtrack.") + ".py").startswith(COMPOSITION_ROOTS)
    }  # fmt: skip

    def reachable(start: str) -> set[str]:
        seen, todo = set(), [start]
        while todo:
            for d in graph.get(todo.pop(), set()) - seen:
                seen.add(d)
                todo.append(d)
        return seen

    inner = [
        m
        for m in graph
        if m.startswith("mavtrack") and m not in roots and m != "mavtrack" and not imports_sim({m})
    ]
    assert len(inner) > 40 and "mavtrack.scenario_runs" in roots and "mavtrack.cli" in roots
    for m in inner:
        reached = reachable(m)
        assert not imports_sim(reached), m
        assert not reached & roots, f"{m} reaches the composition root(s) {reached & roots}"
    assert "mavtrack.evaluation.montecarlo" in reachable(f"{SIM}.station.scoring")


def test_importing_any_module_but_a_root_loads_no_sim_module() -> None:
    """The same at run time, in a fresh interpreter: every mavtrack module outside the
    composition roots imported, and no sim module loaded."""
    modules = sorted(
        module_name(p)
        for p in MAVTRACK.rglob("*.py")
        if "generated" not in p.parts
        and not p.relative_to(MAVTRACK).as_posix().startswith(COMPOSITION_ROOTS)
        and p.name != "__main__.py"
    )
    code = (
        f"import importlib, sys\nfor m in {modules!r}: importlib.import_module(m)\n"
        "print(sorted(m for m in sys.modules if m.startswith(('mavtrack.sim', 'sim'))))"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, check=True
    )
    assert out.stdout.strip() == "[]"


def test_station_scoring_uses_no_estimator() -> None:
    """The station scores what it received: it builds no filter result of its own."""
    path = SIM_DIR / "station" / "scoring.py"
    modules = imported_modules(path.read_text(encoding="utf-8"), f"{SIM}.station.scoring")
    assert not {m for m in modules if m.startswith("mavtrack.filter")}
    assert "mavtrack.evaluation" in modules


def test_nothing_imports_the_simulator_by_its_tree_path() -> None:
    """The wheel has no top-level ``sim``: every import of the simulator is ``mavtrack.sim``
    (``sim`` at the top of the tree is only where its files live)."""
    offenders = {}
    for path in sorted(
        [*MAVTRACK.rglob("*.py"), *SIM_DIR.rglob("*.py"), *(ROOT / "tests").rglob("*.py")]
    ):
        if "generated" in path.parts:
            continue
        mods = imported_modules(path.read_text(encoding="utf-8"), "tests.x")
        bad = {m for m in mods if m == "sim" or m.startswith("sim.")}
        if bad:
            offenders[path.relative_to(ROOT).as_posix()] = sorted(bad)
    assert offenders == {}
