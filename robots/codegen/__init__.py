"""Build and run the C++ generator that instantiates Pinocchio's algorithms on casadi::SX.

pip's ``pin`` has no ``pinocchio.casadi`` module, but the ``pin`` and ``casadi`` wheels ship
all headers and libraries needed to instantiate Pinocchio's templated algorithms on
``casadi::SX``. The generator (the C++ files next to this module) is compiled once per
(forgepath, pin, casadi, compiler) version into the user's cache; each robot's functions are
then generated in seconds and cached by a hash of its model.

The functions are generated for the arm with its tool frame at the origin of the tool's parent
joint; ``load_generated`` composes the actual tool placement onto them in CasADi (see
``forgepath.robots.dynamics``). The generated functions therefore depend only on the arm, not on
a scenario's TCP offset, which is what lets forgepath ship them for its built-in robots:
``robots/data/generated/<model hash>/`` holds the serialized functions, the model text they were
generated from and a manifest, keyed by ``model_hash`` of that text (not by the generator's key,
which depends on the local compiler). Lookup order: the shipped folder, then the cache, then the
generator (compiled first if needed). ``python -m forgepath.robots.codegen.ship`` regenerates the
shipped folders.
"""

from __future__ import annotations

import hashlib
import logging
import os
import shutil
import subprocess
import sys
import tempfile
import time
from concurrent.futures import ThreadPoolExecutor, as_completed
from importlib import metadata
from pathlib import Path

import casadi
import numpy as np
import pinocchio as pin
from tqdm import tqdm
from tqdm.contrib.logging import logging_redirect_tqdm

from .. import build_cache
from ..build_cache import build_once, cache_dir
from ..dynamics import Dynamics, load_dynamics
from ..errors import DynamicsBuildError, RobotError

log = logging.getLogger(__name__)  # forgepath.robots.codegen

SOURCE_DIR = Path(__file__).parent
# Generated functions of the built-in robots, shipped as package data: SHIPPED_DIR/<model_hash>/.
SHIPPED_DIR = SOURCE_DIR.parent / "data" / "generated"
MODEL_FILE = "model.txt"
MANIFEST_FILE = "manifest.json"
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
    """The C++ compiler to use: $CXX, else g++, else clang++ (robots.build_cache)."""
    found = build_cache.find_compiler("c++")
    if found is None:
        raise DynamicsBuildError(
            "forgepath generates the robot dynamics by compiling Pinocchio's algorithms, which needs "
            "a C++17 compiler, and none was found (tried $CXX, g++, clang++, c++). Install one, e.g. "
            "`apt-get install g++` (Debian/Ubuntu), `dnf install gcc-c++` (Fedora) or "
            "`xcode-select --install` (macOS), or set CXX to its path."
        )
    return found


def _compiler_version(cxx: str) -> str:
    return build_cache.compiler_version(cxx).splitlines()[0]


def _versions(cxx: str) -> str:
    parts = []
    for dist in ("forgepath", "pin", "casadi"):
        try:
            parts.append(f"{dist}={metadata.version(dist)}")
        except metadata.PackageNotFoundError:
            parts.append(f"{dist}=?")
    parts.append(_compiler_version(cxx))
    return "\n".join(parts)


def _unit_key(source: str, versions: str) -> str:
    """One compiled unit: its source, the shared header, library and compiler versions."""
    h = hashlib.sha256(versions.encode())
    for name in (source, *HEADERS):
        h.update((SOURCE_DIR / name).read_bytes())
    return h.hexdigest()[:16]


def _flags() -> tuple[list[str], list[str]]:
    casadi_dir, prefix = _site_dirs()
    flags = ["-std=c++17", "-O0", "-w"] + [f"-D{d}" for d in DEFINES]
    flags += [f"-I{casadi_dir / 'include'}", f"-I{casadi_dir / 'include' / 'eigen3'}", f"-I{prefix / 'include'}"]
    link = []
    for d in (casadi_dir, prefix / "lib"):
        link += [f"-L{d}", f"-Wl,-rpath,{d}"]
    return flags, link + ["-lcasadi", "-lpinocchio_default"]


def _parallel_jobs() -> int:
    try:
        available = os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_AVPHYS_PAGES") / 2**30
    except (ValueError, OSError):
        available = 8.0
    return max(1, min(os.cpu_count() or 1, int(available // GIB_PER_COMPILE_JOB)))


def generator_executable() -> Path:
    """Path of the compiled generator, building what is missing first (minutes, once).

    Object files are cached per unit, so a change to one unit recompiles only that unit. A
    file lock serialises concurrent builds; results are written to temporary names and
    renamed into place, so an interrupted build never leaves a corrupt cache entry.
    """
    cxx = find_compiler()
    versions = _versions(cxx)
    units = {src: _unit_key(src, versions) for src in SOURCES}
    key = hashlib.sha256("".join(units.values()).encode()).hexdigest()[:16]
    root = cache_dir()
    exe = root / f"generator-{key}" / EXECUTABLE
    objects = root / "objects"
    objects.mkdir(exist_ok=True)
    return build_once(exe, lambda: _build(cxx, units, objects, exe), lock=root / "generator.lock")


def _build(cxx: str, units: dict[str, str], objects: Path, exe: Path) -> None:
    """Compile the missing units (each logged at INFO as it starts and finishes, with a tqdm bar
    on stderr if it is a terminal) and link the generator; the start of a multi-minute compile
    is the one WARNING."""
    flags, link_flags = _flags()
    todo = [(src, objects / f"{Path(src).stem}-{k}.o") for src, k in units.items()]
    missing = [(src, obj) for src, obj in todo if not obj.exists()]
    jobs = _parallel_jobs()
    total = len(missing)
    if missing:
        cached = len(todo) - total
        log.warning(
            "compiling the dynamics generator once: %d unit%s%s, %d at a time; Pinocchio's templates "
            "on casadi::SX take a few minutes and ~3 GB of memory per unit",
            total, "" if total == 1 else "s", f" ({cached} already compiled)" if cached else "", jobs,
        )  # fmt: skip
    start = time.monotonic()

    def compile_unit(number: int, src: str, obj: Path) -> subprocess.CompletedProcess:
        log.info("compiling the dynamics generator: unit %d/%d %s ...", number, total, src)
        began = time.monotonic()
        tmp = obj.with_suffix(f".{os.getpid()}.tmp")
        result = subprocess.run(
            [cxx, *flags, "-c", str(SOURCE_DIR / src), "-o", str(tmp)], capture_output=True, text=True
        )
        if result.returncode == 0:
            os.replace(tmp, obj)
            log.info(
                "compiling the dynamics generator: unit %d/%d %s done (%.0f s)",
                number,
                total,
                src,
                time.monotonic() - began,
            )
        return result

    if missing:
        with (
            ThreadPoolExecutor(max_workers=jobs) as pool,
            tqdm(total=total, desc="dynamics generator", unit="unit", file=sys.stderr, disable=None) as bar,
            logging_redirect_tqdm([logging.root, logging.getLogger("forgepath")]),
        ):
            futures = {pool.submit(compile_unit, k, src, obj): src for k, (src, obj) in enumerate(missing, 1)}
            for future in as_completed(futures):
                src, result = futures[future], future.result()
                if result.returncode != 0:
                    for other in futures:
                        other.cancel()
                    raise DynamicsBuildError(
                        f"compiling {src} failed (exit {result.returncode}):\n{result.stderr[-4000:]}"
                    )
                bar.set_postfix_str(src)
                bar.update(1)
    exe.parent.mkdir(parents=True, exist_ok=True)
    tmp = exe.with_suffix(f".{os.getpid()}.tmp")
    log.info("linking the dynamics generator")
    result = subprocess.run(
        [cxx, *(str(o) for _, o in todo), "-o", str(tmp), *link_flags], capture_output=True, text=True
    )
    if result.returncode != 0:
        raise DynamicsBuildError(f"linking the dynamics generator failed:\n{result.stderr[-4000:]}")
    os.replace(tmp, exe)
    if missing:
        log.info("dynamics generator built in %.0f s", time.monotonic() - start)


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


def tool_at_joint(model: pin.Model, tool_frame: str) -> tuple[pin.Model, pin.SE3]:
    """A copy of `model` whose tool frame sits at the origin of its parent joint, and the tool
    frame's placement in that joint's frame: the model the functions are generated for and
    the placement ``load_generated`` composes onto them."""
    base = model.copy()
    frame_id = base.getFrameId(tool_frame)
    frame = base.frames[frame_id]
    placement = pin.SE3(frame.placement)
    frame.placement = pin.SE3.Identity()
    base.frames[frame_id] = frame
    return base, placement


def model_hash(text: str) -> str:
    """Key of generated functions that does not depend on the local compiler: a hash of the
    model text alone (the shipped folders are named by it)."""
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def shipped_directory(text: str, root: Path | None = None) -> Path | None:
    """The shipped folder of functions generated from model text `text`, or None."""
    folder = (SHIPPED_DIR if root is None else root) / model_hash(text)
    model_file = folder / MODEL_FILE
    if not model_file.is_file() or model_file.read_text() != text:
        return None
    if any(not (folder / f"{n}.casadi").is_file() for n in FUNCTION_NAMES):
        return None
    return folder


def load_generated(model: pin.Model, tool_frame: str, coulomb: np.ndarray, viscous: np.ndarray) -> Dynamics:
    """The Dynamics of `model` with its tool at `tool_frame`: the functions generated for the
    tool's parent joint, from the shipped folder if there is one for this arm, else from the
    cache or the generator, with the tool placement composed onto them."""
    base, placement = tool_at_joint(model, tool_frame)
    text = model_text(base, tool_frame)
    shipped = shipped_directory(text)
    if shipped is not None:
        try:
            return load_dynamics(shipped, coulomb, viscous, placement)
        except RuntimeError as exc:  # e.g. serialized by a casadi this one cannot read
            log.warning("cannot load the shipped dynamics in %s (%s); generating them instead", shipped, exc)
    return load_dynamics(generate(base, tool_frame), coulomb, viscous, placement)


def run_generator(exe: Path, text: str, out: Path) -> None:
    """Run the generator on model text `text`, writing model.txt and the functions into `out`."""
    out.mkdir(parents=True, exist_ok=True)
    (out / MODEL_FILE).write_text(text)
    result = subprocess.run([str(exe), str(out / MODEL_FILE), str(out)], capture_output=True, text=True)
    if result.returncode != 0:
        raise DynamicsBuildError(f"generating the dynamics failed:\n{result.stderr[-4000:]}")
    missing = [n for n in FUNCTION_NAMES if not (out / f"{n}.casadi").exists()]
    if missing:
        raise DynamicsBuildError(f"the generator did not write {missing}")


def generate(model: pin.Model, tool_frame: str) -> Path:
    """Directory of the robot's serialized casadi.Functions (for the tool frame exactly where
    `model` has it), generating them into the cache if needed."""
    text = model_text(model, tool_frame)
    exe = generator_executable()
    key = hashlib.sha256((exe.parent.name + "\n" + text).encode()).hexdigest()[:20]
    final = cache_dir() / "robots" / key

    def build() -> None:
        work = Path(tempfile.mkdtemp(prefix=f"{key}-", dir=final.parent))
        try:
            run_generator(exe, text, work)
            (work / "complete").write_text("ok\n")
            if final.exists():
                shutil.rmtree(final)
            os.replace(work, final)
        finally:
            if work.exists():
                shutil.rmtree(work, ignore_errors=True)

    return build_once(final, build, ready=(final / "complete").exists)
