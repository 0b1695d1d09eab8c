"""control/c_struct.py: the typedef written from a field list and the ctypes mirror made from
it lay the struct out alike, member by member, as the C compiler sees it (gcc is the reference);
the controller library's cache key holds the generated headers; pack_contact follows
fp_reference's field list."""

from __future__ import annotations

import ctypes
import subprocess

import numpy as np

from forgepath.control.c_struct import c_typedef, ctypes_struct
from forgepath.control.cell.signals import pack_contact, reference_fields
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


def test_pack_contact_puts_each_field_where_fp_reference_has_it():
    # one contact (the per-step path) and rows (the reference generator's), against the
    # offsets of fp_reference's own field list
    n = 6
    at, offsets = 0, {}
    for name, _, count, _ in reference_fields(n):
        offsets[name] = slice(at, at + count)
        at += count
    start = offsets["normal"].start
    normal, point = np.array([0.0, 0.6, 0.8]), np.array([1.0, -0.2, 0.3])
    scalars = {"stiffness": 1e9, "force": 150.0, "force_rate": -2.5, "force_accel": 7}
    one = pack_contact(normal, point, *scalars.values())
    rows = pack_contact(np.tile(normal, (4, 1)), point, *scalars.values())  # rows by the normal alone
    assert one.shape == (10,) and rows.shape == (4, 10)
    for packed in (one, *rows):
        np.testing.assert_array_equal(packed[offsets["normal"].start - start : offsets["normal"].stop - start], normal)
        np.testing.assert_array_equal(packed[offsets["point"].start - start : offsets["point"].stop - start], point)
        for name, value in scalars.items():
            assert packed[offsets[name].start - start] == value
