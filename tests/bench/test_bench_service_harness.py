"""The service figure's harness against real server processes, on a few hundred measurements:
every measurement sent is answered, in both loops, by both servers."""

from __future__ import annotations

from mavtrack.bench.loopback import Loopback, closed_loop, open_loop, percentile
from mavtrack.bench.server import bare_args, serve_args, server
from mavtrack.bench.traffic import make_traffic


def test_both_servers_answer_every_measurement_in_both_loops() -> None:
    with Loopback() as link:
        for args in (serve_args(), bare_args()):
            with server(args, link.reply_port) as srv:
                # one continuing UAV clock (40 rounds of 0.2 s from 1 s, then from 9 s): a gap
                # would make the tracks coast and be lost, which is estimates too
                closed = closed_loop(link, srv.port, make_traffic(5, 40), 8, 30.0)
                assert closed.measurements_sent == closed.estimates_received == 200
                assert closed.lost == 0 and closed.rate_mps > 0
                paced = open_loop(
                    link, srv.port, make_traffic(5, 20, start_s=9.0), 200.0, latency=True
                )
                assert paced.lost == 0 and len(paced.latencies_s) == 100
                assert 0 < percentile(paced.latencies_s, 99) < 1.0
                assert srv.peak_rss_kb() > 0
                counters = srv.stop()  # SIGINT, and the JSON line it printed at exit
                assert srv.process.returncode == 0
                if args == serve_args():
                    link_in = counters["counters"]["links"]["in"]
                    assert link_in["datagrams_dropped_overflow"] == 0
                    assert link_in["datagrams_received"] > 300
