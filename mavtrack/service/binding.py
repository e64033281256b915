"""Which network address each MAVLink source speaks from.

A MAVLink source is named by its (system id, component id), which anyone can write into a
frame. The address a source's frames come from is harder to copy: a stranger on another port
or host must also spoof UDP source addresses. So a source is bound to the address it was first
heard from (or to one configured for it), and frames with its ids from any other address are
refused under their own reason. With ``per_system`` each system is also bound to a host (every
component of a vehicle speaks from the vehicle's computer or its link's router, on ports of
their own), so that a stranger on another host cannot feed a vehicle's tracks as a component
of its own.

A real sender may come back from another port (its router or its process restarted). A
source silent at its bound address for ``rebind_after_s`` (on the receiver's monotonic
clock) may move to the next address it is heard from; a configured address never moves. What
only signing protects against: a stranger who speaks first, or while the real sender is
silent, or who spoofs its source address, can take its ids; with a key, no frame of a
stranger's is accepted at all.

The table is bounded (``max_entries``). When it is full, a source silent for
``rebind_after_s`` makes room for a new one; if none is, the new source is refused
(``source_table_full``) rather than letting a flood of forged ids push out the real ones.
"""

from __future__ import annotations

import ipaddress
from collections import OrderedDict
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, Final

Address = tuple[Any, ...]  # (host, port) or (host, port, flowinfo, scope) from the socket
SourceKey = tuple[int, int]  # (system id, component id)

DEFAULT_REBIND_AFTER_S: Final = 10.0
DEFAULT_MAX_ENTRIES: Final = 1024
ADDRESS_MISMATCH: Final = "source_address_mismatch"
TABLE_FULL: Final = "source_table_full"


def normalized_host(host: str) -> str:
    """An IP address in one spelling (an IPv4-mapped IPv6 address as its IPv4 address).

    Raises ValueError for anything that is not an IP address (a name would need a resolver,
    and could resolve to something else later).
    """
    ip = ipaddress.ip_address(host.split("%", 1)[0])
    if isinstance(ip, ipaddress.IPv6Address) and ip.ipv4_mapped is not None:
        ip = ip.ipv4_mapped
    return str(ip)


@dataclass(frozen=True)
class FixedAddress:
    """A configured address: ``port`` None means any port of ``host`` (an IP address)."""

    host: str
    port: int | None = None

    def matches(self, addr: Address) -> bool:
        try:
            host = normalized_host(str(addr[0]))
        except ValueError:
            return False
        return host == self.host and (self.port is None or int(addr[1]) == self.port)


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
        *,
        per_system: bool = False,
    ) -> None:
        if not rebind_after_s > 0.0:
            raise ValueError(f"rebind_after_s must be > 0, got {rebind_after_s}")
        if max_entries < 1:
            raise ValueError(f"max_entries must be >= 1, got {max_entries}")
        self.fixed: dict[SourceKey, FixedAddress] = dict(fixed or {})
        self.rebind_after_s = rebind_after_s
        self.max_entries = max_entries
        self.per_system = per_system
        self._bound: OrderedDict[SourceKey, _Bound] = OrderedDict()  # least recently heard first
        self._hosts: OrderedDict[int, _Bound] = OrderedDict()  # per_system: each system's host
        self.rebinds = 0  # a source that moved to a new address after its silence

    def __len__(self) -> int:
        return len(self._bound)

    def address_of(self, key: SourceKey) -> Address | None:
        bound = self._bound.get(key)
        return bound.addr if bound is not None else None

    def check(self, key: SourceKey, addr: Address | None, now_s: float) -> str | None:
        """None if ``addr`` is (now) the address of ``key`` (binding a source heard first),
        else why not: ``source_address_mismatch`` or ``source_table_full``.

        With ``per_system`` the source's host must also be its system's (the host first heard
        for it, or the host of a configured address of one of its components): a vehicle's
        components may speak from ports of their own, not from another host.
        ``addr`` None (a frame from a recording, not a socket) is always accepted.
        """
        if addr is None:
            return None
        fixed = self.fixed.get(key)
        if fixed is not None and not fixed.matches(addr):
            return ADDRESS_MISMATCH
        if self.per_system:
            host = (addr[0],)  # as the socket spells it: one peer, one spelling (no parsing)
            if fixed is not None:  # a configured address speaks for its system's host
                self._hosts.pop(key[0], None)
            why = self._bind(self._hosts, key[0], host, now_s)
            if why is not None:
                return why
        if fixed is not None:
            return None
        return self._bind(self._bound, key, addr, now_s)

    def _bind(
        self, table: OrderedDict[Any, _Bound], key: Any, addr: Address, now_s: float
    ) -> str | None:
        """Bind ``key`` to ``addr`` in ``table`` (least recently heard first), or say why not."""
        bound = table.get(key)
        if bound is not None:
            if bound.addr == addr:
                bound.last_heard_s = now_s
                table.move_to_end(key)
                return None
            if now_s - bound.last_heard_s <= self.rebind_after_s:
                return ADDRESS_MISMATCH  # the right ids from another address
            self.rebinds += 1
            del table[key]
        elif len(table) >= self.max_entries:
            stalest_key, stalest = next(iter(table.items()))
            if now_s - stalest.last_heard_s <= self.rebind_after_s:
                return TABLE_FULL  # every bound source is alive: the newcomer waits
            del table[stalest_key]
        table[key] = _Bound(addr, now_s)
        return None


def parse_source(text: str) -> tuple[SourceKey, FixedAddress | None]:
    """``"SYS/COMP"`` or ``"SYS/COMP@HOST"`` or ``"SYS/COMP@HOST:PORT"`` (HOST an IP address,
    IPv6 in brackets). Raises ValueError naming what is wrong.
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
        host, closed, rest = where[1:].partition("]")
        if not closed or (rest and not rest.startswith(":")):
            raise ValueError(f"{text!r}: expected @[IPV6] or @[IPV6]:PORT")
        port = _port(text, rest[1:]) if rest else None
    elif where.count(":") == 1:
        host, _, port_text = where.partition(":")
        port = _port(text, port_text)
    try:
        return key, FixedAddress(normalized_host(host), port)
    except ValueError:
        raise ValueError(f"{text!r}: {host!r} is not an IP address") from None


def _port(text: str, port_text: str) -> int:
    if not port_text.isdigit() or not 0 < int(port_text) < 65536:
        raise ValueError(f"{text!r}: the port must be 1-65535")
    return int(port_text)
