"""Pure math of the estimators: numpy only (scipy is not imported), no I/O, no clock.

One interface (:mod:`.estimator`): ``start``, ``predict``, ``update``, and the :class:`Report`
of what was decided, implemented by the paper's filter (:class:`PaperFilter`), the IMM
(:class:`Imm`) and the variable-structure IMM (:class:`Vsimm`); measurement models
(:mod:`.measurement`) apart from them; one Monte Carlo driver (:func:`run`).
"""

from .ekf import Update, predict, update
from .estimator import Estimator, EstimatorState, Report
from .imm import Imm, ImmState
from .imm_params import MODES, ImmParams
from .maneuver import Window, window_thresholds
from .measurement import (
    Measurement,
    RangeBearingElevation,
    RelativePosition,
    range_bearing_elevation,
    relative_position,
)
from .models import (
    measure,
    measurement_jacobian,
    measurement_noise,
    observer_control,
    process_noise,
    relative_position_from_measurement,
    transition_matrix,
    wrap_angle_rad,
)
from .monte_carlo import Run, run
from .paper import FilterState, PaperFilter
from .params import FilterParams
from .vsimm import Vsimm, VsimmState

__all__ = [
    "MODES",
    "Estimator",
    "EstimatorState",
    "FilterParams",
    "FilterState",
    "Imm",
    "ImmParams",
    "ImmState",
    "Measurement",
    "PaperFilter",
    "RangeBearingElevation",
    "RelativePosition",
    "Report",
    "Run",
    "Update",
    "Vsimm",
    "VsimmState",
    "Window",
    "measure",
    "measurement_jacobian",
    "measurement_noise",
    "observer_control",
    "predict",
    "process_noise",
    "range_bearing_elevation",
    "relative_position",
    "relative_position_from_measurement",
    "run",
    "transition_matrix",
    "update",
    "window_thresholds",
    "wrap_angle_rad",
]
