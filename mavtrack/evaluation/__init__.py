"""Offline evaluation: estimates scored against truth, Table 2's convergence, reports, figures.

Plain arrays in (:class:`ScenarioTruth`, :class:`Estimates`): evaluation never imports the
simulator; ``mavtrack.scenario_runs`` composes the Monte Carlo runs it scores.
"""

from .convergence import Errors, Summary, convergence_times_s, errors, summarize
from .estimates import Estimates
from .montecarlo import ScenarioResult, evaluate, rmse_over_time
from .plots import write_figures
from .report import format_table, to_json
from .truth import ScenarioTruth

__all__ = [
    "Errors",
    "Estimates",
    "ScenarioResult",
    "ScenarioTruth",
    "Summary",
    "convergence_times_s",
    "errors",
    "evaluate",
    "format_table",
    "rmse_over_time",
    "summarize",
    "to_json",
    "write_figures",
]
