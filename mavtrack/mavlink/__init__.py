"""The wire: mavtrack's MAVLink dialect, a sans-IO codec and framer, tlogs, connection strings.

``mavtrack.xml`` is the source of truth; ``generated/`` is produced from it by
``python -m mavtrack.mavlink.generate`` and never edited. Only this package imports pymavlink.

Every name below is imported on first use (PEP 562), so that importing one module of the
package (``mavtrack.mavlink.endpoints``, or ``generated.mavtrack`` alone, as the bench's bare
pymavlink process does) loads only that module: numpy comes with the covariance helpers only.
"""

import importlib  # modules only: tests/mavlink/test_public_api.py takes any other public
import typing  # name here for an export

if typing.TYPE_CHECKING:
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

# each exported name and the module it comes from (the same as the imports above)
_FROM: dict[str, str] = {
    **dict.fromkeys(
        ["MAVLINK2_MAGIC", "Codec", "DecodeResult", "Frame", "Message", "RejectCounts"],
        "mavtrack.mavlink.codec",
    ),
    **dict.fromkeys(
        ["covariance_from_upper_triangle", "covariance_to_upper_triangle"],
        "mavtrack.mavlink.covariance",
    ),
    **dict.fromkeys(
        ["Endpoint", "SerialEndpoint", "TcpEndpoint", "UdpEndpoint", "parse_endpoint"],
        "mavtrack.mavlink.endpoints",
    ),
    **dict.fromkeys(
        [
            "TARGET_MEASUREMENT",
            "TARGET_MEASUREMENT_ID",
            "TRACK_ESTIMATE",
            "TRACK_ESTIMATE_ID",
            "MeasurementFlags",
            "target_measurement",
            "track_estimate",
        ],
        "mavtrack.mavlink.messages",
    ),
    **dict.fromkeys(
        ["TlogDefect", "TlogReader", "TlogRecord", "TlogWriter"], "mavtrack.mavlink.tlog"
    ),
    "TrackStatus": "mavtrack.track_status",
}


if not typing.TYPE_CHECKING:  # mypy sees the imports above: a misspelt name stays an error

    def __getattr__(name: str) -> object:
        """An exported name, imported from its module the first time it is asked for."""
        if name == "dialect":
            value: object = importlib.import_module("mavtrack.mavlink.generated.mavtrack")
        elif name in _FROM:
            value = getattr(importlib.import_module(_FROM[name]), name)
        else:
            raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
        globals()[name] = value
        return value

    def __dir__() -> list[str]:
        return sorted({*globals(), *__all__})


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
