"""The loop's control steps in C (loop_c/fp_loop.c) when nothing in them needs Python.

control/simulation/loop.py runs a step itself when the step needs Python: a controller written
in Python, measurement noise, delay or faults, a payload or a plan segment that changes, a
progress report, a time past the plan's end. The C step of the hybrid controller, on the
sensors' own readings and a plan that goes on as it was, needs none of that: ``FastLoop.run``
then runs a stretch of such steps in C, MuJoCo's stages and the C step called from C, and
writes the same log rows as loop.py does (tests/test_simulation.py compares the two).

``FastLoop.build`` gives None when the run has no such steps, or without a C compiler.
"""

from __future__ import annotations

import ctypes
import functools
import logging
import os
import subprocess
import tempfile
from pathlib import Path

import mujoco
import numpy as np

from forgepath.control.cell.signals import Measurement
from forgepath.control.hybrid.compiled_function import cached_library

logger = logging.getLogger(__name__)

SOURCE = Path(__file__).resolve().parent / "loop_c" / "fp_loop.c"
COMPILE_FLAGS = ("-std=c99", "-O2", "-fPIC", "-shared", "-D_POSIX_C_SOURCE=199309L")

_int_p, _double_p = ctypes.POINTER(ctypes.c_int), ctypes.POINTER(ctypes.c_double)
_char_p, _uchar_p = ctypes.c_void_p, ctypes.POINTER(ctypes.c_ubyte)
_long_long_p = ctypes.POINTER(ctypes.c_longlong)


class _LoopData(ctypes.Structure):
    """fp_loop_data of fp_loop.c, field by field."""

    _fields_ = [
        ("n", ctypes.c_int), ("physics_steps", ctypes.c_int), ("euler", ctypes.c_int), ("max_pairs", ctypes.c_int),
        ("control_dt", ctypes.c_double), ("q_sensor", _int_p), ("qd_sensor", _int_p), ("force_adr", ctypes.c_int),
        ("torque_adr", ctypes.c_int), ("ctrl_adr", _int_p), ("dof_adr", _int_p), ("gear", _double_p),
        ("ctrl_low", _double_p), ("ctrl_high", _double_p), ("damping", _double_p), ("last_finite", _double_p),
        ("tool_site", ctypes.c_int), ("tip_geom", ctypes.c_int), ("surface_of_geom", _int_p), ("role", _int_p),
        ("intended", _uchar_p), ("payload_mass", ctypes.c_double), ("noise_std", _double_p), ("noise", _double_p),
        ("samples", _double_p), ("capacity", ctypes.c_int), ("held", ctypes.c_int), ("oldest", ctypes.c_int),
        ("step", ctypes.c_void_p),
        ("controller", ctypes.c_void_p), ("info", _char_p), ("info_size", ctypes.c_long), ("reference", _char_p),
        ("reference_size", ctypes.c_long),
        *((name, _double_p) for name in ("t", "q", "qd", "q_meas", "qd_meas", "wrench", "wrench_true", "tau_cmd",
                                         "tau", "tool_pos", "tool_rot", "force_n", "payload_mass_log", "step_us",
                                         "unplanned_force", "unplanned_pair_force")),
        ("contact_surface", _long_long_p), ("unplanned_geoms", _long_long_p),
        ("saturated", _uchar_p), ("nan_hold", _uchar_p), ("in_contact", _uchar_p), ("info_rows", _char_p),
        ("diverged", ctypes.c_int),
    ]  # fmt: skip


@functools.cache
def _library() -> ctypes.CDLL | None:
    """fp_loop.c compiled against the MuJoCo this process runs (cached), or None without a C
    compiler or when the build fails (the loop then runs every step in Python)."""
    package = Path(mujoco.__file__).resolve().parent
    shared = sorted(package.glob("libmujoco.so*")) or sorted(package.glob("libmujoco*.dylib"))
    if not shared or not (package / "include" / "mujoco" / "mujoco.h").exists():
        return None
    key = SOURCE.read_bytes() + " ".join(COMPILE_FLAGS).encode() + mujoco.__version__.encode()

    def build(compiler: str, library: Path) -> None:
        with tempfile.TemporaryDirectory(dir=library.parent) as work:
            partial = Path(work) / library.name
            command = [compiler, *COMPILE_FLAGS, f"-I{package / 'include'}", str(SOURCE), "-o", str(partial),
                       f"-L{package}", f"-l:{shared[0].name}", f"-Wl,-rpath,{package}", "-lm"]  # fmt: skip
            subprocess.run(command, check=True, capture_output=True, text=True)
            os.replace(partial, library)  # atomic: concurrent processes see all of it or nothing

    try:
        path = cached_library("fp_loop", key, build)
    except (OSError, subprocess.CalledProcessError) as exc:
        logger.warning("building the C loop failed (%s); every control step runs in Python", exc)
        return None
    if path is None:
        return None
    lib = ctypes.CDLL(str(path))
    lib.fp_loop_run.restype = ctypes.c_long
    lib.fp_loop_run.argtypes = [ctypes.c_void_p, ctypes.c_void_p, ctypes.c_void_p, ctypes.c_long, ctypes.c_long]
    return lib


def _pointer(array: np.ndarray, kind):
    return array.ctypes.data_as(kind)


class FastLoop:
    """Stretches of a run's control steps in C, writing into loop.py's log arrays.

    Build it with :meth:`build`; before each :meth:`run`, loop.py has run the step before the
    stretch itself (the payload, the segment and the controller's payload set for it).
    """

    def __init__(self, lib: ctypes.CDLL, cell, binding, channel, arrays: dict, records: np.ndarray, settings, damping):
        self._lib, self._cell, self._binding, self._channel = lib, cell, binding, channel
        n = cell.nq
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
            "noise_std": channel.noise_std(n),
            "samples": np.zeros((channel.delay_samples + 1, 2 * n + 7)),
        }
        data = self._data = _LoopData()
        data.n, data.physics_steps = n, settings.physics_steps_per_control
        data.euler = int(cell.model.opt.integrator == mujoco.mjtIntegrator.mjINT_EULER)
        data.control_dt = settings.control_dt
        data.force_adr, data.torque_adr = cell._force.start, cell._torque.start
        data.tool_site, data.tip_geom = cell.tool_site_id, cell.tip_geom_id
        data.noise_std = None if channel.noiseless else _pointer(keep["noise_std"], _double_p)
        data.samples, data.capacity = _pointer(keep["samples"], _double_p), len(keep["samples"])
        for name in ("q_sensor", "qd_sensor", "ctrl_adr", "dof_adr"):
            setattr(data, name, _pointer(keep[name], _int_p))
        for name in ("gear", "ctrl_low", "ctrl_high", "damping", "last_finite"):
            setattr(data, name, _pointer(keep[name], _double_p))
        pairs = arrays["unplanned_contact_geoms"].shape[1]
        data.max_pairs = pairs
        data.step, data.controller = binding.step_address, binding.address
        data.info, data.info_size = binding.info_address, records.dtype.itemsize
        data.reference_size = 8 * (binding.reference.size + 1)
        for name, key in (("t", "t"), ("q", "q"), ("qd", "qd"), ("q_meas", "q_meas"), ("qd_meas", "qd_meas"),
                          ("wrench", "wrench"), ("wrench_true", "wrench_true"), ("tau_cmd", "tau_cmd"), ("tau", "tau"),
                          ("tool_pos", "tool_pos"), ("tool_rot", "tool_rot"), ("force_n", "force_n"),
                          ("payload_mass_log", "payload_mass"), ("step_us", "step_us"),
                          ("unplanned_force", "unplanned_contact_force_n"),
                          ("unplanned_pair_force", "unplanned_contact_pair_force_n")):  # fmt: skip
            setattr(data, name, _pointer(arrays[key], _double_p))
        for name, key in (("contact_surface", "contact_surface"), ("unplanned_geoms", "unplanned_contact_geoms")):
            setattr(data, name, _pointer(arrays[key], _long_long_p))
        for name, key in (("saturated", "saturated"), ("nan_hold", "nan_hold"), ("in_contact", "in_contact")):
            setattr(data, name, arrays[key].ctypes.data_as(_uchar_p))
        data.info_rows = records.ctypes.data
        self._reference_rows: tuple[int, np.ndarray] | None = None

    @classmethod
    def build(cls, cell, controller, reference, channel, faulty: bool, arrays: dict, info_recorder, settings,
              damping):  # fmt: skip
        """A FastLoop for this run, or None when no step of it can run in C: the controller
        has no C step, faults are injected, the reference is not a grid at the control
        period, or there is no C compiler. `channel`: the run's MeasurementChannel."""
        if (faulty or not hasattr(controller, "c_step") or not hasattr(info_recorder, "records")
                or getattr(reference, "period", None) != settings.control_dt or not hasattr(reference, "grid_rows")
                or os.environ.get("FORGEPATH_PYTHON_LOOP")):  # fmt: skip
            return None
        lib = _library()
        if lib is None:
            return None
        return cls(lib, cell, controller.c_step(), channel, arrays, info_recorder.records, settings, damping)

    def run(self, k0: int, k1: int, rows, last_finite: np.ndarray) -> tuple[int, bool, np.ndarray]:
        """Control steps k0 .. k1-1 in C, all in the grid chunk `rows` (GridRows), whose segment
        and payload are those of step k0 - 1; `last_finite`: the last finite command (N m).
        Returns (the step after the last one run: k1, or earlier at the end of the channel's
        block of noise draws or when MuJoCo reported a diverging state; whether it did; the
        last finite command)."""
        cell, data, channel, n = self._cell, self._data, self._channel, self._cell.nq
        if not channel.noiseless:
            noise = self._keep["noise"] = channel.take_noise(k1 - k0, n)
            k1 = k0 + len(noise)  # no further than the channel's block of draws
            data.noise = _pointer(noise, _double_p)
        held = channel.held  # the delay line, oldest first
        samples = self._keep["samples"]
        for row, sample in zip(samples, held):
            row[0], row[1 : 1 + n], row[1 + n : 1 + 2 * n], row[1 + 2 * n :] = (
                sample.t,
                sample.q,
                sample.qd,
                sample.wrench,
            )
        data.held, data.oldest = len(held), 0
        if self._reference_rows is None or self._reference_rows[0] != rows.start:
            self._reference_rows = (rows.start, self._binding.reference_rows(rows))
        table = self._reference_rows[1]
        data.reference = table.ctypes.data + (k0 - rows.start) * data.reference_size
        surface, role, intended = cell.contact_tables()
        self._keep.update(surface=surface, role=role, intended=intended)
        data.surface_of_geom, data.role = _pointer(surface, _int_p), _pointer(role, _int_p)
        data.intended = intended.ctypes.data_as(_uchar_p)
        data.payload_mass = float(cell.payload[0])
        self._keep["last_finite"][:] = last_finite
        reached = self._lib.fp_loop_run(cell.model._address, cell.data._address, ctypes.addressof(data), k0, k1)
        if reached < 0:
            raise RuntimeError("fp_loop_run refused its arguments")
        if not channel.noiseless:
            channel.give_back_noise(k1 - reached)
        rows = (samples[(data.oldest + i) % data.capacity] for i in range(data.held))
        channel.hold([Measurement(float(r[0]), r[1 : 1 + n].copy(), r[1 + n : 1 + 2 * n].copy(), r[1 + 2 * n :].copy())
                      for r in rows])  # fmt: skip
        return int(reached), bool(data.diverged), self._keep["last_finite"].copy()
