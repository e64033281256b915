"""Plain parameters of the paper's filter (no pydantic here: config.py converts to this)."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

import numpy as np

from . import chi_square
from .maneuver import window_thresholds
from .models import MEAS_DIM, Array

Initiation = Literal["two_point", "single_point"]


@dataclass(frozen=True)
class FilterParams:
    """Everything the paper leaves open, with the project's documented defaults.

    sigma_w_mps2: white-acceleration plant noise, 1 sigma (26)-(30). Not given by the paper;
        0.1 m/s^2 is a nearly-constant-velocity target (the 3 deg/s turn at 400 m/s is 21 m/s^2).
    window, confidence: the maneuver detector's sliding window and its chi-square confidence.
    fudge_factor: Q is multiplied by this while a maneuver is declared (paper: 10).
    gate_confidence: a single NIS above chi2.ppf(gate_confidence, 3) is an outlier, not fused,
        except while a maneuver is declared (then large innovations are what is expected).
    initiation: "two_point" differences the first two measurements (Bar-Shalom's two-point
        initiation); "single_point" starts at rest with ``init_speed_sigma_mps`` per axis.
    init_speed_sigma_mps: velocity prior for "single_point" (1 sigma per axis).
    """

    sigma_w_mps2: float = 0.1
    window: int = 5
    confidence: float = 0.99
    fudge_factor: float = 10.0
    gate_confidence: float = 0.9999
    initiation: Initiation = "two_point"
    init_speed_sigma_mps: float = 300.0
    thresholds: Array = field(init=False, repr=False, compare=False)
    gate_nis: float = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        if self.sigma_w_mps2 < 0 or not np.isfinite(self.sigma_w_mps2):
            raise ValueError(f"sigma_w_mps2 must be finite and >= 0, got {self.sigma_w_mps2}")
        if self.fudge_factor < 1:
            raise ValueError(f"fudge_factor must be >= 1, got {self.fudge_factor}")
        if not 0.0 < self.gate_confidence < 1.0:
            raise ValueError(f"gate_confidence must be in (0, 1), got {self.gate_confidence}")
        if self.init_speed_sigma_mps <= 0:
            raise ValueError(f"init_speed_sigma_mps must be > 0, got {self.init_speed_sigma_mps}")
        object.__setattr__(self, "thresholds", window_thresholds(self.window, self.confidence))
        object.__setattr__(self, "gate_nis", chi_square.ppf(self.gate_confidence, MEAS_DIM))
