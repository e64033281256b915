"""mavtrack.mavlink exports its public names through __all__, and pymavlink stays inside it."""

from __future__ import annotations

import ast
import importlib
import types
from pathlib import Path

import mavtrack
import mavtrack.mavlink

MAVTRACK_DIR = Path(mavtrack.__file__).parent


def test_all_is_complete_and_importable() -> None:
    module = mavtrack.mavlink
    exported = set(module.__all__)
    for name in exported:  # each is imported on first use (PEP 562): every one asked for first
        assert hasattr(module, name), name
    # Submodules are attributes too; only the generated dialect module is exported on purpose.
    public = {
        n
        for n, v in vars(module).items()
        if not n.startswith("_") and (not isinstance(v, types.ModuleType) or n in exported)
    }
    assert public == exported, {"not exported": sorted(public - exported)}
    assert "dialect" in exported and module.dialect.DIALECT == "mavtrack"
    for name in exported:
        assert hasattr(module, name), name


def test_every_mavlink_module_imports() -> None:
    for path in (MAVTRACK_DIR / "mavlink").glob("*.py"):
        importlib.import_module(f"mavtrack.mavlink.{path.stem}")


def test_pymavlink_is_imported_only_inside_mavtrack_mavlink() -> None:
    offenders = []
    for path in MAVTRACK_DIR.rglob("*.py"):
        if (MAVTRACK_DIR / "mavlink") in path.parents:
            continue
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            names = (
                [a.name for a in node.names]
                if isinstance(node, ast.Import)
                else [node.module or ""]
                if isinstance(node, ast.ImportFrom)
                else []
            )
            offenders += [f"{path}: {n}" for n in names if n.split(".")[0] == "pymavlink"]
    assert offenders == []
