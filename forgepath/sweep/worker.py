"""What runs on a Dask worker: one run of a sweep, with the worker's caches.

Each worker process keeps

* its **plans**, by plan key (a plan is not picklable: its Ruckig pieces hold
  ``ruckig.Trajectory`` objects, so plans cannot be scattered; each worker plans a plan the
  first time one of its runs needs it, and every later run of that plan on the worker reuses
  it). A plan that fails is remembered as a failure, so its runs become error rows at once;
* its **scenario variants**, by scenario key (a variant that differs from its plan only in
  simulation-only sections is validated against the schema, and the plan's task, which the
  cell is built from, is rebuilt from it: :func:`with_scenario`);
* and, through the plan's robot, the **loaded dynamics** (``robot.dynamics()`` is a cached
  property of the robot). The generated dynamics and the controllers' compiled libraries are
  cached on disk (``FORGEPATH_CACHE_DIR``), so they are built once per machine (or once for
  all machines on shared storage), never once per run.

A run never raises: whatever fails (planning, an invalid variant, the controller, the
simulation) becomes a row with status ``error`` and the error's text. Only the loss of the
worker itself (a crash, a killed process, a lost machine) escapes, and Dask reruns the run
elsewhere.
"""

from __future__ import annotations

import dataclasses
import os
import socket
import time
import traceback
from collections import OrderedDict
from pathlib import Path
from typing import Any

PLAN_CACHE_SIZE = 8
SCENARIO_CACHE_SIZE = 64

_plans: "OrderedDict[str, Any]" = OrderedDict()
_scenarios: "OrderedDict[str, Any]" = OrderedDict()


@dataclasses.dataclass(frozen=True)
class PlanFailure:
    """Why a plan could not be made (kept in the cache like a plan)."""

    text: str


@dataclasses.dataclass(frozen=True)
class RunTask:
    """Everything a worker needs for one run (plain data: it is sent to the worker).

    Attributes:
        run: the Run (``forgepath.sweep.runs.Run``).
        planning: the document to plan; scenario: the run's own document.
        scenario_path: the scenario file (relative robot files resolve against its folder).
        jerk_limited: planning option; duration: simulated seconds (None: the whole plan).
        simulation_only: whether `scenario` differs from `planning` only in simulation-only
            sections (then it is validated against the schema alone).
    """

    run: Any
    planning: dict
    scenario: dict
    scenario_path: str
    jerk_limited: bool
    duration: float | None
    simulation_only: bool


def _remember(cache: OrderedDict, key: str, value: Any, size: int) -> Any:
    cache[key] = value
    cache.move_to_end(key)
    while len(cache) > size:
        cache.popitem(last=False)
    return value


def _error_text(exc: BaseException) -> str:
    text = str(exc).strip().splitlines()[0] if str(exc).strip() else ""
    return f"{type(exc).__name__}: {text}" if text else type(exc).__name__


def _scenario_error_text(exc) -> str:
    return f"{exc.key_path}: {exc.reason}" if exc.key_path else exc.reason


def _parse(document: dict, scenario_path: str):
    import yaml

    from forgepath.scenario import parse_scenario

    return parse_scenario(yaml.safe_dump(document, sort_keys=False), source=Path(scenario_path))


def plan_for(task: RunTask) -> tuple[Any, float]:
    """The run's plan (or PlanFailure) and the seconds spent planning it here (0 if cached)."""
    key = task.run.plan_key
    if key in _plans:
        _plans.move_to_end(key)
        return _plans[key], 0.0
    from forgepath.planner import plan
    from forgepath.scenario import ScenarioError

    tic = time.perf_counter()
    try:
        made = plan(_parse(task.planning, task.scenario_path), jerk_limited=task.jerk_limited)
        made.robot.dynamics()  # loaded once here, kept with the plan's robot
    except ScenarioError as exc:
        made = PlanFailure(f"planning: {_scenario_error_text(exc)}")
    except Exception as exc:  # noqa: BLE001 - a plan that cannot be made is an error row
        made = PlanFailure(f"planning: {_error_text(exc)}")
    return _remember(_plans, key, made, PLAN_CACHE_SIZE), time.perf_counter() - tic


def scenario_for(task: RunTask, plan) -> Any:
    """The run's own Scenario (the plan's, when the run's document is the plan's)."""
    run = task.run
    if run.scenario_key == run.plan_key or task.scenario == task.planning:
        return plan.scenario
    if run.scenario_key in _scenarios:
        _scenarios.move_to_end(run.scenario_key)
        return _scenarios[run.scenario_key]
    if task.simulation_only:
        from forgepath.scenario import Scenario

        scenario = Scenario.model_validate(task.scenario, context={"base_dir": Path(task.scenario_path).parent})
    else:
        scenario = _parse(task.scenario, task.scenario_path)
    return _remember(_scenarios, run.scenario_key, scenario, SCENARIO_CACHE_SIZE)


def with_scenario(plan, scenario):
    """`plan` for `scenario`, which differs from the plan's only in what planning never reads
    (``SIMULATION_ONLY_SECTIONS``): the plan's task (what the cell, the reference and the
    metrics use) is rebuilt from it around the same robot, trajectory and segment timings."""
    from forgepath.planner import cell_task

    task = cell_task(scenario, plan.robot, plan.trajectory, plan.segments)
    return dataclasses.replace(plan, scenario=scenario, task=task)


def safety_problems(result) -> list[str]:
    """What went wrong in a simulated run, in words: the command line's own safety checks
    (``forgepath.simulate.safety_problems``), so that a sweep's "pass" is what
    ``forgepath simulate`` would exit 0 for."""
    from forgepath.simulate import safety_problems as problems

    return problems(result)


def _worker_name() -> str:
    return f"{socket.gethostname()}:{os.getpid()}"


def execute(task: RunTask) -> dict:
    """Run one task: a dict with the run's metrics, events and timings, or its error."""
    tic, cpu = time.perf_counter(), time.process_time()
    run = task.run
    row: dict[str, Any] = {"run_id": run.run_id, "metrics": {}, "events": [], "error": None,
                           "plan_s": 0.0, "worker": _worker_name()}  # fmt: skip
    try:
        from pydantic import ValidationError

        from forgepath.scenario import ScenarioError
        from forgepath.simulate import simulate

        plan, row["plan_s"] = plan_for(task)
        if isinstance(plan, PlanFailure):
            row["error"] = plan.text
            return row
        try:
            scenario = scenario_for(task, plan)
        except ScenarioError as exc:
            row["error"] = f"scenario: {_scenario_error_text(exc)}"
            return row
        except ValidationError as exc:
            first = exc.errors(include_url=False)[0]
            where = ".".join(str(p) for p in first["loc"])
            row["error"] = f"scenario: {where}: {first['msg']}"
            return row
        if scenario is not plan.scenario:
            plan = with_scenario(plan, scenario)
        sim_tic = time.perf_counter()
        result = simulate(None, controller=run.controller, seed=run.noise_seed, plan=plan,
                          duration=task.duration, **_tuples(run.overrides))  # fmt: skip
        row["sim_s"] = time.perf_counter() - sim_tic
        row["metrics"] = {k: _number(v) for k, v in result.metrics.items()}
        row["events"] = safety_problems(result)
    except Exception as exc:  # noqa: BLE001 - a failing run is a row with its error
        row["error"] = _error_text(exc)
        row["traceback"] = traceback.format_exc(limit=-3)
    finally:
        row["wall_s"] = time.perf_counter() - tic
        row["cpu_s"] = time.process_time() - cpu  # this process's CPU time: all its threads
    return row


def _number(value: Any) -> Any:
    """A metric as the journal keeps it: numbers as floats; reports (the protective stop, the
    unplanned contacts: dicts and lists) as they are."""
    if isinstance(value, bool):
        return int(value)
    if isinstance(value, (int, float)) or hasattr(value, "item"):
        return float(value)
    return value


def _tuples(overrides: dict) -> dict:
    """JSON lists back to what the settings take (noise_wrench=(force, torque))."""
    return {k: tuple(v) if isinstance(v, list) else v for k, v in overrides.items()}


def warm_up() -> str:
    """Import what runs need (a worker's first run would otherwise pay for it); the worker's name."""
    import forgepath.planner  # noqa: F401 - imported for its side effect: loaded before the first run
    import forgepath.simulate  # noqa: F401

    return _worker_name()


__all__ = ["PlanFailure", "RunTask", "execute", "plan_for", "safety_problems", "warm_up"]
