"""Every public name a package defines is exported through __all__, and nothing else (httpx)."""

from __future__ import annotations

import importlib

import pytest

PACKAGES = [
    "mavtrack",
    "mavtrack.filter",
    "mavtrack.evaluation",
    "mavtrack.sim",
    "mavtrack.sim.station",
]


@pytest.mark.parametrize("name", PACKAGES)
def test_all_is_complete_and_importable(name: str) -> None:
    module = importlib.import_module(name)
    exported = set(module.__all__)
    public = {
        n
        for n, v in vars(module).items()
        if (not n.startswith("_") or n == "__version__")
        and not isinstance(v, type(importlib))
        and n != "annotations"
    }
    assert public == exported, {"not exported": sorted(public - exported)}
    for n in exported:
        assert hasattr(module, n), n
