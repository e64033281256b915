"""The footprint figure's peer: a bare pymavlink process that says HEARTBEAT and nothing else.

``python -m mavtrack.bench.bare_idle OUT_PORT`` imports the dialect ``mavtrack serve`` uses
(pymavlink-generated, :mod:`mavtrack.mavlink.generated.mavtrack`) and no other mavtrack module,
binds a UDP socket on 127.0.0.1 on a port the OS picks (as ``serve --in udpin:127.0.0.1:0``),
and sends a HEARTBEAT to 127.0.0.1:OUT_PORT at once and then once a second, as ``serve`` does,
parsing whatever it receives. No asyncio, no numpy, no pydantic, no configuration: the least
a MAVLink process in Python holds, beside which the service's memory and start are measured.

It stops on SIGINT or SIGTERM, or after ``IDLE_EXIT_S``, and prints how many heartbeats it sent
as JSON on stdout.
"""

from __future__ import annotations

import contextlib
import json
import signal
import socket
import sys
import time
from collections.abc import Sequence

from mavtrack.mavlink.generated import mavtrack as dialect

IDLE_EXIT_S = 120.0
HEARTBEAT_INTERVAL_S = 1.0  # serve's default (service.heartbeat_interval_s)


class _Stop(Exception):
    """SIGINT or SIGTERM."""


def main(argv: Sequence[str] | None = None) -> int:
    args = list(sys.argv[1:] if argv is None else argv)
    if len(args) != 1:
        print("usage: python -m mavtrack.bench.bare_idle OUT_PORT", file=sys.stderr)
        return 2
    out = ("127.0.0.1", int(args[0]))
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(("127.0.0.1", 0))
    mav = dialect.MAVLink(None, srcSystem=1, srcComponent=191)
    mav.robust_parsing = True
    hb = dialect.MAVLink_heartbeat_message(
        type=dialect.MAV_TYPE_ONBOARD_CONTROLLER,
        autopilot=dialect.MAV_AUTOPILOT_INVALID,
        base_mode=0,
        custom_mode=0,
        system_status=dialect.MAV_STATE_ACTIVE,
        mavlink_version=3,
    )

    def on_signal(signum: int, frame: object) -> None:
        raise _Stop  # out of a blocking recv at once (a flag would wait for its timeout)

    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, on_signal)
    start = next_s = time.monotonic()
    sent = 0
    try:
        while next_s - start < IDLE_EXIT_S:
            now = time.monotonic()
            if now >= next_s:
                sock.sendto(hb.pack(mav), out)
                sent += 1
                next_s += HEARTBEAT_INTERVAL_S
                continue
            sock.settimeout(next_s - now)
            with contextlib.suppress(TimeoutError):
                mav.parse_buffer(sock.recv(65535))
    except _Stop:
        pass
    print(json.dumps({"process": "bare_idle", "heartbeats": sent}), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
