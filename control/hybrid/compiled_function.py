"""A casadi.Function compiled to C once and loaded back; the compile cache of control/.

CasADi's virtual machine evaluates the controller's model terms (M, h, J, dJ/dt qd and the
pose: about 2500 SX instructions) in 15-30 us from Python; the same Function generated as C
by CasADi's own code generator and compiled with -O1 runs in under 1 us, and gives the
identical numbers (it is the same expression graph). Compiling takes a fraction of a
second; the shared library is cached on disk by a hash of the serialized Function and the
compiler, so a given model is compiled once.

``cached_library`` keys control's builds (the hybrid controller's C library goes through it
too, control/hybrid/controller_library.py) in forgepath's one compile cache, ``robots.build_cache``,
which the dynamics generator uses as well.

Without a C compiler (or with FORGEPATH_NO_COMPILE=1) the Function is used as it is (the
hybrid controller, being C, then refuses to build).
"""

from __future__ import annotations

import hashlib
import logging
import os
import subprocess
import tempfile
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import casadi
import numpy as np

from forgepath.robots.build_cache import build_once, cache_dir, compiler_version, find_compiler, native_cpu

logger = logging.getLogger(__name__)

COMPILE_FLAGS = ("-O1", "-fPIC", "-shared")


def cached_library(stem: str, key: bytes, build: Callable[[str, Path], None], required: bool = False) -> Path | None:
    """The shared library ``<cache>/control/<stem>-<hash>.so`` for `key` (everything the
    build depends on: sources or their inputs, flags; the compiler's version and the CPU that
    -march=native stands for are added here, so a build may use that flag),
    built by ``build(compiler, path)`` the first time, once across processes (build_once).
    None when there is no C compiler, or FORGEPATH_NO_COMPILE is set and the library is not
    `required` (the simulation loop, which has no other form, is). Raises what `build`
    raises (the caller falls back)."""
    compiler = find_compiler("c")
    if compiler is None or (os.environ.get("FORGEPATH_NO_COMPILE") and not required):
        return None
    machine = f"{compiler_version(compiler)}\n{native_cpu(compiler)}"
    digest = hashlib.sha256(key + machine.encode()).hexdigest()[:20]
    library = cache_dir() / "control" / f"{stem}-{digest}.so"
    return build_once(library, lambda: build(compiler, library))


def compiled(function: casadi.Function) -> casadi.Function:
    """`function` as compiled C (``casadi.external`` of a cached shared library), or
    `function` itself when no C compiler is available or compilation fails."""
    try:
        library = cached_library(function.name(), function.serialize().encode() + " ".join(COMPILE_FLAGS).encode(),
                                 lambda compiler, path: _build(function, compiler, path))  # fmt: skip
        if library is None:
            return function
        return casadi.external(function.name(), str(library))
    except (OSError, RuntimeError, subprocess.CalledProcessError) as exc:
        logger.warning("compiling %s failed (%s); using CasADi's virtual machine", function.name(), exc)
        return function


def _build(function: casadi.Function, compiler: str, library: Path) -> None:
    with tempfile.TemporaryDirectory(dir=library.parent) as work:
        source = f"{function.name()}.c"
        generator = casadi.CodeGenerator(source, {"with_header": False})
        generator.add(function)
        generator.generate(work + os.sep)
        partial = Path(work) / library.name
        subprocess.run([compiler, *COMPILE_FLAGS, str(Path(work) / source), "-o", str(partial), "-lm"],
                       check=True, capture_output=True)  # fmt: skip
        os.replace(partial, library)  # atomic: concurrent processes see all of it or nothing


def output_arrays(function: casadi.Function) -> list[np.ndarray]:
    """Zeroed arrays for `function`'s outputs in CasADi's layout: (rows,) for a vector, and for
    a (rows, cols) matrix a C-contiguous (cols, rows) array (column-major), whose transpose is
    the matrix as numpy reads it."""
    arrays = []
    for i in range(function.n_out()):
        rows, cols = function.size_out(i)
        arrays.append(np.zeros((cols, rows)) if cols > 1 else np.zeros(rows))
    return arrays


def bind_buffers(
    function: casadi.Function, inputs: Sequence[np.ndarray], outputs: Sequence[np.ndarray]
) -> tuple[Any, Callable[[], None]]:
    """Bind `inputs` and `outputs` (C-contiguous float arrays, kept by the caller) as the
    argument and result memory of `function` (``Function.buffer``): calling the returned
    trigger evaluates it in place, a copy per argument instead of a call with conversions.
    Returns (the buffer object, which must be kept alive too, the trigger)."""
    buffer, trigger = function.buffer()
    for i, array in enumerate(inputs):
        buffer.set_arg(i, memoryview(array))
    for i, array in enumerate(outputs):
        buffer.set_res(i, memoryview(array))
    return buffer, trigger
