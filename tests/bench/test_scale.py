"""The scale figure at tiny sizes: its shape, its traffic, and that every timed measurement
went through the service's pipeline into an existing track (counters, never times)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from mavtrack.bench.scale import (
    Case,
    ScaleSizes,
    _config,
    fused_measurements,
    run_scale,
    split,
    vehicle_rounds,
    write_scale_figure,
)
from mavtrack.bench.scale_loopback import run_scale_loopback
from mavtrack.bench.targets import targets
from mavtrack.mavlink import TARGET_MEASUREMENT, Codec

TINY = ScaleSizes(
    tracks=(1, 3),
    vehicles=(1, 2),
    vehicle_tracks=3,
    block_measurements=6,
    slice_measurements=3,
    repeats=2,
    warmup_rounds=1,
    over_bound=(5, 2),
    loopback_tracks=(),
)


@pytest.fixture(scope="module")
def figure() -> dict:
    fig: dict = json.loads(json.dumps(run_scale(TINY)))  # JSON-ready
    return fig


def test_split_is_even_and_whole() -> None:
    assert split(1000, 16) == [63] * 8 + [62] * 8
    assert split(3, 2) == [2, 1] and sum(split(1000, 3)) == 1000


def test_rounds_are_round_robin_over_every_vehicle() -> None:
    rounds = vehicle_rounds(5, 2, 3)
    reader = Codec(0, 0)
    for r, rnd in enumerate(rounds):
        fixes = [reader.decode(d).frames[0] for d, _ in rnd.fixes]
        assert [(f.system_id, f.name) for f in fixes] == [
            (1, "GLOBAL_POSITION_INT"),
            (2, "GLOBAL_POSITION_INT"),
        ]
        meas = [(reader.decode(d).frames[0], a) for d, a in rnd.measurements]
        assert all(f.name == TARGET_MEASUREMENT for f, _ in meas)
        # vehicle 1 has targets 1-3, vehicle 2 targets 1-2, taken in turn
        assert [(f.system_id, f.message.target_id) for f, _ in meas] == [
            (1, 1), (2, 1), (1, 2), (2, 2), (1, 3)
        ]  # fmt: skip
        assert {a for _, a in meas} == {a for _, a in rnd.fixes} and len(rnd.fixes) == 2
        # each vehicle on its own clock, each elsewhere on the path
        times = {(f.system_id, f.message.time_usec) for f, _ in meas}
        assert times == {(j + 1, 1_000_000 + r * 200_000 + j * 7_300_000) for j in (0, 1)}
        assert fixes[0].message.lon != fixes[1].message.lon


def test_shape_and_every_timed_measurement_fused(figure: dict) -> None:
    assert figure["unit"] == "us per measurement"
    assert figure["tracks"] == [1, 3] and len(figure["median_us"]) == 2
    assert [len(r) for r in figure["repeats_us"]] == [2, 2]
    assert figure["vehicles"] == [1, 2] and len(figure["vehicles_median_us"]) == 2
    assert figure["vehicles_split"] == [[3], [2, 1]]
    assert all(v > 0 for v in (*figure["median_us"], *figure["vehicles_median_us"]))
    assert figure["ratio"]["tracks=3"] == pytest.approx(
        figure["median"]["tracks=3"] / figure["median"]["tracks=1"]
    )
    assert figure["median"]["vehicles=1"] == figure["median"]["tracks=3"]  # the same case
    assert figure["fused_all"] is True
    for label, ch in figure["checks"].items():
        n = 1 if label == "tracks=1" else 3
        # 2 repeats of 6 measurements, in slices of 3
        assert ch["timed"] == 12, label
        assert ch["fused"] == ch["estimates"] == ch["timed"], label
        assert ch["tracks"] == ch["tracking"] == n and ch["evicted"] == 0, label
    assert figure["checks"]["vehicles=2"]["vehicles"] == 2
    assert set(figure["initiation_us"]) == set(figure["checks"])
    assert all(len(v) == 2 for v in figure["initiation_us"].values())
    assert figure["bound"]["raised"] is False  # 3 tracks fit the default
    assert figure["loopback"] is None


def test_more_tracks_than_the_bound_thrash_and_none_tracks(figure: dict) -> None:
    """5 targets of one vehicle measured in turn, room for 2: each new one evicts the stalest,
    which is the next to be measured, so no track ever gets its second measurement."""
    ob = figure["over_bound"]
    assert ob["tracks_offered"] == 5 and ob["max_tracks_per_vehicle"] == 2
    assert ob["is_default"] is False
    assert ob["tracks_held"] == 2 and ob["tracking"] == 0
    assert ob["tracks_evicted_per_measurement"] == 1.0
    assert ob["checks"]["fused_all"] is False


def test_the_check_fails_when_measurements_are_not_fused() -> None:
    """The same rounds again: every measurement a duplicate, refused, so not fused."""
    c = Case("replayed", 2, 1, _config(None), vehicle_rounds(2, 1, 4))
    c.run(8)  # the 4 rounds, all fused
    c.close_repeat(keep=False)
    assert fused_measurements(c.service) == 8 and c.cursor == len(c.items)
    c.fused_before = fused_measurements(c.service)
    c.estimates_before = c.service.pipeline.estimates_sent
    c.cursor = 2 * 3  # round 2: its fix, then its 2 measurements
    c.run(4)
    c.close_repeat()
    ch = c.checks()
    assert ch["timed"] == 4 and ch["fused"] == 0 and ch["fused_all"] is False


def test_targets_rows(figure: dict) -> None:
    rows = [r for r in targets({"scale": figure}) if r["figure"] == "scale"]
    assert [r["value"] for r in rows] == [
        figure["ratio"]["tracks=3"],
        figure["ratio"]["vehicles=2"],
    ]
    assert all(isinstance(r["met"], bool) for r in rows)
    unfused = {**figure, "fused_all": False}
    assert not any(r["met"] for r in targets({"scale": unfused}))


def test_figure_png(figure: dict, tmp_path: Path) -> None:
    pytest.importorskip("matplotlib")
    path = write_scale_figure(figure, tmp_path / "figs" / "scale.png")
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_loopback_every_measurement_answered() -> None:
    lb = run_scale_loopback((1, 3), measurements=6, repeats=1, window=4)
    assert lb["tracks"] == [1, 3] and lb["lost"] == [0, 0]
    assert lb["datagrams_per_measurement"] == [2.0, pytest.approx(4 / 3)]
    assert lb["max_tracks_per_vehicle"] == 256 and all(v > 0 for v in lb["median_us"])
