"""forgepath.sweep: robustness campaigns, thousands of simulated runs on Dask.

    from forgepath.sweep import load_sweep, run_sweep
    sweep = load_sweep("sweeps/deburr_robustness.yaml")     # SweepError names file, line, key
    outcome = run_sweep(sweep, "out/deburr_robustness")       # LocalCluster, or scheduler="tcp://..."
    outcome.summary["pass_rate"], outcome.table                # summary.json, results.parquet

    default_sweep("scenarios/deburr_casting.yaml")            # a small sweep for reports
    robustness_sweep(scenario, "out/report/robustness", plan=planned)   # forgepath run --sweep

One concept per module: :mod:`.spec` (the sweep file), :mod:`.dimensions` (key paths and
values), :mod:`.runs` (the runs, their ids and seeds), :mod:`.worker` (one run on a worker),
:mod:`.runner` (Dask), :mod:`.results` (the folder and its streamed rows), :mod:`.summary`
(pass / fail, pass rates, percentiles), :mod:`.plots` (figures), :mod:`.default` (the default
sweep), :mod:`.robustness` (the default sweep of a report), :mod:`.command` (``forgepath
sweep``). See docs/sweeps.md.
"""

from .default import default_sweep
from .dimensions import SIMULATION_ONLY_SECTIONS, Dimension, register_kind
from .results import read_table
from .robustness import failing_points, robustness_sweep
from .runner import SweepOutcome, SweepProgress, run_sweep
from .runs import Run, expand
from .spec import Criterion, Sweep, SweepError, load_sweep, sweep_from_data
from .summary import format_summary, summarize

__all__ = [
    "SIMULATION_ONLY_SECTIONS",
    "Criterion",
    "Dimension",
    "Run",
    "Sweep",
    "SweepError",
    "SweepOutcome",
    "SweepProgress",
    "default_sweep",
    "expand",
    "failing_points",
    "format_summary",
    "load_sweep",
    "read_table",
    "register_kind",
    "robustness_sweep",
    "run_sweep",
    "summarize",
    "sweep_from_data",
]
