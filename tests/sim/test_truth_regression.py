"""The truth regression: the scenarios that existed before speed changes, observer climbs and
recorded targets must give exactly the truth they gave then (tests/data/truth_regression.json,
written from that code's output). A change that moves any of their positions or velocities by
any amount fails here; if it is intended, regenerate with
``python -m tests.data.make_truth_regression`` and say so in the commit."""

from __future__ import annotations

import json

import pytest

from tests.data.make_truth_regression import EXPECTED, SCENARIOS, record

EXPECTED_TRUTH = json.loads(EXPECTED.read_text())


@pytest.mark.parametrize("name", SCENARIOS)
def test_the_truth_is_exactly_what_it_was(name: str) -> None:
    got, expected = record(name), EXPECTED_TRUTH[name]
    assert got.keys() == expected.keys()
    changed = [k for k in expected if got[k] != expected[k]]
    assert not changed, f"{name}: {changed} changed"
    assert len(expected["times_s"]) == 31
