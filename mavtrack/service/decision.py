"""What the pipeline decided about one frame: returned by ``TrackerPipeline.handle``."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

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

    Nothing to send is the empty tuple: such a decision is immutable, so the pipeline hands out
    one shared decision for each outcome that sends nothing and causes no event (an ignored
    HEARTBEAT, a duplicate, an ownship fix that ages no track) instead of building one per
    frame. A caller must not change the sequences it is given.
    """

    messages: Sequence[Message] = ()  # to send, in order
    estimates: Sequence[Estimate] = ()  # what the messages were built from
    rejection: str | None = None
    ignored: str | None = None
    fused: bool = False  # its sender is one a link may answer
    events: tuple[Event, ...] = ()  # e.g. track_started, vehicle_evicted, estimate_not_built
