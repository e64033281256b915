"""Each measured figure as the report's JSON: medians, ratios to the peers, agreement.

The figures whose modules shape their own JSON (replay_foreign, junk, scale, footprint,
monte_carlo_memory) are not here.
"""

from __future__ import annotations

import statistics
from typing import Any

from .filterstep import StepFigure
from .immstep import ImmStepFigure
from .loopback import percentile
from .montecarlo import EstimatorMonteCarlo, MonteCarloFigure
from .replay import ReplayFigure
from .service import ServiceFigure


def filter_step_json(f: StepFigure) -> dict[str, Any]:
    median = {name: f.per_step_us(name) for name in f.timings}
    return {
        "unit": "us per predict+update",
        "steps": f.steps,
        "steps_timed": dict(f.steps_of),
        "repeats": {name: t.repeats for name, t in f.timings.items()},
        "median": median,
        "ratio": {p: median["mavtrack"] / median[p] for p in ("filterpy", "stonesoup")},
        "ratio_core": {p: median["mavtrack_core"] / median[p] for p in ("filterpy", "stonesoup")},
        "agreement": {name: a.as_dict() for name, a in f.agreements.items()},
    }


def imm_step_json(f: ImmStepFigure) -> dict[str, Any]:
    median = {name: f.per_step_us(name) for name in f.timings}
    return {
        "unit": "us per IMM cycle (3 modes)",
        "steps": f.steps,
        "repeats": {name: t.repeats for name, t in f.timings.items()},
        "median": median,
        "ratio": {"filterpy": median["mavtrack"] / median["filterpy"]},
        "agreement": {**f.agreement.as_dict(), "max_abs_mode_probability": f.max_abs_mu},
        **(
            {}
            if "mavtrack_vsimm" not in median
            else {
                "ratio_vsimm": {"filterpy": median["mavtrack_vsimm"] / median["filterpy"]},
                "vsimm_structure_changes": f.vsimm_switches,
            }
        ),
    }


def monte_carlo_json(
    f: MonteCarloFigure, more: list[EstimatorMonteCarlo] | None = None
) -> dict[str, Any]:
    """The paper's filter's figure, with ``estimators``: every estimator's batch beside its
    FilterPy loop (``paper`` the same numbers as the figure's own)."""
    median = {name: f.scaled_s(name) for name in ("mavtrack", "filterpy", "stonesoup")}
    estimators: dict[str, Any] = {
        "paper": {
            "peer": "FilterPy EKF loop",
            "median": {"mavtrack": median["mavtrack"], "filterpy": median["filterpy"]},
            "ratio": {"filterpy": median["mavtrack"] / median["filterpy"]},
            "peer_runs": f.filterpy_runs,
        }
    }
    for e in more or []:
        m = {"mavtrack": e.mavtrack.median_s, "filterpy": e.scaled_peer_s()}
        estimators[e.name] = {
            "peer": e.peer,
            "median": m,
            "ratio": {"filterpy": m["mavtrack"] / m["filterpy"]},
            "peer_runs": e.peer_runs,
            "repeats": {"mavtrack": e.mavtrack.repeats, "filterpy": e.peer_timing.repeats},
            "agreement": None if e.agreement is None else e.agreement.as_dict(),
        }
    return {
        "unit": f"s for {f.runs} runs of {f.steps} measurements",
        "runs": f.runs,
        "steps": f.steps,
        "peer_runs": {"filterpy": f.filterpy_runs, "stonesoup": f.stonesoup_runs},
        "repeats": {
            "mavtrack": f.mavtrack.repeats,
            "filterpy": f.filterpy.repeats,
            "stonesoup": f.stonesoup.repeats,
        },
        "median": median,
        "ratio": {p: median["mavtrack"] / median[p] for p in ("filterpy", "stonesoup")},
        "agreement": {name: a.as_dict() for name, a in f.agreements.items()},
        "estimators": estimators,
    }


def service_json(f: ServiceFigure) -> dict[str, Any]:
    serve, bare = statistics.median(f.serve_capacity_mps), statistics.median(f.bare_capacity_mps)
    lat_ms = [s * 1e3 for s in f.latency_s]
    return {
        "unit": "measurements/s",
        "repeats": {"serve": len(f.serve_capacity_mps), "bare_pymavlink": len(f.bare_capacity_mps)},
        "median": {"serve": serve, "bare_pymavlink": bare},
        "ratio": {"bare_pymavlink": serve / bare},
        "capacity_lost": f.capacity_lost,
        "sustained": {"zero_loss_mps": f.sustained_zero_loss_mps(), "tries": f.sustained},
        "latency_ms": {
            "rate_mps": f.latency_rate_mps,
            "count": len(lat_ms),
            "lost": f.latency_lost,
            "p50": percentile(lat_ms, 50),
            "p99": percentile(lat_ms, 99),
            "max": max(lat_ms) if lat_ms else float("nan"),
        },
    }


def memory_json(f: ServiceFigure) -> dict[str, Any]:
    short, long = f.memory_kb["short"] / 1024, f.memory_kb["long"] / 1024
    return {
        "unit": "MB peak RSS (VmHWM) of serve",
        "measurements": dict(f.memory_measurements),
        "median": {"short": short, "long": long},
        "growth_mb": long - short,
    }


def replay_json(f: ReplayFigure) -> dict[str, Any]:
    rep, bare = f.rate_mps("replay"), f.rate_mps("bare")
    r = f.recording
    return {
        "unit": "measurements/s",
        "recording": {
            "duration_s": r.duration_s,
            "records": r.records,
            "measurements": r.measurements,
        },
        "repeats": {"replay": f.replay.repeats, "bare_pymavlink": f.bare.repeats},
        "median": {"replay": rep, "bare_pymavlink": bare},
        "ratio": {"bare_pymavlink": rep / bare},
        "estimates": f.estimates,
    }
