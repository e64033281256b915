"""Every estimator's Monte Carlo figure: the IMM's batch gives FilterPy's IMMEstimator's
estimates run by run, the VSIMM is timed beside the same loop. Correctness only, no time."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("filterpy")

from mavtrack.bench.filterstep import scenario_inputs
from mavtrack.bench.immstep import MavtrackVsimmRunner, run_imm_step
from mavtrack.bench.montecarlo import IMM_PEER, VSIMM_PEER, run_monte_carlo_estimators
from mavtrack.config import ScenarioConfig
from mavtrack.filter import Vsimm


def shortened(cfg: ScenarioConfig, duration_s: float) -> ScenarioConfig:
    return cfg.model_copy(update={"run": cfg.run.model_copy(update={"duration_s": duration_s})})


def test_imm_and_vsimm_batches_beside_filterpys_imm(scenario2: ScenarioConfig) -> None:
    cfg = shortened(scenario2, 60.0)
    imm, vsimm = run_monte_carlo_estimators(cfg, runs=3, repeats=1, peer_runs=2)
    assert (imm.name, imm.peer, vsimm.name, vsimm.peer) == ("imm", IMM_PEER, "vsimm", VSIMM_PEER)
    assert imm.agreement is not None and imm.agreement.ok and imm.agreement.steps == 2 * 59
    assert vsimm.agreement is None  # another estimator: timed, not compared
    assert imm.peer_runs == vsimm.peer_runs == 2 and imm.runs == 3 and imm.steps == 61
    assert imm.scaled_peer_s() == pytest.approx(imm.peer_timing.median_s * 3 / 2)


def test_the_vsimm_step_switches_at_the_turn(scenario2: ScenarioConfig) -> None:
    """The timed VSIMM run goes through the structure change, so its time includes the group."""
    inputs = scenario_inputs(shortened(scenario2, 380.0))
    vsimm = Vsimm(scenario2.filter.imm_params())
    assert MavtrackVsimmRunner(inputs, vsimm).switches() >= 1
    fig = run_imm_step(inputs, repeats=1, vsimm=vsimm)
    assert fig.vsimm_switches is not None and fig.vsimm_switches >= 1
    assert np.isfinite(fig.per_step_us("mavtrack_vsimm"))
