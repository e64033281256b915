"""The wire: mavtrack's MAVLink dialect, a sans-IO codec and framer, tlogs, connection strings.

``mavtrack.xml`` is the source of truth; ``generated/`` is produced from it by
``python -m mavtrack.mavlink.generate`` and never edited. Only this package imports pymavlink.
"""

from mavtrack.mavlink.codec import (
    MAVLINK2_MAGIC,
    Codec,
    DecodeResult,
    Frame,
    Message,
    RejectCounts,
)
from mavtrack.mavlink.covariance import (
    covariance_from_upper_triangle,
    covariance_to_upper_triangle,
)
from mavtrack.mavlink.endpoints import (
    Endpoint,
    SerialEndpoint,
    TcpEndpoint,
    UdpEndpoint,
    parse_endpoint,
)
from mavtrack.mavlink.generated import mavtrack as dialect
from mavtrack.mavlink.messages import (
    TARGET_MEASUREMENT,
    TARGET_MEASUREMENT_ID,
    TRACK_ESTIMATE,
    TRACK_ESTIMATE_ID,
    MeasurementFlags,
    target_measurement,
    track_estimate,
)
from mavtrack.mavlink.tlog import TlogDefect, TlogReader, TlogRecord, TlogWriter
from mavtrack.track_status import TrackStatus

__all__ = [
    "MAVLINK2_MAGIC",
    "TARGET_MEASUREMENT",
    "TARGET_MEASUREMENT_ID",
    "TRACK_ESTIMATE",
    "TRACK_ESTIMATE_ID",
    "Codec",
    "DecodeResult",
    "Endpoint",
    "Frame",
    "MeasurementFlags",
    "Message",
    "RejectCounts",
    "SerialEndpoint",
    "TcpEndpoint",
    "TlogDefect",
    "TlogReader",
    "TlogRecord",
    "TlogWriter",
    "TrackStatus",
    "UdpEndpoint",
    "covariance_from_upper_triangle",
    "covariance_to_upper_triangle",
    "dialect",
    "parse_endpoint",
    "target_measurement",
    "track_estimate",
]
