"""The sweep file: a scenario, its dimensions, seeds, controllers and pass criteria.

Plain YAML, validated with pydantic; every problem is one :class:`SweepError` naming the file,
the line and the key (like scenario files)::

    version: 1
    scenario: ../scenarios/deburr_casting.yaml   # relative to this file
    planning: {jerk_limited: false}
    duration: 2 s                                # simulated time per run (default: the plan's)
    controllers: [hybrid, pid]
    seeds: 10                                    # 0..9, or a list [0, 4, 7]
    set: {noise_wrench: 1.0}                     # the same value in every run
    dimensions:
      payloads.spindle.mass: 0..25 kg:6
      surfaces.workpiece.stiffness: {from: 1e4 N/m, to: 1e9 N/m, count: 6, scale: log}
      surfaces.workpiece.position[2]: {from: -2 mm, to: 2 mm, count: 3, relative: add}
      model_mass_scale: 0.8..1.2                 # no count: sampled
    sampling: {method: lhs, count: 20, seed: 0}  # how the sampled dimensions are drawn
    metrics:
      rms_force_error_N: {max: 3}
      rms_position_error_mm: {max: 0.5}
    min_pass_rate: 0.95

The format is documented in docs/sweeps.md; :mod:`.dimensions` says what a key path may name.
"""

from __future__ import annotations

import difflib
import hashlib
import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal, Union

import yaml
from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator, model_validator
from pydantic_core import PydanticCustomError

from forgepath.scenario import ScenarioError, load_scenario, units
from forgepath.scenario.yaml_source import read_text_file, read_yaml

from .dimensions import Dimension, DimensionError, Target, fixed_value, make_dimension, parse_quantity, resolve_target

# What compute_metrics reports (control/simulation/metrics.py); a criterion on another name is refused
# when it looks like a misspelling of one of these, and accepted otherwise (newer metrics).
KNOWN_METRICS = (
    "rms_position_error_mm", "max_position_error_mm", "rms_orientation_error_deg", "max_orientation_error_deg",
    "rms_force_error_N", "max_force_N", "force_overshoot_pct", "torque_saturation_s", "nan_hold_s",
    "joint_limit_violations", "failed_solves", "qp_solve_us_p50", "qp_solve_us_p99", "step_us_p50", "step_us_p99",
    "realtime_factor", "simulated_s", "diverged", "unplanned_contact_peak_force_N", "unplanned_contacts",
    "protective_stop", "faults", "max_obstacle_force_N",
)  # fmt: skip


class SweepError(ScenarioError):
    """A sweep cannot be used as written: file, line, key path and reason (like ScenarioError,
    which it is, so the command line reports it the same way, exit code BAD_INPUT)."""

    def problem_text(self) -> str:
        if self.path is None:  # built from command-line options
            where = "forgepath sweep"
            return f"{where}: {self.key_path}: {self.reason}" if self.key_path else f"{where}: {self.reason}"
        return super().problem_text()


# -- the schema ------------------------------------------------------------------------------------


class _Model(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True, populate_by_name=True)

    @model_validator(mode="before")
    @classmethod
    def _reject_unknown_keys(cls, data: Any) -> Any:
        if isinstance(data, dict):
            allowed = [f.alias or name for name, f in cls.model_fields.items()]
            for key in data:
                if key not in allowed and key not in cls.model_fields:
                    guess = difflib.get_close_matches(str(key), allowed, n=1)
                    hint = f"; did you mean '{guess[0]}'?" if guess else ""
                    raise PydanticCustomError(
                        "unknown_key", "unknown key '{key}' (allowed here: {allowed}){hint}",
                        {"key": str(key), "allowed": ", ".join(allowed), "hint": hint},
                    )  # fmt: skip
        return data


class Criterion(_Model):
    """A metric's pass criterion: ``{max: 3}``, ``{min: 5}`` or both (bounds included)."""

    max: float | None = None
    min: float | None = None

    @model_validator(mode="after")
    def _some_bound(self) -> "Criterion":
        if self.max is None and self.min is None:
            raise PydanticCustomError("criterion", "a criterion needs max, min or both, e.g. {max: 3}")
        return self

    def check(self, value: float) -> str | None:
        """None if `value` passes, else why not (``'4.12 > 3'``); NaN never passes."""
        if value is None or value != value:
            return "not measured (NaN)"
        if self.max is not None and value > self.max:
            return f"{value:.4g} > {self.max:g}"
        if self.min is not None and value < self.min:
            return f"{value:.4g} < {self.min:g}"
        return None

    @property
    def worst_is_high(self) -> bool:
        """Whether large values are the bad ones (a max criterion, or no criterion)."""
        return self.max is not None or self.min is None


class RangeSpec(_Model):
    """A range of values: a grid with `count`, sampled without it."""

    from_: Any = Field(alias="from")
    to: Any
    count: int | None = Field(default=None, ge=1)
    scale: Literal["linear", "log"] = "linear"
    relative: Literal["add", "scale"] | None = None


class ValuesSpec(_Model):
    """Explicit values."""

    values: list = Field(min_length=1)
    relative: Literal["add", "scale"] | None = None


class SamplingSpec(_Model):
    """How sampled dimensions are drawn: `count` points, random or Latin hypercube."""

    method: Literal["random", "lhs"] = "lhs"
    count: int = Field(ge=1)
    seed: int = 0


class PlanningSpec(_Model):
    """Planning options (``forgepath.plan``)."""

    jerk_limited: bool = True


class SweepFile(_Model):
    """A sweep file, as written."""

    version: Literal[1] = 1
    name: str | None = None
    scenario: str
    planning: PlanningSpec = PlanningSpec()
    duration: Union[str, None] = None
    controllers: list[str] = Field(default_factory=lambda: ["hybrid"], min_length=1)
    seeds: Union[int, list[int]] = 1
    set: dict[str, Any] = {}
    dimensions: dict[str, Any] = {}  # each checked by _dimension_spec
    sampling: SamplingSpec | None = None
    metrics: dict[str, Criterion] = {}
    min_pass_rate: float | None = Field(default=None, ge=0.0, le=1.0)

    @field_validator("seeds", mode="before")
    @classmethod
    def _count_or_list(cls, seeds: Any) -> Any:
        # one reason for a bad value, where the union's two members would each give theirs
        def is_integer(x: Any) -> bool:
            return isinstance(x, int) and not isinstance(x, bool)

        if is_integer(seeds):
            return seeds
        if isinstance(seeds, list):
            bad = next((i for i, x in enumerate(seeds) if not is_integer(x)), None)
            if bad is None:
                return seeds
            raise PydanticCustomError("seeds", "seed {index} is {value}: seeds are integers",
                                      {"index": bad, "value": json.dumps(seeds[bad], default=str)})  # fmt: skip
        raise PydanticCustomError(
            "seeds", "give a count >= 1 or a list of integers, not {value}", {"value": json.dumps(seeds, default=str)}
        )


# -- the resolved sweep ----------------------------------------------------------------------------


@dataclass(frozen=True)
class Fixed:
    """A ``set:`` value: the same in every run."""

    key: str
    target: Target
    value: Any
    unit: str | None


@dataclass(frozen=True)
class Sweep:
    """A checked sweep, ready to expand into runs (``forgepath.sweep.runs.expand``).

    Attributes:
        name: the sweep's name (default: the sweep file's stem, or the scenario's name).
        scenario_path: the scenario file.
        scenario_text: its text (what the plan keys hash, through the data parsed from it).
        scenario_data: its document (``yaml.safe_load``), which every run's variant edits.
        dimensions, fixed: what varies, and what is set the same in every run.
        seeds: the replicate seeds; controllers: the controllers run at every point.
        sampling: how sampled dimensions are drawn (None: no sampled dimension).
        duration: simulated seconds per run (None: the whole plan).
        jerk_limited: plan with jerk limits.
        criteria: metric name -> Criterion.
        min_pass_rate: below it the command exits LIMITS_OR_SAFETY (None: never).
        source: the sweep file (None: built from command-line options).
        lines: key path -> line of the sweep file.
    """

    name: str
    scenario_path: Path
    scenario_text: str
    scenario_data: dict
    dimensions: tuple[Dimension, ...]
    fixed: tuple[Fixed, ...] = ()
    seeds: tuple[int, ...] = (0,)
    controllers: tuple[str, ...] = ("hybrid",)
    sampling: SamplingSpec | None = None
    duration: float | None = None
    jerk_limited: bool = True
    criteria: dict[str, Criterion] = field(default_factory=dict)
    min_pass_rate: float | None = None
    source: Path | None = None
    lines: dict = field(default_factory=dict, compare=False, repr=False)

    def error(self, key_path: tuple, reason: str) -> SweepError:
        """A SweepError at `key_path` of the sweep file (its line if known)."""
        line = None
        path = tuple(key_path)
        while path and line is None:
            line = self.lines.get(path)
            path = path[:-1]
        return SweepError(self.source, _key_text(key_path), line, reason)

    def identity(self) -> dict:
        """What decides the set of runs and each run's result (not the criteria, which only
        decide pass or fail): equal identities, equal tables. JSON-ready."""
        return {
            "scenario": self.scenario_data,
            "dimensions": [_dimension_identity(d) for d in self.dimensions],
            "fixed": [[f.key, _jsonable(f.value), f.unit] for f in self.fixed],
            "seeds": list(self.seeds),
            "controllers": list(self.controllers),
            "sampling": None if self.sampling is None else self.sampling.model_dump(),
            "duration": self.duration,
            "jerk_limited": self.jerk_limited,
        }

    def key(self) -> str:
        """A hash of :meth:`identity`: the manifest's key, which a resumed sweep must match."""
        return stable_hash(self.identity())


def _dimension_identity(d: Dimension) -> dict:
    return {"key": d.key, "values": _jsonable(d.values), "low": d.low, "high": d.high, "log": d.log,
            "unit": d.unit, "relative": d.relative}  # fmt: skip


def _jsonable(value: Any) -> Any:
    if isinstance(value, tuple):
        return [_jsonable(v) for v in value]
    return value


def stable_hash(data: Any, length: int = 16) -> str:
    """Hex digest of `data`'s canonical JSON (sorted keys, shortest float repr)."""
    text = json.dumps(data, sort_keys=True, separators=(",", ":"), default=str, allow_nan=True)
    return hashlib.sha256(text.encode()).hexdigest()[:length]


def _key_text(key_path: tuple) -> str:
    """('dimensions', 'payloads.spindle.mass') -> 'dimensions.payloads.spindle.mass'."""
    text = ""
    for part in key_path:
        text += f"[{part}]" if isinstance(part, int) else (f".{part}" if text else str(part))
    return text


# -- loading ---------------------------------------------------------------------------------------


def load_sweep(path: str | Path) -> Sweep:
    """Read and check the sweep file `path` (and the scenario it names).

    Raises:
        SweepError: naming the file, the line, the key and the reason.
        ScenarioError: the scenario itself cannot be loaded (naming the scenario file).
    """
    path = Path(path)
    text = read_text_file(path, "sweep", SweepError)
    try:
        document = read_yaml(text, path)
    except SweepError:
        raise
    except ScenarioError as exc:  # YAML syntax: the same words, as a sweep error
        raise SweepError(exc.path, exc.key_path, exc.line, exc.reason) from None
    if not isinstance(document.data, dict):
        raise SweepError(
            path, "", document.line_of(()) or 1, "a sweep file is a mapping (scenario, dimensions, seeds, ...)"
        )
    return sweep_from_data(document.data, source=path, lines=dict(document.lines))


def is_sweep_document(data: Any) -> bool:
    """Whether YAML data is a sweep file rather than a scenario (it names a scenario)."""
    return isinstance(data, dict) and "scenario" in data and "segments" not in data


def sweep_from_data(data: dict, source: Path | None = None, lines: dict | None = None,
                    scenario_path: Path | None = None, origin: dict | None = None) -> Sweep:  # fmt: skip
    """A Sweep from sweep-file data (a parsed file, or what the command line builds).

    Args:
        data: the sweep document.
        source: the sweep file (relative scenario paths are relative to its folder); None for
            the command line, whose errors name the option instead of a line.
        lines: key path -> line in `source`.
        scenario_path: the scenario file, overriding ``data['scenario']`` (command line).
        origin: key path -> how to name it in errors without a file (``--vary KEY``).
    """
    lines = lines or {}
    origin = origin or {}

    def fail(key_path: tuple, reason: str) -> SweepError:
        for prefix in (tuple(key_path[:2]), tuple(key_path[:1])):
            if prefix in origin:  # given on the command line: name the option
                return SweepError(None, origin[prefix], None, reason)
        line = None
        probe = tuple(key_path)
        while probe and line is None:
            line = lines.get(probe)
            probe = probe[:-1]
        return SweepError(source, _key_text(key_path), line if line is not None else lines.get(()), reason)

    try:
        spec = SweepFile.model_validate(data)
    except ValidationError as exc:  # every problem at once, as a scenario's are
        problems = []
        for error in exc.errors(include_url=False):
            loc = _document_path(error["loc"], data)
            reason = error["msg"]
            if error["type"] == "unknown_key":
                loc = (*loc, error["ctx"]["key"])
            elif error["type"] == "missing":
                reason = f"missing key '{loc[-1]}'" + (" (the scenario file to sweep)" if loc[-1] == "scenario" else "")
            problems.append(fail(loc, reason[:1].lower() + reason[1:]))
        raise SweepError.all_of(problems) from None

    base = source.parent if source is not None else Path.cwd()
    if scenario_path is None:
        scenario_path = Path(spec.scenario)
        if not scenario_path.is_absolute():
            scenario_path = base / scenario_path
    if not scenario_path.exists():
        raise fail(("scenario",), f"no such scenario file {scenario_path}")
    load_scenario(scenario_path)  # the nominal scenario must load: its own errors name its file
    scenario_text = scenario_path.read_text(encoding="utf-8")
    scenario_data = yaml.safe_load(scenario_text)

    dimensions = []
    for key, values in spec.dimensions.items():
        if isinstance(values, dict):
            values = _dimension_spec(values, ("dimensions", key), fail)
        try:
            dimensions.append(make_dimension(key, values, scenario_data))
        except DimensionError as exc:
            raise fail(("dimensions", key), str(exc)) from None
    sampled = [d for d in dimensions if d.sampled]
    if sampled and spec.sampling is None:
        raise fail(("dimensions", sampled[0].key),
                   "a range without count is sampled: add sampling: {method: lhs, count: N} (or give a count)")  # fmt: skip

    fixed = []
    for key, value in spec.set.items():
        if key in spec.dimensions:
            raise fail(("set", key), f"{key} is also a dimension")
        try:
            target = resolve_target(key, scenario_data)
            number, unit = fixed_value(value)
        except DimensionError as exc:
            raise fail(("set", key), str(exc)) from None
        fixed.append(Fixed(key, target, number, unit))

    duration = None
    if spec.duration is not None:
        try:
            duration = units.parse_scalar(spec.duration, units.TIME)
        except units.UnitError as exc:
            raise fail(("duration",), str(exc)) from None
        if not duration > 0:
            raise fail(("duration",), "the duration must be > 0 s")

    _check_controllers(spec.controllers, fail)
    for metric in spec.metrics:
        if metric not in KNOWN_METRICS:
            guess = difflib.get_close_matches(metric, KNOWN_METRICS, n=1, cutoff=0.75)
            if guess:
                raise fail(("metrics", metric), f"unknown metric '{metric}'; did you mean '{guess[0]}'?")

    seeds = tuple(range(spec.seeds)) if isinstance(spec.seeds, int) else tuple(spec.seeds)
    if not seeds:
        raise fail(("seeds",), "no seeds: give a count >= 1 or a list")
    if len(set(seeds)) != len(seeds):
        raise fail(("seeds",), "the seeds repeat a value")
    if len(set(spec.controllers)) != len(spec.controllers):
        raise fail(("controllers",), "a controller is named twice")
    name = spec.name or (source.stem if source is not None else f"{scenario_data.get('name', 'scenario')}_sweep")
    sweep = Sweep(
        name=name,
        scenario_path=scenario_path,
        scenario_text=scenario_text,
        scenario_data=scenario_data,
        dimensions=tuple(dimensions),
        fixed=tuple(fixed),
        seeds=seeds,
        controllers=tuple(spec.controllers),
        sampling=spec.sampling if sampled else None,
        duration=duration,
        jerk_limited=spec.planning.jerk_limited,
        criteria=dict(spec.metrics),
        min_pass_rate=spec.min_pass_rate,
        source=source,
        lines=lines,
    )
    from .runs import check_variants

    check_variants(sweep, fail)
    return sweep


def _dimension_spec(values: dict, key_path: tuple, fail) -> dict:
    """A dimension written as a mapping, checked: {values: [...]} or {from, to, count, scale}."""
    model = ValuesSpec if "values" in values else RangeSpec
    try:
        checked = model.model_validate(values)
    except ValidationError as exc:
        error = exc.errors(include_url=False)[0]
        loc = _document_path(error["loc"], values)
        if error["type"] == "unknown_key":
            loc = (*loc, error["ctx"]["key"])
            reason = error["msg"]
        elif error["type"] == "missing":
            missing = error["loc"][-1]
            reason = f"missing key '{'from' if missing == 'from_' else missing}' (a range is {{from, to, count}}; or give values: [...])"
        else:
            reason = error["msg"][:1].lower() + error["msg"][1:]
        raise fail((*key_path, *loc), reason) from None
    return checked.model_dump(by_alias=True, exclude_none=True)


def _check_controllers(names: list[str], fail) -> None:
    from forgepath.control.registry import controller_names

    known = controller_names()
    for i, name in enumerate(names):
        if name not in known:
            guess = difflib.get_close_matches(name, known, n=1)
            hint = f"; did you mean '{guess[0]}'?" if guess else ""
            raise fail(("controllers", i), f"unknown controller '{name}' (choose from {', '.join(known)}){hint}")


def _document_path(loc: tuple, data: Any) -> tuple:
    """pydantic's error location -> the key path in the sweep document: union member names
    (``str``, ``list[any]``, ``RangeSpec``) dropped."""
    path: list = []
    node = data
    for part in loc:
        if isinstance(node, dict) and part in node:
            path.append(part)
            node = node[part]
        elif isinstance(node, list) and isinstance(part, int) and part < len(node):
            path.append(part)
            node = node[part]
    return tuple(path)


def parse_criterion(text: str) -> tuple[str, Criterion]:
    """``'rms_force_error_N<=3'`` / ``'realtime_factor>=5'`` (command line) -> (metric, Criterion)."""
    for op, bound in (("<=", "max"), (">=", "min"), ("<", "max"), (">", "min")):
        if op in text:
            metric, _, value = text.partition(op)
            quantity = parse_quantity(value.strip())
            if quantity is None or not metric.strip():
                break
            return metric.strip(), Criterion(**{bound: quantity.value})
    raise DimensionError(f"'{text}' is not a criterion like rms_force_error_N<=3 or realtime_factor>=5")


__all__ = ["Criterion", "Fixed", "Sweep", "SweepError", "SweepFile", "is_sweep_document", "load_sweep",
           "parse_criterion", "stable_hash", "sweep_from_data"]  # fmt: skip
