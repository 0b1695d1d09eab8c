"""forgepath's one compile cache: where it lives, which compiler builds into it, and building a
cached artifact once across processes.

Everything forgepath compiles goes through here: the dynamics generator and the generated
dynamics (robots/codegen), the compiled CasADi functions and the hybrid controller's C library
(control/hybrid/compiled_function.py, control/hybrid/controller_library.py), and the C export's test builds.
It lives in robots, the lowest layer that compiles anything, so planning and control use it
without robots knowing of them.

An artifact is built at most once: ``build_once`` checks it, takes a file lock next to it,
checks again (another process may have built it while this one waited), and only then builds.
Builds write to temporary names and rename into place, so an interrupted build never leaves a
half-written artifact where a later run would take it as done.
"""

from __future__ import annotations

import functools
import os
import re
import shutil
import subprocess
from collections.abc import Callable
from pathlib import Path

from filelock import FileLock
from platformdirs import user_cache_dir

# $CC / $CXX first, then the usual names on the PATH.
_COMPILERS = {"c": ("CC", ("cc", "gcc", "clang")), "c++": ("CXX", ("g++", "clang++", "c++"))}


def cache_dir() -> Path:
    """Root of forgepath's cache ($FORGEPATH_CACHE_DIR, else the user cache directory)."""
    root = os.environ.get("FORGEPATH_CACHE_DIR") or user_cache_dir("forgepath")
    path = Path(root)
    path.mkdir(parents=True, exist_ok=True)
    return path


def find_compiler(language: str) -> str | None:
    """Full path of the compiler for `language` ("c" or "c++"): $CC / $CXX, else the usual
    names on the PATH; None if there is none."""
    variable, names = _COMPILERS[language]
    for candidate in (os.environ.get(variable), *names):
        if candidate and shutil.which(candidate):
            return shutil.which(candidate)
    return None


@functools.cache
def compiler_version(compiler: str) -> str:
    """``compiler --version`` (asked once per process; part of every cache key)."""
    return subprocess.run([compiler, "--version"], capture_output=True, text=True).stdout


@functools.cache
def native_cpu(compiler: str) -> str | None:
    """The CPU that ``-march=native`` stands for with `compiler` ("znver3", "skylake"), from
    the command it would run (``-###``), or None when it does not take the flag.

    Every cached build's key holds it (control/hybrid/compiled_function.cached_library), so a
    build may use -march=native (the controller's step library does) and a cache shared by
    machines with other CPUs (a cluster's home directory) never hands one of them a library
    with instructions it lacks."""
    probe = subprocess.run([compiler, "-march=native", "-###", "-x", "c", "-c", os.devnull, "-o", os.devnull],
                           capture_output=True, text=True)  # fmt: skip
    if probe.returncode != 0:
        return None
    # gcc: "-march=znver3" (after its own "-march=native"); clang: "-target-cpu" "znver3"
    found = [m for m in re.findall(r"-march=([\w.-]+)", probe.stderr) if m != "native"]
    found += re.findall(r'"-target-cpu" "([\w.-]+)"', probe.stderr)
    return found[-1] if found else None


def build_once(target: Path, build: Callable[[], None], ready: Callable[[], bool] | None = None,
               lock: Path | None = None) -> Path:  # fmt: skip
    """`target`, built by ``build()`` unless ``ready()`` (default: `target` exists) says it is
    there; under the file lock `lock` (default ``<target>.lock``), checked again once held.
    Raises what `build` raises."""
    is_ready = ready or target.exists
    if not is_ready():
        target.parent.mkdir(parents=True, exist_ok=True)
        with FileLock(str(lock or Path(str(target) + ".lock"))):
            if not is_ready():
                build()
    return target


__all__ = ["build_once", "cache_dir", "compiler_version", "find_compiler", "native_cpu"]
