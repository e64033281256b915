"""Measurement models: a position fix is the linear Kalman update, the paper's sensor's one-track
linearization is the stack's, a stack's run and mode views, initiation from any model, and a
track that fuses both kinds of measurement."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from mavtrack.config import FilterConfig
from mavtrack.filter import (
    Measurement,
    RangeBearingElevation,
    RelativePosition,
    measure,
    measurement_jacobian,
    measurement_noise,
    range_bearing_elevation,
    relative_position,
)
from mavtrack.filter.ekf import update
from mavtrack.filter.initiation import single_point, two_point
from mavtrack.filter.models import innovation, sensor_model
from mavtrack.tracker import Track, TrackStatus
from tests.strategies import states

R_SENSOR = measurement_noise(10.0, np.radians(0.33), np.radians(0.33))


def covariance(rng: np.random.Generator) -> np.ndarray:
    a = rng.normal(size=(6, 6)) * 20.0
    p: np.ndarray = a @ a.T + np.diag([100.0, 100.0, 25.0, 400.0, 400.0, 100.0])
    return p


def rotation(angle_rad: float, axis: int = 2) -> np.ndarray:
    """A small rotation about one axis: the sensor's frame turned from the state's."""
    c, s = np.cos(angle_rad), np.sin(angle_rad)
    i, j = [k for k in range(3) if k != axis]
    m = np.eye(3)
    m[i, i] = m[j, j] = c
    m[i, j], m[j, i] = -s, s
    return m


# -- a position fix ---------------------------------------------------------------------------


def kalman_by_hand(
    x: np.ndarray, p: np.ndarray, z: np.ndarray, r: np.ndarray
) -> tuple[np.ndarray, np.ndarray, float]:
    """The linear Kalman update with H = [0 | I], written out."""
    h = np.hstack([np.zeros((3, 3)), np.eye(3)])
    s = h @ p @ h.T + r
    k = p @ h.T @ np.linalg.inv(s)
    nu = z - h @ x
    i_kh = np.eye(6) - k @ h
    return x + k @ nu, i_kh @ p @ i_kh.T + k @ r @ k.T, float(nu @ np.linalg.solve(s, nu))


def test_a_position_fix_is_the_linear_kalman_update() -> None:
    rng = np.random.default_rng(1)
    x = np.array([100.0, -50.0, 2.0, 4000.0, 3000.0, 500.0])
    p = covariance(rng)
    r = np.diag([30.0, 30.0, 60.0]) ** 2 + 50.0  # correlated, vertical worse
    z = x[3:] + np.array([25.0, -40.0, 70.0])
    x_ref, p_ref, nis_ref = kalman_by_hand(x, p, z, r)
    one = update(x, p, relative_position(z, r))
    np.testing.assert_allclose(one.x, x_ref, rtol=1e-12, atol=1e-9)
    np.testing.assert_allclose(one.p, p_ref, rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(float(one.nis), nis_ref, rtol=1e-10)
    np.testing.assert_allclose(one.innovation, z - x[3:], rtol=1e-15)
    np.testing.assert_allclose(one.innovation_cov, p[3:, 3:] + r, rtol=1e-12)
    # with the optimal gain the Joseph form is the short form (I - K H) P
    h = np.hstack([np.zeros((3, 3)), np.eye(3)])
    k = p @ h.T @ np.linalg.inv(h @ p @ h.T + r)
    np.testing.assert_allclose(one.p, (np.eye(6) - k @ h) @ p, rtol=1e-7, atol=1e-6)
    # a stack of runs: each its own
    xs = np.stack([x, x + 10.0, x - 5.0])
    ps = np.stack([p, 2.0 * p, p + np.eye(6)])
    zs = np.stack([z, z + 1.0, z - 30.0])
    many = update(xs, ps, relative_position(zs, np.broadcast_to(r, (3, 3, 3))))
    for i in range(3):
        x_ref, p_ref, nis_ref = kalman_by_hand(xs[i], ps[i], zs[i], r)
        np.testing.assert_allclose(many.x[i], x_ref, rtol=1e-12, atol=1e-9)
        np.testing.assert_allclose(many.p[i], p_ref, rtol=1e-9, atol=1e-9)
        np.testing.assert_allclose(many.nis[i], nis_ref, rtol=1e-10)
    # the velocity is corrected through its correlation with the position only
    assert not np.allclose(one.x[:3], x[:3])


# -- the paper's sensor -----------------------------------------------------------------------


@settings(max_examples=150, deadline=None)
@given(x=states(), angle=st.floats(-0.05, 0.05), axis=st.integers(0, 2), rotated=st.booleans())
def test_range_bearing_elevation_one_track_linearization_is_the_stack(
    x: np.ndarray, angle: float, axis: int, rotated: bool
) -> None:
    rot = rotation(angle, axis) if rotated else None
    model = RangeBearingElevation(rot)
    z_one, h_one = model.linearize_one(x)
    z_stack, h_stack = RangeBearingElevation(None if rot is None else rot[None]).linearize(x[None])
    np.testing.assert_allclose(np.array(z_one), z_stack[0], rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(h_one, h_stack[0], rtol=1e-10, atol=1e-12 * np.abs(h_one).max())
    # both are h(x) and H's position block of the models (35)-(40)
    z_ref, h_ref = sensor_model(x, rot)
    np.testing.assert_allclose(z_stack[0], z_ref, rtol=1e-12)
    np.testing.assert_allclose(h_stack[0], h_ref[:, 3:], rtol=1e-12, atol=1e-15)
    if rot is None:
        np.testing.assert_allclose(z_ref, measure(x), rtol=1e-15)
        np.testing.assert_allclose(h_ref, measurement_jacobian(x), rtol=1e-15)
    # the residual, the bearing wrapped, the same both ways
    z = z_ref + np.array([3.0, 2.0 * np.pi - 0.01, -0.002])
    nu_one = model.residual_one(tuple(z.tolist()), z_one)  # type: ignore[arg-type]
    np.testing.assert_allclose(np.array(nu_one), innovation(z, z_stack[0]), atol=1e-9)
    assert -np.pi < nu_one[1] <= np.pi


def test_bearing_residual_wraps_across_north() -> None:
    model = RangeBearingElevation()
    nu = model.residual_one((1000.0, np.radians(359.0), 0.0), (1000.0, np.radians(1.0), 0.0))
    assert np.isclose(np.degrees(nu[1]), -2.0)
    nu_s = model.residual(np.array([[1000.0, np.radians(1.0), 0.0]]),
                          np.array([[1000.0, np.radians(359.0), 0.0]]))  # fmt: skip
    assert np.isclose(np.degrees(nu_s[0, 1]), 2.0)


# -- a stack's runs and modes -----------------------------------------------------------------


def test_take_gives_one_run_of_a_stack() -> None:
    rng = np.random.default_rng(5)
    n = 4
    rotations = np.stack([rotation(0.01 * (i + 1), i % 3) for i in range(n)])
    xs = np.stack([np.r_[rng.normal(0, 50, 3), rng.normal(0, 5000, 3) + 20_000] for _ in range(n)])
    ps = np.stack([covariance(rng) for _ in range(n)])
    z = np.stack([measure(np.r_[0, 0, 0, rotations[i] @ xs[i, 3:]]) for i in range(n)])
    z = z + rng.normal(size=(n, 3)) * np.sqrt(np.diag(R_SENSOR))
    r = np.broadcast_to(R_SENSOR, (n, 3, 3))
    m = range_bearing_elevation(z, r, rotations)
    stacked = update(xs, ps, m)
    for i in range(n):
        one = m.take(i)
        np.testing.assert_array_equal(one.z, z[i])
        np.testing.assert_array_equal(one.r, r[i])
        assert isinstance(one.model, RangeBearingElevation)
        assert one.model.rotation is not None
        np.testing.assert_array_equal(one.model.rotation, rotations[i])
        u = update(xs[i], ps[i], one)
        np.testing.assert_allclose(u.x, stacked.x[i], rtol=1e-12, atol=1e-8)
        np.testing.assert_allclose(u.p, stacked.p[i], rtol=1e-9, atol=1e-9)
        np.testing.assert_allclose(float(u.nis), stacked.nis[i], rtol=1e-9)
    # a model without per-run values is the same model for every run
    shared = RangeBearingElevation(rotations[0])
    assert shared.take(2) is shared and shared.expand() is shared
    plain = RangeBearingElevation()
    assert plain.take(1) is plain and plain.expand() is plain
    fix = RelativePosition()
    assert fix.take(3) is fix and fix.expand() is fix
    fixes = relative_position(xs[:, 3:], np.broadcast_to(np.eye(3), (n, 3, 3)))
    np.testing.assert_array_equal(fixes.take(2).z, xs[2, 3:])


def test_expand_adds_a_mode_axis_before_the_per_run_values() -> None:
    """An IMM's stack (runs, modes, 6) against one measurement per run: every mode of run i
    is updated with run i's rotation."""
    rng = np.random.default_rng(8)
    n, modes = 3, 2
    rotations = np.stack([rotation(0.02 * (i + 1), 0) for i in range(n)])
    model = RangeBearingElevation(rotations)
    expanded = model.expand()
    assert expanded.rotation is not None and expanded.rotation.shape == (n, 1, 3, 3)
    xs = np.stack(
        [[np.r_[rng.normal(0, 50, 3), 30_000.0 + rng.normal(0, 300, 3)] for _ in range(modes)]
         for _ in range(n)]
    )  # fmt: skip
    ps = np.stack([[covariance(rng) for _ in range(modes)] for _ in range(n)])
    z = np.stack([measure(np.r_[0, 0, 0, rotations[i] @ xs[i, 0, 3:]]) for i in range(n)])
    r = np.broadcast_to(R_SENSOR, (n, 3, 3))
    per_mode = Measurement(z[:, None, :], r[:, None, :, :], expanded)
    upd = update(xs, ps, per_mode)
    assert upd.x.shape == (n, modes, 6) and upd.nis.shape == (n, modes)
    for i in range(n):
        for j in range(modes):
            one = update(xs[i, j], ps[i, j], range_bearing_elevation(z[i], R_SENSOR, rotations[i]))
            np.testing.assert_allclose(upd.x[i, j], one.x, rtol=1e-12, atol=1e-8)
            np.testing.assert_allclose(upd.nis[i, j], float(one.nis), rtol=1e-9)


# -- initiation -------------------------------------------------------------------------------


def test_initiation_from_position_fixes() -> None:
    pos = np.array([3000.0, -4000.0, 250.0])
    cov = np.array([[400.0, 50.0, 0.0], [50.0, 300.0, 10.0], [0.0, 10.0, 900.0]])
    x, p = single_point(relative_position(pos, cov), 250.0)
    np.testing.assert_array_equal(x, np.r_[0.0, 0.0, 0.0, pos])
    np.testing.assert_array_equal(p[:3, :3], 250.0**2 * np.eye(3))
    np.testing.assert_array_equal(p[3:, 3:], cov)
    np.testing.assert_array_equal(p[:3, 3:], np.zeros((3, 3)))
    # two fixes 2 s apart, the observer having moved 40 m east: its motion is added back
    pos2 = pos + np.array([-200.0, 600.0, 10.0])
    cov2 = 2.0 * cov
    disp = np.array([40.0, 0.0, 0.0])
    x, p = two_point(relative_position(pos, cov), relative_position(pos2, cov2), 2.0, disp)
    np.testing.assert_allclose(x[:3], (pos2 - pos + disp) / 2.0)
    np.testing.assert_array_equal(x[3:], pos2)
    np.testing.assert_allclose(p[:3, :3], (cov + cov2) / 4.0)
    np.testing.assert_allclose(p[:3, 3:], cov2 / 2.0)
    np.testing.assert_allclose(p[3:, 3:], cov2)
    assert np.all(np.linalg.eigvalsh(p) > 0)
    # a stack of fixes initiates a stack; a range/bearing/elevation and a fix initiate together
    xs, ps = single_point(relative_position(np.stack([pos, pos2]), np.stack([cov, cov2])), 250.0)
    np.testing.assert_array_equal(xs[1, 3:], pos2)
    np.testing.assert_array_equal(ps[1, 3:, 3:], cov2)
    first = range_bearing_elevation(measure(np.r_[0, 0, 0, pos]), R_SENSOR)
    x, p = two_point(first, relative_position(pos2, cov2), 2.0, disp)
    np.testing.assert_allclose(x[:3], (pos2 - pos + disp) / 2.0, atol=1e-9)
    assert np.all(np.linalg.eigvalsh(p) > 0)


# -- one track, both sensors ------------------------------------------------------------------

FIX_SIGMA_M = 20.0
DURATION_S = 300
RUNS = 8


def straight_truth() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A target flying straight (150 m/s north-west) while the observer flies east at 20 m/s:
    times, the observer's position and the target's position relative to it (3 to 45 km)."""
    t = np.arange(DURATION_S + 1, dtype=np.float64)
    observer = np.stack([20.0 * t, np.zeros_like(t), np.full_like(t, 1000.0)], axis=-1)
    target = np.array([3000.0, 4000.0, 1500.0]) + t[:, None] * np.array([-50.0, 140.0, 0.0])
    return t, observer, target - observer


def feed(
    method: str, kinds: str, rel: np.ndarray, rng: np.random.Generator
) -> tuple[Track, np.ndarray, dict[str, list[float]], dict[str, np.ndarray]]:
    """One track over the straight truth: ``kinds`` "both" alternates range/bearing/elevation
    (even seconds) and position fixes (odd seconds); "rbe" and "fix" keep only their own."""
    t, observer, _ = straight_truth()
    track = Track(FilterConfig(method=method).estimator())
    fix_r = FIX_SIGMA_M**2 * np.eye(3)
    errors = np.full((t.size, 3), np.nan)
    nis: dict[str, list[float]] = {"rbe": [], "fix": []}
    raw: dict[str, np.ndarray] = {}
    z_rbe = measure(np.hstack([np.zeros_like(rel), rel]))
    z_rbe = z_rbe + rng.normal(size=z_rbe.shape) * np.sqrt(np.diag(R_SENSOR))
    z_fix = rel + rng.normal(0.0, FIX_SIGMA_M, rel.shape)
    raw["rbe"] = RangeBearingElevation().position(z_rbe, R_SENSOR)[0] - rel
    raw["fix"] = z_fix - rel
    for k in range(t.size):
        kind = "rbe" if k % 2 == 0 else "fix"
        if kinds not in ("both", kind):
            continue
        m = (
            range_bearing_elevation(z_rbe[k], R_SENSOR)
            if kind == "rbe"
            else relative_position(z_fix[k], fix_r)
        )
        out = track.process(float(t[k]), m, observer[k])
        if out.status is TrackStatus.TRACKING:
            errors[k] = out.x[3:] - rel[k]
            assert np.all(np.isfinite(out.x)) and np.all(np.isfinite(out.p))
            if np.isfinite(out.nis) and k > 20:
                nis[kind].append(out.nis)
    assert track.healthy()
    return track, errors, nis, raw


def radial_and_cross(errors: np.ndarray, rel: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    u = rel / np.linalg.norm(rel, axis=-1, keepdims=True)
    radial = np.sum(errors * u, axis=-1)
    cross = np.linalg.norm(errors - radial[..., None] * u, axis=-1)
    return radial, cross


@pytest.mark.parametrize("method", ["paper", "imm", "vsimm"])
def test_a_track_fuses_range_bearing_elevation_and_position_fixes(method: str) -> None:
    """Alternate measurements of both kinds on one straight target: the track is consistent
    with both, better at the end than either sensor's raw measurements, and better than a
    track on either sensor alone where that sensor is the weaker (the fixes in range, the
    angles across the line of sight at tens of km)."""
    _, _, rel = straight_truth()
    end = slice(DURATION_S - 40, DURATION_S + 1)
    sq: dict[str, list[np.ndarray]] = {"both": [], "rbe": [], "fix": []}
    radial: dict[str, list[np.ndarray]] = {"both": [], "fix": []}
    cross: dict[str, list[np.ndarray]] = {"both": [], "rbe": []}
    nis_all: dict[str, list[float]] = {"rbe": [], "fix": []}
    raw_sq: dict[str, list[np.ndarray]] = {"rbe": [], "fix": []}
    for seed in range(RUNS):
        for kinds in ("both", "rbe", "fix"):
            # the same noise for the three tracks of a seed
            _, err, nis, raw = feed(method, kinds, rel, np.random.default_rng(seed))
            e = err[end]
            e = e[np.isfinite(e[:, 0])]
            sq[kinds].append(np.sum(e**2, axis=-1))
            rad, crs = radial_and_cross(err[end], rel[end])
            if kinds in radial:
                radial[kinds].append(rad[np.isfinite(rad)] ** 2)
            if kinds in cross:
                cross[kinds].append(crs[np.isfinite(crs)] ** 2)
            if kinds == "both":
                for kind in nis_all:
                    nis_all[kind] += nis[kind]
                    raw_sq[kind].append(np.sum(raw[kind][end] ** 2, axis=-1))

    def rms(values: list[np.ndarray]) -> float:
        return float(np.sqrt(np.mean(np.concatenate(values))))

    fused = rms(sq["both"])
    # both kinds were fused, each consistent with the state: mean NIS near its 3 dof
    for kind in ("rbe", "fix"):
        assert len(nis_all[kind]) > RUNS * 0.9 * (DURATION_S - 20) / 2
        assert 2.4 < float(np.mean(nis_all[kind])) < 3.6, (kind, np.mean(nis_all[kind]))
    # well below either sensor's own position error at the end
    assert fused < 0.5 * min(rms(raw_sq["rbe"]), rms(raw_sq["fix"]))
    # and below a track on either sensor alone, most where that sensor is weak
    assert fused < rms(sq["rbe"]) and fused < rms(sq["fix"])
    assert rms(cross["both"]) < 0.5 * rms(cross["rbe"])
    assert rms(radial["both"]) < 0.75 * rms(radial["fix"])
