"""The VSIMM against what a real link sends it: outliers early and late, chained predictions
(a coast), callers that reuse their buffers, and the memory a track keeps."""

from __future__ import annotations

import numpy as np

from mavtrack.config import load_scenario
from mavtrack.filter import PaperFilter, Vsimm, range_bearing_elevation
from mavtrack.filter.initiation import two_point
from mavtrack.scenario_runs import measurement_covariances
from mavtrack.sim.scenario import monte_carlo
from tests.conftest import CONFIG_DIR

CFG = load_scenario(CONFIG_DIR / "scenario1.toml", ["run.duration_s=340"])
DATA = monte_carlo(CFG, 1, 8)
R = measurement_covariances(DATA)[0]
T = DATA.times_s


def vsimm() -> Vsimm:
    est = CFG.filter.model_copy(update={"method": "vsimm"}).estimator()
    assert isinstance(est, Vsimm)
    return est


def fly(est, z: np.ndarray, stop: int):  # type: ignore[no-untyped-def]
    """Steps 2..stop-1 through predict/update from the two-point start; (errors, reports)."""
    obs = DATA.observer_enu_m[0]
    m = [range_bearing_elevation(z[k], R[k]) for k in range(len(z))]
    x, p = two_point(m[0], m[1], float(T[1] - T[0]), obs[1] - obs[0])
    state, errors, reports = est.start(x, p), {}, {}
    for k in range(2, stop):
        state, reports[k] = est.update(
            est.predict(state, float(T[k] - T[k - 1]), obs[k] - obs[k - 1]), m[k]
        )
        errors[k] = float(np.linalg.norm(state.x[3:] - DATA.state[0, k, 3:]))
    return errors, reports


def with_outlier(k: int, sigmas: float = 300.0) -> np.ndarray:
    z = DATA.z[0].copy()
    z[k, 0] += sigmas * np.sqrt(R[k, 0, 0])
    return z


def test_an_outlier_right_after_initiation_is_refused_as_the_papers_filter_refuses_it() -> None:
    """A 300-sigma range fires the switch-on test at once (one value in the window); the
    re-run must refuse it again, not fuse it with its gate forced open."""
    z = with_outlier(2)
    errors, reports = fly(vsimm(), z, 12)
    paper_errors, paper_reports = fly(PaperFilter(CFG.filter.params()), z, 12)
    assert bool(paper_reports[2].gated) and bool(reports[2].gated)
    assert bool(reports[2].structure_changed)  # the one value did fire the test
    # the 3 km range error is not in the estimate (fused, it was 2.5 km off)
    assert errors[2] < 100.0 and paper_errors[2] < 100.0
    assert max(errors.values()) < 100.0


def test_an_outlier_kept_in_the_history_stays_refused_when_the_group_is_switched_on() -> None:
    """An outlier 19 steps before the turn's switch-on is the oldest step the re-run filters
    again (it also switches the group on and off by itself, as the paper's filter inflates Q
    for it): refused each time, the estimates stay the clean run's to a fraction of it."""
    _, clean = fly(vsimm(), DATA.z[0], 340)
    k_on = next(k for k, r in clean.items() if bool(r.structure_changed))
    z = with_outlier(k_on - 19)
    errors, reports = fly(vsimm(), z, k_on + 5)
    assert bool(reports[k_on - 19].gated)
    assert bool(reports[k_on].structure_changed)
    clean_errors, _ = fly(vsimm(), DATA.z[0], k_on + 5)
    for k in range(k_on - 19, k_on + 5):
        # fused, the 3 km outlier put the estimate 2.2 km off (bearing sigma here: 700 m)
        assert abs(errors[k] - clean_errors[k]) < 150.0, k


def test_chained_predictions_keep_the_whole_interval() -> None:
    """Predicting twice from a posterior (a coast, then the measurement) is one interval: the
    history keeps its sum, and the re-run over it lands where one prediction would."""
    est = vsimm()
    obs = DATA.observer_enu_m[0]
    m = [range_bearing_elevation(DATA.z[0, k], R[k]) for k in range(len(T))]
    x, p = two_point(m[0], m[1], 1.0, obs[1] - obs[0])
    one = two = est.start(x, p)
    for k in range(2, len(T)):
        d = obs[k] - obs[k - 1]
        one, _ = est.update(est.predict(one, 1.0, d), m[k])
        half = est.predict(two, 0.5, 0.5 * d)
        two, _ = est.update(est.predict(half, 0.5, 0.5 * d), m[k])
        assert two.kept.dt_s[-1] == 1.0
        np.testing.assert_allclose(two.kept.displacement_enu_m[-1], d)
    # the two differ only by Q over two half steps against one whole one: metres at 120 km
    # (a re-run on a clock short by the first half put it 1.2 km and 116 m/s off)
    assert float(np.linalg.norm(one.x[3:] - two.x[3:])) < 50.0
    assert float(np.linalg.norm(one.x[:3] - two.x[:3])) < 2.0


def test_a_caller_reusing_its_buffers_does_not_rewrite_the_history() -> None:
    est = vsimm()
    obs = DATA.observer_enu_m[0]
    z_buf, r_buf, d_buf = np.zeros(3), np.zeros((3, 3)), np.zeros(3)
    m0 = range_bearing_elevation(DATA.z[0, 0], R[0])
    m1 = range_bearing_elevation(DATA.z[0, 1], R[1])
    x, p = two_point(m0, m1, 1.0, obs[1] - obs[0])
    mine = theirs = est.start(x, p)
    for k in range(2, len(T)):
        d = obs[k] - obs[k - 1]
        mine, _ = est.update(
            est.predict(mine, 1.0, d.copy()),
            range_bearing_elevation(DATA.z[0, k].copy(), R[k].copy()),
        )
        z_buf[:], r_buf[:], d_buf[:] = DATA.z[0, k], R[k], d
        theirs, _ = est.update(
            est.predict(theirs, 1.0, d_buf), range_bearing_elevation(z_buf, r_buf)
        )
        z_buf[:] = 0.0  # the caller's next use of its buffers
        r_buf[:] = np.eye(3)
        d_buf[:] = 1e6
    np.testing.assert_array_equal(mine.x, theirs.x)
    assert int(np.count_nonzero(mine.kept.z)) > 0


def test_a_track_keeps_a_bounded_history() -> None:
    """The history is a ring of plain numbers: its size does not grow with the track's age and
    stays under ten kilobytes (the values a re-run needs, not a tuple of objects per step)."""
    est = vsimm()
    errors_state = []
    obs = DATA.observer_enu_m[0]
    m = [range_bearing_elevation(DATA.z[0, k], R[k]) for k in range(len(T))]
    x, p = two_point(m[0], m[1], 1.0, obs[1] - obs[0])
    state = est.start(x, p)
    for k in range(2, len(T)):
        state, _ = est.update(est.predict(state, 1.0, obs[k] - obs[k - 1]), m[k])
        if k in (100, 300):
            kept = state.kept
            errors_state.append(kept.rows.nbytes + len(kept.models))
    assert errors_state[0] == errors_state[1]
    assert errors_state[0] < 10_000  # 20 steps of x, P, dt, displacement, z, R, gate
