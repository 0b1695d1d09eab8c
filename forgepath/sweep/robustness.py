"""The robustness part of a report: the default sweep of a run's scenario, on the run's plan.

    from forgepath.sweep import robustness_sweep
    outcome = robustness_sweep(scenario, "out/deburr_casting/robustness", plan=planned)
    outcome.summary["pass_rate"], outcome.figures     # summary.json, plots/*.png

``forgepath run --sweep`` calls :func:`robustness_sweep` into ``<report>/robustness/`` (inside
the report folder before it is renamed into place) with the plan it has just made, so the sweep
plans nothing; ``forgepath.report_html`` shows the folder's summary.json, plots and results.csv
as the page's "Robustness" section. A pass rate below 100 % is logged as a warning naming the
failing points; it does not change the run's exit code.
"""

from __future__ import annotations

import logging
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

from .default import default_sweep
from .dimensions import format_value
from .runner import SweepOutcome, SweepProgress, run_sweep
from .spec import Sweep

_log = logging.getLogger(__name__)

WARNED_POINTS = 8  # failing points named in the warning; the rest are counted


def failing_points(records: list[dict], sweep: Sweep) -> list[str]:
    """Each design point with a run that did not pass, in design order, in words: its values,
    how many of its runs did not pass and why (the failed criteria, events or errors), e.g.
    ``stiffness_scale=0.5, noise_wrench=[2.0, 0.1]: 2 of 2 runs did not pass (rms_force_error_N)``.

    `records` must be judged (``SweepOutcome.records``)."""
    by_point: dict[int, list[dict]] = {}
    for record in records:
        by_point.setdefault(record["point"], []).append(record)
    out = []
    for point in sorted(by_point):
        runs = by_point[point]
        bad = [r for r in runs if r["status"] != "pass"]
        if not bad:
            continue
        params = runs[0].get("params") or {}
        values = ", ".join(f"{d.key}={format_value(params.get(d.key), d.unit)}" for d in sweep.dimensions)
        why: dict[str, None] = {}
        for r in bad:
            for part in (r.get("reason") or r["status"]).split("; "):
                name = part.split(" ", 1)[0]
                why[name if name in sweep.criteria or name in (r.get("metrics") or {}) else part] = None
        out.append(f"{values or 'nominal'}: {len(bad)} of {len(runs)} runs did not pass ({', '.join(why)})")
    return out


def robustness_sweep(
    scenario,
    folder: str | Path,
    *,
    plan=None,
    seeds: int = 2,
    duration: float | None = None,
    n_workers: int | None = None,
    scheduler: str | None = None,
    client=None,
    progress: Callable[[SweepProgress], None] | None = None,
    values: Mapping[str, Any] | None = None,
) -> SweepOutcome:
    """Run :func:`~forgepath.sweep.default_sweep` of `scenario` (jerk-limited, the hybrid
    controller) into `folder`, plots included, and warn (logging) when not every run passed.

    Args:
        scenario: the scenario file, or a Scenario loaded from one.
        folder: the sweep folder (``<report>/robustness``): new or empty (or this same sweep,
            resumed).
        plan: the jerk-limited ``Plan`` of `scenario` if already made (``forgepath run``'s):
            the sweep then plans nothing.
        seeds, duration: the default sweep's replicate seeds and simulated seconds per run
            (default: the whole plan).
        n_workers, scheduler, client, progress: as for :func:`~forgepath.sweep.run_sweep`.
        values: key path -> value set in every run (``forgepath run --set``'s; `plan` must be
            the plan of the scenario with them).

    Returns:
        The sweep's outcome (``summary``: summary.json; ``figures``: plots/*.png).
    """
    sweep = default_sweep(scenario, seeds=seeds, duration=duration, values=values)
    outcome = run_sweep(sweep, folder, plan=plan, n_workers=n_workers, scheduler=scheduler, client=client,
                        progress=progress)  # fmt: skip
    points = failing_points(outcome.records, sweep)
    if points:
        summary = outcome.summary
        more = len(points) - WARNED_POINTS
        named = "; ".join(points[:WARNED_POINTS]) + (f"; and {more} more points" if more > 0 else "")
        _log.warning("%s: robustness pass rate %.1f %% (%d of %d runs passed); failing points: %s",
                     sweep.name, 100 * (summary["pass_rate"] or 0.0), summary["passed"], summary["runs"], named)  # fmt: skip
    return outcome


__all__ = ["failing_points", "robustness_sweep"]
