"""``default_sweep(scenario)``: a small robustness sweep any scenario can be given, for reports.

    sweep = default_sweep("scenarios/deburr_casting.yaml")
    outcome = run_sweep(sweep, "out/deburr_casting/robustness")

What it varies (no dimension that needs another plan: the whole sweep shares one plan):

* if the task presses on a surface, the stiffness the controller assumes, half, equal to and
  twice the cell's (``stiffness_scale``);
* the controller's model of the links, as written and 20 % heavier (``model_mass_scale``);
* the wrist force/torque sensor's noise, none and 2 N / 0.1 N m (``noise_wrench``);
* 2 seeds, the hybrid controller.

Pass criteria: RMS position error <= 1 mm, and, if the task has contact, RMS normal force
error <= 5 % of the largest force setpoint. 24 runs with contact, 8 without.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

from forgepath.scenario import Scenario, load_scenario
from forgepath.scenario.schema import ForceHold, ForceRamp

from .spec import Sweep, sweep_from_data

POSITION_TOLERANCE_MM = 1.0
FORCE_TOLERANCE_FRACTION = 0.05


def _contacts(scenario: Scenario) -> tuple[list[str], float]:
    """The surfaces pressed on (in order) and the largest force setpoint, N."""
    surfaces: list[str] = []
    peak = 0.0
    for segment in scenario.segments:
        contact = getattr(segment, "contact", None)
        if contact is None:
            continue
        if contact.surface not in surfaces:
            surfaces.append(contact.surface)
        force = contact.force
        if isinstance(force, ForceHold):
            peak = max(peak, force.value)
        elif isinstance(force, ForceRamp):
            peak = max(peak, force.initial, force.final)
    return surfaces, peak


def default_sweep(scenario: str | Path | Scenario, seeds: int = 2, duration: float | None = None,
                  controllers: tuple[str, ...] = ("hybrid",), jerk_limited: bool = True,
                  values: Mapping[str, Any] | None = None) -> Sweep:  # fmt: skip
    """The default robustness sweep of `scenario` (a file, or a Scenario loaded from one).

    Args:
        scenario: the scenario file, or a Scenario read from a file.
        seeds: replicate seeds per point.
        duration: simulated seconds per run (default: the whole plan).
        controllers: the controllers run at every point.
        jerk_limited: plan with jerk limits (as ``forgepath run`` does).
        values: key path -> value set in every run (the sweep file's ``set:``; ``forgepath run
            --set``'s values); a default dimension they name is not varied.
    """
    if isinstance(scenario, Scenario):
        source = getattr(scenario, "_source", None)
        if source is None:
            raise ValueError("default_sweep needs the scenario's file: load it with load_scenario, or pass the path")
        loaded, path = scenario, Path(source)
    else:
        path = Path(scenario)
        loaded = load_scenario(path)
    surfaces, peak = _contacts(loaded)
    dimensions: dict = {"stiffness_scale": [0.5, 1.0, 2.0]} if surfaces else {}
    dimensions["model_mass_scale"] = [1.0, 1.2]
    dimensions["noise_wrench"] = [[0.0, 0.0], [2.0, 0.1]]
    for key in values or {}:  # a value set for every run is no longer varied
        dimensions.pop(key, None)
    metrics: dict = {"rms_position_error_mm": {"max": POSITION_TOLERANCE_MM}}
    if peak > 0:
        metrics["rms_force_error_N"] = {"max": round(FORCE_TOLERANCE_FRACTION * peak, 6)}
    data = {
        "name": f"{loaded.name}_robustness",
        "scenario": str(path),
        "planning": {"jerk_limited": jerk_limited},
        "controllers": list(controllers),
        "seeds": seeds,
        "dimensions": dimensions,
        "metrics": metrics,
    }
    if duration is not None:
        data["duration"] = f"{float(duration)!r} s"
    if values:
        data["set"] = dict(values)
    return sweep_from_data(data, scenario_path=path)


__all__ = ["default_sweep"]
