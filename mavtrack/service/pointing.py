"""One vehicle's pointing: its attitude and its gimbals' over the last seconds, and the line
of sight (NED) they give a range at any time within them.

The combination in time: each attitude stream is kept as a short history
(:class:`~mavtrack.attitude_history.AttitudeHistory`), and a range (DISTANCE_SENSOR,
LANDING_TARGET) is turned by the attitude of its own time, interpolated between the samples
around it or held from the nearest within ``inputs.max_attitude_age_s``. A gimbal in the
vehicle frame is turned to north when it is heard, by its ``delta_yaw`` or by ATTITUDE's yaw
at its time. A range pairs with the gimbal ``inputs.gimbal_component_id`` /
``gimbal_device_id`` name, or with the one gimbal that has an attitude at its time (two with
one: the autopilot's own report of its mount, if one of them is; else ``gimbal_ambiguous``,
name one in the config). Gimbals are bounded in number per vehicle
(``inputs.max_gimbals_per_vehicle``; the least recently heard goes).
"""

from __future__ import annotations

from collections import OrderedDict
from typing import Final

from mavtrack.attitude import Quat, Vec3, from_euler, multiply, rotate, yaw_rad
from mavtrack.attitude_history import AttitudeHistory
from mavtrack.config import InputsConfig

from .pointing_inputs import GimbalSample, LandingTarget

BORESIGHT: Final[Vec3] = (1.0, 0.0, 0.0)  # a gimbal's x axis
_SAMPLES: Final = 64  # per stream: 3 s of a 20 Hz ATTITUDE, more than any range's lateness


class Pointing:
    def __init__(
        self, inputs: InputsConfig, restart_jump_s: float, autopilot_component_id: int = 1
    ) -> None:
        self.inputs = inputs
        self.autopilot_component_id = autopilot_component_id
        self.restart_jump_s = restart_jump_s
        self.body = self._history()
        self.gimbals: OrderedDict[tuple[int, int], AttitudeHistory] = OrderedDict()
        self.gimbals_dropped = 0

    def _history(self) -> AttitudeHistory:
        return AttitudeHistory(_SAMPLES, self.inputs.max_attitude_age_s, self.restart_jump_s)

    def add_body(self, time_s: float, q: Quat) -> str | None:
        reason = self.body.add(time_s, q)
        return None if reason is None else f"vehicle_{reason}"

    def add_gimbal(self, time_s: float, sample: GimbalSample) -> str | None:
        q = sample.q
        if sample.vehicle_frame:  # its yaw from the vehicle's heading: turned to north
            heading = sample.delta_yaw_rad
            if heading is None:
                body = self.body.at(time_s)
                if isinstance(body, str):
                    return f"vehicle_{body}"
                heading = yaw_rad(body)
            q = multiply(from_euler(0.0, 0.0, heading), q)
        history = self.gimbals.get(sample.key)
        if history is None:
            if len(self.gimbals) >= self.inputs.max_gimbals_per_vehicle:
                self.gimbals.popitem(last=False)
                self.gimbals_dropped += 1
            history = self.gimbals[sample.key] = self._history()
        self.gimbals.move_to_end(sample.key)
        reason = history.add(time_s, q)
        return None if reason is None else f"gimbal_{reason}"

    def gimbal_at(self, time_s: float) -> tuple[tuple[int, int], Quat] | str:
        """The gimbal a range at ``time_s`` pairs with, and its attitude then (earth frame)."""
        comp, dev = self.inputs.gimbal_component_id, self.inputs.gimbal_device_id
        found: list[tuple[tuple[int, int], Quat]] = []
        reason = "no_gimbal_attitude"
        for key, history in self.gimbals.items():
            if (comp is not None and key[0] != comp) or (dev is not None and key[1] != dev):
                continue
            q = history.at(time_s)
            if isinstance(q, str):
                reason = f"gimbal_{q}"
            else:
                found.append((key, q))
        if len(found) > 1:  # the autopilot's report of its mount (the gimbal manager's) first
            own = [f for f in found if f[0][0] == self.autopilot_component_id]
            if len(own) != 1:
                return "gimbal_ambiguous"
            return own[0]
        return found[0] if found else reason

    def line_of_sight(self, target: LandingTarget, time_s: float) -> tuple[Vec3, float] | str:
        """A LANDING_TARGET's line of sight in NED at ``time_s`` (and the gimbal's pointing
        sigma it adds, 0 when not on the gimbal), or why it has none."""
        if target.frame == "ned":
            return target.line_of_sight, 0.0
        if target.frame == "body":
            q = self.body.at(time_s)
            if isinstance(q, str):
                return f"vehicle_{q}"
            return rotate(q, target.line_of_sight), 0.0
        paired = self.gimbal_at(time_s)
        if isinstance(paired, str):
            return paired
        return rotate(paired[1], target.line_of_sight), self.inputs.gimbal_angle_sigma_rad
