"""Every link a MAVLink user has, behind one interface: :func:`open_link` takes any connection
string of :mod:`mavtrack.mavlink.endpoints` (udpin, udpout, udp, udpbcast, tcp, tcpin, a serial
device) and returns the link for it; :class:`Link` is what the service, the UAV and the station
may use of it. UDP links are :class:`mavtrack.service.udp.UdpLink`; the byte streams are in
:mod:`mavtrack.service.stream_links`.
"""

from __future__ import annotations

from typing import Any, Protocol

from mavtrack.mavlink.endpoints import (
    Endpoint,
    SerialEndpoint,
    TcpEndpoint,
    UdpEndpoint,
    parse_endpoint,
)

from .stream_links import SerialLink, TcpClientLink, TcpServerLink
from .udp import Address, LinkCounters, UdpLink

__all__ = ["Link", "describe_bound", "describe_open", "open_link"]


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
