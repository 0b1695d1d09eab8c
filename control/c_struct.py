"""A C struct shared with Python, defined once: from a list of its fields, the typedef that C
includes and the ctypes structure that Python fills.

    FIELDS = [("n", "int", 1, "joints"), ("gear", "const double *", 1, "ctrl = tau / gear")]
    header = c_typedef("fp_example", FIELDS)          # typedef struct { ... } fp_example;
    Example = ctypes_struct("fp_example", FIELDS, {"int": ctypes.c_int, ...})

A field is (name, C type, count, what it is); it is an array when count > 1 or its name is in
`arrays` (a per-joint array stays one for a one-joint arm).
"""

from __future__ import annotations

import ctypes
from collections.abc import Iterable, Mapping

Field = tuple[str, str, int, str]


def _is_array(name: str, count: int, arrays: Iterable[str]) -> bool:
    return count > 1 or name in arrays


def c_typedef(type_name: str, fields: Iterable[Field], arrays: Iterable[str] = ()) -> str:
    """``typedef struct { ... } type_name;``, a member per field with its comment."""
    arrays = frozenset(arrays)
    lines = ["typedef struct {"]
    for name, c_type, count, what in fields:
        dim = f"[{count}]" if _is_array(name, count, arrays) else ""
        lines.append(
            f"    {c_type}{'' if c_type.endswith('*') else ' '}{name}{dim};" + (f" /* {what} */" if what else "")
        )
    lines.append(f"}} {type_name};")
    return "\n".join(lines) + "\n"


def ctypes_struct(type_name: str, fields: Iterable[Field], ctypes_of: Mapping[str, object],
                  arrays: Iterable[str] = ()) -> type[ctypes.Structure]:  # fmt: skip
    """The ctypes mirror of ``c_typedef(type_name, fields, arrays)``; `ctypes_of`: the ctypes
    type of each C type the fields use."""
    arrays = frozenset(arrays)
    members = [(name, ctypes_of[c_type] * count if _is_array(name, count, arrays) else ctypes_of[c_type])
               for name, c_type, count, _ in fields]  # fmt: skip
    return type(type_name, (ctypes.Structure,), {"_fields_": members})
