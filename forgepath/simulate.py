"""`simulate`: a scenario's plan tracked by a controller in the simulated MuJoCo cell.

    import forgepath as fp
    res = fp.simulate("scenarios/deburr_casting.yaml", controller="hybrid", seed=0)
    res.metrics["rms_force_error_N"], res.log["force_n"], res.plan.trajectory.duration

    # noise, delay and rates are settings; other keywords go to the controller's factory
    res = fp.simulate(sc, controller="pid", noise_wrench=(2.0, 0.1), delay_samples=1, control_dt=0.002)

    # faults: the scenario's `faults:` section by default; or fault values, or their YAML mappings
    res = fp.simulate(sc, controller="pid", faults=[{"kind": "ft_freeze", "at": "2 s", "duration": "0.5 s"}])

The same scenario, settings and seed give the same log (up to the wall-clock timings).
"""

from __future__ import annotations

import logging
from collections.abc import Callable, Sequence
from dataclasses import dataclass, fields, replace
from pathlib import Path
from typing import Any

import numpy as np

from forgepath.control import faults as control_faults
from forgepath.control.cell.cell import build_cell
from forgepath.control.cell.scene import PLATE_MASS_MAX, CellOptions, stiff_surface_step
from forgepath.control.hybrid import step_status
from forgepath.control.simulation.log import SimulationLog
from forgepath.control.simulation.loop import SimulationSettings, run
from forgepath.control.simulation.metrics import compute_metrics
from forgepath.planning.task.cell_task import CellTask
from forgepath.robots import Robot

from .controllers import build_controller
from .planner import Plan, plan_given, stop_refusal
from .scenario import Scenario
from .scenario.schema import FaultSpec

logger = logging.getLogger(__name__)

_SETTINGS_FIELDS = {f.name for f in fields(SimulationSettings)} - {"seed"}
_CELL_FIELDS = {f.name for f in fields(CellOptions)}


@dataclass(frozen=True)
class SimulationResult:
    """A simulated scenario.

    Attributes:
        robot: the robot simulated (tool frame at the scenario's TCP).
        metrics: figures of merit (``forgepath.control.simulation.metrics.compute_metrics``).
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


def _stiff_surface_step(plan: Plan, settings: dict, cell: dict) -> None:
    """A stiff die the plan presses on is simulated at a smaller physics step (unless the step
    or the plates' frequency is given): at 1 ms its plate would weigh tonnes (3958 kg at 1e9
    N/m), a heavy mass on a spring rather than the elastic contact of a die
    (docs/force_control.md)."""
    if "physics_dt" in settings or "surface_frequency_hz" in cell or not plan.task.surfaces:
        return
    pressed = {c.surface for c in plan.contacts if c is not None}  # a fixture's stiffness is not the die's
    if not pressed:
        return
    control_dt = float(settings.get("control_dt", SimulationSettings().control_dt))
    name, surface = max(((n, plan.task.surfaces[n]) for n in pressed), key=lambda item: item[1].stiffness)
    step = stiff_surface_step(surface.stiffness, control_dt)
    if step is not None:
        settings["physics_dt"], cell["surface_frequency_hz"] = step
        logger.info("surface '%s' (%.3g N/m): physics step %.3g us, so that its plate stays below %g kg",
                    name, surface.stiffness, step[0] * 1e6, PLATE_MASS_MAX)  # fmt: skip


def _stops_of(plan: Plan, controller: Any) -> Plan:
    """The plan, its protective stops checked again with `controller`'s own stop limits where
    they differ from those `plan` checked (``--set controller.fallback.stop_acceleration_fraction``:
    a gentler stop brakes farther). A ScenarioError where one would then break the clearance or a
    joint range, unless the plan was made with ``allow_collisions``."""
    fallback = getattr(getattr(controller, "settings", None), "fallback", None)
    if plan.stops is None or fallback is None:  # not checked, or a controller without the C step's stop
        return plan
    from forgepath.control.hybrid.fallback import stop_limits
    from forgepath.control.hybrid.stop_envelope import check_stop_envelope
    from forgepath.planning.collision.task import task_checker

    if np.array_equal(stop_limits(plan.robot, fallback)[1], plan.stops.stop_acceleration):
        return plan
    stops = check_stop_envelope(plan.task, task_checker(plan.task), controller.binding.lib, fallback)
    if stops.problems() and not plan.collisions_allowed:
        hint = (f"(braking with the controller's stop_acceleration_fraction {fallback.stop_acceleration_fraction:g}, "
                "not the plan check's default; --set controller.fallback.stop_acceleration_fraction)")  # fmt: skip
        raise stop_refusal(plan.scenario, plan.task, stops, hint)
    logger.info("%s: protective stops checked again with the controller's stop limits: %d stops, least clearance %.1f mm",
                plan.scenario.name, stops.stops, stops.min_clearance * 1e3)  # fmt: skip
    return replace(plan, stops=stops)


def _reference(task: CellTask, control_dt: float):
    try:
        from forgepath.control.simulation.reference import ReferenceGenerator
    except ImportError as exc:
        raise RuntimeError(
            f"forgepath.control.simulation.reference.ReferenceGenerator is not available ({exc})"
        ) from None
    return ReferenceGenerator(task, period=control_dt)


def _fault_value(spec: Any, scenario: Scenario, index: int, robot: Robot) -> Any:
    """A scenario fault (schema model) as the control layer's fault value (SI, joints from 0).

    Names and joint numbers are checked against the scenario and robot here, pointing at the
    scenario's line when it came from a file."""
    surface = getattr(spec, "surface", None)
    if surface is not None and surface not in scenario.surfaces:
        defined = ", ".join(scenario.surfaces) or "none defined"
        raise scenario.error_at_key(("faults", index, "surface"), f"unknown surface '{surface}' (surfaces: {defined})")
    for key in ("joint", "joints"):
        value = getattr(spec, key, None)
        for joint in value if isinstance(value, tuple) else () if value is None else (value,):
            if not 1 <= joint <= robot.nq:
                raise scenario.error_at_key(
                    ("faults", index, key), f"joint {joint} does not exist (joints 1..{robot.nq})"
                )
    fields = {k: getattr(spec, k) for k in type(spec).model_fields if k != "kind" and getattr(spec, k) is not None}
    kind = spec.kind
    if kind == "ft_bias_drift":
        fields["rate"] = (*fields.pop("force_rate"), *fields.pop("torque_rate"))
    elif kind == "encoder_noise_burst" and "joints" in fields:
        fields["joints"] = tuple(j - 1 for j in fields["joints"])
    elif kind == "encoder_jump":
        fields["joint"] -= 1
    elif kind == "unplanned_obstacle":
        fields["size"] = (fields.pop("radius"),) if spec.shape == "sphere" else fields["size"]
    return control_faults.FAULT_TYPES[kind](**fields)


def _faults(faults: Any, scenario: Scenario, robot: Robot) -> list:
    """The run's control fault values: the scenario's section (None) or the given list of fault
    values, schema models or their YAML mappings ({"kind": "ft_freeze", "at": "2 s", ...})."""
    from pydantic import TypeAdapter, ValidationError

    if faults is None:
        return [_fault_value(spec, scenario, i, robot) for i, spec in enumerate(scenario.faults)]
    out = []
    for i, fault in enumerate(faults):
        if isinstance(fault, control_faults.Fault):
            out.append(fault)
            continue
        if isinstance(fault, dict):
            try:
                fault = TypeAdapter(FaultSpec).validate_python(fault)
            except ValidationError as exc:
                first = exc.errors(include_url=False)[0]
                where = ".".join(str(p) for p in first["loc"] if not str(p).startswith("kind:"))
                raise ValueError(f"faults[{i}]{'.' + where if where else ''}: {first['msg']}") from None
        out.append(_fault_value(fault, scenario, i, robot))
    return out


def simulate(
    scenario: Scenario | Plan | str | Path | None,
    controller: str | Any = "hybrid",
    seed: int = 0,
    plan: Plan | None = None,
    duration: float | None = None,
    progress: "Callable[[float, float], None] | None" = None,
    faults: "Sequence[Any] | None" = None,
    **overrides: Any,
) -> SimulationResult:
    """Plan `scenario` (unless `plan` is given) and run `controller` on it in MuJoCo.

    Args:
        scenario: a Scenario, a scenario file, a Plan (``fp.simulate(plan)``: the same as
            ``plan=plan``), or None when `plan` is given.
        controller: a registered name ("hybrid", "pid", "ctc", see
            ``forgepath.control.registry``) or a controller object
            (``compute(t, measurement, reference) -> tau``).
        seed: seed of the measurement noise.
        plan: a plan of the scenario, to skip planning (planning with jerk limits takes ~20 s).
        duration: simulated time, s; default the trajectory's duration.
        progress: optional ``progress(t, duration)`` callback in simulated seconds (the CLI's
            progress bar); the library itself prints nothing.
        faults: faults to inject (issue 14): None (default) takes the scenario's ``faults:``
            section; otherwise a list (``[]``: none) of ``forgepath.control.faults`` values,
            scenario fault models, or their YAML mappings (``{"kind": "surface_removed",
            "surface": "workpiece", "at": "3 s"}``). They are seeded by `seed`; the log's
            ``fault_active`` and ``metrics["faults"]`` say when they acted.
        **overrides: ``SimulationSettings`` fields (physics_dt, control_dt, noise_q, noise_qd,
            noise_wrench, delay_samples, hold_speed_fraction), ``CellOptions`` fields
            (tip_radius, friction, surface_frequency_hz, ...); any other keyword is a controller
            option, passed as a dict to the controller's factory.

    Raises:
        KeyError: `controller` is a name no controller is registered under.
        TypeError: controller options were given with a controller object, or `scenario` is
            none of the types above.
        ValueError: no plan, the plan given twice, `plan` of another scenario than `scenario`,
            or an invalid fault mapping.
        ScenarioError: a fault names an unknown surface or joint (with the scenario's line).
    """
    plan = plan_given(scenario, plan)

    settings_overrides, cell_overrides, controller_options = _split_overrides(overrides)
    _stiff_surface_step(plan, settings_overrides, cell_overrides)
    settings = replace(SimulationSettings(seed=seed), **settings_overrides)
    cell_options = CellOptions(**cell_overrides)
    if isinstance(controller, str):  # a factory gets the whole Plan (its CellTask attributes and more)
        controller = build_controller(plan, controller, controller_options)
        plan = _stops_of(plan, controller)
    elif controller_options:
        raise TypeError(
            f"unknown options {', '.join(sorted(controller_options))}: controller options go to a named "
            "controller's factory; configure a controller object yourself"
        )

    task = plan.task  # the cell, reference and metrics get the plan's plain values, not the scenario
    injected = _faults(faults, plan.scenario, task.robot)
    obstacles = [f for f in injected if isinstance(f, control_faults.UnplannedObstacle)]
    cell = build_cell(task.robot, task.surfaces, cell_options, obstacles=obstacles, task=task)
    reference = _reference(task, settings.control_dt)
    log = run(cell, controller, reference, task.trajectory.duration if duration is None else float(duration),
              settings, payload_schedule=task.trajectory.payload, progress=progress, faults=injected)  # fmt: skip
    metrics = compute_metrics(log, task.robot, task.segments)
    return SimulationResult(plan.robot, metrics, log, plan, settings, cell_options, controller)


def safety_problems(result: SimulationResult) -> list[str]:
    """What went wrong in a simulated run, in words (empty: nothing): divergence, non-finite
    torque commands, failed QP solves (each held by the fallback for one control period; as
    many in a row as ``failures_before_stop`` make the protective stop), joint limit violations,
    a protective stop, unplanned contacts. The CLI exits with the safety code when this is not
    empty; a sweep's "pass" requires it empty."""
    m = result.metrics
    problems = []
    if m.get("diverged"):
        problems.append(f"the simulation diverged at t = {result.log.diverged_at:.3f} s")
    if m.get("nan_hold_s", 0.0) > 0:
        problems.append(f"non-finite torque commands for {m['nan_hold_s']:.3f} s (held and damped)")
    if (failed := m.get("failed_solves")) and np.isfinite(failed):
        times = result.log["t"][result.log.controller_info["status"] == step_status.QP_FAILED]
        many = failed > 1
        problems.append(f"{int(failed)} failed QP solve{'s' if many else ''} held by the fallback for one control "
                        f"period{' each' if many else ''} (first at t = {times[0]:.3f} s; the step's qp_status and "
                        "qp_iterations are in the log)")  # fmt: skip
    if m.get("joint_limit_violations", 0) > 0:
        problems.append(f"{int(m['joint_limit_violations'])} joint limit violations")
    if (stop := m.get("protective_stop")) is not None:
        unit = f" {stop['unit']}" if stop.get("unit") else ""
        if stop["kind"] == "stop_requested":
            problems.append(f"protective stop (stop_requested) at t = {stop['t']:.3f} s: asked for by the cell, "
                            f"joint {stop['index'] + 1} at {stop['value']:.3g} rad/s")  # fmt: skip
        elif stop["kind"] == "implied_force":
            side = (
                "beyond the force limit"
                if stop["index"] < 0
                else "as far below the plan's force as the limit is above it"
            )
            problems.append(f"protective stop (implied_force) at t = {stop['t']:.3f} s: the joint torques imply "
                            f"{stop['value']:.4g} N pressed, {side} ({stop['threshold']:.4g} N), where the F/T "
                            "reading is not: the reading is off (a bias drifting)")  # fmt: skip
        else:
            problems.append(f"protective stop ({stop['kind']}) at t = {stop['t']:.3f} s: {stop['value']:.4g}{unit} "
                            f"(threshold {stop['threshold']:.4g}{unit})")  # fmt: skip
        if (halted := m.get("program_halted_at_s")) is not None:
            problems[-1] += (
                f"; the cell's program halted with it (its picks, places and pours from t = {halted:.3f} s not made)"
            )
    for c in m.get("unplanned_contacts", ()):
        problems.append(f"unplanned contact {c['bodies'][0]} / {c['bodies'][1]} at t = {c['t_first']:.3f}"
                        f"..{c['t_last']:.3f} s, peak {c['peak_force_N']:.1f} N")  # fmt: skip
    return problems


__all__ = ["SimulationResult", "safety_problems", "simulate"]
