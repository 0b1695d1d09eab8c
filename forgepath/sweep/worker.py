"""What runs on a Dask worker: the plans of a sweep, and its runs.

* **Plans** are tasks of their own (:func:`make_plan`, one per distinct plan key of a sweep):
  the runner submits each once and hands its future to every run of that plan, so Dask makes
  the plan on one worker and ships it (pickled: the Ruckig pieces compute their trajectories
  again from their inputs, see ``planning.trajectory.RuckigPiece``) to the workers whose runs
  need it; each worker unpickles it once and keeps it while its runs need it. If the worker
  holding a plan is lost, Dask makes it again. A plan that fails is a :class:`PlanFailure`,
  not an exception, so each of its runs becomes an error row at once. A plan made before the
  sweep (``run_sweep(plan=...)``) travels in a task too (:func:`given_plan`).
* A worker keeps its **scenario variants**, by scenario key (a variant that differs from its
  plan only in simulation-only sections is validated against the schema, and the plan's task,
  which the cell is built from, is rebuilt from it: :func:`with_scenario`);
* and, through the plan's robot, the **loaded dynamics** (``robot.dynamics()`` is a cached
  property of the robot, loaded where the plan is made and pickled with it). The generated
  dynamics and the controllers' compiled libraries are cached on disk
  (``FORGEPATH_CACHE_DIR``), so they are built once per machine (or once for all machines on
  shared storage), never once per run.

:func:`execute` without a plan (one run in this process, as ``bench/bench_sweep.py`` times
it) plans itself and keeps its plans per process (:func:`plan_for`).

A run never raises: whatever fails (planning, an invalid variant, the controller, the
simulation) becomes a row with status ``error``, the error's text and ``error_code``, the exit
code ``forgepath simulate`` would give it (BAD_INPUT: this point of the sweep cannot be planned
or is not a valid scenario; ENVIRONMENT; INTERNAL_ERROR: a bug, whose last frames the row
keeps as ``traceback``). Only the loss of the worker itself (a crash, a killed process, a lost
machine) escapes, and Dask reruns the run elsewhere.
"""

from __future__ import annotations

import dataclasses
import os
import socket
import time
import traceback
import uuid
from collections import OrderedDict
from pathlib import Path
from typing import Any

PLAN_CACHE_SIZE = 8
SCENARIO_CACHE_SIZE = 64

_plans: "OrderedDict[str, Any]" = OrderedDict()
_scenarios: "OrderedDict[str, Any]" = OrderedDict()


@dataclasses.dataclass(frozen=True)
class PlanFailure:
    """Why a plan could not be made (kept in the cache like a plan).

    Attributes:
        text: the error, one line; code: the ``ExitCode`` ``forgepath plan`` would exit with
            (BAD_INPUT: the scenario at this point cannot be planned; INTERNAL_ERROR: a bug);
        traceback: the last frames, for an internal error.
    """

    text: str
    code: int
    traceback: str | None = None


@dataclasses.dataclass(frozen=True)
class MadePlan:
    """A plan as a plan task returns it.

    Attributes:
        plan: the ``forgepath.planner.Plan``, or a :class:`PlanFailure`.
        seconds: time spent planning it.
        token: unique to this making of the plan (a plan Dask makes again after losing its
            worker has another), so the runner counts the plans really made; None for a plan
            given to the sweep (made before it).
    """

    plan: Any
    seconds: float
    token: str | None


@dataclasses.dataclass(frozen=True)
class PlanTask:
    """Everything a worker needs to make one plan (plain data).

    Attributes:
        plan_key: the plan's key (``forgepath.sweep.runs.plan_key``).
        planning: the document to plan; scenario_path: the scenario file (relative robot
            files resolve against its folder); jerk_limited: planning option.
    """

    plan_key: str
    planning: dict
    scenario_path: str
    jerk_limited: bool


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
    """Every problem of the run's scenario, ``key.path: reason`` each, in one row's line."""
    return "; ".join(f"{p.key_path}: {p.reason}" if p.key_path else p.reason for p in (exc, *exc.more))


def _classified(exc: BaseException) -> tuple[str, int, str | None]:
    """(text, exit code, traceback) of a run's error: the code ``forgepath simulate`` would
    exit with for it; an internal error (a bug) keeps its last frames, for the journal."""
    from forgepath.exit_codes import ExitCode, exit_code_of
    from forgepath.scenario import ScenarioError

    if isinstance(exc, ScenarioError):
        return _scenario_error_text(exc), int(ExitCode.BAD_INPUT), None
    code = exit_code_of(exc)
    if code is None:
        return _error_text(exc), int(ExitCode.INTERNAL_ERROR), traceback.format_exc(limit=-3)
    return _error_text(exc), int(code), None


def _parse(document: dict, scenario_path: str):
    import yaml

    from forgepath.scenario import parse_scenario

    return parse_scenario(yaml.safe_dump(document, sort_keys=False), source=Path(scenario_path))


def make_plan(task: PlanTask) -> MadePlan:
    """Plan `task` (a plan task of the sweep); a plan that cannot be made is a PlanFailure."""
    from forgepath.planner import plan

    tic = time.perf_counter()
    try:
        made = plan(_parse(task.planning, task.scenario_path), jerk_limited=task.jerk_limited)
        # Loaded here, kept with the plan's robot and pickled with it: the workers the plan is
        # sent to need not load it, and the robot does not change while it is being sent.
        made.robot.dynamics()
    except Exception as exc:  # noqa: BLE001 - a plan that cannot be made is an error row
        text, code, trace = _classified(exc)
        made = PlanFailure(f"planning: {text}", code, trace)
    return MadePlan(made, time.perf_counter() - tic, uuid.uuid4().hex)


def given_plan(made: MadePlan) -> MadePlan:
    """A plan made before the sweep, as the task its runs take (the scheduler keeps the task,
    so the plan is sent again if the worker holding it is lost)."""
    return made


def plan_task(task: RunTask) -> PlanTask:
    """What making the plan of `task` needs."""
    return PlanTask(task.run.plan_key, task.planning, task.scenario_path, task.jerk_limited)


def plan_for(task: RunTask) -> tuple[MadePlan, float]:
    """The run's plan made in this process, kept per process (a plan key's plan is made once):
    the plan and the seconds spent planning it in this call (0 if it was kept)."""
    key = task.run.plan_key
    if key in _plans:
        _plans.move_to_end(key)
        return _plans[key], 0.0
    made = _remember(_plans, key, make_plan(plan_task(task)), PLAN_CACHE_SIZE)
    return made, made.seconds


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


def execute(task: RunTask, made: MadePlan | None = None) -> dict:
    """Run one task on the plan `made` (a plan task's result; None: plan in this process, see
    :func:`plan_for`): a dict with the run's metrics, events and timings, or its error.

    ``plan_s`` is the time this call spent planning (0 on a plan made elsewhere), ``plan`` the
    (token, seconds) of the plan used, from which the runner counts the plans made."""
    tic, cpu = time.perf_counter(), time.process_time()
    run = task.run
    row: dict[str, Any] = {"run_id": run.run_id, "metrics": {}, "events": [], "error": None, "error_code": None,
                           "plan_s": 0.0, "worker": _worker_name()}  # fmt: skip
    try:
        from pydantic import ValidationError

        from forgepath.exit_codes import ExitCode
        from forgepath.scenario import ScenarioError
        from forgepath.simulate import simulate

        if made is None:
            made, row["plan_s"] = plan_for(task)
        row["plan"] = (made.token, made.seconds)
        plan = made.plan
        if isinstance(plan, PlanFailure):
            row["error"], row["error_code"], row["traceback"] = plan.text, plan.code, plan.traceback
            return row
        try:
            scenario = scenario_for(task, plan)
        except ScenarioError as exc:
            row["error"], row["error_code"] = f"scenario: {_scenario_error_text(exc)}", int(ExitCode.BAD_INPUT)
            return row
        except ValidationError as exc:
            first = exc.errors(include_url=False)[0]
            where = ".".join(str(p) for p in first["loc"])
            row["error"], row["error_code"] = f"scenario: {where}: {first['msg']}", int(ExitCode.BAD_INPUT)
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
        row["error"], row["error_code"], row["traceback"] = _classified(exc)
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


__all__ = ["MadePlan", "PlanFailure", "PlanTask", "RunTask", "execute", "given_plan", "make_plan", "plan_for",
           "plan_task", "safety_problems", "warm_up"]  # fmt: skip
