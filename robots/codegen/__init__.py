"""Build and run the C++ generator that instantiates Pinocchio's algorithms on casadi::SX.

pip's ``pin`` has no ``pinocchio.casadi`` module, but the ``pin`` and ``casadi`` wheels ship
all headers and libraries needed to instantiate Pinocchio's templated algorithms on
``casadi::SX``. The generator (the C++ files next to this module) is compiled once per
(forgepath, pin, casadi, compiler) version into the user's cache; each robot's functions are
then generated in seconds and cached by a hash of its model.
"""

from __future__ import annotations

import hashlib
import os
import shutil
import subprocess
import sys
import tempfile
import time
from concurrent.futures import ThreadPoolExecutor
from importlib import metadata
from pathlib import Path

import casadi
import numpy as np
import pinocchio as pin
from filelock import FileLock
from platformdirs import user_cache_dir
from tqdm import tqdm

from ..errors import DynamicsBuildError, RobotError

SOURCE_DIR = Path(__file__).parent
SOURCES = ("main.cpp", "kinematics.cpp", "rnea.cpp", "crba.cpp", "aba.cpp", "regressor.cpp")
HEADERS = ("generator.hpp",)
EXECUTABLE = "forgepath-dyngen"
# Peak memory of g++ instantiating one algorithm on casadi::SX at -O0, measured here: 2.4-2.8 GB
# (aba is the largest); rounded up so that parallel jobs never push the machine into swap.
GIB_PER_COMPILE_JOB = 3.2
DEFINES = (
    "BOOST_MPL_CFG_NO_PREPROCESSED_HEADERS",
    "BOOST_MPL_LIMIT_LIST_SIZE=30",
    "BOOST_MPL_LIMIT_VECTOR_SIZE=30",
    "BOOST_FUSION_INVOKE_MAX_ARITY=12",
    "PINOCCHIO_ENABLE_TEMPLATE_INSTANTIATION",
)
FUNCTION_NAMES = (
    "fk",
    "tool_rpy",
    "rpy_rate_map",
    "jacobian",
    "jacobian_dot_v",
    "rnea",
    "nonlinear_effects",
    "gravity",
    "mass_matrix",
    "aba",
    "payload_regressor",
)


def cache_dir() -> Path:
    """Root of forgepath's cache ($FORGEPATH_CACHE_DIR, else the user cache directory)."""
    root = os.environ.get("FORGEPATH_CACHE_DIR") or user_cache_dir("forgepath")
    path = Path(root)
    path.mkdir(parents=True, exist_ok=True)
    return path


def _site_dirs() -> tuple[Path, Path]:
    """The casadi package directory and the cmeel prefix holding Pinocchio's C++ files."""
    casadi_dir = Path(casadi.__file__).parent
    prefix = Path(pin.__file__).resolve()
    for parent in prefix.parents:
        if (parent / "include" / "pinocchio").is_dir():
            return casadi_dir, parent
    raise DynamicsBuildError(
        "cannot find Pinocchio's C++ headers next to the installed 'pin' package "
        f"({pin.__file__}); reinstall it with `pip install --force-reinstall pin`"
    )


def find_compiler() -> str:
    """The C++ compiler to use: $CXX, else g++, else clang++."""
    for candidate in (os.environ.get("CXX"), "g++", "clang++", "c++"):
        if candidate and shutil.which(candidate):
            return shutil.which(candidate)
    raise DynamicsBuildError(
        "forgepath generates the robot dynamics by compiling Pinocchio's algorithms, which needs "
        "a C++17 compiler, and none was found (tried $CXX, g++, clang++, c++). Install one, e.g. "
        "`apt-get install g++` (Debian/Ubuntu), `dnf install gcc-c++` (Fedora) or "
        "`xcode-select --install` (macOS), or set CXX to its path."
    )


def _compiler_version(cxx: str) -> str:
    return subprocess.run([cxx, "--version"], capture_output=True, text=True).stdout.splitlines()[0]


def generator_key(cxx: str) -> str:
    """Identifies one build of the generator: sources, library versions, compiler."""
    h = hashlib.sha256()
    for name in SOURCES + HEADERS:
        h.update((SOURCE_DIR / name).read_bytes())
    for dist in ("forgepath", "pin", "casadi"):
        try:
            h.update(f"{dist}={metadata.version(dist)}".encode())
        except metadata.PackageNotFoundError:
            h.update(f"{dist}=?".encode())
    h.update(_compiler_version(cxx).encode())
    return h.hexdigest()[:16]


def _compile_commands(cxx: str, build_dir: Path) -> tuple[list[list[str]], list[str]]:
    casadi_dir, prefix = _site_dirs()
    flags = ["-std=c++17", "-O0", "-w"] + [f"-D{d}" for d in DEFINES]
    includes = [f"-I{casadi_dir / 'include'}", f"-I{casadi_dir / 'include' / 'eigen3'}", f"-I{prefix / 'include'}"]
    compiles = [
        [cxx, *flags, *includes, "-c", str(SOURCE_DIR / src), "-o", str(build_dir / f"{Path(src).stem}.o")]
        for src in SOURCES
    ]
    libdirs = [casadi_dir, prefix / "lib"]
    link = [cxx, *(str(build_dir / f"{Path(s).stem}.o") for s in SOURCES), "-o", str(build_dir / EXECUTABLE)]
    for d in libdirs:
        link += [f"-L{d}", f"-Wl,-rpath,{d}"]
    link += ["-lcasadi", "-lpinocchio_default"]
    return compiles, link


def _parallel_jobs() -> int:
    try:
        available = os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_AVPHYS_PAGES") / 2**30
    except (ValueError, OSError):
        available = 8.0
    return max(1, min(os.cpu_count() or 1, int(available // GIB_PER_COMPILE_JOB)))


def generator_executable() -> Path:
    """Path of the compiled generator, building it first if needed (minutes, once)."""
    cxx = find_compiler()
    key = generator_key(cxx)
    final = cache_dir() / f"generator-{key}"
    exe = final / EXECUTABLE
    if exe.exists():
        return exe
    with FileLock(str(final) + ".lock"):
        if exe.exists():  # another process built it while we waited
            return exe
        build_dir = Path(tempfile.mkdtemp(prefix=f"generator-{key}-", dir=cache_dir()))
        try:
            _build(cxx, build_dir)
            if final.exists():
                shutil.rmtree(final)
            os.replace(build_dir, final)
        finally:
            if build_dir.exists():
                shutil.rmtree(build_dir, ignore_errors=True)
    return exe


def _build(cxx: str, build_dir: Path) -> None:
    compiles, link = _compile_commands(cxx, build_dir)
    jobs = _parallel_jobs()
    print(
        f"forgepath: compiling the dynamics generator once ({len(compiles)} units, {jobs} at a time; "
        "Pinocchio's templates on casadi::SX take a few minutes and ~3 GB per unit) ...",
        file=sys.stderr,
    )
    start = time.monotonic()

    def run(cmd: list[str]) -> tuple[list[str], subprocess.CompletedProcess]:
        return cmd, subprocess.run(cmd, capture_output=True, text=True)

    with ThreadPoolExecutor(max_workers=jobs) as pool, tqdm(
        total=len(compiles) + 1, desc="dynamics generator", unit="unit", file=sys.stderr, disable=None
    ) as bar:
        for cmd, result in pool.map(run, compiles):
            if result.returncode != 0:
                raise DynamicsBuildError(
                    f"compiling {cmd[-3]} failed (exit {result.returncode}):\n{result.stderr[-4000:]}"
                )
            bar.update(1)
        _, result = run(link)
        if result.returncode != 0:
            raise DynamicsBuildError(f"linking the dynamics generator failed:\n{result.stderr[-4000:]}")
        bar.update(1)
    print(f"forgepath: dynamics generator built in {time.monotonic() - start:.0f} s", file=sys.stderr)


_JOINT_TYPES = {
    "JointModelRX": "RX",
    "JointModelRY": "RY",
    "JointModelRZ": "RZ",
    "JointModelPX": "PX",
    "JointModelPY": "PY",
    "JointModelPZ": "PZ",
    "JointModelRevoluteUnaligned": "RU",
    "JointModelPrismaticUnaligned": "PU",
}


def _numbers(values) -> str:
    return " ".join(repr(float(v)) for v in np.asarray(values, dtype=float).reshape(-1))


def _placement(se3: pin.SE3) -> str:
    return _numbers(se3.translation) + " " + _numbers(se3.rotation)


def model_text(model: pin.Model, tool_frame: str) -> str:
    """The generator's input: every joint, inertia and the tool frame, at full precision."""
    lines = ["forgepath-model 1", "gravity " + _numbers(model.gravity.linear)]
    for j in range(1, model.njoints):
        joint = model.joints[j]
        kind = _JOINT_TYPES.get(joint.shortname())
        if kind is None or joint.nq != 1 or joint.nv != 1:
            raise RobotError(
                f"joint '{model.names[j]}' is of type {joint.shortname()}; forgepath supports "
                "revolute and prismatic joints with one degree of freedom"
            )
        axis = ""
        if kind in ("RU", "PU"):
            axis = _numbers(joint.extract().axis) + " "
        inertia = model.inertias[j]
        I = inertia.inertia
        lines.append(
            f"joint {model.names[j]} {kind} {axis}{model.parents[j]} {_placement(model.jointPlacements[j])} "
            f"{inertia.mass!r} {_numbers(inertia.lever)} "
            f"{_numbers([I[0, 0], I[0, 1], I[1, 1], I[0, 2], I[1, 2], I[2, 2]])} "
            f"{float(model.armature[joint.idx_v])!r}"
        )
    frame = model.frames[model.getFrameId(tool_frame)]
    lines.append(f"tool {tool_frame} {frame.parentJoint} {_placement(frame.placement)}")
    return "\n".join(lines) + "\n"


def generate(model: pin.Model, tool_frame: str) -> Path:
    """Directory of the robot's serialized casadi.Functions, generating them if needed."""
    text = model_text(model, tool_frame)
    exe = generator_executable()
    key = hashlib.sha256((exe.parent.name + "\n" + text).encode()).hexdigest()[:20]
    final = cache_dir() / "robots" / key
    if (final / "complete").exists():
        return final
    final.parent.mkdir(parents=True, exist_ok=True)
    with FileLock(str(final) + ".lock"):
        if (final / "complete").exists():
            return final
        work = Path(tempfile.mkdtemp(prefix=f"{key}-", dir=final.parent))
        try:
            (work / "model.txt").write_text(text)
            result = subprocess.run([str(exe), str(work / "model.txt"), str(work)], capture_output=True, text=True)
            if result.returncode != 0:
                raise DynamicsBuildError(f"generating the dynamics failed:\n{result.stderr[-4000:]}")
            missing = [n for n in FUNCTION_NAMES if not (work / f"{n}.casadi").exists()]
            if missing:
                raise DynamicsBuildError(f"the generator did not write {missing}")
            (work / "complete").write_text("ok\n")
            if final.exists():
                shutil.rmtree(final)
            os.replace(work, final)
        finally:
            if work.exists():
                shutil.rmtree(work, ignore_errors=True)
    return final
