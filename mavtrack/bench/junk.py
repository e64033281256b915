"""Figure: datagrams that are not MAVLink, refused by the codec and by pymavlink's parser.

Three kinds of junk, seeded, a few hundred datagrams each:

- ``random``: random bytes, 16 to 280 long (a 0xFD or 0xFE turns up every 128 bytes, as
  chance has it, and starts a frame that fails);
- ``text``: what else lands on a UDP port: NMEA sentences, JSON, HTTP requests, syslog lines
  (no magic byte at all);
- ``magic``: random bytes with 1 to 4 MAVLink 1 and 2 frame starts planted in them (a magic
  byte, a payload length, flags and ids): frames whose CRC fails, whose id no dialect has,
  whose flags are unknown, or that run past the end of the datagram.

mavtrack: :meth:`Codec.decode` of each datagram, as ``serve`` decodes what its socket gives
(rejections counted by reason). pymavlink: one parser in robust mode, ``parse_buffer`` of each
datagram, as a bare pymavlink loop on a UDP socket (mavutil's) does; a frame start cut by the
end of a datagram waits in its buffer for the next datagram's bytes, as there. Before timing,
no datagram may give either a message of its dialect. Datagrams per second; the two are timed
in turn, repeat by repeat.
"""

from __future__ import annotations

import random
from dataclasses import dataclass
from functools import partial
from typing import Any

from mavtrack.mavlink import Codec, dialect

from .interleave import measure_in_turn
from .timing import Timing

KINDS = ("random", "text", "magic")
KIND_NOTES = {
    "random": "random bytes, 16 to 280 long",
    "text": "NMEA, JSON, HTTP and syslog lines: no 0xFD/0xFE",
    "magic": "random bytes, 40 to 280 long, with 1 to 4 MAVLink 1/2 frame starts planted",
}


def junk_datagrams(kind: str, count: int, seed: int = 1) -> list[bytes]:
    rng = random.Random(f"{kind}-{seed}")
    make = {"random": _random, "text": _text, "magic": _magic}[kind]
    return [make(rng) for _ in range(count)]


def _random(rng: random.Random) -> bytes:
    return rng.randbytes(rng.randint(16, 280))


def _text(rng: random.Random) -> bytes:
    lat, lon = rng.uniform(-90, 90), rng.uniform(-180, 180)
    lines = [
        f"$GPGGA,{rng.randint(0, 235959):06d},{abs(lat) * 100:09.4f},{'NS'[lat < 0]},"
        f"{abs(lon) * 100:010.4f},{'EW'[lon < 0]},1,{rng.randint(4, 12):02d},0.9,"
        f"{rng.uniform(0, 900):.1f},M,46.9,M,,*{rng.randint(0, 255):02X}\r\n",
        f'{{"id": {rng.randint(1, 999)}, "lat": {lat:.7f}, "lon": {lon:.7f}, '
        f'"alt_m": {rng.uniform(0, 900):.2f}, "status": "ok"}}\n',
        f"GET /api/v1/status?since={rng.randint(0, 10**9)} HTTP/1.1\r\nHost: 10.0.0."
        f"{rng.randint(2, 254)}\r\nUser-Agent: probe/1.0\r\nAccept: */*\r\n\r\n",
        f"<14>Dec 15 12:{rng.randint(0, 59):02d}:{rng.randint(0, 59):02d} companion "
        f"telemetry[{rng.randint(100, 9999)}]: link quality {rng.randint(0, 100)}%\n",
    ]
    return rng.choice(lines).encode("ascii")


def _magic(rng: random.Random) -> bytes:
    data = bytearray(rng.randbytes(rng.randint(40, 280)))
    for _ in range(rng.randint(1, 4)):
        at = rng.randrange(len(data))
        length = rng.choice((rng.randint(0, 40), rng.randint(0, 255)))
        if rng.random() < 0.5:  # MAVLink 2: flags mostly none or signed, now and then unknown
            flags = rng.choice((0, 0, 0, 1, 2))
            head = bytes([0xFD, length, flags, 0, rng.randrange(256), 1, 1])
            head += rng.choice((0, 33, 24, 30, 60_123, rng.randrange(2**24))).to_bytes(3, "little")
        else:
            head = bytes([0xFE, length, rng.randrange(256), 1, 1, rng.choice((0, 33, 30, 200))])
        data[at : at + len(head)] = head
    return bytes(data)


def _ours(datagrams: list[bytes], passes: int = 1) -> int:
    codec = Codec(1, 1)
    for _ in range(passes):
        for d in datagrams:
            codec.decode(d)
    return codec.frames_total


def _pymavlink(datagrams: list[bytes], passes: int = 1) -> int:
    mav = dialect.MAVLink(None, srcSystem=1, srcComponent=1)
    mav.robust_parsing = True
    known = 0
    for _ in range(passes):
        for d in datagrams:
            for m in mav.parse_buffer(d) or ():
                known += not isinstance(m, dialect.MAVLink_bad_data | dialect.MAVLink_unknown)
    return known


@dataclass(frozen=True)
class JunkFigure:
    datagrams: dict[str, int]  # per kind, each timed call decodes them ``passes`` times
    passes: int
    timings: dict[str, dict[str, Timing]]  # kind -> "mavtrack" / "pymavlink" -> timing

    def rate_dps(self, kind: str, who: str) -> float:
        return self.datagrams[kind] * self.passes / self.timings[kind][who].median_s


def run_junk_figure(count: int, repeats: int, passes: int = 10) -> JunkFigure:
    """``count`` datagrams of each kind, each timed call going over them ``passes`` times (a
    call of a few milliseconds is at the mercy of the scheduler on a shared machine)."""
    timings: dict[str, dict[str, Timing]] = {}
    sizes: dict[str, int] = {}
    for kind in KINDS:
        datagrams = junk_datagrams(kind, count)
        if _ours(datagrams) or _pymavlink(datagrams):  # the seeds give none: keep it so
            raise AssertionError(f"a {kind} junk datagram holds a good frame")
        sizes[kind] = len(datagrams)
        timings[kind] = measure_in_turn(
            {
                "mavtrack": partial(_ours, datagrams, passes),
                "pymavlink": partial(_pymavlink, datagrams, passes),
            },
            repeats,
        )
    return JunkFigure(sizes, passes, timings)


def junk_json(f: JunkFigure) -> dict[str, Any]:
    """The junk figure for ``mavtrack bench --json``: datagrams/s over every kind (the sum of
    the kinds' median times), and each kind's; a ratio above 1 is mavtrack faster."""
    total = sum(f.datagrams.values()) * f.passes
    median = {
        who: total / sum(f.timings[k][who].median_s for k in KINDS)
        for who in ("mavtrack", "pymavlink")
    }
    by_kind: dict[str, dict[str, Any]] = {
        kind: {
            "datagrams": f.datagrams[kind],
            "median": {who: f.rate_dps(kind, who) for who in ("mavtrack", "pymavlink")},
            "ratio": {"pymavlink": f.rate_dps(kind, "mavtrack") / f.rate_dps(kind, "pymavlink")},
        }
        for kind in KINDS
    }
    return {
        "unit": "datagrams/s",
        "kinds": dict(KIND_NOTES),
        "peer": "pymavlink MAVLink.parse_buffer, robust_parsing, one parser for all datagrams",
        "repeats": {k: f.timings[k]["mavtrack"].repeats for k in KINDS},
        "passes": f.passes,
        "median": median,
        "ratio": {"pymavlink": median["mavtrack"] / median["pymavlink"]},
        "by_kind": by_kind,
        "lowest_ratio": min(v["ratio"]["pymavlink"] for v in by_kind.values()),
    }
