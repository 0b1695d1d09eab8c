"""`simulate`: a scenario's plan tracked by a controller in the simulated MuJoCo cell.

    import forgepath as fp
    res = fp.simulate("scenarios/deburr_casting.yaml", controller="hybrid", seed=0)
    res.metrics["rms_force_error_N"], res.log["force_n"], res.plan.trajectory.duration

    # noise, delay and rates are settings; other keywords go to the controller's factory
    res = fp.simulate(sc, controller="pid", noise_wrench=(2.0, 0.1), delay_samples=1, control_dt=0.002)

The same scenario, settings and seed give the same log (up to the wall-clock timings).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, fields, replace
from pathlib import Path
from typing import Any


from forgepath.control.cell import build_cell
from forgepath.control.metrics import compute_metrics
from forgepath.control.registry import factory
from forgepath.control.scene import CellOptions
from forgepath.control.simulation import SimulationSettings, run
from forgepath.control.simulation_log import SimulationLog
from forgepath.planning.cell_task import CellTask
from forgepath.robots import Robot

from .planner import Plan, plan as make_plan
from .scenario import Scenario, load_scenario

_SETTINGS_FIELDS = {f.name for f in fields(SimulationSettings)} - {"seed"}
_CELL_FIELDS = {f.name for f in fields(CellOptions)}


@dataclass(frozen=True)
class SimulationResult:
    """A simulated scenario.

    Attributes:
        robot: the robot simulated (tool frame at the scenario's TCP).
        metrics: figures of merit (``forgepath.control.metrics.compute_metrics``).
        log: everything recorded, one row per control step.
        plan: the plan the controller tracked.
        settings: the loop's settings (time steps, noise, delay, seed).
        cell_options: how the cell was modelled.
        controller: the controller object that ran.
    """

    robot: Robot
    metrics: dict[str, float]
    log: SimulationLog
    plan: Plan
    settings: SimulationSettings = SimulationSettings()
    cell_options: CellOptions = CellOptions()
    controller: Any = None


def _split_overrides(overrides: dict[str, Any]) -> tuple[dict, dict, dict]:
    settings = {k: v for k, v in overrides.items() if k in _SETTINGS_FIELDS}
    cell = {k: v for k, v in overrides.items() if k in _CELL_FIELDS}
    controller = {k: v for k, v in overrides.items() if k not in _SETTINGS_FIELDS | _CELL_FIELDS}
    return settings, cell, controller


def _reference(task: CellTask, control_dt: float):
    try:
        from forgepath.control.reference import ReferenceGenerator
    except ImportError as exc:
        raise RuntimeError(f"forgepath.control.reference.ReferenceGenerator is not available ({exc})") from None
    return ReferenceGenerator(task, period=control_dt)


def simulate(
    scenario: Scenario | str | Path | None,
    controller: str | Any = "hybrid",
    seed: int = 0,
    plan: Plan | None = None,
    duration: float | None = None,
    progress: "Callable[[float, float], None] | None" = None,
    **overrides: Any,
) -> SimulationResult:
    """Plan `scenario` (unless `plan` is given) and run `controller` on it in MuJoCo.

    Args:
        scenario: a Scenario, a scenario file, or None when `plan` is given.
        controller: a registered name ("hybrid", "pid", "ctc", see
            ``forgepath.control.registry``) or a controller object
            (``compute(t, measurement, reference) -> tau``).
        seed: seed of the measurement noise.
        plan: a plan of the scenario, to skip planning (planning with jerk limits takes ~20 s).
        duration: simulated time, s; default the trajectory's duration.
        progress: optional ``progress(t, duration)`` callback in simulated seconds (the CLI's
            progress bar); the library itself prints nothing.
        **overrides: ``SimulationSettings`` fields (physics_dt, control_dt, noise_q, noise_qd,
            noise_wrench, delay_samples, hold_speed_fraction), ``CellOptions`` fields
            (tip_radius, friction, surface_frequency_hz, ...); any other keyword is a controller
            option, passed as a dict to the controller's factory.

    Raises:
        KeyError: `controller` is a name no controller is registered under.
        TypeError: controller options were given with a controller object.
        ValueError: `plan` is of another scenario than `scenario`.
    """
    if plan is None:
        if scenario is None:
            raise ValueError("give a scenario or a plan")
        plan = make_plan(scenario if isinstance(scenario, Scenario) else load_scenario(scenario))
    elif scenario is not None:
        name = scenario.name if isinstance(scenario, Scenario) else load_scenario(scenario).name
        if name != plan.scenario.name:
            raise ValueError(f"plan is of scenario '{plan.scenario.name}', not '{name}'")

    settings_overrides, cell_overrides, controller_options = _split_overrides(overrides)
    settings = replace(SimulationSettings(seed=seed), **settings_overrides)
    cell_options = CellOptions(**cell_overrides)
    if isinstance(controller, str):  # a factory gets the whole Plan (its CellTask attributes and more)
        controller = factory(controller)(plan, controller_options)
    elif controller_options:
        raise TypeError(
            f"unknown options {', '.join(sorted(controller_options))}: controller options go to a named "
            "controller's factory; configure a controller object yourself"
        )

    task = plan.task  # the cell, reference and metrics get the plan's plain values, not the scenario
    cell = build_cell(task.robot, task.surfaces, cell_options)
    reference = _reference(task, settings.control_dt)
    log = run(cell, controller, reference, task.trajectory.duration if duration is None else float(duration),
              settings, payload_schedule=task.trajectory.payload, progress=progress)  # fmt: skip
    metrics = compute_metrics(log, task.robot, task.segments)
    return SimulationResult(plan.robot, metrics, log, plan, settings, cell_options, controller)


__all__ = ["SimulationResult", "simulate"]
