"""A sweep expanded into runs: design points, scenario variants, plan keys, run ids and seeds.

Every run is keyed by a stable id, a hash of everything that decides its result: the plan key,
the run's scenario variant, its simulation keywords, the controller, the replicate seed and
the duration. The same sweep therefore has the same run ids on any machine and in any order,
which is what resuming (skip the ids done) and the final table (sorted by id) rely on.

* **Plan key**: a hash of the scenario document with its simulation-only sections
  (``SIMULATION_ONLY_SECTIONS``: the future ``faults``) left as the nominal scenario has them,
  and the planning options.
  Runs with equal plan keys share one plan, made once per sweep (see :mod:`.worker`).
* **Noise seed**: the seed passed to ``forgepath.simulate``, drawn with
  ``numpy.random.SeedSequence`` from a hash of the run's condition and replicate seed. The
  controller is not part of it, so the controllers compared at one point of one replicate see
  the same sensor noise (a paired comparison).
"""

from __future__ import annotations

import copy
import itertools
import json
from dataclasses import dataclass, field
from typing import Any, Callable

import numpy as np
import yaml

from forgepath.scenario import ScenarioError, parse_scenario

from .dimensions import (
    SIMULATION_ONLY_SECTIONS,
    DimensionError,
    apply,
    check_simulation_values,
    format_key_path,
    format_value,
)
from .spec import Sweep, stable_hash


@dataclass(frozen=True)
class Run:
    """One simulated run of a sweep.

    Attributes:
        run_id: stable id (16 hex digits).
        plan_key: the plan it tracks.
        scenario_key: hash of its scenario document.
        point: index of its design point (its dimension values) in :func:`design_points`.
        controller: controller name.
        seed: the replicate seed (the sweep's ``seeds``).
        noise_seed: the seed given to ``forgepath.simulate``.
        params: dimension key -> value (SI; offsets and factors for relative dimensions).
        overrides: keywords for ``forgepath.simulate`` (settings, cell and controller options).
    """

    run_id: str
    plan_key: str
    scenario_key: str
    point: int
    controller: str
    seed: int
    noise_seed: int
    params: dict = field(hash=False)
    overrides: dict = field(hash=False)


@dataclass(frozen=True)
class Expansion:
    """Every run of a sweep, with the scenario documents they need.

    Attributes:
        runs: in design order (point, controller, seed).
        scenarios: scenario key -> the run's scenario document.
        plans: plan key -> the document to plan (simulation-only sections nominal).
        points: the design points (dimension key -> value).
    """

    runs: tuple[Run, ...]
    scenarios: dict[str, dict]
    plans: dict[str, dict]
    points: tuple[dict, ...]


def _unit_samples(sweep: Sweep, n_dims: int) -> np.ndarray:
    sampling = sweep.sampling
    if sampling.method == "random":
        return np.random.default_rng(sampling.seed).random((sampling.count, n_dims))
    from scipy.stats import qmc

    try:
        sampler = qmc.LatinHypercube(d=n_dims, rng=sampling.seed)
    except TypeError:  # scipy < 1.15 names it seed
        sampler = qmc.LatinHypercube(d=n_dims, seed=sampling.seed)
    return sampler.random(sampling.count)


def design_points(sweep: Sweep) -> tuple[dict, ...]:
    """The dimension values of every point: the grid dimensions' product (in the order they
    are written), crossed with the sampled dimensions' `sampling.count` points."""
    grid = [d for d in sweep.dimensions if not d.sampled]
    sampled = [d for d in sweep.dimensions if d.sampled]
    samples: list[dict] = [{}]
    if sampled:
        u = _unit_samples(sweep, len(sampled))
        samples = [{d.key: d.from_unit(float(x)) for d, x in zip(sampled, row)} for row in u]
    points = []
    for values in itertools.product(*(d.values for d in grid)):
        for sample in samples:
            point = dict(zip((d.key for d in grid), values))
            point.update(sample)
            points.append({d.key: point[d.key] for d in sweep.dimensions})
    return tuple(points)


def _apply_all(sweep: Sweep, point: dict) -> tuple[dict, dict]:
    """(scenario document, simulate keywords) of a design point, `set:` values first."""
    data = copy.deepcopy(sweep.scenario_data)
    overrides: dict = {}
    for fixed in sweep.fixed:
        apply(fixed.target, fixed.value, data, overrides, fixed.unit)
    for dimension in sweep.dimensions:
        apply(dimension.target, point[dimension.key], data, overrides, dimension.unit, dimension.relative)
    return data, overrides


def planning_document(sweep: Sweep, data: dict) -> dict:
    """`data` with its simulation-only sections as the nominal scenario has them."""
    planning = dict(data)
    for section in SIMULATION_ONLY_SECTIONS:
        if section in sweep.scenario_data:
            planning[section] = sweep.scenario_data[section]
        else:
            planning.pop(section, None)
    return planning


def plan_key(sweep: Sweep, planning: dict) -> str:
    return stable_hash({"scenario": planning, "jerk_limited": sweep.jerk_limited})


def nominal_plan_key(sweep: Sweep) -> str:
    """The plan key of the sweep's scenario as the sweep file gives it (its ``set:`` values
    applied, no dimension): the plan of every run whose dimensions leave planning alone."""
    return plan_key(sweep, planning_document(sweep, _fixed_only(sweep)))


def _jsonable(value: Any) -> Any:
    return json.loads(json.dumps(value, default=list))


def expand(sweep: Sweep) -> Expansion:
    """Every run of `sweep` (points x controllers x seeds)."""
    points = design_points(sweep)
    runs, scenarios, plans = [], {}, {}
    for index, point in enumerate(points):
        data, overrides = _apply_all(sweep, point)
        scenario_key = stable_hash(data)
        planning = planning_document(sweep, data)
        key = plan_key(sweep, planning)
        scenarios.setdefault(scenario_key, data)
        plans.setdefault(key, planning)
        overrides = _jsonable(overrides)
        condition = {"plan": key, "scenario": scenario_key, "overrides": overrides, "duration": sweep.duration}
        for seed in sweep.seeds:
            entropy = int(stable_hash({**condition, "seed": seed}, 32), 16)
            noise_seed = int(np.random.SeedSequence(entropy).generate_state(1, dtype=np.uint32)[0])
            for controller in sweep.controllers:
                run_id = stable_hash({**condition, "seed": seed, "controller": controller})
                runs.append(
                    Run(run_id, key, scenario_key, index, controller, int(seed), noise_seed, dict(point), overrides)
                )
    ids = [r.run_id for r in runs]
    if len(set(ids)) != len(ids):  # two points giving the same run (e.g. repeated values)
        seen: dict[str, int] = {}
        for r in runs:
            if r.run_id in seen:
                raise DimensionError(
                    f"design points {seen[r.run_id]} and {r.point} are the same run: a dimension repeats a value"
                )
            seen[r.run_id] = r.point
    return Expansion(tuple(runs), scenarios, plans, points)


def validate_document(data: dict, sweep: Sweep) -> None:
    """Load a scenario variant as ``forgepath.load_scenario`` would (schema and whole-task
    checks); relative robot files resolve against the scenario's folder.

    Raises:
        ScenarioError: from the variant, its key path in the scenario document.
    """
    parse_scenario(yaml.safe_dump(data, sort_keys=False), source=sweep.scenario_path)


def check_variants(sweep: Sweep, fail: Callable[[tuple, str], Exception]) -> None:
    """Catch sweep-file mistakes before any run: every ``set:`` value, and each dimension's
    first and last value (its range's ends) alone, must give a loadable scenario, and every
    value of a simulation setting valid settings. Other combinations are checked where they
    run (a bad one is an error row); controller options are checked by the controllers."""
    fixed_overrides: dict = {}
    for fixed in sweep.fixed:
        if fixed.target.kind == "simulation":
            apply(fixed.target, fixed.value, {}, fixed_overrides, fixed.unit)
    try:
        check_simulation_values(fixed_overrides)
    except DimensionError as exc:
        raise fail(("set",), str(exc)) from None
    for dimension in sweep.dimensions:
        if dimension.target.kind != "simulation":
            continue
        for value in (dimension.low, dimension.high) if dimension.sampled else dimension.values:
            overrides = dict(fixed_overrides)
            apply(dimension.target, value, {}, overrides, dimension.unit)
            try:
                check_simulation_values(overrides)
            except DimensionError as exc:
                raise fail(("dimensions", dimension.key), f"at {format_value(value, dimension.unit)}: {exc}") from None
    if any(f.target.kind == "scenario" for f in sweep.fixed):
        try:
            validate_document(_fixed_only(sweep), sweep)
        except ScenarioError as exc:
            key = next(f.key for f in sweep.fixed if f.target.kind == "scenario")
            raise fail(("set", key), f"the scenario with these values: {_where(exc)}") from None
    for dimension in sweep.dimensions:
        if dimension.target.kind != "scenario":
            continue
        ends = (dimension.low, dimension.high) if dimension.sampled else (dimension.values[0], dimension.values[-1])
        for value in dict.fromkeys(ends):
            data = _fixed_only(sweep)
            apply(dimension.target, value, data, {}, dimension.unit, dimension.relative)
            try:
                validate_document(data, sweep)
            except ScenarioError as exc:
                where = _where(exc, dimension.target.path)
                raise fail(
                    ("dimensions", dimension.key), f"at {format_value(value, dimension.unit)}: {where}"
                ) from None


def _fixed_only(sweep: Sweep) -> dict:
    data = copy.deepcopy(sweep.scenario_data)
    for fixed in sweep.fixed:
        apply(fixed.target, fixed.value, data, {}, fixed.unit)
    return data


def _where(exc: ScenarioError, path: tuple = ()) -> str:
    """The variant's error; its key path unless it is the dimension's own."""
    if not exc.key_path or exc.key_path == format_key_path(path):
        return exc.reason
    return f"{exc.key_path}: {exc.reason}"


__all__ = ["Expansion", "Run", "design_points", "expand", "nominal_plan_key", "plan_key", "planning_document",
           "validate_document"]  # fmt: skip
