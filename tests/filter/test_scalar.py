"""The one-track float kernels (:mod:`mavtrack.filter.scalar`) against the stacked reference,
over whole scenario runs: estimates to 1e-9, every decision identical."""

from __future__ import annotations

import math

import numpy as np
import pytest

from mavtrack.config import ScenarioConfig
from mavtrack.filter import Imm, PaperFilter, Report, range_bearing_elevation, relative_position
from mavtrack.filter.measurement import Measurement
from mavtrack.filter.models import relative_position_from_measurement
from mavtrack.scenario_runs import measurement_covariances
from mavtrack.sim.scenario import monte_carlo

RTOL = 1e-9


def rotation(angle_rad: float) -> np.ndarray:
    c, s = np.cos(angle_rad), np.sin(angle_rad)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]) @ np.array(
        [[1.0, 0.0, 0.0], [0.0, c, s], [0.0, -s, c]]
    )


def measurements(
    cfg: ScenarioConfig, kind: str, run: int = 0
) -> tuple[np.ndarray, list[tuple[Measurement, Measurement]], np.ndarray]:
    """Times, (one-track, stack-of-one) measurements of one run, and the observer."""
    data = monte_carlo(cfg, run + 1, 3)
    r = measurement_covariances(data)[run]
    out = []
    for k in range(data.times_s.size):
        z, rk = data.z[run, k], r[k]
        if kind == "range_bearing_elevation":
            one, many = range_bearing_elevation(z, rk), range_bearing_elevation(z[None], rk[None])
        elif kind == "rotated":
            c = rotation(0.003)
            one = range_bearing_elevation(z, rk, c)
            many = range_bearing_elevation(z[None], rk[None], c[None])
        else:  # a position fix with a dense covariance
            pos = relative_position_from_measurement(z)
            a = np.array([[30.0, 5.0, -2.0], [5.0, 40.0, 3.0], [-2.0, 3.0, 20.0]])
            cov = a @ a.T
            one, many = relative_position(pos, cov), relative_position(pos[None], cov[None])
        out.append((one, many))
    return data.times_s, out, data.observer_enu_m[run]


@pytest.mark.parametrize("kind", ["range_bearing_elevation", "rotated", "relative_position"])
@pytest.mark.parametrize("fudge", [True, False])
def test_a_whole_run_equals_the_stacked_reference(
    scenario2: ScenarioConfig, kind: str, fudge: bool
) -> None:
    pf = PaperFilter(scenario2.filter.params())
    pf = pf if fudge else pf.without_fudge()
    times, ms, observer = measurements(scenario2, kind)
    one_m = ms[0][0]
    x0 = np.concatenate([np.zeros(3), one_m.model.position(one_m.z, one_m.r)[0]])
    p0 = np.diag([300.0**2] * 3 + [0.0] * 3)
    p0[3:, 3:] = one_m.model.position(one_m.z, one_m.r)[1]
    one, many = pf.start(x0, p0), pf.start(x0[None], p0[None])
    worst_x = worst_p = 0.0
    decisions: list[tuple[bool, bool]] = []
    for k in range(1, times.size):
        dt, d = float(times[k] - times[k - 1]), observer[k] - observer[k - 1]
        prior1, priorm = pf.predict(one, dt, d), pf.predict(many, dt, d[None])
        one, r1 = pf.update(prior1, ms[k][0])
        many, rm = pf.update(priorm, ms[k][1])
        for got, ref in ((prior1.x, priorm.x[0]), (one.x, many.x[0])):
            worst_x = max(worst_x, float(np.max(np.abs(got - ref) / np.maximum(np.abs(ref), 1))))
        for got, ref in ((prior1.p, priorm.p[0]), (one.p, many.p[0])):
            worst_p = max(worst_p, float(np.max(np.abs(got - ref)) / np.abs(ref).max()))
        assert_same_report(r1, rm)
        decisions.append((bool(r1.gated), bool(r1.maneuver)))
        assert np.array_equal(one.p, one.p.T)
    assert 0.0 < worst_x <= RTOL and 0.0 < worst_p <= RTOL, (worst_x, worst_p)
    if kind != "relative_position":  # the turn is declared, both ways alike
        assert any(m for _, m in decisions)


def assert_same_report(one: Report, many: Report) -> None:
    for name, a, b in zip(Report._fields, one, many, strict=True):
        b0 = np.asarray(b)[0]
        if np.asarray(a).dtype == bool:
            assert bool(a) == bool(b0), name
        else:
            np.testing.assert_allclose(np.asarray(a, dtype=float), b0, rtol=RTOL, err_msg=name)


def test_gating_decisions_are_the_references(scenario2: ScenarioConfig) -> None:
    """Outliers put into a run are refused on both paths, at the same steps."""
    pf = PaperFilter(scenario2.filter.params())
    times, ms, observer = measurements(scenario2, "range_bearing_elevation")
    one_m = ms[0][0]
    pos, cov = one_m.model.position(one_m.z, one_m.r)
    x0, p0 = np.concatenate([np.zeros(3), pos]), np.diag([300.0**2] * 3 + [0.0] * 3)
    p0[3:, 3:] = cov
    one, many = pf.start(x0, p0), pf.start(x0[None], p0[None])
    gated = []
    for k in range(1, 200):
        one_k, many_k = ms[k]
        if k % 40 == 0:  # an outlier in range
            one_k = one_k._replace(z=one_k.z + np.array([5000.0, 0.0, 0.0]))
            many_k = many_k._replace(z=many_k.z + np.array([5000.0, 0.0, 0.0]))
        dt, d = float(times[k] - times[k - 1]), observer[k] - observer[k - 1]
        one, r1 = pf.update(pf.predict(one, dt, d), one_k)
        many, rm = pf.update(pf.predict(many, dt, d[None]), many_k)
        assert_same_report(r1, rm)
        gated.append(bool(r1.gated))
    assert [k + 1 for k, g in enumerate(gated) if g] == [40, 80, 120, 160]


def test_kept_floats_are_used_only_for_their_own_arrays() -> None:
    pf = PaperFilter()
    x = np.array([0.0, -200.0, 0.0, 1000.0, 20_000.0, 500.0])
    p = np.diag([100.0, 100.0, 25.0, 400.0, 400.0, 100.0])
    state = pf.predict(pf.start(x, p), 1.0, np.zeros(3))
    assert state.floats is not None
    with pytest.raises(ValueError):
        state.x[0] = 1.0  # read-only: the kept floats cannot go stale
    moved = state._replace(x=state.x + np.array([0.0, 0.0, 0.0, 50.0, 0.0, 0.0]))
    fresh = PaperFilter().start(moved.x.copy(), moved.p.copy())
    a = pf.predict(moved, 1.0, np.zeros(3))
    b = pf.predict(fresh, 1.0, np.zeros(3))
    np.testing.assert_array_equal(a.x, b.x)
    np.testing.assert_array_equal(a.p, b.p)


SINGULAR = {
    "S = 0": (np.diag([100.0] * 3 + [0.0] * 3), np.zeros((3, 3))),
    "S = 1e-110 I (its determinant underflows)": (
        np.block([[np.eye(3), np.zeros((3, 3))], [np.zeros((3, 3)), np.eye(3) * 1e-110]]),
        np.eye(3) * 1e-110,
    ),
    "rank 2": (
        np.block([[np.eye(3) * 100, np.zeros((3, 3))], [np.zeros((3, 3)), np.diag([1.0, 1, 0])]]),
        np.diag([1.0, 1, 0]),
    ),
}


@pytest.mark.parametrize("name", SINGULAR)
def test_a_singular_s_gives_nan_as_the_stack_does_never_an_exception(name: str) -> None:
    """The float kernels divide by det(S) and take its log: where numpy gives inf or NaN (and
    the health check then refuses the track) they must too, not raise ZeroDivisionError or a
    math domain error out of the estimator."""
    p, cov = SINGULAR[name]
    x = np.array([0.0, 0, 0, 1000.0, 2000.0, 100.0])
    pos = np.array([1000.5, 2000.5, 100.5])
    for est in (PaperFilter(), Imm()):
        with np.errstate(all="ignore"):
            _, one = est.update(est.start(x, p), relative_position(pos, cov))
            _, many = est.update(
                est.start(x[None], p[None]), relative_position(pos[None], cov[None])
            )
        fast, ref = float(one.nis), float(np.asarray(many.nis).ravel()[0])
        assert math.isnan(fast) == math.isnan(ref), (type(est).__name__, fast, ref)
