"""mavtrack's IMM against an independent one: FilterPy's ``IMMEstimator`` (bench figure 6).

Correctness only, nothing here asserts a time. FilterPy is in the ``test`` extra for this.
"""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("filterpy")

from mavtrack.bench.filterstep import scenario_inputs
from mavtrack.bench.immstep import FilterPyImmRunner, MavtrackImmRunner, run_imm_step
from mavtrack.config import ScenarioConfig


def shortened(cfg: ScenarioConfig, duration_s: float) -> ScenarioConfig:
    return cfg.model_copy(update={"run": cfg.run.model_copy(update={"duration_s": duration_s})})


def test_filterpy_imm_gives_mavtracks_estimates_and_probabilities(
    scenario2: ScenarioConfig,
) -> None:
    """Through scenario 2's turn: the same mixing, mode-matched EKFs and combination."""
    inputs = scenario_inputs(shortened(scenario2, 380.0))
    (x, p, mu), (xf, pf, muf) = MavtrackImmRunner(inputs).run(), FilterPyImmRunner(inputs).run()
    done = np.isfinite(x[:, 0])
    assert done.sum() == 379
    np.testing.assert_allclose(xf[done], x[done], rtol=1e-8, atol=1e-6)
    np.testing.assert_allclose(pf[done], p[done], rtol=1e-8, atol=1e-6)
    np.testing.assert_allclose(muf[done], mu[done], atol=1e-8)
    t = inputs.times_s
    assert mu[(t > 315) & (t < 340), 1].mean() > 0.8  # the right turn, in both
    fig = run_imm_step(inputs, repeats=1)
    assert fig.agreement.ok and fig.max_abs_mu < 1e-8 and fig.per_step_us("filterpy") > 0


def test_the_imm_check_catches_a_different_switching_matrix(scenario2: ScenarioConfig) -> None:
    """The comparison is sensitive: another prior gives other probabilities at once."""
    inputs = scenario_inputs(shortened(scenario2, 60.0))
    ref = MavtrackImmRunner(inputs).run()
    other = FilterPyImmRunner(inputs)
    imm = other.new_estimator()
    assert np.allclose(imm.M, other.params.switching(1.0))
    other.params = type(other.params)(base=other.params.base, sojourn_cv_s=60.0)
    _, _, mu = other.run()
    done = np.isfinite(ref[2][:, 0])
    assert np.max(np.abs(mu[done] - ref[2][done])) > 1e-3
