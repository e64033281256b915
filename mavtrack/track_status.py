"""A track's status, one definition for the tracker and the wire (MAVTRACK_TRACK_STATUS).

The dialect XML is the wire's source of truth; tests/mavlink/test_messages.py checks that these
names and values are its enum's, entry for entry.
"""

from __future__ import annotations

import enum


class TrackStatus(enum.IntEnum):
    INITIATING = 0  # waiting for the second measurement of a two-point start
    TRACKING = 1
    COASTING = 2  # not measured for coast_after_s: the estimate is predicted
    LOST = 3  # not measured for lost_after_s: the last report before the track is deleted
