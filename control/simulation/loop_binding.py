"""The binding of loop_c/fp_loop.c, the loop's control periods: its library, its data, and
the buffers Python shares with it.

control/simulation/loop.py drives it: ``LoopData.run`` runs a stretch of control steps in C
and calls Python back (``hook(event, k, j)``) only for the events a step's bit in ``hooks``
asks for (``HOOK_*``: progress and cell faults before the sensors, sensor faults on the
sample, a controller written in Python, a payload change within a period).
"""

from __future__ import annotations

import ctypes
import functools
import logging
import os
import subprocess
import tempfile
from collections.abc import Callable
from pathlib import Path

import mujoco
import numpy as np

from forgepath.control.c_struct import c_typedef, ctypes_struct
from forgepath.control.hybrid.compiled_function import cached_library

logger = logging.getLogger(__name__)

SOURCE = Path(__file__).resolve().parent / "loop_c" / "fp_loop.c"
COMPILE_FLAGS = ("-std=c99", "-O2", "-fPIC", "-shared", "-D_POSIX_C_SOURCE=199309L")

# the events of a step that Python handles, bits of `hooks` (fp_loop.c's FP_HOOK_*, written from these)
HOOK_BEFORE = 1  # before mj_forward: progress report, payload carried, cell faults
HOOK_SENSED = 2  # the noisy sample (LoopData.sample): sensor faults; returns their extra delay
HOOK_CONTROL = 4  # the controller in Python: LoopData.measured in, LoopData.command out
HOOK_PAYLOAD = 8  # physics step j > 0 of the period: the payload may change
HOOK_FAILED = -2  # fp_loop_run's result when a hook failed
_EVENTS = {"HOOK_BEFORE": HOOK_BEFORE, "HOOK_SENSED": HOOK_SENSED, "HOOK_CONTROL": HOOK_CONTROL,
           "HOOK_PAYLOAD": HOOK_PAYLOAD}  # fmt: skip

HookFunction = ctypes.CFUNCTYPE(ctypes.c_int, ctypes.c_int, ctypes.c_long, ctypes.c_int)

_int_p, _double_p, _uchar_p = (
    ctypes.POINTER(ctypes.c_int),
    ctypes.POINTER(ctypes.c_double),
    ctypes.POINTER(ctypes.c_ubyte),
)
_long_long_p = ctypes.POINTER(ctypes.c_longlong)
# the C types of fp_loop_data's fields, as ctypes sees them
_CTYPES = {
    "int": ctypes.c_int, "long": ctypes.c_long, "double": ctypes.c_double, "const int *": _int_p,
    "const double *": _double_p, "double *": _double_p, "const unsigned char *": _uchar_p, "unsigned char *": _uchar_p,
    "long long *": _long_long_p, "const char *": ctypes.c_void_p, "char *": ctypes.c_void_p, "void *": ctypes.c_void_p,
    "fp_step_function": ctypes.c_void_p, "fp_hook_function": HookFunction,
}  # fmt: skip

# the log's columns C writes, rows indexed by k: (field, the log's key)
_LOG_DOUBLES = (
    ("t", "t"), ("q", "q"), ("qd", "qd"), ("q_meas", "q_meas"), ("qd_meas", "qd_meas"), ("wrench", "wrench"),
    ("wrench_true", "wrench_true"), ("tau_cmd", "tau_cmd"), ("tau", "tau"), ("tool_pos", "tool_pos"),
    ("tool_rot", "tool_rot"), ("force_n", "force_n"), ("payload_mass_log", "payload_mass"), ("step_us", "step_us"),
    ("unplanned_force", "unplanned_contact_force_n"), ("unplanned_pair_force", "unplanned_contact_pair_force_n"),
)  # fmt: skip
_LOG_LONGS = (("contact_surface", "contact_surface"), ("unplanned_geoms", "unplanned_contact_geoms"))
_LOG_BOOLS = (("saturated", "saturated"), ("nan_hold", "nan_hold"), ("in_contact", "in_contact"))

# fp_loop_data, what fp_loop_run runs on: (field, C type, count, what it is). The one definition: the
# C typedef (fp_loop_data.h) is written from it into the build, the ctypes mirror made from it.
FIELDS = (
    ("n", "int", 1, "robot joints"),
    ("physics_steps", "int", 1, "physics steps per control period"),
    ("euler", "int", 1, "the model integrates with Euler"),
    ("max_pairs", "int", 1, "unplanned geom pairs logged per step"),
    ("control_dt", "double", 1, "s"),
    ("q_sensor", "const int *", 1, "sensordata index of each joint's position"),
    ("qd_sensor", "const int *", 1, "... and velocity"),
    ("force_adr", "int", 1, "sensordata index of the wrist F/T force"),
    ("torque_adr", "int", 1, "... and torque"),
    ("ctrl_adr", "const int *", 1, "the ctrl entry of each joint's motor"),
    ("dof_adr", "const int *", 1, "each joint's dof"),
    ("gear", "const double *", 1, "ctrl = tau / gear"),
    ("ctrl_low", "const double *", 1, "the ctrl range"),
    ("ctrl_high", "const double *", 1, ""),
    ("damping", "const double *", 1, "N m s/rad: the hold that replaces a non-finite command"),
    ("last_finite", "double *", 1, "the last finite command"),
    ("tool_site", "int", 1, ""),
    ("tip_geom", "int", 1, ""),
    ("surface_of_geom", "const int *", 1, "per geom: the surface's index, or -1"),
    ("role", "const int *", 1, "per geom: nonzero when it moves with the arm"),
    ("intended", "const unsigned char *", 1, "per geom: a surface the tip may touch in this segment"),
    ("payload_mass", "double", 1, "kg, carried now"),
    ("noise_std", "const double *", 1, "the channel's noise [q (n), qd (n), wrench (6)]; NULL: noiseless"),
    ("noise", "const double *", 1, "its standard normal draws, one row of 2 n + 6 per step from k0"),
    ("delay", "int", 1, "periods"),
    ("sample", "double *", 1, "the step's noisy sample [t, q, qd, wrench] (2 n + 7)"),
    ("samples", "double *", 1, "the delay line: rows like `sample`, a ring"),
    ("capacity", "int", 1, "rows of the ring: the longest delay + 1"),
    ("held", "int", 1, "rows held"),
    ("oldest", "int", 1, "where the oldest is"),
    ("measured", "double *", 1, "what the controller gets, a row like `sample`"),
    ("command", "double *", 1, "the controller's torques (n), N m"),
    ("step", "fp_step_function", 1, "the C step; NULL: every step has FP_HOOK_CONTROL"),
    ("controller", "void *", 1, ""),
    ("info", "const char *", 1, "the C step's fp_step_info, read after each of its steps"),
    ("info_size", "long", 1, ""),
    ("reference", "const char *", 1, "fp_reference of step k at reference + (k - k0) * reference_size"),
    ("reference_size", "long", 1, ""),
    ("hook", "fp_hook_function", 1, "Python's part of a step"),
    ("hooks", "const unsigned char *", 1, "per step from k0: the FP_HOOK_ events Python handles"),
    *((name, "double *", 1, f"the log's {key}") for name, key in _LOG_DOUBLES),
    *((name, "long long *", 1, f"the log's {key}") for name, key in _LOG_LONGS),
    *((name, "unsigned char *", 1, f"the log's {key}") for name, key in _LOG_BOOLS),
    ("info_rows", "char *", 1, "the log's C step records"),
    ("diverged", "int", 1, "set when MuJoCo reported a diverging state at the end of a step"),
)


_LoopData = ctypes_struct("fp_loop_data", FIELDS, _CTYPES)


def struct_header() -> str:
    """fp_loop_data.h, which fp_loop.c includes: the HOOK_* events and the typedef of FIELDS."""
    events = ", ".join(f"FP_{name} = {value}" for name, value in _EVENTS.items())
    return (f"/* Written by control/simulation/loop_binding.py. */\nenum {{ {events} }};\n"
            f"#define FP_LOOP_HOOK_FAILED ({HOOK_FAILED})\n" + c_typedef("fp_loop_data", FIELDS))  # fmt: skip


@functools.cache
def loop_library() -> ctypes.CDLL:
    """fp_loop.c compiled against the MuJoCo this process runs (cached on disk).

    Raises:
        RuntimeError: no C compiler, or the build failed.
    """
    package = Path(mujoco.__file__).resolve().parent
    shared = sorted(package.glob("libmujoco.so*")) or sorted(package.glob("libmujoco*.dylib"))
    if not shared or not (package / "include" / "mujoco" / "mujoco.h").exists():
        raise RuntimeError(f"the simulation loop needs MuJoCo's library and headers, not found in {package}")
    header = struct_header()
    key = SOURCE.read_bytes() + header.encode() + " ".join(COMPILE_FLAGS).encode() + mujoco.__version__.encode()

    def build(compiler: str, library: Path) -> None:
        with tempfile.TemporaryDirectory(dir=library.parent) as work:
            (Path(work) / "fp_loop_data.h").write_text(header)
            partial = Path(work) / library.name
            command = [compiler, *COMPILE_FLAGS, f"-I{work}", f"-I{package / 'include'}", str(SOURCE), "-o", str(partial),
                       f"-L{package}", f"-l:{shared[0].name}", f"-Wl,-rpath,{package}", "-lm"]  # fmt: skip
            subprocess.run(command, check=True, capture_output=True, text=True)
            os.replace(partial, library)  # atomic: concurrent processes see all of it or nothing

    try:
        path = cached_library("fp_loop", key, build, required=True)
    except (OSError, subprocess.CalledProcessError) as exc:
        detail = getattr(exc, "stderr", None) or exc
        raise RuntimeError(f"building the simulation loop ({SOURCE.name}) failed: {detail}") from exc
    if path is None:
        raise RuntimeError(
            "the simulation loop is C and needs a C compiler (cc or gcc; scripts/system-packages.sh installs one)"
        )
    lib = ctypes.CDLL(str(path))
    lib.fp_loop_run.restype = ctypes.c_long
    lib.fp_loop_run.argtypes = [ctypes.c_void_p, ctypes.c_void_p, ctypes.c_void_p, ctypes.c_long, ctypes.c_long]
    return lib


def _pointer(array: np.ndarray, kind):
    return array.ctypes.data_as(kind)


class LoopData:
    """fp_loop.c's data for one run of `cell`: its indices, the measurement channel, the
    controller and the log arrays (`arrays`, loop.py's, written in place).

    Args:
        cell: the simulated cell (control/cell/cell.Cell).
        settings: the run's SimulationSettings.
        damping: N m s/rad per joint, the hold that replaces a non-finite command.
        arrays: the log's arrays by key, one row per control step.
        capacity: rows of the delay line, the longest delay + 1.
        hook: ``hook(event, k, j) -> int``, Python's part of a step (HOOK_*); an exception it
            raises stops the run and is raised again by :meth:`run`.
        c_step: the C step's binding (ControllerBinding), called from C, or None: every step's
            controller is Python's (HOOK_CONTROL).
        info_rows: the records the C step's info is copied to after each of its steps.

    Raises:
        RuntimeError: the loop's library cannot be built (``loop_library``).
    """

    def __init__(self, cell, settings, damping: np.ndarray, arrays: dict, capacity: int,
                 hook: Callable[[int, int, int], int], c_step=None, info_rows: np.ndarray | None = None):  # fmt: skip
        # built (or found) now, before the run's clock starts: not a cost of the first stretch
        self._lib = loop_library()
        self._cell, n = cell, cell.nq
        width = 2 * n + 7  # a sample: [t, q, qd, wrench]
        noise = settings.noise
        self._keep = keep = {
            "q_sensor": np.asarray(cell._q_index, dtype=np.int32),
            "qd_sensor": np.asarray(cell._qd_index, dtype=np.int32),
            "ctrl_adr": np.asarray(cell.actuator_ids, dtype=np.int32),
            "dof_adr": np.asarray(cell.dof_adr, dtype=np.int32),
            "gear": np.ascontiguousarray(cell.gear, dtype=float),
            "ctrl_low": np.ascontiguousarray(cell._ctrl_low, dtype=float),
            "ctrl_high": np.ascontiguousarray(cell._ctrl_high, dtype=float),
            "damping": np.ascontiguousarray(damping, dtype=float),
            "last_finite": np.zeros(n),
            "noise_std": noise.std_vector(n),
            "sample": np.zeros(width), "samples": np.zeros((capacity, width)), "measured": np.zeros(width),
            "command": np.zeros(n),
        }  # fmt: skip
        surface, role, intended = cell.contact_tables()
        keep.update(surface=surface, role=role, intended=intended)
        self.sample, self.measured, self.command = keep["sample"], keep["measured"], keep["command"]
        self.noiseless = not keep["noise_std"].any()
        data = self._data = _LoopData()
        data.n, data.physics_steps = n, settings.physics_steps_per_control
        data.euler = int(cell.model.opt.integrator == mujoco.mjtIntegrator.mjINT_EULER)
        data.control_dt = settings.control_dt
        data.force_adr, data.torque_adr = cell._force.start, cell._torque.start
        data.tool_site, data.tip_geom = cell.tool_site_id, cell.tip_geom_id
        data.noise_std = None if self.noiseless else _pointer(keep["noise_std"], _double_p)
        data.delay, data.capacity = int(settings.delay_samples), capacity
        for name in ("q_sensor", "qd_sensor", "ctrl_adr", "dof_adr"):
            setattr(data, name, _pointer(keep[name], _int_p))
        for name in ("gear", "ctrl_low", "ctrl_high", "damping", "last_finite", "sample", "samples", "measured",
                     "command"):  # fmt: skip
            setattr(data, name, _pointer(keep[name], _double_p))
        data.surface_of_geom, data.role = _pointer(surface, _int_p), _pointer(role, _int_p)
        data.intended = _pointer(intended, _uchar_p)
        data.max_pairs = arrays["unplanned_contact_geoms"].shape[1]
        for name, key in _LOG_DOUBLES:
            setattr(data, name, _pointer(arrays[key], _double_p))
        for name, key in _LOG_LONGS:
            setattr(data, name, _pointer(arrays[key], _long_long_p))
        for name, key in _LOG_BOOLS:
            setattr(data, name, _pointer(arrays[key], _uchar_p))
        if c_step is not None:
            data.step, data.controller = c_step.step_address, c_step.address
            data.info, data.info_size = c_step.info_address, info_rows.dtype.itemsize
            data.reference_size = 8 * (c_step.reference.size + 1)
            data.info_rows = info_rows.ctypes.data
        self.error: BaseException | None = None

        def guarded(event: int, k: int, j: int) -> int:
            try:
                return hook(event, k, j) or 0
            except BaseException as exc:  # noqa: BLE001 -- it cannot cross C; run() raises it
                self.error = exc
                return -1

        self._hook = data.hook = HookFunction(guarded)  # kept: C holds a pointer to it

    @property
    def payload_mass(self) -> float:
        return self._data.payload_mass

    @payload_mass.setter
    def payload_mass(self, mass: float) -> None:
        """kg, the payload carried (the log's payload_mass from the next row on)."""
        self._data.payload_mass = float(mass)

    def contacts_changed(self) -> None:
        """The cell's segment changed: the geoms the tip may touch, anew (in place: C holds it)."""
        self._keep["intended"][:] = self._cell.contact_tables()[2]

    @property
    def diverged(self) -> bool:
        return bool(self._data.diverged)

    def run(self, k0: int, k1: int, hooks: np.ndarray, noise: np.ndarray | None = None,
            reference: np.ndarray | None = None) -> int:  # fmt: skip
        """Control steps k0 .. k1-1 (``fp_loop_run``). `hooks`: the HOOK_* events of each
        (uint8, k1 - k0); `noise`: the standard normal draws of their samples (k1 - k0,
        2 n + 6), when the channel is noisy; `reference`: the C step's fp_reference of each
        (ControllerBinding.reference_rows), for the steps without HOOK_CONTROL.

        Returns the step after the last one run: k1, or the one after the step at whose end
        MuJoCo reported a diverging state (``diverged``). Raises what a hook raised."""
        data, cell = self._data, self._cell
        hooks = np.ascontiguousarray(hooks, dtype=np.uint8)
        data.hooks = _pointer(hooks, _uchar_p)
        if not self.noiseless:
            noise = np.ascontiguousarray(noise, dtype=float)
            data.noise = _pointer(noise, _double_p)
        data.reference = None if reference is None else reference.ctypes.data
        reached = self._lib.fp_loop_run(cell.model._address, cell.data._address, ctypes.addressof(data), k0, k1)
        if reached == HOOK_FAILED:
            error, self.error = self.error, None
            raise error
        if reached < 0:
            raise RuntimeError("fp_loop_run refused its arguments")
        return int(reached)
