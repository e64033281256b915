"""The footprint figure on one repeat: its JSON shape and readings that make sense, both bytecode
modes, and the report's rows. Nothing here asserts a time or a target."""

from __future__ import annotations

import json
import os
from pathlib import Path

import pytest

from mavtrack.bench.footprint import (
    BYTECODE,
    PROCESSES,
    FootprintSizes,
    _is_heartbeat,
    _proc_status_kb,
    bytecode_env,
    footprint_json,
    run_footprint,
)
from mavtrack.bench.report import format_table
from mavtrack.bench.targets import targets
from mavtrack.mavlink import Codec, dialect, target_measurement


def test_a_heartbeat_is_told_from_other_datagrams() -> None:
    codec = Codec(1, 191)
    hb = dialect.MAVLink_heartbeat_message(dialect.MAV_TYPE_ONBOARD_CONTROLLER, 8, 0, 0, 4, 3)
    assert _is_heartbeat(Codec(0, 0), codec.encode(hb))
    reading = target_measurement(
        time_usec=1, target_id=2, range_m=3.0, bearing_rad=0.1, elevation_rad=0.2,
        range_sigma_m=10.0, bearing_sigma_rad=0.01, elevation_sigma_rad=0.01,
    )  # fmt: skip
    other = codec.encode(reading)
    assert not _is_heartbeat(Codec(0, 0), other)
    assert not _is_heartbeat(Codec(0, 0), b"not mavlink")


def test_proc_status_reads_this_process() -> None:
    kb = _proc_status_kb(os.getpid())
    assert set(kb) == {"peak_kb", "rss_kb"} and 0 < kb["rss_kb"] <= kb["peak_kb"]


def test_bytecode_envs() -> None:
    cached, cold = bytecode_env("cached", Path("/c")), bytecode_env("cold", Path("/n"))
    assert "PYTHONDONTWRITEBYTECODE" not in cached and cached["PYTHONPYCACHEPREFIX"] == "/c"
    assert cold["PYTHONDONTWRITEBYTECODE"] == "1" and cold["PYTHONPYCACHEPREFIX"] == "/n"


@pytest.mark.slow
def test_one_repeat_has_the_figures_shape() -> None:
    fig = footprint_json(run_footprint(FootprintSizes(repeats=1, idle_heartbeats=1)))
    fig = json.loads(json.dumps(fig))  # JSON-ready
    assert fig["bytecode"] == "cached" and fig["cold"]["bytecode"] == "none"
    assert fig["repeats"] == {name: 1 for name in PROCESSES} and fig["idle_heartbeats"] == 1
    for part in (fig, fig["cold"]):
        m = part["median"]
        assert all(isinstance(v, float) and v > 0 for v in m.values())
        for name in PROCESSES:
            # the peak is never below what is resident, nor below the peak at the first HEARTBEAT
            assert m[f"{name}_idle_peak_mb"] >= m[f"{name}_idle_rss_mb"]
            assert m[f"{name}_idle_peak_mb"] >= m[f"{name}_first_peak_mb"]
        # the service holds numpy, pydantic and asyncio beside the dialect the peer holds alone
        assert m["serve_idle_peak_mb"] > m["bare_pymavlink_idle_peak_mb"]
        r = part["ratio"]
        assert r["bare_pymavlink_idle_peak"] == pytest.approx(
            m["serve_idle_peak_mb"] / m["bare_pymavlink_idle_peak_mb"]
        )
        assert r["bare_pymavlink_start"] == pytest.approx(
            m["serve_start_s"] / m["bare_pymavlink_start_s"]
        )
        assert r["python_help"] == pytest.approx(m["help_s"] / m["python_s"])
    for b in BYTECODE:
        for name in PROCESSES:
            (sample,) = fig["samples"][b][name]
            assert 0 < sample["first"]["peak_kb"] <= sample["idle"]["peak_kb"]
        assert [len(fig["exits_s"][b][k]) for k in ("help", "python")] == [1, 1]
    rows = targets({"footprint": fig})
    assert [(t["figure"], t["target"]) for t in rows] == [
        ("footprint", "<= 80"),
        ("footprint", "< 0.5"),
    ]
    assert rows[0]["value"] == fig["median"]["serve_idle_peak_mb"]
    assert rows[1]["value"] == fig["median"]["serve_start_s"]
    table = format_table({"figures": {"footprint": fig}, "targets": rows})
    assert table.count("bare pymavlink process") == 4 and "mavtrack --help, no bytecode" in table
