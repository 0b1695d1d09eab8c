"""The exported C controller, built as a shared library and driven from Python through ctypes.

    library = build_shared_library(exported)              # gcc -std=c99 -O2 -shared ...
    controller = CController(library)                     # a Controller for control.simulation
    tau = controller.compute(t, measurement, reference)   # fp_controller_step, embedded reference

This is how tests and benchmarks put the C controller in the same MuJoCo loop as the Python
one. The struct lives in a ctypes buffer owned by the CController; the reference argument of
``compute`` is ignored by default (the C controller reads its embedded table), or passed
sample by sample with ``feed_reference=True`` (fp_controller_step_reference).
"""

from __future__ import annotations

import ctypes
import os
import subprocess
from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

import numpy as np

from forgepath.control.compiled_function import find_c_compiler
from forgepath.control.signals import Measurement, Reference

from .export import ExportedController

WARNINGS = ("-std=c99", "-Wall", "-Wextra", "-Werror")
SANITIZERS = ("-fsanitize=address,undefined", "-fno-sanitize-recover=all", "-fno-omit-frame-pointer", "-g")

def compiler() -> str:
    """The C compiler: $CC, else cc / gcc / clang (control/compiled_function.py)."""
    found = find_c_compiler()
    if found is not None:
        return found
    raise RuntimeError("no C compiler found (install gcc, e.g. `apt install gcc`, or set CC)")


def build_shared_library(
    exported: ExportedController, flags: Sequence[str] = ("-O2",), name: str = "libforgepath_controller.so"
) -> Path:
    """Compile the exported sources into ``<directory>/build/<name>`` with the warnings of
    the export (-std=c99 -Wall -Wextra -Werror) and `flags`; returns its path.

    Raises:
        subprocess.CalledProcessError: the compiler failed (its output is in the exception).
    """
    root = exported.directory
    build = root / "build"
    build.mkdir(exist_ok=True)
    output = build / name
    partial = build / f".{name}.partial"
    command = [compiler(), *WARNINGS, *flags, "-fPIC", "-shared", *exported.compiler_inputs(), "-o", str(partial), "-lm"]
    subprocess.run(command, check=True, capture_output=True, text=True)
    os.replace(partial, output)
    return output




def _reference_type(n: int) -> type[ctypes.Structure]:
    d = ctypes.c_double
    fields = [("q", d * n), ("qd", d * n), ("qdd", d * n), ("position", d * 3), ("rotation", d * 9),
              ("twist", d * 6), ("accel", d * 6), ("in_contact", ctypes.c_int), ("normal", d * 3),
              ("point", d * 3), ("stiffness", d), ("force", d), ("force_rate", d), ("force_accel", d),
              ("upcoming", ctypes.c_int), ("upcoming_normal", d * 3), ("upcoming_point", d * 3),
              ("upcoming_stiffness", d), ("upcoming_force", d), ("upcoming_force_rate", d),
              ("upcoming_force_accel", d)]  # fmt: skip
    return type("fp_reference", (ctypes.Structure,), {"_fields_": fields})


def _info_type(n: int) -> type[ctypes.Structure]:
    d = ctypes.c_double
    fields = [("status", ctypes.c_int), ("phase", ctypes.c_int), ("qp_status", ctypes.c_int),
              ("qp_iterations", ctypes.c_int), ("normal_force", d), ("force_command", d), ("payload", d * 10),
              ("disturbance", d * n)]  # fmt: skip
    return type("fp_step_info", (ctypes.Structure,), {"_fields_": fields})


@dataclass(frozen=True)
class StepResult:
    """One call of the C step: its status and torques (N m)."""

    status: int
    tau: np.ndarray


class CController:
    """An instance of the exported controller (a Controller for control.simulation.run).

    Args:
        library: path of the shared library (build_shared_library).
        nq: joints the controller was exported for.
        feed_reference: pass ``compute``'s reference to the C controller each step
            (fp_controller_step_reference) instead of its embedded table.
        upcoming_contact: with feed_reference, maps a scenario segment index to the contact
            the next segment asks for (control/reference.py upcoming_contacts).
    """

    def __init__(self, library: str | Path, nq: int = 6, feed_reference: bool = False, upcoming_contact=None):
        self.library = Path(library)
        self.lib = ctypes.CDLL(str(self.library))
        self.nq = nq
        self.feed_reference = feed_reference
        self.upcoming_contact = upcoming_contact
        lib = self.lib
        lib.fp_controller_size.restype = ctypes.c_size_t
        double_p = ctypes.POINTER(ctypes.c_double)
        lib.fp_controller_step.argtypes = [ctypes.c_void_p, ctypes.c_double, double_p, double_p, double_p, double_p]
        lib.fp_controller_step_reference.argtypes = [ctypes.c_void_p, ctypes.c_double, ctypes.c_void_p, double_p,
                                                     double_p, double_p, double_p]  # fmt: skip
        lib.fp_controller_set_payload.argtypes = [ctypes.c_void_p, double_p]
        lib.fp_reference_at.argtypes = [ctypes.c_void_p, ctypes.c_double, ctypes.c_void_p]
        lib.fp_controller_info.argtypes = [ctypes.c_void_p, ctypes.c_void_p]
        lib.fp_controller_init.argtypes = [ctypes.c_void_p]
        lib.fp_controller_reset.argtypes = [ctypes.c_void_p]
        lib.fp_reference_duration.restype = ctypes.c_double
        lib.fp_reference_period.restype = ctypes.c_double
        self.size = int(lib.fp_controller_size())
        self._memory = ctypes.create_string_buffer(self.size)
        self._handle = ctypes.cast(self._memory, ctypes.c_void_p)
        self._reference = _reference_type(nq)()
        self._info = _info_type(nq)()
        self._q, self._qd, self._wrench, self._tau = np.zeros(nq), np.zeros(nq), np.zeros(6), np.zeros(nq)
        self._pointers = [a.ctypes.data_as(double_p) for a in (self._q, self._qd, self._wrench, self._tau)]
        status = lib.fp_controller_init(self._handle)
        if status != 0:
            raise RuntimeError(f"fp_controller_init returned {status}")
        self.last_info: dict = {}
        self.last_status = 0

    @property
    def duration(self) -> float:
        """Duration of the embedded reference, s."""
        return float(self.lib.fp_reference_duration())

    @property
    def period(self) -> float:
        """Sample period of the embedded reference, s."""
        return float(self.lib.fp_reference_period())

    def reset(self) -> None:
        self.lib.fp_controller_reset(self._handle)

    def set_payload(self, parameters: np.ndarray) -> int:
        """fp_controller_set_payload; returns its status."""
        p = np.ascontiguousarray(parameters, dtype=float).reshape(10)
        return int(self.lib.fp_controller_set_payload(self._handle, p.ctypes.data_as(ctypes.POINTER(ctypes.c_double))))

    def _step(self, t: float, q, qd, wrench, reference: Reference | None = None) -> int:
        """One C step into the torque buffer: with the embedded reference, or with `reference`
        (fp_controller_step_reference); returns the status."""
        self._q[:], self._qd[:], self._wrench[:] = q, qd, wrench
        if reference is None:
            return int(self.lib.fp_controller_step(self._handle, float(t), *self._pointers))
        self._fill_reference(reference)
        return int(self.lib.fp_controller_step_reference(self._handle, float(t), ctypes.byref(self._reference),
                                                         *self._pointers))  # fmt: skip

    def step(self, t: float, q, qd, wrench) -> StepResult:
        """fp_controller_step with the embedded reference."""
        return StepResult(self._step(t, q, qd, wrench), self._tau.copy())

    def embedded_reference(self, t: float) -> dict[str, np.ndarray]:
        """fp_reference_at: the embedded reference at t as arrays (rotation 3x3)."""
        status = self.lib.fp_reference_at(self._handle, float(t), ctypes.byref(self._reference))
        if status != 0:
            raise ValueError(f"fp_reference_at returned {status}")
        r = self._reference
        out = {name: np.array(getattr(r, name)) for name, _ in r._fields_ if name not in ("in_contact", "upcoming")}
        out["rotation"] = out["rotation"].reshape(3, 3)
        out["in_contact"], out["upcoming"] = int(r.in_contact), int(r.upcoming)
        return out

    def _fill_reference(self, reference: Reference) -> None:
        r = self._reference
        for name in ("q", "qd", "qdd"):
            getattr(r, name)[:] = np.asarray(getattr(reference, name), dtype=float)
        r.position[:] = reference.position
        r.rotation[:] = np.asarray(reference.rotation).reshape(-1)
        r.twist[:], r.accel[:] = reference.twist, reference.accel
        contact = reference.contact
        r.in_contact = int(contact is not None)
        if contact is not None:
            r.normal[:], r.point[:] = contact.normal, contact.point
            r.stiffness, r.force, r.force_rate, r.force_accel = (contact.stiffness, contact.force,
                                                                 contact.force_rate, contact.force_accel)  # fmt: skip
        coming = None if contact is not None or self.upcoming_contact is None else self.upcoming_contact(reference.segment)
        r.upcoming = int(coming is not None)
        if coming is not None:
            r.upcoming_normal[:], r.upcoming_point[:] = coming.normal, coming.point
            r.upcoming_stiffness, r.upcoming_force = coming.stiffness, coming.force
            r.upcoming_force_rate, r.upcoming_force_accel = coming.force_rate, coming.force_accel

    def compute(self, t: float, measurement: Measurement, reference: Reference | None = None) -> np.ndarray:
        """Joint torques (N m) from the C controller for this measurement."""
        status = self._step(t, measurement.q, measurement.qd, measurement.wrench,
                            reference if self.feed_reference else None)  # fmt: skip
        self.last_status = status
        self.lib.fp_controller_info(self._handle, ctypes.byref(self._info))
        info = self._info
        self.last_info = {
            "status": int(status),
            "phase": int(info.phase),
            "qp_iterations": int(info.qp_iterations),
            "qp_status_value": int(info.qp_status),
            "fallback": int(status in (1, 2)),
            "normal_force": float(info.normal_force),
            "force_command": float(info.force_command),
            "payload_mass": float(info.payload[0]),
            "disturbance": np.array(info.disturbance),
        }
        return self._tau.copy()
