"""What the pipeline decided about one frame: returned by ``TrackerPipeline.handle``."""

from __future__ import annotations

from dataclasses import dataclass, field

from mavtrack.mavlink import Message

from .counters import Event
from .estimates import Estimate


@dataclass(frozen=True, slots=True)
class FrameDecision:
    """One frame's outcome, as counted for its source: exactly one of ``fused``,
    ``rejection`` (the reason, under ``rejected``) or ``ignored`` (the kind, under
    ``ignored``); with what to send and the events the frame caused, for the caller's log.

    A rejected frame may still have estimates to send: an ``"outlier"`` measurement predicts
    its track without being fused; an ``"internal_error"`` has an ``internal_error`` event.
    """

    messages: list[Message] = field(default_factory=list)  # to send, in order
    estimates: list[Estimate] = field(default_factory=list)  # what the messages were built from
    rejection: str | None = None
    ignored: str | None = None
    fused: bool = False  # its sender is one a link may answer
    events: tuple[Event, ...] = ()  # e.g. track_started, vehicle_evicted, estimate_not_built
