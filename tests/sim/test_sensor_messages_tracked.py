"""The same truth through the project's message and through a geolocating camera's
CAMERA_TRACKING_GEO_STATUS: both make one track of the target, the same to within the
messages' resolution (the camera's stated accuracy is isotropic, the larger axis of the
reading's own)."""

from __future__ import annotations

import numpy as np

from mavtrack.config import TrackerConfig, load_scenario
from mavtrack.frames import LocalFrame
from mavtrack.mavlink import Codec
from mavtrack.service.pipeline import TrackerPipeline
from sim.uav_plan import plan
from tests.conftest import CONFIG_DIR

CFG = load_scenario(
    CONFIG_DIR / "scenario1.toml", ["run.duration_s=200", "target.maneuver.start_s=190"]
)


def track(sensor_messages: str) -> tuple[np.ndarray, np.ndarray, np.ndarray, dict]:  # type: ignore[type-arg]
    """Per measurement time: the position error (m), the velocity error (m/s), the h_acc of
    the camera (or NaN), and the source's counters."""
    p = plan(CFG, 4, sensor_messages=sensor_messages)
    pipeline = TrackerPipeline(TrackerConfig())
    sender, receiver = Codec(1, 1), Codec(0, 0)
    o = CFG.origin
    frame = LocalFrame(o.latitude_deg, o.longitude_deg, o.altitude_m)
    pos, vel, acc = [], [], []
    times = p.truth.times_s.tolist()
    for t, m in p.events:
        (f,) = receiver.decode(sender.encode(m)).frames
        decision = pipeline.handle(f, now_s=t)  # the receiver's clock: as the link delivers
        for e in decision.estimates:
            if e.age_s:
                continue
            k = (
                times.index(round(e.time_usec * 1e-6, 6))
                if round(e.time_usec * 1e-6, 6) in times
                else None
            )
            if k is None:
                k = int(np.argmin(np.abs(np.asarray(times) - e.time_usec * 1e-6)))
            enu = frame.to_enu(e.lat_deg, e.lon_deg, e.alt_m)
            pos.append(np.linalg.norm(enu - p.truth.target_enu_m[k]))
            vel.append(np.linalg.norm(e.output.x[:3] - p.truth.target_vel_enu_mps[k]))
            acc.append(getattr(m, "h_acc", np.nan))
    src = pipeline.counters()["sources"]["1/1"]
    return np.array(pos), np.array(vel), np.array(acc), src


def test_the_camera_path_tracks_the_same_target_within_its_accuracy() -> None:
    pos_own, vel_own, _, src_own = track("mavtrack")
    pos_cam, vel_cam, h_acc, src_cam = track("camera_tracking_geo")
    assert len(pos_own) == 201 and len(pos_cam) >= 195  # every reading an estimate
    assert set(src_own["rejected"]) <= {"outlier"}
    assert set(src_cam["rejected"]) <= {"outlier", "ownship_before_history"}
    assert src_cam["fused"] >= 195 * 6  # the fixes and the camera's readings
    late = slice(130, 186)  # the straight leg before the turn at 190 s
    # each within what its messages say of the target
    assert np.sqrt(np.mean(pos_cam[late] ** 2)) < np.mean(h_acc[late])
    # the same track: the error is across the line of sight, where both carry the bearing
    # (measured: 72.6 and 72.7 m, 0.57 and 0.55 m/s); the camera's isotropic accuracy drops the
    # 10 m range, which along the line of sight the filter hardly needs at 35 km
    rms_own, rms_cam = (float(np.sqrt(np.mean(e[late] ** 2))) for e in (pos_own, pos_cam))
    assert abs(rms_cam - rms_own) < 0.25 * rms_own
    assert np.sqrt(np.mean(vel_own[late] ** 2)) < 2.0 and np.sqrt(np.mean(vel_cam[late] ** 2)) < 2.0
