from __future__ import annotations

import numpy as np
import pytest

from mavtrack.filter import FilterParams, PaperFilter, range_bearing_elevation
from mavtrack.filter.maneuver import (
    declared,
    empty_window,
    evaluate,
    push,
    push_one,
    statistic,
    threshold_ratio,
    window_thresholds,
)
from mavtrack.filter.models import measure, measurement_noise, process_noise, transition_matrix


def test_threshold_for_paper_window_at_99_percent() -> None:
    c = window_thresholds(5, 0.99)
    assert c.shape == (5,)
    assert round(float(c[-1]), 2) == 30.58  # chi2.ppf(0.99, 15), NOTES.md
    assert round(float(c[0]), 2) == 11.34  # chi2.ppf(0.99, 3) while the window fills
    with pytest.raises(ValueError):
        window_thresholds(0, 0.99)
    with pytest.raises(ValueError):
        window_thresholds(5, 1.0)


def test_window_slides_and_sums_the_last_five() -> None:
    c = window_thresholds(5, 0.99)
    w = empty_window(5)
    for v in [1.0, 2.0, 3.0, 4.0, 5.0, 6.0]:
        w = push(w, np.float64(v))
    assert float(statistic(w)) == 2 + 3 + 4 + 5 + 6
    assert int(w.filled) == 5
    assert not bool(declared(w, c))
    w = push(w, np.float64(20.0))  # 3+4+5+6+20 = 38 >= 30.58
    assert float(statistic(w)) == 38.0 and bool(declared(w, c))
    for _ in range(5):
        w = push(w, np.float64(1.0))
    assert not bool(declared(w, c))  # falls back: maneuver over


def test_one_track_window_is_the_stacks() -> None:
    c = window_thresholds(5, 0.99)
    w1, ws = empty_window(5), empty_window(5, (1,))
    for v in [1.0, 12.0, 3.0, 4.0, 5.0, 6.0, 20.0, 0.5]:
        w1, total, flag, ratio = push_one(w1, v, c)
        ws = push(ws, np.array([v]))
        np.testing.assert_array_equal(w1.values, ws.values[0])
        assert int(w1.filled) == int(ws.filled[0])
        assert total == float(statistic(ws)[0]) and flag == bool(declared(ws, c)[0])
        assert ratio == float(threshold_ratio(ws, c)[0])
        d, r, m = evaluate(ws, c)  # the three at once, as the stacked estimators take them
        assert (d, r, m) == (statistic(ws), threshold_ratio(ws, c), declared(ws, c))
    assert float(threshold_ratio(empty_window(5), c)) == 0.0
    assert evaluate(empty_window(5), c) == (0.0, 0.0, False)


@pytest.mark.parametrize("stacked", [False, True])
def test_declared_maneuver_scales_next_q_by_fudge_factor(stacked: bool) -> None:
    """The paper's filter's prior covariance is F P F^T + Q, with Q times the fudge factor
    while a maneuver is declared."""
    params = FilterParams(fudge_factor=10.0, sigma_w_mps2=0.5)
    pf = PaperFilter(params)
    r = measurement_noise(10.0, np.radians(0.33), np.radians(0.33))
    x = np.array([0.0, 0.0, 0.0, 0.0, 10_000.0, 0.0])
    p = np.eye(6) * 100.0
    if stacked:
        x, p = np.stack([x, x]), np.stack([p, p])
    state = pf.start(x, p)
    flag = np.ones(x.shape[:-1], dtype=bool)
    prior_m = pf.predict(state._replace(maneuver=flag), 1.0, np.zeros(3))
    prior_n = pf.predict(state._replace(maneuver=~flag), 1.0, np.zeros(3))
    f, q = transition_matrix(1.0), process_noise(1.0, 0.5)
    base = f @ (np.eye(6) * 100.0) @ f.T
    np.testing.assert_allclose(prior_m.p, np.broadcast_to(base + 10.0 * q, prior_m.p.shape))
    np.testing.assert_allclose(prior_n.p, np.broadcast_to(base + q, prior_n.p.shape))
    np.testing.assert_allclose(prior_m.p - prior_n.p, np.broadcast_to(9.0 * q, prior_m.p.shape))
    np.testing.assert_array_equal(prior_m.x, prior_n.x)
    # the fudge factor of one: never inflated
    prior_1 = pf.without_fudge().predict(state._replace(maneuver=flag), 1.0, np.zeros(3))
    np.testing.assert_allclose(prior_1.p, prior_n.p, rtol=1e-15)
    z = measure(x)
    m = range_bearing_elevation(z, np.broadcast_to(r, (*z.shape, 3)))
    new_m, rep_m = pf.update(prior_m, m)
    new_n, rep_n = pf.update(prior_n, m)
    # more plant noise, less confidence in the prediction: larger velocity variance remains
    assert np.all(new_m.p[..., 0, 0] > new_n.p[..., 0, 0])
    assert np.all(rep_m.accepted) and np.all(rep_n.accepted)
