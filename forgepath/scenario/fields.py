"""Pydantic field types for quantities with units.

Each type reads the form of :mod:`.units` (a quantity ``'450 mm'``; a vector, a list of
quantities each with its unit, ``['1.2 m', '0 m', '800 mm']``), stores the SI value as a plain
float or tuple of floats, writes it back in the same form in SI (``'0.45 m'``,
``['1.2 m', '0.0 m', '0.8 m']``, so a dumped scenario is a valid scenario again), and describes
that form in the JSON Schema: strings checked by a pattern, and arrays of them.
"""

from __future__ import annotations

import math
import re
from typing import Annotated, Any, Callable

from pydantic import BeforeValidator, PlainSerializer, WithJsonSchema
from pydantic_core import PydanticCustomError

from . import units
from .units import Dimension, UnitError

Vec3 = tuple[float, float, float]


def _as_validation_error(parse: Callable[[Any], Any]) -> Callable[[Any], Any]:
    """Unit errors become pydantic errors whose message is the reason alone."""

    def validate(value: Any) -> Any:
        try:
            return parse(value)
        except UnitError as exc:
            # The reason goes in the context: message templates treat braces as placeholders.
            raise PydanticCustomError("unit", "{reason}", {"reason": str(exc)}) from None

    return validate


def _spelling_pattern(symbol: str) -> str:
    """A regex for every spelling of `symbol` that units._normalise_unit accepts:
    'kg*m^2' also as 'kg m^2', 'kg·m²', 'kg*m2'; 'deg/s' also as 'deg / s', '°/s'."""
    parts = {"*": r"(?:\s*[*·]\s*|\s+)", "/": r"\s*/\s*", "^2": r"(?:\^2|²|2)", "deg": "(?:deg|°)"}
    return "".join(parts.get(token, re.escape(token)) for token in re.split(r"(\*|/|\^2|deg)", symbol) if token)


def _unit_pattern(dimension: Dimension) -> str:
    spellings = sorted(dimension.units, key=len, reverse=True)
    return "|".join(_spelling_pattern(s) for s in spellings)


def _scalar_schema(dimension: Dimension, extra: str = "") -> dict[str, Any]:
    return {
        "type": "string",
        "pattern": rf"^\s*[-+]?(\d+(\.\d*)?|\.\d+)([eE][-+]?\d+)?\s*({_unit_pattern(dimension)})\s*$",
        "description": f"{dimension.name}{extra}, a number and a unit ({dimension.accepted()})",
        "examples": [dimension.example],
    }


def _list_schema(
    dimension: Dimension, size: int | None, extra: str = "", example: list[str] | None = None
) -> dict[str, Any]:
    """A YAML list of `size` (any number if None) quantities of `dimension`, each with its unit."""
    what = f"{size} {dimension.name}s" if size else f"{dimension.name}s"
    example = example or units.example_items(dimension, size or 3)
    schema: dict[str, Any] = {
        "type": "array",
        "items": _scalar_schema(dimension),
        "description": f"{what}{extra}, each a number and its unit, e.g. [{', '.join(example)}]",
        "examples": [example],
    }
    if size:
        schema |= {"minItems": size, "maxItems": size}
    return schema


def quantity(dimension: Dimension, minimum: float | None = None, exclusive: bool = False, extra: str = "") -> Any:
    """A scalar quantity of `dimension` (SI float), optionally bounded below (in SI)."""

    def parse(value: Any) -> float:
        result = units.parse_scalar(value, dimension)
        if minimum is not None and (result < minimum or (exclusive and result == minimum)):
            bound = "greater than" if exclusive else "at least"
            raise UnitError(f"{value!r} must be {bound} {units.format_scalar(minimum, dimension)}")
        return result

    return Annotated[
        float,
        BeforeValidator(_as_validation_error(parse)),
        PlainSerializer(lambda x: units.format_scalar(x, dimension), return_type=str),
        WithJsonSchema(_scalar_schema(dimension, extra)),
    ]


def vector(dimension: Dimension, size: int | None = 3, extra: str = "", example: list[str] | None = None) -> Any:
    """A list of quantities of `dimension`, each with its unit (tuple of SI floats); `size`
    components if given. `example` is the schema's example value."""

    def parse(value: Any) -> tuple[float, ...]:
        return units.parse_vector(value, dimension, size)

    return Annotated[
        Vec3 if size == 3 else tuple[float, ...],
        BeforeValidator(_as_validation_error(parse)),
        PlainSerializer(lambda x: units.format_list(x, dimension), return_type=list[str]),
        WithJsonSchema(_list_schema(dimension, size, extra, example)),
    ]


def _parse_direction(value: Any) -> Vec3:
    """A dimensionless direction, normalised; zero or wrong-size vectors are rejected."""
    if isinstance(value, str):
        raise UnitError(f"a direction is a list of 3 plain numbers like [0, 0, 1] (no unit), got {value!r}")
    if not isinstance(value, (list, tuple)) or len(value) != 3:
        raise UnitError(f"a direction is a list of 3 numbers like [0, 0, 1], got {value!r}")
    if not all(isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) for v in value):
        raise UnitError(f"a direction is a list of 3 finite numbers like [0, 0, 1], got {value!r}")
    norm = math.sqrt(sum(float(v) ** 2 for v in value))
    if norm < 1e-9:
        raise UnitError(f"a direction cannot be zero, got {list(value)}")
    return tuple(float(v) / norm for v in value)  # type: ignore[return-value]


Direction = Annotated[
    Vec3,
    BeforeValidator(_as_validation_error(_parse_direction)),
    WithJsonSchema(
        {
            "type": "array",
            "items": {"type": "number"},
            "minItems": 3,
            "maxItems": 3,
            "description": "direction in the world frame, no unit; normalised at load, must be non-zero",
        }
    ),
]

Length = quantity(units.LENGTH)
PositiveLength = quantity(units.LENGTH, minimum=0.0, exclusive=True)
NonNegativeLength = quantity(units.LENGTH, minimum=0.0)
Angle = quantity(units.ANGLE)
LinearSpeed = quantity(units.LINEAR_SPEED, minimum=0.0, exclusive=True)
AngularSpeed = quantity(units.ANGULAR_SPEED, minimum=0.0, exclusive=True)
Force = quantity(units.FORCE, minimum=0.0, extra=" pressing along -normal (>= 0)")
Stiffness = quantity(units.STIFFNESS, minimum=0.0, exclusive=True)
Mass = quantity(units.MASS, minimum=0.0)
Duration = quantity(units.TIME, minimum=0.0, exclusive=True)

_POSITION_EXAMPLE = ["1.2 m", "0 m", "800 mm"]
Position = vector(units.LENGTH, 3, " (x, y, z)", _POSITION_EXAMPLE)
Rpy = vector(units.ANGLE, 3, " (roll, pitch, yaw), R = Rz(yaw) Ry(pitch) Rx(roll)", ["180 deg", "0 deg", "180 deg"])
JointAngles = vector(units.ANGLE, None, ", one per joint", ["0 deg", "0 deg", "0 deg", "0 deg", "90 deg", "0 deg"])
Size2 = vector(units.LENGTH, 2, " (extent along the surface's x and y axes)", ["0.4 m", "0.4 m"])
PositiveLength3 = vector(
    units.LENGTH, 3, " (full edge lengths along the solid's x, y, z), each > 0", ["0.6 m", "0.6 m", "400 mm"]
)


def _parse_scale(value: Any) -> Vec3:
    """A mesh scale: one plain number or 3 (per axis), > 0, no unit (mesh units to m)."""
    items = [value] * 3 if isinstance(value, (int, float)) and not isinstance(value, bool) else value
    if (
        not isinstance(items, (list, tuple))
        or len(items) != 3
        or not all(
            isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) and v > 0 for v in items
        )
    ):
        raise UnitError(f"a mesh scale is a plain number > 0 (0.001 for a mesh in mm) or 3 of them, got {value!r}")
    return tuple(float(v) for v in items)  # type: ignore[return-value]


Scale = Annotated[
    Vec3,
    BeforeValidator(_as_validation_error(_parse_scale)),
    WithJsonSchema(
        {
            "description": "scale of the mesh vertices to m, no unit: one number (0.001 for a mesh in mm) or 3 (x, y, z)",
            "anyOf": [
                {"type": "number", "exclusiveMinimum": 0},
                {"type": "array", "items": {"type": "number", "exclusiveMinimum": 0}, "minItems": 3, "maxItems": 3},
            ],
        }
    ),
]


_POINTS_EXAMPLE = "[[1.0 m, 0.2 m, 0.5 m], [1.1 m, 0.2 m, 0.5 m]]"


def _parse_points(value: Any) -> tuple[Vec3, ...]:
    points = units.parse_list(value, units.LENGTH)
    for k, point in enumerate(points):
        if not isinstance(point, list) or len(point) != 3:
            found = f"{len(point)} components" if isinstance(point, list) else "a single length"
            raise UnitError(f"points are a list of [x, y, z] positions, e.g. {_POINTS_EXAMPLE}; point {k} is {found}")
    return tuple(tuple(float(c) for c in p) for p in points)  # type: ignore[misc]


PointList = Annotated[
    tuple[Vec3, ...],
    BeforeValidator(_as_validation_error(_parse_points)),
    PlainSerializer(lambda x: units.format_list(x, units.LENGTH), return_type=list[list[str]]),
    WithJsonSchema(
        {
            "type": "array",
            "items": _list_schema(units.LENGTH, 3, " (x, y, z)", _POSITION_EXAMPLE),
            "minItems": 2,  # a via segment's: the only place a point list is used
            "description": f"positions (x, y, z), at least 2, each a list of 3 lengths with their units, e.g. {_POINTS_EXAMPLE}",
        }
    ),
]


def _parse_inertia(value: Any) -> tuple[Vec3, Vec3, Vec3]:
    """3 principal moments (a diagonal inertia) or a full symmetric 3x3 matrix, kg m^2."""
    rows = units.parse_list(value, units.INERTIA)
    if len(rows) == 3 and not any(isinstance(r, list) for r in rows):
        rows = [[rows[0], 0.0, 0.0], [0.0, rows[1], 0.0], [0.0, 0.0, rows[2]]]
    if len(rows) != 3 or not all(isinstance(r, list) and len(r) == 3 for r in rows):
        raise UnitError(
            "inertia is 3 principal moments [Ixx, Iyy, Izz], e.g. [0.03 kg m^2, 0.18 kg m^2, 0.18 kg m^2], "
            "or a 3x3 matrix (3 lists of 3 moments)"
        )
    return tuple(tuple(float(c) for c in r) for r in rows)  # type: ignore[return-value]


_MOMENTS_EXAMPLE = ["0.03 kg m^2", "0.18 kg m^2", "0.18 kg m^2"]

Inertia = Annotated[
    tuple[Vec3, Vec3, Vec3],
    BeforeValidator(_as_validation_error(_parse_inertia)),
    PlainSerializer(lambda x: units.format_list(x, units.INERTIA), return_type=list[list[str]]),
    WithJsonSchema(
        {
            "description": "rotational inertia about the centre of mass in tool axes: 3 principal moments "
            "[0.03 kg m^2, 0.18 kg m^2, 0.18 kg m^2] or a 3x3 matrix, 3 lists of 3 moments",
            "anyOf": [
                _list_schema(units.INERTIA, 3, " (principal moments Ixx, Iyy, Izz)", _MOMENTS_EXAMPLE),
                {
                    "type": "array",
                    "items": _list_schema(
                        units.INERTIA, 3, " (a row of the matrix)", ["0.03 kg m^2", "0 kg m^2", "0 kg m^2"]
                    ),
                    "minItems": 3,
                    "maxItems": 3,
                    "description": "3x3 matrix, symmetric, 3 rows of 3 rotational inertias",
                },
            ],
        }
    ),
]
