"""control/c_struct.py: the typedef written from a field list and the ctypes mirror made from
it lay the struct out alike, member by member, as the C compiler sees it (gcc is the reference)."""

from __future__ import annotations

import ctypes
import subprocess

from forgepath.control.c_struct import c_typedef, ctypes_struct
from forgepath.robots.build_cache import find_compiler

FIELDS = [
    ("n", "int", 1, "an int first"),
    ("dt", "double", 1, "then a double: padding before it"),
    ("gear", "const double *", 1, "a pointer"),
    ("flags", "unsigned char *", 1, ""),
    ("one_joint", "double", 1, "an array of one element"),
    ("payload", "double", 10, "an array"),
    ("count", "int", 1, "an int last: padding after it"),
]
CTYPES = {"int": ctypes.c_int, "double": ctypes.c_double, "const double *": ctypes.c_void_p,
          "unsigned char *": ctypes.c_void_p}  # fmt: skip


def test_the_typedef_and_the_ctypes_mirror_have_the_compilers_layout(tmp_path):
    typedef = c_typedef("fp_example", FIELDS, arrays={"one_joint"})
    assert "double one_joint[1];" in typedef and "const double *gear;" in typedef and "/*  */" not in typedef
    mirror = ctypes_struct("fp_example", FIELDS, CTYPES, arrays={"one_joint"})
    offsets = " ".join(f'printf("%zu ", offsetof(fp_example, {name}));' for name, *_ in FIELDS)
    source = tmp_path / "layout.c"
    source.write_text(f"#include <stddef.h>\n#include <stdio.h>\n{typedef}\n"
                      f'int main(void) {{ {offsets} printf("%zu\\n", sizeof(fp_example)); return 0; }}\n')  # fmt: skip
    program = tmp_path / "layout"
    subprocess.run([find_compiler("c"), "-std=c99", "-Wall", "-Werror", str(source), "-o", str(program)], check=True)
    printed = [
        int(v) for v in subprocess.run([str(program)], capture_output=True, text=True, check=True).stdout.split()
    ]
    assert printed == [getattr(mirror, name).offset for name, *_ in FIELDS] + [ctypes.sizeof(mirror)]
    assert ctypes.sizeof(mirror) == 8 + 8 + 8 + 8 + 8 + 80 + 8  # the int's padding both ways


def test_the_controller_librarys_cache_key_holds_every_generated_struct_header(smec6, monkeypatch):
    """A change to a shared struct (a field, or which fields stay arrays) builds a new library:
    one compiled against the old layout would read the new struct wrongly, without an error."""
    from forgepath.control.hybrid import controller_library
    from forgepath.control.hybrid.controller import HybridController

    code = HybridController(smec6).code
    before = code.key()
    for text in controller_library.struct_headers(code.nq, code.constants).values():
        assert text.encode() in before
    reference_fields = controller_library.reference_fields
    monkeypatch.setattr(
        controller_library, "reference_fields", lambda n: [*reference_fields(n), ("spare", "double", 1, "")]
    )
    assert code.key() != before
    monkeypatch.undo()
    # a one-element field declared an array (what a one-joint arm's per-joint fields are)
    monkeypatch.setattr(controller_library, "_ARRAY_FIELDS", controller_library._ARRAY_FIELDS | {"event_time"})
    assert code.key() != before
