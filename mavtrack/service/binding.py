"""Which network address each MAVLink source speaks from.

A MAVLink source is named by its (system id, component id), which anyone can write into a
frame. Without signing, the address a source's frames come from is the one thing a stranger
on the same network cannot copy without also taking over the sender's socket: so a source is
bound to the address it was first heard from (or to one configured for it), and frames with
its ids from any other address are refused under their own reason.

A real sender may come back from another port (its router or its process restarted). A
source silent at its bound address for ``rebind_after_s`` (on the receiver's monotonic
clock) may move to the next address it is heard from; a configured address never moves. What
only signing protects against: a stranger who speaks first, or while the real sender is
silent, can take its ids; with a key, no frame of a stranger's is accepted at all.

The table is bounded (``max_entries``, least recently heard dropped first) so that forged ids
cannot grow it; a dropped source is bound again on its next frame.
"""

from __future__ import annotations

from collections import OrderedDict
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, Final

Address = tuple[Any, ...]  # (host, port) or (host, port, flowinfo, scope) from the socket
SourceKey = tuple[int, int]  # (system id, component id)

DEFAULT_REBIND_AFTER_S: Final = 10.0
DEFAULT_MAX_ENTRIES: Final = 1024


@dataclass(frozen=True)
class FixedAddress:
    """A configured address: ``port`` None means any port of ``host``."""

    host: str
    port: int | None = None

    def matches(self, addr: Address) -> bool:
        return str(addr[0]) == self.host and (self.port is None or int(addr[1]) == self.port)


@dataclass
class _Bound:
    addr: Address
    last_heard_s: float


class SourceBinding:
    """Binds each source to one address; :meth:`check` says whether a frame's address is its."""

    def __init__(
        self,
        fixed: Mapping[SourceKey, FixedAddress] | None = None,
        rebind_after_s: float = DEFAULT_REBIND_AFTER_S,
        max_entries: int = DEFAULT_MAX_ENTRIES,
    ) -> None:
        if not rebind_after_s > 0.0:
            raise ValueError(f"rebind_after_s must be > 0, got {rebind_after_s}")
        if max_entries < 1:
            raise ValueError(f"max_entries must be >= 1, got {max_entries}")
        self.fixed: dict[SourceKey, FixedAddress] = dict(fixed or {})
        self.rebind_after_s = rebind_after_s
        self.max_entries = max_entries
        self._bound: OrderedDict[SourceKey, _Bound] = OrderedDict()
        self.rebinds = 0  # a source that moved to a new address after its silence

    def __len__(self) -> int:
        return len(self._bound)

    def address_of(self, key: SourceKey) -> Address | None:
        bound = self._bound.get(key)
        return bound.addr if bound is not None else None

    def check(self, key: SourceKey, addr: Address | None, now_s: float) -> bool:
        """True if ``addr`` is (now) the address of ``key``; binds a source heard first.

        ``addr`` None (a frame from a recording, not a socket) is always accepted.
        """
        if addr is None:
            return True
        fixed = self.fixed.get(key)
        if fixed is not None:
            return fixed.matches(addr)
        bound = self._bound.get(key)
        if bound is not None and bound.addr != addr:
            if now_s - bound.last_heard_s <= self.rebind_after_s:
                return False  # the right ids from another address
            self.rebinds += 1
            bound = None
        if bound is None:
            self._bound[key] = _Bound(addr, now_s)
            if len(self._bound) > self.max_entries:
                self._bound.popitem(last=False)
        else:
            bound.last_heard_s = now_s
            self._bound.move_to_end(key)
        return True


def parse_source(text: str) -> tuple[SourceKey, FixedAddress | None]:
    """``"SYS/COMP"`` or ``"SYS/COMP@HOST"`` or ``"SYS/COMP@HOST:PORT"`` (IPv6 in brackets).

    Raises ValueError naming what is wrong.
    """
    ids, sep, where = text.partition("@")
    parts = ids.split("/")
    if len(parts) != 2 or not all(p.isdigit() and 0 <= int(p) <= 255 for p in parts):
        raise ValueError(
            f"{text!r}: expected SYSTEM/COMPONENT (0-255 each), optionally @HOST[:PORT]"
        )
    key = (int(parts[0]), int(parts[1]))
    if not sep:
        return key, None
    host, port = where, None
    if where.startswith("["):  # [::1]:14550
        host, _, rest = where[1:].partition("]")
        port = _port(text, rest[1:]) if rest.startswith(":") else None
    elif where.count(":") == 1:
        host, _, port_text = where.partition(":")
        port = _port(text, port_text)
    if not host:
        raise ValueError(f"{text!r}: no host after '@'")
    return key, FixedAddress(host, port)


def _port(text: str, port_text: str) -> int:
    if not port_text.isdigit() or not 0 < int(port_text) < 65536:
        raise ValueError(f"{text!r}: the port must be 1-65535")
    return int(port_text)
