"""pymavlink-style connection strings, parsed into values (no sockets here).

UDP (datagrams; one datagram is one or more whole frames):

``udpin:HOST:PORT``    listen: bind HOST:PORT and receive (reply to the peer the owner names).
``udp:HOST:PORT``      same as ``udpin``, as in ``mavutil.mavlink_connection``.
``udpout:HOST:PORT``   send: datagrams go to HOST:PORT (replies are heard).
``udpbcast:ADDR:PORT`` send to the broadcast address ADDR:PORT (SO_BROADCAST) and hear replies;
                       once the owner names a replier it is answered directly, as mavutil does.

TCP (a byte stream; frames are cut out of it, see :mod:`mavtrack.mavlink.stream`):

``tcp:HOST:PORT``      connect out (ArduPilot SITL listens on tcp:127.0.0.1:5760); reconnects.
``tcpin:HOST:PORT``    listen on HOST:PORT and serve one client at a time: the newest replaces
                       the one before (a half-dead connection never locks a vehicle out).

Serial (a byte stream on a tty, at a baud rate):

``DEVICE,BAUD``        mavutil's and MAVProxy's own form: ``/dev/ttyUSB0,57600``.
``serial:DEVICE:BAUD`` explicit (``serial:/dev/ttyUSB0:57600``); ``serial:DEVICE,BAUD`` too.
``/DEVICE:BAUD``       a path with a colon and a baud rate (``/dev/ttyUSB0:57600``). mavutil
                       would take this for a UDP host; a path is never one, so here it is serial.

A serial device needs its baud rate (no silent default: mavutil's is 115200, MAVProxy's 57600),
one of the standard rates termios knows. HOST is a name or an IPv4 address; an IPv6 address
goes in brackets (``udpin:[::1]:14550``), which mavutil itself does not accept. Port 0 (an
ephemeral port) is allowed for the listeners ``udpin`` and ``tcpin`` only.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from typing import ClassVar, Final, Generic, Literal, TypeVar

Direction = Literal["udpin", "udpout", "udpbcast"]
TcpDirection = Literal["tcp", "tcpin"]

_UDP: Final[dict[str, Direction]] = {
    "udpin": "udpin",
    "udp": "udpin",
    "udpout": "udpout",
    "udpbcast": "udpbcast",
}
_TCP: Final[dict[str, TcpDirection]] = {"tcp": "tcp", "tcpin": "tcpin"}
_SCHEMES: Final = ", ".join(sorted([*_UDP, *_TCP, "serial"]))
_PATTERN: Final = re.compile(
    r"(?P<scheme>[a-z]+):(?:\[(?P<ipv6>[0-9A-Fa-f.]*:[0-9A-Fa-f:.]*)\]|(?P<host>[^:\[\]\s]+)):(?P<port>\d{1,5})"
)
# the standard rates (termios.B*) on Linux; others need the termios2 ioctl, not supported
BAUD_RATES: Final = (
    50, 75, 110, 134, 150, 200, 300, 600, 1200, 1800, 2400, 4800, 9600, 19200, 38400, 57600,
    115200, 230400, 460800, 500000, 576000, 921600, 1000000, 1152000, 1500000, 2000000,
    2500000, 3000000, 3500000, 4000000,
)  # fmt: skip
_EXPECTED: Final = (
    "expected udpin:HOST:PORT, udpout:HOST:PORT, udp:HOST:PORT, udpbcast:ADDR:PORT, "
    "tcp:HOST:PORT, tcpin:HOST:PORT, DEVICE,BAUD or serial:DEVICE:BAUD"
)


def _check_host_port(host: str, port: int, lowest: int, name: str) -> None:
    if not lowest <= port <= 65535:
        raise ValueError(f"{name} port must be in {lowest}..65535, got {port}")
    if not host:
        raise ValueError("host must not be empty")


def _bracketed(host: str) -> str:
    return f"[{host}]" if ":" in host else host


_D = TypeVar("_D", Direction, TcpDirection)


@dataclass(frozen=True, slots=True)
class _HostPortEndpoint(Generic[_D]):
    """What a UDP and a TCP endpoint share: a direction (the scheme), HOST and PORT."""

    direction: _D
    host: str  # without brackets, also for IPv6
    port: int
    _listener: ClassVar[str]  # the direction that listens (port 0 allowed)

    def __post_init__(self) -> None:
        _check_host_port(self.host, self.port, 0 if self.is_listener else 1, self.direction)

    @property
    def is_listener(self) -> bool:
        return self.direction == self._listener

    def __str__(self) -> str:
        return f"{self.direction}:{_bracketed(self.host)}:{self.port}"


@dataclass(frozen=True, slots=True)
class UdpEndpoint(_HostPortEndpoint[Direction]):
    """``udpin``, ``udpout`` or ``udpbcast`` at HOST:PORT."""

    _listener: ClassVar[str] = "udpin"


@dataclass(frozen=True, slots=True)
class TcpEndpoint(_HostPortEndpoint[TcpDirection]):
    """``tcp`` (connect out) or ``tcpin`` (listen) at HOST:PORT."""

    _listener: ClassVar[str] = "tcpin"


@dataclass(frozen=True, slots=True)
class SerialEndpoint:
    device: str  # a path: /dev/ttyUSB0, /dev/serial/by-id/..., a pseudo-terminal
    baud: int

    def __post_init__(self) -> None:
        if not self.device:
            raise ValueError("the serial device must not be empty")
        if "," in self.device:
            raise ValueError(f"the serial device must not contain ',', got {self.device!r}")
        if self.baud not in BAUD_RATES:
            raise ValueError(
                f"baud {self.baud} is not a standard rate (one of "
                f"{', '.join(map(str, BAUD_RATES))})"
            )

    @property
    def is_listener(self) -> bool:
        return False

    def __str__(self) -> str:
        return f"{self.device},{self.baud}"  # mavutil's form


Endpoint = UdpEndpoint | TcpEndpoint | SerialEndpoint


def parse_endpoint(text: str) -> Endpoint:
    """Parse a connection string (see the module docstring for every form).

    Raises ValueError, naming the string and what is wrong with it.
    """
    try:
        return _parse(text)
    except ValueError as exc:
        raise ValueError(f"bad connection string {text!r}: {exc}") from None


def parse_udp_endpoint(text: str) -> UdpEndpoint:
    """:func:`parse_endpoint`, for a place that takes UDP only (ValueError otherwise)."""
    endpoint = parse_endpoint(text)
    if not isinstance(endpoint, UdpEndpoint):
        raise ValueError(f"bad connection string {text!r}: a UDP one is needed here")
    return endpoint


def _parse(text: str) -> Endpoint:
    if text.startswith("serial:"):
        return _parse_serial(text[len("serial:") :], ":,")
    if text.startswith("/"):
        return _parse_serial(text, ",:")
    if "," in text and ":" not in text:  # COMx,BAUD or a relative path: mavutil's form
        return _parse_serial(text, ",")
    if re.fullmatch(r"[a-z]+::\d+", text):
        raise ValueError("host must not be empty")
    match = _PATTERN.fullmatch(text)
    if match is None:
        raise ValueError(_EXPECTED)
    scheme = match["scheme"]
    host = match["ipv6"] if match["ipv6"] is not None else match["host"]
    port = int(match["port"])
    if scheme in _UDP:
        return UdpEndpoint(_UDP[scheme], host, port)
    if scheme in _TCP:
        return TcpEndpoint(_TCP[scheme], host, port)
    raise ValueError(f"scheme {scheme!r} is not one of {_SCHEMES}")


def _parse_serial(rest: str, separators: str) -> SerialEndpoint:
    """``DEVICE<sep>BAUD`` with the last separator of ``separators`` found in ``rest``."""
    cut = max(rest.rfind(sep) for sep in separators)
    if cut < 0:
        raise ValueError(f"a serial device needs a baud rate: {rest},57600")
    device, baud = rest[:cut], rest[cut + 1 :]
    if not device:
        raise ValueError("the serial device must not be empty")
    if not baud.isascii() or not baud.isdigit():
        raise ValueError(f"baud must be a number, got {baud!r}")
    return SerialEndpoint(device, int(baud))
