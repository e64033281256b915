"""The same truth through the project's message and through each standard form `mavtrack sim
--sensor-messages` sends: every form makes one track of the target, the same to within the
messages' resolution where the form carries the reading whole (LANDING_TARGET's position,
a gimbal with its rangefinder), and as good where the form changes its accuracy (the camera's
isotropic h_acc, ADS-B's configured one, a gimbal camera's added pointing error)."""

from __future__ import annotations

import numpy as np
import pytest

from mavtrack.config import InputsConfig, ScenarioConfig, TrackerConfig, load_scenario
from mavtrack.frames import LocalFrame
from mavtrack.mavlink import Codec
from mavtrack.service.pipeline import TrackerPipeline
from mavtrack.sim.uav_plan import plan
from tests.conftest import CONFIG_DIR

# scenario 1's straight leg, 2 to 35 km away: the camera and the gimbal camera
FAR = load_scenario(
    CONFIG_DIR / "scenario1.toml", ["run.duration_s=200", "target.maneuver.start_s=190"]
)
# 300 m away: within DISTANCE_SENSOR's uint16 cm, and ADS-B's accuracy about the reading's
NEAR = load_scenario(
    CONFIG_DIR / "scenario1.toml",
    [
        "run.duration_s=60",
        "target.initial_range_m=300",
        "target.speed_mps=2",
        "observer.speed_mps=1",
        "target.maneuver.start_s=50",
    ],
)
STRAIGHT = {"far": slice(130, 186), "near": slice(30, 49)}  # the leg before the turn
INPUTS: dict[str, dict[str, object]] = {
    "gimbal_distance_sensor": {"gimbal_rangefinder_id": 0},
    "gimbal_landing_target": {"landing_target_camera": "gimbal"},
    # ADS-B states no accuracy: the tracker is told the reading's larger sigma (10 m range)
    "adsb": {"adsb_horizontal_sigma_m": 10.0, "adsb_geometric_altitude_sigma_m": 10.0},
}


def track(cfg: ScenarioConfig, form: str) -> tuple[np.ndarray, np.ndarray, dict]:  # type: ignore[type-arg]
    """Per reading time: the estimate's position (scenario ENU, NaN if none) and velocity
    error (m/s); and the source's counters."""
    p = plan(cfg, 4, sensor_messages=form)
    inputs = InputsConfig(**INPUTS.get(form, {}))  # type: ignore[arg-type]
    pipeline = TrackerPipeline(TrackerConfig(inputs=inputs))
    sender, receiver = Codec(1, 1), Codec(0, 0)
    o = cfg.origin
    frame = LocalFrame(o.latitude_deg, o.longitude_deg, o.altitude_m)
    times = p.truth.times_s
    pos = np.full((len(times), 3), np.nan)
    vel = np.full(len(times), np.nan)
    for t, m in p.events:
        (f,) = receiver.decode(sender.encode(m)).frames
        decision = pipeline.handle(f, now_s=t)  # the receiver's clock: as the link delivers
        for e in decision.estimates:
            if e.age_s:
                continue
            k = int(np.argmin(np.abs(times - e.time_usec * 1e-6)))
            assert abs(times[k] - e.time_usec * 1e-6) < 1e-6  # on a reading's own time
            pos[k] = frame.to_enu(e.lat_deg, e.lon_deg, e.alt_m)
            vel[k] = np.linalg.norm(e.output.x[:3] - p.truth.target_vel_enu_mps[k])
    return pos, vel, pipeline.counters()["sources"]["1/1"]


def errors(cfg: ScenarioConfig, pos: np.ndarray) -> np.ndarray:  # type: ignore[type-arg]
    truth = plan(cfg, 4).truth.target_enu_m
    return np.linalg.norm(pos - truth, axis=1)


@pytest.fixture(scope="module")
def own() -> dict[str, tuple[np.ndarray, np.ndarray, dict]]:  # type: ignore[type-arg]
    return {"far": track(FAR, "mavtrack"), "near": track(NEAR, "mavtrack")}


@pytest.mark.parametrize(
    "where, form",
    [
        ("far", "camera_tracking_geo"),
        ("far", "landing_target"),
        ("far", "gimbal_landing_target"),
        ("near", "adsb"),
        ("near", "gimbal_distance_sensor"),
        ("near", "landing_target"),
    ],
)
def test_each_form_tracks_the_target_as_the_project_message_does(own, where, form) -> None:
    cfg = FAR if where == "far" else NEAR
    pos_own, vel_own, src_own = own[where]
    pos, vel, src = track(cfg, form)
    n = len(pos)
    assert not np.isnan(pos_own).any() and not np.isnan(pos).any()  # every reading an estimate
    assert set(src_own["rejected"]) <= {"outlier"} and set(src["rejected"]) <= {"outlier"}
    assert sum(src["rejected"].values()) <= 1 and src["fused"] >= 3 * n - 1
    # each message of the form counted as fused under its own name
    sent = {str(m.get_type()) for _, m in plan(cfg, 4, sensor_messages=form).events}
    assert set(src["fused_by"]) == sent - {"GPS_RAW_INT"}  # ignored: not the ownship's source
    late = STRAIGHT[where]
    err_own, err = errors(cfg, pos_own)[late], errors(cfg, pos)[late]
    rms_own, rms = (float(np.sqrt(np.mean(e**2))) for e in (err_own, err))
    if form in ("landing_target", "gimbal_distance_sensor"):
        # the reading whole: the same track, to the messages' resolution (a float32 position
        # is 2 mm at 35 km, DISTANCE_SENSOR 1 cm); measured: at most 3.7 mm (far), 2.8 mm
        # (rangefinder) and 0.24 mm (near) apart; RMS 72.60 beside 72.61 m, 2.72 beside 2.72
        gap = np.linalg.norm(pos - pos_own, axis=1)
        assert gap.max() < (0.02 if where == "far" else 0.01), gap.max()
    else:
        # the accuracy changed by the form: as good, measured 72.66 (camera) and 70.99 m
        # (gimbal camera) beside 72.61 m, 2.81 m (ADS-B) beside 2.72 m
        assert abs(rms - rms_own) < 0.25 * rms_own, (rms, rms_own)
    assert np.sqrt(np.mean(vel[late] ** 2)) < 2.0 * max(0.3, np.sqrt(np.mean(vel_own[late] ** 2)))
