"""Connection strings in pymavlink's forms: udpin/udpout/udp/udpbcast, tcp/tcpin, serial."""

from __future__ import annotations

import dataclasses

import pytest
from hypothesis import given
from hypothesis import strategies as st

from mavtrack.mavlink import SerialEndpoint, TcpEndpoint, UdpEndpoint, parse_endpoint
from mavtrack.mavlink.endpoints import parse_udp_endpoint


@pytest.mark.parametrize(
    ("text", "expected"),
    [
        ("udpin:0.0.0.0:14550", UdpEndpoint("udpin", "0.0.0.0", 14550)),
        ("udpout:127.0.0.1:14551", UdpEndpoint("udpout", "127.0.0.1", 14551)),
        ("udp:localhost:14550", UdpEndpoint("udpin", "localhost", 14550)),  # as mavutil
        ("udpout:gcs.example:65535", UdpEndpoint("udpout", "gcs.example", 65535)),
        ("udpin:127.0.0.1:0", UdpEndpoint("udpin", "127.0.0.1", 0)),  # ephemeral, for tests
        ("udpin:[::1]:14550", UdpEndpoint("udpin", "::1", 14550)),
        ("udpbcast:192.168.1.255:14550", UdpEndpoint("udpbcast", "192.168.1.255", 14550)),
        ("tcp:127.0.0.1:5760", TcpEndpoint("tcp", "127.0.0.1", 5760)),  # ArduPilot SITL
        ("tcp:[::1]:5760", TcpEndpoint("tcp", "::1", 5760)),
        ("tcpin:0.0.0.0:5760", TcpEndpoint("tcpin", "0.0.0.0", 5760)),
        ("tcpin:127.0.0.1:0", TcpEndpoint("tcpin", "127.0.0.1", 0)),  # ephemeral
        ("/dev/ttyUSB0,57600", SerialEndpoint("/dev/ttyUSB0", 57600)),  # mavutil, MAVProxy
        ("/dev/ttyUSB0:57600", SerialEndpoint("/dev/ttyUSB0", 57600)),
        ("serial:/dev/ttyACM0:115200", SerialEndpoint("/dev/ttyACM0", 115200)),
        ("serial:/dev/ttyACM0,921600", SerialEndpoint("/dev/ttyACM0", 921600)),
        (
            "/dev/serial/by-id/usb-3DR:if00,57600",
            SerialEndpoint("/dev/serial/by-id/usb-3DR:if00", 57600),
        ),
        ("COM3,57600", SerialEndpoint("COM3", 57600)),
    ],
)
def test_parses(text: str, expected: UdpEndpoint | TcpEndpoint | SerialEndpoint) -> None:
    assert parse_endpoint(text) == expected


def test_direction() -> None:
    assert parse_endpoint("udp:h:1").is_listener
    assert not parse_endpoint("udpout:h:1").is_listener
    assert not parse_endpoint("udpbcast:h:1").is_listener
    assert parse_endpoint("tcpin:h:1").is_listener
    assert not parse_endpoint("tcp:h:1").is_listener
    assert not parse_endpoint("/dev/ttyS0,9600").is_listener


def test_str_is_a_form_that_parses_back() -> None:
    for text in ("tcp:h:5760", "tcpin:[::1]:0", "udpbcast:10.0.0.255:14550", "/dev/ttyS0,9600"):
        assert str(parse_endpoint(text)) == text
        assert parse_endpoint(str(parse_endpoint(text))) == parse_endpoint(text)
    assert str(parse_endpoint("serial:/dev/ttyS0:9600")) == "/dev/ttyS0,9600"


def test_udp_only_places_refuse_the_others() -> None:
    assert parse_udp_endpoint("udpbcast:h:1") == UdpEndpoint("udpbcast", "h", 1)
    with pytest.raises(ValueError, match="a UDP one is needed"):
        parse_udp_endpoint("tcp:h:1")


@pytest.mark.parametrize(
    ("text", "why"),
    [
        ("", "expected udpin:HOST:PORT"),
        ("udpin:14550", "expected udpin:HOST:PORT"),  # no host
        ("udpin::14550", "host must not be empty"),
        ("udpin:host:", "expected udpin:HOST:PORT"),
        ("udpin:host:port", "expected udpin:HOST:PORT"),
        ("udpin:host:+80", "expected udpin:HOST:PORT"),
        ("udpin:host:80 ", "expected udpin:HOST:PORT"),
        ("udpin:a:b:80", "expected udpin:HOST:PORT"),  # bare IPv6 needs brackets
        ("udpin:[1.2.3.4]:80", "expected udpin:HOST:PORT"),
        ("UDPIN:host:80", "expected udpin:HOST:PORT"),
        ("ftp:host:5760", "scheme 'ftp' is not one of serial, tcp, tcpin, udp, udpbcast"),
        ("udpin:host:65536", "port must be in 0..65535"),
        ("udpout:host:0", "udpout port must be in 1..65535"),
        ("udpbcast:host:0", "udpbcast port must be in 1..65535"),
        ("tcp:host:0", "tcp port must be in 1..65535"),
        ("tcp:host:65536", "tcp port must be in 1..65535"),
        ("tcpin:host:99999", "tcpin port must be in 0..65535"),
        ("tcp::5760", "host must not be empty"),
        ("tcpin::5760", "host must not be empty"),
        ("udpbcast::14550", "host must not be empty"),
        ("tcp:host", "expected udpin:HOST:PORT"),
        ("tcp:host:", "expected udpin:HOST:PORT"),
        ("tcpin:host:-1", "expected udpin:HOST:PORT"),
        ("/dev/ttyUSB0", "a serial device needs a baud rate"),
        ("serial:/dev/ttyUSB0", "a serial device needs a baud rate"),
        ("/dev/ttyUSB0,fast", "baud must be a number, got 'fast'"),
        ("/dev/ttyUSB0:57600x", "baud must be a number"),
        ("/dev/ttyUSB0,", "baud must be a number, got ''"),
        ("/dev/ttyUSB0,-9600", "baud must be a number"),
        ("/dev/ttyUSB0,\u0663", "baud must be a number"),  # a non-ASCII digit
        ("/dev/ttyUSB0,12345", "baud 12345 is not a standard rate"),
        ("/dev/ttyUSB0,0", "baud 0 is not a standard rate"),
        ("serial::57600", "the serial device must not be empty"),
        ("serial:,57600", "the serial device must not be empty"),
        (",57600", "the serial device must not be empty"),
        ("/dev/a,b,57600", "must not contain ','"),
    ],
)
def test_bad_strings_say_what_is_wrong(text: str, why: str) -> None:
    with pytest.raises(ValueError, match="bad connection string") as info:
        parse_endpoint(text)
    assert why in str(info.value)
    assert repr(text) in str(info.value)


@given(
    st.sampled_from(["udpin", "udpout"]),
    st.one_of(st.from_regex(r"[a-z][a-z0-9.-]{0,20}", fullmatch=True), st.just("::1")),
    st.integers(1, 65535),
)
def test_str_round_trips(direction: str, host: str, port: int) -> None:
    endpoint = parse_endpoint(f"{direction}:{f'[{host}]' if ':' in host else host}:{port}")
    assert (endpoint.direction, endpoint.host, endpoint.port) == (direction, host, port)
    assert parse_endpoint(str(endpoint)) == endpoint


def test_endpoint_is_frozen_and_validates_itself() -> None:
    endpoint = parse_endpoint("udpin:h:1")
    with pytest.raises(dataclasses.FrozenInstanceError):
        endpoint.port = 2  # type: ignore[misc]
    with pytest.raises(ValueError, match="host must not be empty"):
        UdpEndpoint("udpout", "", 1)
    with pytest.raises(ValueError, match="host must not be empty"):
        TcpEndpoint("tcp", "", 1)
    with pytest.raises(ValueError, match="not a standard rate"):
        SerialEndpoint("/dev/ttyS0", 57601)
