"""Every link a MAVLink user has, behind one interface: :func:`open_link` takes any connection
string of :mod:`mavtrack.mavlink.endpoints` (udpin, udpout, udp, udpbcast, tcp, tcpin, a serial
device) and returns the link for it; :class:`Link` is what the service, the UAV and the station
may use of it. UDP links are :class:`mavtrack.service.udp.UdpLink`; the byte streams are in
:mod:`mavtrack.service.stream_links`.
"""

from __future__ import annotations

import asyncio
import errno
import socket
from typing import Any, Protocol

from mavtrack.errors import OptionError
from mavtrack.mavlink.endpoints import (
    Endpoint,
    SerialEndpoint,
    TcpEndpoint,
    UdpEndpoint,
    parse_endpoint,
)

from .stream_links import SerialLink, TcpClientLink, TcpServerLink, os_error_reason
from .udp import Address, LinkCounters, UdpLink

__all__ = ["Link", "describe_bound", "describe_open", "open_link", "open_option_link"]


class Link(Protocol):
    """What a process does with a link: send frames, receive packets (a datagram, or one
    frame cut from a stream) with their sender, name a peer to answer, count, close."""

    @property
    def counters(self) -> LinkCounters: ...

    @property
    def local_address(self) -> Address: ...

    @property
    def peer(self) -> Address | None: ...

    def send(self, data: bytes) -> bool: ...

    async def recv(self) -> tuple[bytes, Address]: ...

    def pending(self) -> int: ...

    def take_waiting(self, limit: int) -> int: ...

    def answer(self, addr: Address) -> bool: ...

    def refresh_kernel_drops(self) -> int | None: ...

    def close(self) -> None: ...

    async def aclose(self) -> None: ...

    async def __aenter__(self) -> Any: ...

    async def __aexit__(self, *exc: object) -> None: ...


async def open_link(endpoint: str | Endpoint, queue_size: int = 4096, **options: Any) -> Link:
    """The link for ``endpoint`` (a ValueError for a bad string, an OSError for a port in use
    or a missing serial device). ``options`` go to the stream links (reconnect bounds, ...)."""
    ep = parse_endpoint(endpoint) if isinstance(endpoint, str) else endpoint
    if isinstance(ep, UdpEndpoint):
        return await UdpLink.open(ep, queue_size=queue_size)
    if isinstance(ep, TcpEndpoint):
        cls = TcpServerLink if ep.is_listener else TcpClientLink
        return await cls.open(ep, queue_size, **options)
    assert isinstance(ep, SerialEndpoint)
    return await SerialLink.open(ep, queue_size, **options)


async def open_option_link(
    option: str,
    endpoint: str,
    *,
    sends_first: bool = False,
    queue_size: int = 4096,
    **options: Any,
) -> Link:
    """:func:`open_link` for a command's option (``--in``, ``--out``, ``--to``): what keeps the
    link from working is an :class:`OptionError` naming the option and the value, found now:

    - ``sends_first``: the command must send before it hears anything on this link (the UAV,
      the tracker's output), so a ``udpin`` (or ``udp:``) there would never send: it answers
      only a peer that sent to it first. ``tcpin`` is fine: the connection names the peer.
    - a host that does not resolve (``udpout``, ``udpbcast``, a listener's address; for
      ``tcp:``, which connects in the background and retries, a name the resolver says does
      not exist, not a resolver that is not answering yet);
    - an address in use, or not this host's; a serial device missing or refused.

    A bad connection string is still the ValueError of :func:`parse_endpoint`.
    """
    ep = parse_endpoint(endpoint)
    if sends_first and isinstance(ep, UdpEndpoint) and ep.is_listener:
        suggestion = f"udpout:{_host_port(ep)}"
        raise OptionError(
            option,
            endpoint,
            "a udpin link listens and only answers a peer that sent to it first, but here this "
            f"command sends first (nothing would ever go out): use {suggestion}",
        )
    try:
        if isinstance(ep, TcpEndpoint) and not ep.is_listener:
            await _resolves(ep)
        return await open_link(ep, queue_size, **options)
    except OSError as exc:
        raise OptionError(option, endpoint, _open_failure(ep, exc)) from exc


async def _resolves(ep: TcpEndpoint) -> None:
    """A gaierror if the resolver says ``ep.host`` does not exist (EAI_NONAME); other failures
    (a resolver not answering yet) are left to the link's reconnecting."""
    try:
        await asyncio.get_running_loop().getaddrinfo(ep.host, ep.port, type=socket.SOCK_STREAM)
    except socket.gaierror as exc:
        if exc.errno == socket.EAI_NONAME:
            raise


def _host_port(ep: UdpEndpoint | TcpEndpoint) -> str:
    return f"[{ep.host}]:{ep.port}" if ":" in ep.host else f"{ep.host}:{ep.port}"


def _open_failure(ep: Endpoint, exc: OSError) -> str:
    """Why ``ep`` could not be opened, in words that name the address or the device."""
    reason = os_error_reason(exc)
    if isinstance(ep, SerialEndpoint):
        return f"cannot open {ep.device}: {reason}"
    if isinstance(exc, socket.gaierror):
        return f"cannot resolve host {ep.host!r} ({reason})"
    where = _host_port(ep)
    if exc.errno == errno.EADDRINUSE:
        return f"cannot listen on {where}: the address is in use (another socket is bound to it)"
    if exc.errno == errno.EADDRNOTAVAIL:
        return f"cannot listen on {where}: not an address of this host ({reason})"
    if exc.errno == errno.EACCES and ep.port < 1024:
        return f"cannot listen on {where}: {reason} (a port below 1024 needs privileges)"
    return f"cannot open {where}: {reason}"


def describe_bound(link: Link, endpoint: str | Endpoint) -> str:
    """The endpoint as bound: a listener's real port (port 0 asked for an ephemeral one), the
    others as given."""
    ep = parse_endpoint(endpoint) if isinstance(endpoint, str) else endpoint
    if isinstance(ep, UdpEndpoint | TcpEndpoint) and ep.is_listener:
        host, port = link.local_address[:2]
        return str(type(ep)(ep.direction, str(host), int(port)))  # type: ignore[arg-type]
    return str(ep)


def describe_open(link: Link, endpoint: str | Endpoint) -> str:
    """What a process says on stderr once ``link`` is open, true to which way it goes:
    ``listening on udpin:HOST:PORT`` or ``listening on tcpin:HOST:PORT`` for a listener (its
    real port: what ``mavtrack.demo.LISTENING`` and the tests look for), ``connecting to
    tcp:HOST:PORT`` for a TCP client (it connects in the background), ``sending to
    udpout:HOST:PORT`` (or ``udpbcast:``) for a UDP sender, ``opened DEVICE at BAUD baud`` for
    a serial device."""
    ep = parse_endpoint(endpoint) if isinstance(endpoint, str) else endpoint
    if isinstance(ep, SerialEndpoint):
        return f"opened {ep.device} at {ep.baud} baud"
    bound = describe_bound(link, ep)
    if ep.is_listener:
        return f"listening on {bound}"
    return f"connecting to {bound}" if isinstance(ep, TcpEndpoint) else f"sending to {bound}"
