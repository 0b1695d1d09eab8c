"""Quantities with explicit units, as scenario files write them, converted to SI.

A scenario file never relies on an implied unit: a length is ``0.45 m`` or ``450 mm``, a
position ``[1.2, 0.0, 0.8] m``, an angle ``30 deg`` or ``0.5 rad``. A bare number where a
quantity is expected is an error ("missing unit"), because a silent metre/millimetre or
degree/radian mix-up moves a 20 kg billet to the wrong place.

This module is pure parsing (no pydantic, no YAML): it turns such text into SI floats and
raises :class:`UnitError` with a reason a person can act on.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass
from typing import Any, Mapping


class UnitError(ValueError):
    """A quantity is malformed, has no unit, or has a unit of the wrong kind."""


@dataclass(frozen=True)
class Dimension:
    """A kind of quantity and the units accepted for it.

    Attributes:
        name: what the quantity is, for messages ("length", "angle", ...).
        si_unit: the SI unit every value is converted to (and written back with).
        units: accepted unit symbol -> factor to SI (value_si = value * factor).
        example: a typical value, shown in "missing unit" messages.
    """

    name: str
    si_unit: str
    units: Mapping[str, float]
    example: str

    def factor(self, unit: str) -> float:
        """SI factor of `unit`; raises UnitError naming the accepted units otherwise."""
        key = _normalise_unit(unit)
        if key in self.units:
            return self.units[key]
        for other in ALL_DIMENSIONS:
            if other is not self and key in other.units:
                raise UnitError(
                    f"'{unit}' is a unit of {other.name}, expected a {self.name} ({self.accepted()})"
                )
        raise UnitError(f"unknown unit '{unit}' for a {self.name} ({self.accepted()})")

    def accepted(self) -> str:
        """The accepted units as a readable list."""
        return "accepted units: " + ", ".join(self.units)


_DEG = math.pi / 180.0

LENGTH = Dimension("length", "m", {"m": 1.0, "cm": 1e-2, "mm": 1e-3}, "0.45 m")
ANGLE = Dimension("angle", "rad", {"rad": 1.0, "deg": _DEG}, "30 deg")
LINEAR_SPEED = Dimension("linear speed", "m/s", {"m/s": 1.0, "mm/s": 1e-3}, "0.25 m/s")
ANGULAR_SPEED = Dimension("angular speed", "rad/s", {"rad/s": 1.0, "deg/s": _DEG}, "90 deg/s")
FORCE = Dimension("force", "N", {"N": 1.0, "kN": 1e3}, "150 N")
STIFFNESS = Dimension("stiffness", "N/m", {"N/m": 1.0, "N/mm": 1e3, "kN/m": 1e3, "kN/mm": 1e6}, "1e5 N/m")
MASS = Dimension("mass", "kg", {"kg": 1.0, "g": 1e-3}, "20 kg")
TIME = Dimension("time", "s", {"s": 1.0, "ms": 1e-3}, "1.5 s")
INERTIA = Dimension("rotational inertia", "kg*m^2", {"kg*m^2": 1.0, "g*mm^2": 1e-9}, "0.05 kg*m^2")

ALL_DIMENSIONS = (LENGTH, ANGLE, LINEAR_SPEED, ANGULAR_SPEED, FORCE, STIFFNESS, MASS, TIME, INERTIA)

# A number the way people write them in YAML: 450, -0.5, .5, 1e5, 1.2E-3.
_NUMBER = r"[-+]?(?:\d+(?:\.\d*)?|\.\d+)(?:[eE][-+]?\d+)?"
_SCALAR = re.compile(rf"^\s*({_NUMBER})\s*(\S.*?)?\s*$")
_VECTOR = re.compile(r"^\s*\[(.*)\]\s*(\S.*?)?\s*$", re.DOTALL)


def _normalise_unit(unit: str) -> str:
    """One spelling per unit: 'kg m^2', 'kg·m²' and 'kg*m2' all become 'kg*m^2'; '°' is 'deg'."""
    text = unit.strip().replace("·", "*").replace("²", "^2").replace("°", "deg")
    text = re.sub(r"\s*/\s*", "/", text)
    text = re.sub(r"\s*\*\s*|\s+", "*", text)
    text = re.sub(r"m2$", "m^2", text)
    return text


def _check_finite(value: float, text: str) -> float:
    if not math.isfinite(value):
        raise UnitError(f"'{text}' is not a finite number")
    return value


def _missing_unit(dimension: Dimension, value: Any) -> UnitError:
    return UnitError(
        f"missing unit: {value!r} needs a unit, e.g. '{dimension.example}' ({dimension.accepted()})"
    )


def parse_scalar(value: Any, dimension: Dimension) -> float:
    """``'450 mm'`` -> 0.45 (SI float) for `dimension`.

    Raises:
        UnitError: for a bare number ("missing unit"), a wrong or unknown unit, or text that
            is not a number followed by a unit.
    """
    if isinstance(value, bool) or not isinstance(value, (str, int, float)):
        raise UnitError(f"expected a {dimension.name} like '{dimension.example}', got {value!r}")
    if isinstance(value, (int, float)):
        raise _missing_unit(dimension, value)
    match = _SCALAR.match(value)
    if match is None:
        raise UnitError(f"'{value}' is not a {dimension.name} like '{dimension.example}'")
    number, unit = match.groups()
    if unit is None:
        raise _missing_unit(dimension, value)
    return _check_finite(float(number), value) * dimension.factor(unit)


def _split_numbers(body: str, text: str) -> list[Any]:
    """'[1, 2, 3]' body -> numbers; nested '[[..],[..]]' bodies -> lists of numbers."""
    body = body.strip()
    if body.startswith("["):
        rows = re.findall(r"\[([^\[\]]*)\]", body)
        if not rows or re.sub(r"\[[^\[\]]*\]|[\s,]", "", body):
            raise UnitError(f"'{text}' is not a list of numbers followed by a unit")
        return [_split_numbers(row, text) for row in rows]
    if not body:
        return []
    numbers = []
    for item in body.split(","):
        item = item.strip()
        if not re.fullmatch(_NUMBER, item):
            raise UnitError(f"'{item}' in '{text}' is not a number")
        numbers.append(_check_finite(float(item), text))
    return numbers


def _scale(values: list[Any], factor: float) -> list[Any]:
    return [_scale(v, factor) if isinstance(v, list) else v * factor for v in values]


def parse_list(value: Any, dimension: Dimension) -> list[Any]:
    """A list of quantities in SI, nesting kept.

    Accepted forms:
        ``'[1.2, 0.0, 0.8] m'`` (one unit for all; the scenario reader turns the unquoted YAML
        ``[1.2, 0.0, 0.8] m`` into this string), ``'[[1, 2], [3, 4]] mm'``, and a YAML list
        whose every item carries its own unit: ``[1.2 m, 0 m, 800 mm]`` or, for a list of
        vectors, ``['[1, 2, 3] m', '[4, 5, 6] m']`` (a block list of ``- [1, 2, 3] m``).
    """
    if isinstance(value, str):
        match = _VECTOR.match(value)
        if match is None:
            raise UnitError(f"'{value}' is not a list like '[1.2, 0.0, 0.8] m' (one unit after the brackets)")
        body, unit = match.groups()
        if unit is None:
            raise _missing_unit(dimension, value)
        return _scale(_split_numbers(body, value), dimension.factor(unit))
    if isinstance(value, (list, tuple)):
        if value and all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in value):
            raise UnitError(
                f"missing unit: {list(value)} needs a unit after the brackets, e.g. "
                f"'[{', '.join(str(v) for v in value)}] {dimension.si_unit}' ({dimension.accepted()})"
            )
        return [_parse_item(v, dimension) for v in value]
    if isinstance(value, (int, float)) and not isinstance(value, bool):
        raise _missing_unit(dimension, value)
    raise UnitError(f"expected a list of {dimension.name}s like '[1.2, 0.0, 0.8] {dimension.si_unit}', got {value!r}")


def _parse_item(value: Any, dimension: Dimension) -> Any:
    """An item of a YAML list: a nested list, a '[...] unit' string, or one quantity."""
    if isinstance(value, (list, tuple)) or (isinstance(value, str) and value.lstrip().startswith("[")):
        return parse_list(value, dimension)
    return parse_scalar(value, dimension)


def parse_vector(value: Any, dimension: Dimension, size: int | None = None) -> tuple[float, ...]:
    """A flat list of quantities -> tuple of SI floats; `size` checks the number of components."""
    items = parse_list(value, dimension)
    if any(isinstance(v, list) for v in items):
        raise UnitError(f"expected a flat list of {dimension.name}s, got a nested list")
    if size is not None and len(items) != size:
        raise UnitError(f"expected {size} components, got {len(items)}")
    return tuple(float(v) for v in items)


def format_scalar(value_si: float, dimension: Dimension) -> str:
    """SI float -> text that :func:`parse_scalar` reads back exactly (``0.45 m``)."""
    return f"{float(value_si)!r} {dimension.si_unit}"


def format_list(values_si: Any, dimension: Dimension) -> str:
    """SI floats (possibly nested) -> text that :func:`parse_list` reads back exactly."""

    def body(values: Any) -> str:
        return "[" + ", ".join(body(v) if isinstance(v, (list, tuple)) else repr(float(v)) for v in values) + "]"

    return f"{body(values_si)} {dimension.si_unit}"
