"""The estimator interface: every estimator's one-track path is its stacked path, its Report has
every field in its shape; the VSIMM is the paper's filter without fudge until the data refuse
the straight model, then the IMM re-run over its history, and the straight model again after the
turn."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

from mavtrack.config import ScenarioConfig, load_scenario
from mavtrack.filter import (
    Estimator,
    Imm,
    Measurement,
    PaperFilter,
    Report,
    Run,
    Vsimm,
    range_bearing_elevation,
    run,
)
from mavtrack.filter.imm_params import CV
from mavtrack.filter.initiation import two_point
from mavtrack.filter.maneuver import empty_window, push
from mavtrack.filter.vsimm import HISTORY_WINDOWS
from mavtrack.scenario_runs import measurement_covariances
from mavtrack.sim.scenario import MonteCarloData, monte_carlo
from tests.conftest import CONFIG_DIR, without_maneuver

METHODS = ("paper", "imm", "vsimm")
SCENARIO1 = CONFIG_DIR / "scenario1.toml"
TURN_S = (300.0, 300.0 + 100.0 / 3.0)  # scenario 1: 135 to 235 deg at 3 deg/s


def scenario(method: str, duration_s: float = 400.0) -> ScenarioConfig:
    return load_scenario(SCENARIO1, [f"run.duration_s={duration_s:g}", f"filter.method={method}"])


def straight_scenario(method: str, duration_s: float) -> ScenarioConfig:
    """Scenario 1 without its turn (its first leg held), cut to ``duration_s``."""
    cfg = without_maneuver(scenario(method), velocity_noise_mps2=0.0)
    return cfg.model_copy(update={"run": cfg.run.model_copy(update={"duration_s": duration_s})})


class Data:
    """A scenario's Monte Carlo runs as the estimators take them."""

    def __init__(self, cfg: ScenarioConfig, runs: int, seed: int) -> None:
        self.d: MonteCarloData = monte_carlo(cfg, runs, seed)
        self.r = measurement_covariances(self.d)
        self.t = self.d.times_s

    def run(self, estimator: Estimator[Any]) -> Run:
        d = self.d
        return run(estimator, d.times_s, d.z, self.r, d.observer_enu_m)

    def m(self, i: int, k: int) -> Measurement:
        return range_bearing_elevation(self.d.z[i, k], self.r[i, k])

    def disp(self, i: int, k: int) -> np.ndarray:
        out: np.ndarray = self.d.observer_enu_m[i, k] - self.d.observer_enu_m[i, k - 1]
        return out

    def one_track(
        self, estimator: Estimator[Any], i: int, stop: int | None = None
    ) -> tuple[list[Any], list[Report | None]]:
        """Run i through ``predict`` and ``update`` one track at a time, from the two-point
        start at step 1: the posterior and the report of every step (None before step 2)."""
        x, p = two_point(self.m(i, 0), self.m(i, 1), float(self.t[1] - self.t[0]), self.disp(i, 1))
        state = estimator.start(x, p)
        states: list[Any] = [None, state]
        reports: list[Report | None] = [None, None]
        for k in range(2, self.t.size if stop is None else stop):
            prior = estimator.predict(state, float(self.t[k] - self.t[k - 1]), self.disp(i, k))
            state, rep = estimator.update(prior, self.m(i, k))
            states.append(state)
            reports.append(rep)
        return states, reports


@pytest.mark.parametrize("method", METHODS)
def test_one_track_path_equals_the_stack(method: str) -> None:
    """Scenario 1 through its turn, three runs: the stack (the Monte Carlo driver) and each run
    alone agree on the estimate and on every field of every report."""
    cfg = scenario(method)
    est = cfg.filter.estimator()
    data = Data(cfg, runs=3, seed=4)
    stack = data.run(est)
    assert stack.p is not None
    n_modes = len(est.mode_names)
    for i in range(3):
        states, reports = data.one_track(est, i)
        for k in range(1, data.t.size):
            s = states[k]
            np.testing.assert_allclose(s.x, stack.x[i, k], rtol=1e-9, atol=1e-6)
            np.testing.assert_allclose(s.p, stack.p[i, k], rtol=1e-8, atol=1e-6)
            np.testing.assert_allclose(est.mode_probabilities(s), stack.mode_probabilities[i, k],
                                       atol=1e-9)  # fmt: skip
            rep = reports[k]
            if rep is None:
                continue
            for name in ("nis", "statistic", "test_ratio"):
                assert np.shape(getattr(rep, name)) == ()
                assert float(getattr(rep, name)) == pytest.approx(
                    getattr(stack, name)[i, k], rel=1e-7, abs=1e-9
                ), (name, i, k)
            for name in ("accepted", "gated", "maneuver", "structure_changed"):
                assert np.shape(getattr(rep, name)) == ()
                assert bool(getattr(rep, name)) == bool(getattr(stack, name)[i, k]), (name, i, k)
            assert rep.mode_probabilities.shape == (n_modes,)
            np.testing.assert_allclose(rep.mode_probabilities, stack.mode_probabilities[i, k],
                                       atol=1e-9)  # fmt: skip
    # the turn was seen by each (every path of each estimator was taken)
    turn = (data.t > TURN_S[0] + 5) & (data.t < TURN_S[1])
    assert np.all(stack.maneuver[:, turn].mean(axis=1) > 0.5)
    if method == "vsimm":
        assert np.all(stack.structure_changed.sum(axis=1) >= 2)  # on and off, every run
    else:
        assert not stack.structure_changed.any()


@pytest.mark.parametrize("method", METHODS)
def test_report_fields_and_shapes(method: str) -> None:
    est = scenario(method).filter.estimator()
    assert est.name == method
    n_modes = len(est.mode_names)
    assert est.mode_names == (() if method == "paper" else ("cv", "right", "left"))
    assert Report._fields == (
        "nis", "statistic", "test_ratio", "accepted", "gated", "maneuver",
        "mode_probabilities", "structure_changed",
    )  # fmt: skip
    data = Data(straight_scenario(method, 30.0), runs=4, seed=1)
    x, p = two_point(
        range_bearing_elevation(data.d.z[:, 0], data.r[:, 0]),
        range_bearing_elevation(data.d.z[:, 1], data.r[:, 1]),
        1.0,
        data.d.observer_enu_m[:, 1] - data.d.observer_enu_m[:, 0],
    )
    state = est.start(x, p)
    assert state.x.shape == (4, 6) and state.p.shape == (4, 6, 6)
    assert est.mode_probabilities(state).shape == (4, n_modes)
    for k in range(2, 10):
        disp = data.d.observer_enu_m[:, k] - data.d.observer_enu_m[:, k - 1]
        prior = est.predict(state, 1.0, disp)
        assert est.mode_probabilities(prior).shape == (4, n_modes)
        state, rep = est.update(prior, range_bearing_elevation(data.d.z[:, k], data.r[:, k]))
        for name in ("nis", "statistic", "test_ratio"):
            value = getattr(rep, name)
            assert value.shape == (4,) and value.dtype == np.float64, name
            assert np.all(np.isfinite(value)) and np.all(value >= 0), name
        for name in ("accepted", "gated", "maneuver", "structure_changed"):
            value = getattr(rep, name)
            assert value.shape == (4,) and value.dtype == np.bool_, name
        assert rep.mode_probabilities.shape == (4, n_modes)
        np.testing.assert_array_equal(rep.accepted, ~rep.gated)
        c = est.base.thresholds[min(k - 1, est.base.window) - 1]  # k - 1 updates so far
        np.testing.assert_allclose(rep.test_ratio, rep.statistic / c, rtol=1e-12)
        if n_modes:
            np.testing.assert_allclose(rep.mode_probabilities.sum(axis=-1), 1.0, rtol=1e-12)
            np.testing.assert_allclose(rep.mode_probabilities, est.mode_probabilities(state))


# -- the VSIMM ----------------------------------------------------------------------------------


def test_vsimm_on_a_straight_leg_is_the_papers_filter_without_fudge() -> None:
    """Scenario 1's straight leg, 250 s: as long as the group was never switched on, the
    VSIMM's estimate is the paper's filter's with the fudge factor 1, bit for bit."""
    cfg = straight_scenario("vsimm", 250.0)
    vsimm = cfg.filter.estimator()
    assert isinstance(vsimm, Vsimm)
    straight = PaperFilter(cfg.filter.params()).without_fudge()
    assert straight.params.fudge_factor == 1.0 and cfg.filter.fudge_factor == 10.0
    data = Data(cfg, runs=20, seed=6)
    vs, pf = data.run(vsimm), data.run(straight)
    assert vs.p is not None and pf.p is not None
    never = np.cumsum(vs.structure_changed, axis=1) == 0
    assert never.all(axis=1).mean() >= 0.9  # a false switch-on is rare (the gate's confidence)
    assert never.sum() > 0.9 * never.size
    np.testing.assert_array_equal(vs.x[never], pf.x[never])
    np.testing.assert_array_equal(vs.p[never], pf.p[never])
    for name in ("nis", "statistic", "test_ratio", "accepted", "gated"):
        np.testing.assert_array_equal(getattr(vs, name)[never], getattr(pf, name)[never], name)
    assert not vs.maneuver[never].any()
    alone = np.zeros(3)
    alone[CV] = 1.0
    on = never & (np.arange(data.t.size) >= 1)
    np.testing.assert_array_equal(vs.mode_probabilities[on], np.broadcast_to(alone, (on.sum(), 3)))
    # the paper's own filter (with its fudge factor) is not the same: the test is sensitive
    fudged = data.run(PaperFilter(cfg.filter.params()))
    assert not np.array_equal(fudged.x[never], pf.x[never])
    # one track alike
    states, _ = data.one_track(vsimm, 0)
    ref, _ = data.one_track(straight, 0)
    for k in range(1, data.t.size):
        if not never[0, k]:
            break
        np.testing.assert_allclose(states[k].x, ref[k].x, rtol=1e-12, atol=1e-9)


def test_vsimm_switches_on_in_the_turn_and_off_after_it() -> None:
    cfg = scenario("vsimm", 400.0)
    data = Data(cfg, runs=10, seed=3)
    out = data.run(cfg.filter.estimator())
    t = data.t
    turn = (t >= TURN_S[0]) & (t <= TURN_S[1])
    switched_on = (out.structure_changed & out.maneuver)[:, turn].any(axis=1)
    assert switched_on.mean() >= 0.8
    before = t < TURN_S[0]
    assert out.maneuver[:, before].mean() < 0.01  # the straight model alone before it
    assert np.mean(out.maneuver[:, (t > TURN_S[0] + 10) & (t < TURN_S[1])]) > 0.9
    # off again after the turn: switched off (structure changed, no maneuver), and stays off
    after = t > TURN_S[1]
    switched_off = (out.structure_changed & ~out.maneuver)[:, after].any(axis=1)
    assert switched_off.mean() >= 0.8
    assert (~out.maneuver[:, -1]).mean() >= 0.8
    assert out.maneuver[:, t > TURN_S[1] + 30].mean() < 0.05
    # while on, the group's probabilities; after, the straight model's
    on = out.maneuver[:, turn]
    assert np.all(out.mode_probabilities[:, turn][on][:, CV] < 1.0)
    np.testing.assert_array_equal(out.mode_probabilities[:, -1, CV][~out.maneuver[:, -1]], 1.0)


def test_vsimm_switch_on_reruns_the_imm_over_its_history() -> None:
    """At switch-on the state is an IMM started from the straight model's posterior
    HISTORY_WINDOWS * window steps earlier and run over those steps again, each gated as it
    was (open where the straight model's test had fired before it)."""
    cfg = scenario("vsimm", 340.0)
    vsimm = cfg.filter.estimator()
    assert isinstance(vsimm, Vsimm)
    imm = Imm(cfg.filter.imm_params())
    history = HISTORY_WINDOWS * cfg.filter.window
    assert history == 20
    data = Data(cfg, runs=3, seed=8)
    for i in range(3):
        states, reports = data.one_track(vsimm, i)
        k_on = next(k for k, r in enumerate(reports) if r is not None and r.structure_changed)
        rep_on = reports[k_on]
        assert rep_on is not None and bool(rep_on.maneuver)
        assert TURN_S[0] < data.t[k_on] < TURN_S[1]
        start = states[k_on - history]
        assert not bool(start.active)
        # the start is the straight model's posterior: the paper's filter without fudge
        ref, _ = data.one_track(PaperFilter(cfg.filter.params()).without_fudge(), i, k_on)
        np.testing.assert_array_equal(start.x, ref[k_on - history].x)
        np.testing.assert_array_equal(start.straight.x, start.x)
        # the re-run by hand
        state = imm.start(start.x, start.p)
        cv_window = empty_window(cfg.filter.window)
        rep = None
        for k in range(k_on - history + 1, k_on + 1):
            prior = imm.predict(state, float(data.t[k] - data.t[k - 1]), data.disp(i, k))
            if bool(states[k - 1].straight.maneuver):  # the straight model's gate was open
                prior = prior._replace(gate_open=np.array(True))
            state, rep, mode_nis = imm.update_modes(prior, data.m(i, k))
            cv_window = push(cv_window, mode_nis[CV])
        assert rep is not None
        on = states[k_on]
        assert bool(on.active)
        np.testing.assert_allclose(on.x, state.x, rtol=1e-12, atol=1e-9)
        np.testing.assert_allclose(on.p, state.p, rtol=1e-12, atol=1e-9)
        for a, b in zip(leaves(on.group), leaves(state), strict=True):
            np.testing.assert_allclose(a, b, rtol=1e-12, atol=1e-9)
        np.testing.assert_allclose(on.straight_window.values, cv_window.values, rtol=1e-12)
        assert int(on.straight_window.filled) == int(cv_window.filled)
        # the report is the re-run's last, the structure marked as switched
        for name in ("nis", "statistic", "test_ratio", "accepted", "gated"):
            assert float(getattr(rep_on, name)) == pytest.approx(float(getattr(rep, name)))
        np.testing.assert_allclose(rep_on.mode_probabilities, state.mode_probabilities)
        assert bool(rep_on.structure_changed)
        # the history matters: a group started one window back is elsewhere
        late = states[k_on - cfg.filter.window]
        short = imm.start(late.x, late.p)
        for k in range(k_on - cfg.filter.window + 1, k_on + 1):
            short, _ = imm.update(
                imm.predict(short, float(data.t[k] - data.t[k - 1]), data.disp(i, k)),
                data.m(i, k),
            )
        assert not np.allclose(short.x, on.x, rtol=0, atol=1e-3)


def leaves(t: tuple[Any, ...]) -> list[np.ndarray]:
    """Every array of a (nested) NamedTuple, as floats."""
    out: list[np.ndarray] = []
    for v in t:
        out += leaves(v) if isinstance(v, tuple) else [np.asarray(v, dtype=float)]
    return out


@pytest.mark.parametrize("stacked", [False, True])
def test_vsimm_update_needs_a_prior(stacked: bool) -> None:
    vsimm = scenario("vsimm").filter.estimator()
    x = np.array([0.0, -400.0, 0.0, 0.0, 20_000.0, 0.0])
    p = np.diag([100.0, 100.0, 100.0, 1e4, 1e4, 1e4])
    z = np.array([20_000.0, 0.0, 0.0])
    r = np.diag([100.0, 1e-5, 1e-5])
    if stacked:
        x, p, z, r = x[None], p[None], z[None], r[None]
    m = range_bearing_elevation(z, r)
    state = vsimm.start(x, p)
    with pytest.raises(ValueError, match="predict"):
        vsimm.update(state, m)
    posterior, _ = vsimm.update(vsimm.predict(state, 1.0, np.zeros((*x.shape[:-1], 3))), m)
    with pytest.raises(ValueError, match="predict"):
        vsimm.update(posterior, m)  # a posterior is not a prior either


@pytest.mark.parametrize("method", ["paper", "imm", "vsimm"])
def test_inputs_shared_by_every_run_equal_inputs_given_per_run(method: str) -> None:
    """A displacement (3,) and an R (3, 3) given once for a stack are every run's: the same
    estimates as the same values given per run, through a VSIMM switch-on and its re-run."""
    from mavtrack.filter import range_bearing_elevation
    from mavtrack.filter.initiation import initiate_runs

    cfg = load_scenario(CONFIG_DIR / "scenario1.toml", ["run.duration_s=340"])
    d = monte_carlo(cfg, 1, 8)
    z, obs = np.repeat(d.z, 2, axis=0), np.repeat(d.observer_enu_m, 2, axis=0)
    r = np.diag(d.sigmas**2)
    est = cfg.filter.model_copy(update={"method": method}).estimator()

    def final(shared: bool) -> tuple[np.ndarray, int]:
        def meas(k: int) -> Any:
            return range_bearing_elevation(z[:, k], r if shared else np.broadcast_to(r, (2, 3, 3)))

        k0, x0, p0 = initiate_runs(d.times_s, [meas(0), meas(1)], obs, est.base)
        state, switches = est.start(x0, p0), 0
        for k in range(k0 + 1, z.shape[1]):
            disp = obs[:, k] - obs[:, k - 1]
            prior = est.predict(state, 1.0, disp[0] if shared else disp)
            state, rep = est.update(prior, meas(k))
            switches += int(rep.structure_changed.sum())
        return state.x, switches

    shared_x, switches = final(True)
    np.testing.assert_array_equal(shared_x, final(False)[0])
    assert (switches > 0) == (method == "vsimm")  # the re-run was exercised


@pytest.mark.parametrize("method", ["paper", "imm", "vsimm"])
def test_a_coast_is_the_estimators_own_prediction_and_changes_nothing(method: str) -> None:
    """Track.predicted (a COASTING report) is ``predict`` of the estimator from the posterior:
    for the paper's filter with a maneuver declared it has the fudge factor's Q (as the next
    update would; before the estimator interface a coast used the nominal Q), and the track
    itself is left as it was."""
    from mavtrack.track_status import TrackStatus
    from mavtrack.tracker import Track

    cfg = scenario(method, 340.0)
    est = cfg.filter.estimator()
    data = Data(cfg, runs=1, seed=8)
    track = Track(est)
    obs = data.d.observer_enu_m[0]
    for k in range(312):  # into the turn: a maneuver declared
        track.process(float(data.t[k]), data.m(0, k), obs[k])
    before = track.state
    coast = track.predicted(float(data.t[311]) + 3.0, obs[311], TrackStatus.COASTING)
    prior = est.predict(before, 3.0, np.zeros(3))
    np.testing.assert_array_equal(coast.x, prior.x)
    np.testing.assert_array_equal(coast.p, prior.p)
    assert track.state is before and coast.status is TrackStatus.COASTING
    if method == "paper":
        assert bool(before.maneuver)
        nominal = PaperFilter(cfg.filter.params()).without_fudge().predict(before, 3.0, np.zeros(3))
        assert np.trace(coast.p[:3, :3]) > np.trace(nominal.p[:3, :3])
