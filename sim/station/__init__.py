"""The simulated guidance station: receives the tracker's estimates, shows, records and scores them.

Two layers, as everywhere on the wire side:

- :class:`Station` (``receiver``) is sans-IO: datagrams (or decoded frames), the receive wall
  time, the sender's address and the station's monotonic time go in; it keeps the tracker's
  MAVTRACK_TRACK_ESTIMATEs and counts everything else. Who the tracker is (``trust``): the
  configured sources (``--tracker``) or the first source heard with a valid estimate, each
  bound to the address of its first valid estimate
  (:class:`mavtrack.service.binding.SourceBinding`). Only a valid estimate chooses the tracker
  or binds an address; only a frame of the tracker's from its address may be answered. Every
  decision is a named counter: a frame is a recorded estimate, a duplicate (same target and
  ``time_usec`` as one already kept: the first is kept), an invalid estimate (by reason), a
  refused one (not the tracker's, from another address, a target over the bound), or another
  message (counted by type and by source). Out-of-order estimates are kept and counted; a
  jump of more than ``gap_s`` of UAV time between consecutive estimates of a target is
  recorded as a :class:`Gap` (a tracker restart, a lost link) and the station carries on.
  Every table input can grow is bounded (``tables``: targets, sources, gaps), and so is the
  JSON line. An estimate as kept, its validation and its live line are in ``estimate``.
- :func:`run_station` (``process``) is the process (``mavtrack station``): a ``udpin`` link and
  its tasks (``session``: receive, a 1 Hz HEARTBEAT back to the tracker once a valid
  estimate of its came, never to a stranger, an idle watch that starts with the station and
  that only the tracker's frames reset), a CSV of every estimate and a tlog of every received
  packet, and on exit (``outcome``) the same convergence table as ``mavtrack scenario`` when
  the truth is given. :func:`main` wraps it with signal handling for the command line.

Scoring (:func:`score`, ``scoring``) puts each estimate back into the scenario's ENU frame
(tied to ``scenario.origin``): the position through ECEF, the velocity rotated from the target's
local ENU at the estimate's lat/lon into the origin's, and the relative position against the
truth's observer, then scores these plain arrays (one run) with the same
:func:`mavtrack.evaluation.evaluate` the Monte Carlo runs use. :func:`score_targets` scores a
named target or every target with estimates on truth times (the one with the most is the main
report); a target that cannot be scored carries its error and never fails the station.
"""

from .csv_out import CSV_COLUMNS, EstimateCsvWriter, csv_row
from .estimate import StationEstimate, format_estimate
from .process import main, run_station
from .receiver import (
    DEFAULT_GAP_S,
    STATION_COMPONENT_ID,
    STATION_SYSTEM_ID,
    Decision,
    Received,
    Station,
)
from .scoring import TargetScore, score, score_targets
from .tables import MAX_GAPS_PER_TARGET, MAX_SOURCES, MAX_TARGETS, Gap, TargetState, format_gap

__all__ = [
    "CSV_COLUMNS",
    "DEFAULT_GAP_S",
    "MAX_GAPS_PER_TARGET",
    "MAX_SOURCES",
    "MAX_TARGETS",
    "STATION_COMPONENT_ID",
    "STATION_SYSTEM_ID",
    "Decision",
    "EstimateCsvWriter",
    "Gap",
    "Received",
    "Station",
    "StationEstimate",
    "TargetScore",
    "TargetState",
    "csv_row",
    "format_estimate",
    "format_gap",
    "main",
    "run_station",
    "score",
    "score_targets",
]
