"""Quantities with explicit units, as scenario files write them, converted to SI.

A scenario file never relies on an implied unit: every quantity is a string "number unit"
(a length ``0.45 m`` or ``450 mm``, an angle ``30 deg`` or ``0.5 rad``) and a vector is a
YAML list of such quantities, each with its unit: ``[1.2 m, 0 m, 800 mm]``. A bare number
where a quantity is expected is an error ("missing unit"), because a silent metre/millimetre
or degree/radian mix-up moves a 20 kg billet to the wrong place.

This module is pure parsing (no pydantic, no YAML): it turns such values into SI floats and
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
                raise UnitError(f"'{unit}' is a unit of {other.name}, expected {self.a_name} ({self.accepted()})")
        raise UnitError(f"unknown unit '{unit}' for {self.a_name} ({self.accepted()})")

    @property
    def a_name(self) -> str:
        """The name with its article: 'a length', 'an angle'."""
        return ("an " if self.name[0] in "aeiou" else "a ") + self.name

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
INERTIA = Dimension("rotational inertia", "kg*m^2", {"kg*m^2": 1.0, "g*mm^2": 1e-9}, "0.05 kg m^2")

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
    return UnitError(f"missing unit: {value!r} needs a unit, e.g. '{dimension.example}' ({dimension.accepted()})")


def parse_scalar(value: Any, dimension: Dimension) -> float:
    """``'450 mm'`` -> 0.45 (SI float) for `dimension`.

    Raises:
        UnitError: for a bare number ("missing unit"), a wrong or unknown unit, or text that
            is not a number followed by a unit.
    """
    if isinstance(value, bool) or not isinstance(value, (str, int, float)):
        raise UnitError(f"expected {dimension.a_name} like '{dimension.example}', got {value!r}")
    if isinstance(value, (int, float)):
        raise _missing_unit(dimension, value)
    match = _SCALAR.match(value)
    if match is None:
        raise UnitError(f"'{value}' is not {dimension.a_name} like '{dimension.example}'")
    number, unit = match.groups()
    if unit is None:
        raise _missing_unit(dimension, value)
    return _check_finite(float(number), value) * dimension.factor(unit)


def unit_of(symbol: str) -> str | None:
    """The canonical spelling of `symbol` if some dimension accepts it ('kg m^2' -> 'kg*m^2')."""
    key = _normalise_unit(symbol)
    return key if any(key in d.units for d in ALL_DIMENSIONS) else None


def _example_unit(dimension: Dimension) -> str:
    """The unit of the dimension's example ('30 deg' -> 'deg'): what people write."""
    return dimension.example.split(None, 1)[1]


def example_items(dimension: Dimension, size: int = 3) -> list[str]:
    """`size` quantities of `dimension` as people write them: ``['0 m', '0 m', '0.45 m']``."""
    return [f"0 {_example_unit(dimension)}"] * (size - 1) + [dimension.example]


def example_list(dimension: Dimension, size: int = 3) -> str:
    """The same as YAML writes it: ``[0 m, 0 m, 0.45 m]``."""
    return _flow(example_items(dimension, size))


_NUMBER_TOKEN = re.compile(rf"(?<![\w.+-]){_NUMBER}(?![\w.])")
_BRACKETED_NUMBERS = re.compile(r"^\[[-+\d\s,.eE\[\]]*\]$")


def with_unit_on_each(list_text: str, unit: str) -> str | None:
    """``'[0, 0, 250]'``, ``'mm'`` -> ``'[0 mm, 0 mm, 250 mm]'``: every number of a bracketed
    list of numbers (nesting and the numbers' spelling kept, line breaks folded) gets `unit`.
    None if `list_text` is not a bracketed list of numbers."""
    text = " ".join(list_text.split())
    if not _BRACKETED_NUMBERS.match(text) or not _NUMBER_TOKEN.search(text):
        return None
    text = re.sub(r"\s*,\s*", ", ", re.sub(r"\[\s+", "[", re.sub(r"\s+\]", "]", text)))
    return _NUMBER_TOKEN.sub(lambda m: f"{m.group(0)} {unit}", text)


def _flow(value: Any) -> str:
    """A YAML value as it is written in a flow list: [0, 0 m, 250 mm]."""
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(_flow(v) for v in value) + "]"
    return str(value)


def _is_number(value: Any) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool)


def _leaves(value: Any) -> list[Any]:
    if isinstance(value, (list, tuple)):
        return [leaf for v in value for leaf in _leaves(v)]
    return [value]


def _first_unit(values: Any) -> str | None:
    """The unit of the first quantity among `values` (to suggest for the bare numbers)."""
    for leaf in _leaves(values):
        if isinstance(leaf, str):
            match = _SCALAR.match(leaf)
            if match is not None and match.group(2) is not None:
                return match.group(2)
    return None


def _with_unit(value: Any, unit: str) -> Any:
    if isinstance(value, (list, tuple)):
        return [_with_unit(v, unit) for v in value]
    return f"{value} {unit}" if _is_number(value) else value


def parse_list(value: Any, dimension: Dimension) -> list[Any]:
    """A YAML list of quantities, each with its unit, in SI; nesting kept.

    ``['1.2 m', '0 m', '800 mm']`` (YAML ``[1.2 m, 0 m, 800 mm]``) -> ``[1.2, 0.0, 0.8]``;
    a list of such lists (YAML ``[[1.0 m, 0.2 m, 0.5 m], [1.1 m, 0.2 m, 0.5 m]]``) -> a list of
    lists. A bare number anywhere is a missing unit; text such as ``'[1.2, 0, 0.8] m'`` (one
    unit after the brackets) is not a list and is refused with the list to write instead.
    """
    if isinstance(value, str):
        match = _VECTOR.match(value)
        suggestion = None
        if match is not None:
            body, unit = match.groups()
            suggestion = with_unit_on_each(f"[{body}]", unit or _example_unit(dimension))
        if suggestion is not None:
            raise UnitError(f"{value!r} is text, not a list: write each component with its unit, e.g. {suggestion}")
        raise UnitError(
            f"expected a list of {dimension.name}s, each with its unit, like {example_list(dimension)}, got {value!r}"
        )
    if isinstance(value, (list, tuple)):
        if any(_is_number(leaf) for leaf in _leaves(value)):
            unit = _first_unit(value) or _example_unit(dimension)
            raise UnitError(
                f"missing unit: {_flow(value)} needs a unit on each component, "
                f"e.g. {_flow(_with_unit(value, unit))} ({dimension.accepted()})"
            )
        return [parse_list(v, dimension) if isinstance(v, (list, tuple)) else parse_scalar(v, dimension) for v in value]
    if _is_number(value):
        raise _missing_unit(dimension, value)
    raise UnitError(
        f"expected a list of {dimension.name}s, each with its unit, like {example_list(dimension)}, got {value!r}"
    )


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


def format_list(values_si: Any, dimension: Dimension) -> list[Any]:
    """SI floats (possibly nested) -> a list of quantity strings (nesting kept) that
    :func:`parse_list` reads back exactly: ``[0.0, 0.25]`` -> ``['0.0 m', '0.25 m']``."""
    return [
        format_list(v, dimension) if isinstance(v, (list, tuple)) else format_scalar(v, dimension) for v in values_si
    ]
