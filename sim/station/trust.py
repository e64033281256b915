"""Who the tracker is, and whether a frame is the tracker's: the station's trust.

The tracker is the configured sources (``--tracker SYS/COMP[@HOST[:PORT]]``) or, without any,
the first source to send a valid MAVTRACK_TRACK_ESTIMATE. Each of its sources speaks from one
address: the configured one, or the one its first valid estimate came from, held by a
:class:`mavtrack.service.binding.SourceBinding` (which lets a source silent for
``rebind_after_s`` move to a new address, again only with a valid estimate).

A frame is the tracker's when its source is a tracker's and it comes from that source's
address; only such a frame may have the station answer its sender or keep it from its idle
exit. Nothing else chooses the tracker or binds an address: until a valid estimate has, no
frame is the tracker's (a stranger's HEARTBEAT, even with the tracker's ids, is only counted),
except from a configured address, which is trusted from the start.

What only signing protects against: a stranger who sends a valid estimate before the tracker
does (without ``--tracker``: with any ids; with ``--tracker SYS/COMP``: with those) is taken
for it; with a key, no frame of a stranger's decodes.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any, Final

from mavtrack.service.binding import (
    ADDRESS_MISMATCH,
    DEFAULT_REBIND_AFTER_S,
    Address,
    FixedAddress,
    SourceBinding,
    SourceKey,
)

NOT_TRACKER: Final = "not_tracker"


class TrackerTrust:
    """The tracker's sources and their addresses; says whose frames are the tracker's."""

    def __init__(
        self,
        trackers: Mapping[SourceKey, FixedAddress | None] | None = None,
        rebind_after_s: float = DEFAULT_REBIND_AFTER_S,
    ) -> None:
        trackers = dict(trackers or {})
        self.sources: set[SourceKey] = set(trackers)  # empty: the first valid estimate's
        self.configured: Final = bool(trackers)
        fixed = {key: addr for key, addr in trackers.items() if addr is not None}
        self.binding = SourceBinding(fixed, rebind_after_s=rebind_after_s)

    def estimate_refusal(
        self, key: SourceKey, addr: Address | None, now_s: float, *, valid: bool
    ) -> str | None:
        """Why an estimate of ``key`` from ``addr`` is refused, or None.

        A ``valid`` one may choose the tracker (the first, without configured sources) and
        bind its source's address, or be refused ``not_tracker``, ``source_address_mismatch``
        or ``source_table_full`` (the binding's own reasons). An invalid one chooses and binds
        nothing: it is refused when its source is not a tracker's or its address is not the
        one bound; from a source with no address yet, it is not refused (it is invalid).
        ``addr`` None (a recording) is never refused for its address.
        """
        if self.sources and key not in self.sources:
            return NOT_TRACKER
        if valid:
            refusal = self.binding.check(key, addr, now_s)
            if refusal is None and not self.sources:
                self.sources.add(key)  # the first source heard with a valid estimate
            return refusal
        if addr is None or self._is_address_of(key, addr) is not False:
            return None
        return ADDRESS_MISMATCH

    def heard(self, key: SourceKey, addr: Address | None, now_s: float) -> bool:
        """Whether a frame of ``key`` from ``addr`` is the tracker's: from a tracker source at
        its address (whose binding it then keeps alive). Never chooses, never binds."""
        if key not in self.sources:
            return False
        if addr is None:
            return True
        if not self._is_address_of(key, addr):
            return False
        self.binding.check(key, addr, now_s)  # None: the address is the source's
        return True

    def _is_address_of(self, key: SourceKey, addr: Address) -> bool | None:
        """Whether ``addr`` is ``key``'s address (configured or bound); None: it has none."""
        fixed = self.binding.fixed.get(key)
        if fixed is not None:
            return fixed.matches(addr)
        bound = self.binding.address_of(key)
        return None if bound is None else bound == addr

    def as_dict(self) -> dict[str, Any]:
        return {
            "sources": [f"{s}/{c}" for s, c in sorted(self.sources)],
            "chosen": "configured" if self.configured else "first_heard",
            "rebinds": self.binding.rebinds,
        }
