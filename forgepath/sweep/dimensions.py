"""Sweep dimensions: what a key path names, which values it takes, and how a value is applied.

A dimension is a key path and its values::

    payloads.spindle.mass            0..25 kg:11           grid, 11 values
    surfaces.workpiece.stiffness     1e4..1e9 N/m:6:log    grid, log spaced
    surfaces.workpiece.position[2]   {from: -2 mm, to: 2 mm, count: 5, relative: add}
    segments.edge_front.speed.linear [60 mm/s, 80 mm/s]    explicit values
    model_mass_scale                 0.8..1.2              no count: sampled (random or LHS)

Key paths name one of four kinds of target (:func:`resolve_target`):

* **scenario**: a value of the scenario document (its first key is a scenario section:
  ``payloads``, ``surfaces``, ``segments``, ``tool``, ``start``, ...). List items are reached by
  index (``segments[3]``) or by their ``name`` (``segments.edge_front``). The value is written
  into the scenario *data* as the scenario format writes it (a quantity as ``"25.0 kg"``) and
  the scenario is validated again, so every check of the format applies to every variant. A
  scenario value is the task as configured: the variant is planned, and the controller and
  the cell both get it. (The planner reads nearly everything: surfaces too, for the impact
  speed their stiffness allows and as collision solids.) What the *program* gets wrong about
  the cell is a model error (``stiffness_scale``: the stiffness the controller assumes,
  ``model_mass_scale``, ``known_payload``) or, with issue 14, a fault.
* **simulation**: a ``SimulationSettings`` or ``CellOptions`` field (``noise_wrench``,
  ``delay_samples``, ``noise_q``, ``friction``, ...), passed to ``forgepath.simulate``.
* **controller**: a model-error option every controller accepts (``model_mass_scale``,
  ``stiffness_scale``, ``known_payload``), or any controller option as ``controller.<path>``
  (``controller.gains.force.kp``), passed to the controller's factory.
* a **registered kind** (:func:`register_kind`): a prefix and a function that puts the value
  into the simulation's keywords. This is where fault injection (issue 14) plugs in if its
  faults are not a scenario section; if they are (``faults:`` in the scenario), a
  ``faults.<name>.<param>`` key path is a scenario key like any other, and ``faults`` is in
  :data:`SIMULATION_ONLY_SECTIONS` so that runs differing only in faults share their plan.

Values are kept in SI (a unit in the sweep file is converted, ``-2 mm`` -> ``-0.002``) and
labelled with the SI unit.
"""

from __future__ import annotations

import difflib
import math
import re
from collections.abc import Callable, Mapping
from dataclasses import dataclass, fields
from typing import Any

from forgepath.control.registry import MODEL_OPTIONS  # the model errors every controller accepts
from forgepath.scenario import units

KeyPart = "str | int"

# Scenario sections the planner never reads: runs that differ only in them share their plan
# (the plan's scenario and task are rebuilt from the run's for the simulation). Only the
# future ``faults:`` section (issue 14): ``surfaces`` is read by planning (the impact speed
# their stiffness allows, collision solids), so surface values re-plan.
SIMULATION_ONLY_SECTIONS = frozenset({"faults"})

CONTROLLER_PREFIX = "controller"


class DimensionError(ValueError):
    """A key path or its values cannot be used; the caller adds where it was written."""


# -- key paths ------------------------------------------------------------------------------------

_PART = re.compile(r"([^.\[\]]+)|\[(-?\d+)\]")


def parse_key_path(text: str) -> tuple:
    """``'segments[3].speed.linear'`` -> ``('segments', 3, 'speed', 'linear')``."""
    text = text.strip()
    if not text:
        raise DimensionError("empty key path")
    parts: list = []
    position = 0
    while position < len(text):
        if text[position] == "." and parts and position + 1 < len(text) and text[position + 1] != "[":
            position += 1
        match = _PART.match(text, position)
        if match is None:
            raise DimensionError(f"'{text}' is not a key path like payloads.spindle.mass or segments[3].speed.linear")
        key, index = match.groups()
        parts.append(int(index) if index is not None else key)
        position = match.end()
    if isinstance(parts[0], int):
        raise DimensionError(f"'{text}' starts with an index; it must start with a key")
    return tuple(parts)


def format_key_path(parts: tuple) -> str:
    """The inverse of :func:`parse_key_path`."""
    text = ""
    for part in parts:
        text += f"[{part}]" if isinstance(part, int) else (f".{part}" if text else str(part))
    return text


# -- quantities -----------------------------------------------------------------------------------

_NUMBER = r"[-+]?(?:\d+(?:\.\d*)?|\.\d+)(?:[eE][-+]?\d+)?"
_QUANTITY = re.compile(rf"^\s*({_NUMBER})\s*(.*?)\s*$")


@dataclass(frozen=True)
class Quantity:
    """A number in SI and the dimension of the unit it was written with (None: a bare number)."""

    value: float
    dimension: units.Dimension | None
    integral: bool = False  # written as a whole number without unit (``3``): counts stay ints


def parse_quantity(value: Any) -> Quantity | None:
    """``'25 kg'`` / ``'-2mm'`` / ``3`` / ``'1e4 N/m'`` -> Quantity in SI; None if `value` is no
    number (a bool, a list, a word).

    Raises:
        DimensionError: a number with a unit that no dimension accepts.
    """
    if isinstance(value, bool):
        return None
    if isinstance(value, int):
        return Quantity(float(value), None, True)
    if isinstance(value, float):
        return Quantity(value, None)
    if not isinstance(value, str):
        return None
    match = _QUANTITY.match(value)
    if match is None:
        return None
    number, unit = match.groups()
    if not unit:
        integral = re.fullmatch(r"[-+]?\d+", number) is not None
        return Quantity(float(number), None, integral)
    canonical = units.unit_of(unit)
    if canonical is None:
        known = ", ".join(u for d in units.ALL_DIMENSIONS for u in d.units)
        raise DimensionError(f"unknown unit '{unit}' in '{value}' (units: {known})")
    dimension = next(d for d in units.ALL_DIMENSIONS if canonical in d.units)
    return Quantity(float(number) * dimension.factor(canonical), dimension)


def _common_dimension(quantities: list[Quantity], what: str) -> units.Dimension | None:
    dims = {q.dimension.name if q.dimension else None for q in quantities}
    if len(dims) > 1:
        written = ", ".join(sorted(d or "no unit" for d in dims))
        raise DimensionError(f"{what} mix units of different kinds ({written})")
    return quantities[0].dimension


def format_value(value: Any, unit: str | None) -> str:
    """A design value as people read it: ``0.002 m``, ``1e+05 N/m``, ``0.8``, ``[2.0, 0.1]``."""
    if isinstance(value, float):
        text = f"{value:.6g}"
        return f"{text} {unit}" if unit else text
    return str(value)


# -- targets ---------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Kind:
    """A registered kind of target: `apply(overrides, path, value)` puts `value` into the
    keywords of ``forgepath.simulate`` (``overrides``, a dict it may edit)."""

    prefix: str
    apply: Callable[[dict, tuple, Any], None]
    affects_plan: bool = False


KINDS: dict[str, Kind] = {}


def register_kind(prefix: str, apply: Callable[[dict, tuple, Any], None], affects_plan: bool = False) -> None:
    """Key paths starting with `prefix` go to `apply` (e.g. a future ``faults`` kind that adds
    a fault to the simulation's keywords). Scenario sections take precedence over kinds."""
    KINDS[prefix] = Kind(prefix, apply, affects_plan)


@dataclass(frozen=True)
class Target:
    """Where a key path's value goes.

    Attributes:
        kind: "scenario", "simulation", "controller", or a registered kind's prefix.
        path: the resolved path: in the scenario document (list items by index), the settings
            field (one part), or the controller option (nested parts).
        affects_plan: runs that differ in this value need their own plan.
    """

    kind: str
    path: tuple
    affects_plan: bool


def _simulation_fields() -> set[str]:
    from forgepath.control.cell.scene import CellOptions
    from forgepath.control.simulation.loop import SimulationSettings

    return ({f.name for f in fields(SimulationSettings)} | {f.name for f in fields(CellOptions)}) - {"seed"}


def check_simulation_values(overrides: Mapping) -> None:
    """Build the SimulationSettings and CellOptions that `overrides` (simulate keywords) ask
    for, so that a value they refuse (``delay_samples: -1``) is found before any run.

    Raises:
        DimensionError: with the settings' own reason.
    """
    from dataclasses import replace

    from forgepath.control.cell.scene import CellOptions
    from forgepath.control.simulation.loop import SimulationSettings

    names = {f.name for f in fields(SimulationSettings)} - {"seed"}
    cell_names = {f.name for f in fields(CellOptions)}
    optional = {f.name for f in (*fields(SimulationSettings), *fields(CellOptions)) if f.default is None}
    for key, value in overrides.items():  # the settings' own checks assume numbers
        if key not in names | cell_names or (value is None and key in optional):
            continue
        pair = key == "noise_wrench" and isinstance(value, (list, tuple)) and len(value) == 2
        if not all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in (value if pair else [value])):
            kind = "a number, or a pair (force N, torque N m)" if key == "noise_wrench" else "a number"
            raise DimensionError(f"{key} is {kind}, got {value!r}")
    settings = {k: tuple(v) if isinstance(v, list) else v for k, v in overrides.items() if k in names}
    try:
        replace(SimulationSettings(), **settings)
        CellOptions(**{k: v for k, v in overrides.items() if k in cell_names})
    except (TypeError, ValueError) as exc:
        raise DimensionError(str(exc)) from None


def _scenario_sections() -> list[str]:
    from forgepath.scenario import Scenario

    return [field.alias or name for name, field in Scenario.model_fields.items()]


def _resolve_in(data: Any, parts: tuple, text: str) -> tuple:
    """`parts` with list items named by their ``name`` replaced by their index; every part
    but the last must exist (the last may be a key the scenario leaves at its default)."""
    resolved: list = []
    node = data
    for depth, part in enumerate(parts):
        last = depth == len(parts) - 1
        where = format_key_path(tuple(resolved)) or "the scenario"
        if isinstance(node, list):
            if isinstance(part, str):
                names = [item.get("name") if isinstance(item, dict) else None for item in node]
                if part not in names:
                    named = ", ".join(n for n in names if n) or "none has a name"
                    raise DimensionError(f"{where} has no item named '{part}' (names: {named})")
                part = names.index(part)
            if not -len(node) <= part < len(node):
                raise DimensionError(f"{where} has {len(node)} items, no [{part}]")
            part %= len(node)
            node = node[part]
        elif isinstance(node, dict):
            if isinstance(part, int):
                raise DimensionError(f"{where} is a mapping, not a list: no [{part}]")
            if part not in node:
                if last:
                    resolved.append(part)
                    return tuple(resolved)  # an optional key at its default: the schema decides
                keys = [str(k) for k in node]
                guess = difflib.get_close_matches(part, keys, n=1)
                hint = f"; did you mean '{guess[0]}'?" if guess else ""
                raise DimensionError(f"{where} has no key '{part}' (keys: {', '.join(keys) or 'none'}){hint}")
            node = node[part]
        else:
            raise DimensionError(f"{where} is a value ({node!r}), it has no '{part}'")
        resolved.append(part)
    return tuple(resolved)


def resolve_target(key: str, scenario_data: Mapping) -> Target:
    """The target of key path `key` for a scenario whose document is `scenario_data`.

    Raises:
        DimensionError: naming what is unknown and what is there.
    """
    parts = parse_key_path(key)
    head = parts[0]
    sections = _scenario_sections()
    if head in sections:
        if head not in scenario_data and len(parts) > 1:
            raise DimensionError(f"the scenario has no '{head}' section")
        path = _resolve_in(scenario_data, parts, key)
        return Target("scenario", path, head not in SIMULATION_ONLY_SECTIONS)
    if head in KINDS:
        return Target(head, parts, KINDS[head].affects_plan)
    if head == "seed":
        raise DimensionError("the seed is not a dimension: give the sweep's seeds (seeds: 20)")
    simulation = _simulation_fields()
    if head in simulation or head in MODEL_OPTIONS:
        if len(parts) > 1:
            raise DimensionError(f"'{head}' is a single value, it has no '{format_key_path(parts[1:])}'")
        return Target("simulation" if head in simulation else "controller", parts, False)
    if head == CONTROLLER_PREFIX:
        if len(parts) < 2 or any(isinstance(p, int) for p in parts):
            raise DimensionError(
                "controller options are named controller.<option>[.<field>...], e.g. controller.gains.force.kp"
            )
        return Target("controller", parts[1:], False)
    known = [*sections, *sorted(simulation), *MODEL_OPTIONS, f"{CONTROLLER_PREFIX}.<option>", *KINDS]
    sections = [s for s in sections if s not in ("version", "name", "description")]
    guess = difflib.get_close_matches(str(head), known, n=1)
    hint = f"; did you mean '{guess[0]}'?" if guess else ""
    raise DimensionError(
        f"unknown key path '{key}': it must start with a scenario section ({', '.join(sections)}), a simulation "
        f"setting ({', '.join(sorted(simulation))}), a model error ({', '.join(MODEL_OPTIONS)}) or "
        f"{CONTROLLER_PREFIX}.<option>{hint}"
    )


def _value_at(data: Any, path: tuple) -> Any:
    for part in path:
        data = data[part]
    return data


def _set_at(data: Any, path: tuple, value: Any) -> None:
    for part in path[:-1]:
        data = data[part]
    data[path[-1]] = value


# -- dimensions ------------------------------------------------------------------------------------

_RANGE = re.compile(
    rf"^\s*(?P<low>{_NUMBER})\s*(?P<low_unit>[^.:]*?)\s*\.\.\s*(?P<high>{_NUMBER})\s*(?P<high_unit>[^:]*?)\s*"
    r"(?::\s*(?P<count>\d+)\s*)?(?::\s*(?P<scale>lin|linear|log)\s*)?$"
)


@dataclass(frozen=True)
class Dimension:
    """One dimension of a sweep.

    Attributes:
        key: the key path as written.
        target: where its values go.
        values: the grid values (SI floats, or values as written for non-numbers); None for a
            sampled dimension.
        low, high, log: the range a sampled dimension is drawn from (SI), log-uniformly if log.
        unit: SI unit of the values (None: no unit).
        relative: None (values are the value), "add" (offsets added to the scenario's value) or
            "scale" (factors on it).
    """

    key: str
    target: Target
    values: tuple | None = None
    low: float | None = None
    high: float | None = None
    log: bool = False
    unit: str | None = None
    relative: str | None = None

    @property
    def sampled(self) -> bool:
        return self.values is None

    @property
    def label(self) -> str:
        """``payloads.spindle.mass [kg]``, ``surfaces.workpiece.position[2] offset [m]``."""
        text = self.key + {"add": " offset", "scale": " factor", None: ""}[self.relative]
        return f"{text} [{self.unit}]" if self.unit else text

    def from_unit(self, u: float) -> float:
        """The value of a sampled dimension at `u` in [0, 1]."""
        if self.log:
            return float(math.exp(math.log(self.low) + u * (math.log(self.high) - math.log(self.low))))
        return float(self.low + u * (self.high - self.low))


def _spaced(low: Quantity, high: Quantity, count: int, log: bool) -> tuple:
    if log:
        if low.value <= 0 or high.value <= 0:
            raise DimensionError("a log scale needs values > 0")
        values = [math.exp(x) for x in _linspace(math.log(low.value), math.log(high.value), count)]
        values[0], values[-1] = low.value, high.value  # exactly as written
    else:
        values = _linspace(low.value, high.value, count)
    if low.integral and high.integral and not log and all(float(v).is_integer() for v in values):
        return tuple(int(v) for v in values)
    # 12 significant digits: 1e4..1e9:6:log is 1e5, not 100000.00000000001 (what people wrote
    # and read, and what the run ids hash)
    return tuple(float(f"{v:.12g}") for v in values)


def _linspace(a: float, b: float, count: int) -> list[float]:
    if count == 1:
        if a != b:
            raise DimensionError("count 1 needs from == to (or give a list of values)")
        return [a]
    return [a + (b - a) * i / (count - 1) for i in range(count)]


def _range(low_text: Any, high_text: Any, count: int | None) -> tuple[Quantity, Quantity]:
    low, high = parse_quantity(low_text), parse_quantity(high_text)
    if low is None or high is None:
        raise DimensionError(f"a range needs numbers, got from {low_text!r} to {high_text!r}")
    if count is not None and count < 1:
        raise DimensionError("count must be >= 1")
    _common_dimension([low, high], "from and to")
    if not high.value >= low.value:
        raise DimensionError(f"the range's end ({high_text}) is below its start ({low_text})")
    return low, high


def parse_range_text(text: str) -> dict | None:
    """``'0..25kg:11'``, ``'1e4..1e9 N/m:6:log'``, ``'0.8..1.2'`` -> a mapping like the sweep
    file's ``{from, to, count, scale}``; None if `text` is not of that form."""
    match = _RANGE.match(text)
    if match is None:
        return None
    low_unit, high_unit = match["low_unit"], match["high_unit"]
    unit = high_unit or low_unit  # '0..25kg': the unit written once is the unit of both ends
    spec: dict[str, Any] = {
        "from": f"{match['low']} {low_unit or unit}".strip(),
        "to": f"{match['high']} {high_unit or unit}".strip(),
    }
    if match["count"] is not None:
        spec["count"] = int(match["count"])
    if match["scale"] is not None:
        spec["scale"] = "log" if match["scale"] == "log" else "linear"
    return spec


def parse_value_text(text: str) -> Any:
    """One value written on the command line (``--vary``'s items, ``--set``'s value): a number,
    a quantity (kept as text: ``25kg``), or YAML (``[2, 0.1]``, ``true``)."""
    import yaml

    quantity = parse_quantity(text) if _QUANTITY.match(text) else None
    if quantity is None:
        return yaml.safe_load(text)
    if quantity.dimension is not None:
        return text
    return int(quantity.value) if quantity.integral else quantity.value


def parse_values_text(text: str) -> Any:
    """What ``--vary KEY=TEXT`` gives: a range mapping, or a list of values (``0,1,2``,
    ``1 kg,5 kg``, ``true,false``), each as the sweep file would write it."""
    spec = parse_range_text(text)
    if spec is not None:
        return spec
    items = [item.strip() for item in text.split(",")]
    if any(not item for item in items):
        raise DimensionError(f"'{text}' is not a range FROM..TO[UNIT][:COUNT[:log]] or a list of values a,b,c")
    return [parse_value_text(item) for item in items]


def make_dimension(key: str, spec: Any, scenario_data: Mapping) -> Dimension:
    """A Dimension from its sweep-file form: a range text, a list of values, or a mapping
    ``{values: [...]}`` / ``{from, to, count, scale, relative}``.

    Raises:
        DimensionError: naming the problem (the caller adds the file and line).
    """
    target = resolve_target(key, scenario_data)
    if isinstance(spec, str):
        parsed = parse_range_text(spec)
        if parsed is None:
            raise DimensionError(
                f"'{spec}' is not a range like 0..25 kg:11 (from..to unit:count[:log]; without count the values are "
                "sampled); give several values as a list"
            )
        spec = parsed
    if isinstance(spec, (list, tuple)):
        spec = {"values": list(spec)}
    if not isinstance(spec, Mapping):
        raise DimensionError(
            f"expected values: a list, a range like '0..25 kg:11', or {{from, to, count}}; got {spec!r} "
            "(one value for every run goes under 'set:')"
        )
    relative = spec.get("relative")
    if relative not in (None, "add", "scale"):
        raise DimensionError(f"relative must be add or scale, got {relative!r}")
    if relative is not None and target.kind != "scenario":
        raise DimensionError("relative values (add / scale) apply to scenario values only")
    nominal = None
    if relative is not None:
        nominal = _nominal(scenario_data, target.path, key)
    if "values" in spec:
        values, unit = _explicit_values(spec["values"])
        if relative is not None:
            _check_relative(relative, unit, nominal, key)
        return Dimension(key, target, values=values, unit=unit, relative=relative)
    count = spec.get("count")
    log = spec.get("scale", "linear") == "log"
    low, high = _range(spec.get("from"), spec.get("to"), count)
    dimension = _common_dimension([low, high], "from and to")
    unit = dimension.si_unit if dimension else None
    if relative is not None:
        _check_relative(relative, unit, nominal, key)
    if count is None:
        if log and low.value <= 0:
            raise DimensionError("a log scale needs values > 0")
        return Dimension(key, target, low=low.value, high=high.value, log=log, unit=unit, relative=relative)
    return Dimension(key, target, values=_spaced(low, high, int(count), log), unit=unit, relative=relative)


def _explicit_values(items: Any) -> tuple[tuple, str | None]:
    if not isinstance(items, (list, tuple)) or not items:
        raise DimensionError("values must be a non-empty list")
    quantities = [parse_quantity(v) for v in items]
    if all(q is not None for q in quantities):
        dimension = _common_dimension(quantities, "the values")
        values = tuple(int(q.value) if q.integral else q.value for q in quantities)
        return values, dimension.si_unit if dimension else None
    if any(q is not None and q.dimension is not None for q in quantities):
        raise DimensionError("the values mix quantities with other values")
    return tuple(tuple(v) if isinstance(v, list) else v for v in items), None


def _nominal(scenario_data: Mapping, path: tuple, key: str) -> Quantity:
    try:
        value = _value_at(scenario_data, path)
    except (KeyError, IndexError, TypeError):
        raise DimensionError(f"relative values need the scenario's own value of {key}, and it has none") from None
    quantity = parse_quantity(value)
    if quantity is None:
        raise DimensionError(f"relative values need a number in the scenario at {key}, found {value!r}")
    return quantity


def _check_relative(relative: str, unit: str | None, nominal: Quantity, key: str) -> None:
    if relative == "scale" and unit is not None:
        raise DimensionError("relative: scale takes factors without unit (0.9, 1.1)")
    if relative == "add":
        nominal_unit = nominal.dimension.si_unit if nominal.dimension else None
        if unit != nominal_unit:
            raise DimensionError(
                f"offsets in {unit or 'no unit'} cannot be added to {key}, which is in {nominal_unit or 'no unit'}"
            )


def scenario_value(
    dimension_or_unit: "Dimension | str | None", value: Any, nominal: Any = None, relative: str | None = None
) -> Any:
    """The value as the scenario format writes it: ``25.0`` kg -> ``'25.0 kg'``."""
    unit = dimension_or_unit.unit if isinstance(dimension_or_unit, Dimension) else dimension_or_unit
    if relative is not None:
        base = parse_quantity(nominal)
        value = base.value + value if relative == "add" else base.value * value
        unit = base.dimension.si_unit if base.dimension else None
    if unit is not None and isinstance(value, (int, float)) and not isinstance(value, bool):
        return f"{float(value)!r} {unit}"
    return list(value) if isinstance(value, tuple) else value


def _setting_value(value: Any) -> Any:
    return list(value) if isinstance(value, tuple) else value


def apply(target: Target, value: Any, scenario_data: dict, overrides: dict, unit: str | None = None,
          relative: str | None = None) -> None:  # fmt: skip
    """Put `value` where `target` says: into `scenario_data` (edited in place; a quantity
    written with `unit`, offsets and factors applied to the scenario's own value) or into the
    keywords of ``forgepath.simulate`` (`overrides`, edited in place)."""
    if target.kind == "scenario":
        nominal = _value_at(scenario_data, target.path) if relative is not None else None
        _set_at(scenario_data, target.path, scenario_value(unit, value, nominal, relative))
    elif target.kind in ("simulation", "controller"):
        node = overrides
        for part in target.path[:-1]:
            node = node.setdefault(part, {})
            if not isinstance(node, dict):
                raise DimensionError(f"{format_key_path(target.path)}: {part} is set to a value and to options")
        node[target.path[-1]] = _setting_value(value)
    else:
        KINDS[target.kind].apply(overrides, target.path, value)


def fixed_value(value: Any) -> tuple[Any, str | None]:
    """A ``set:`` value: (SI number, unit) for a quantity, else (value, None) as written."""
    quantity = parse_quantity(value) if not isinstance(value, (list, dict)) else None
    if quantity is not None and quantity.dimension is not None:
        return quantity.value, quantity.dimension.si_unit
    if isinstance(value, list):
        return tuple(value), None
    return value, None
