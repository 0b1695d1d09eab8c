"""An exported controller folder built as a shared library and driven from Python (ctypes).

    library = build_shared_library(exported)              # cc -std=c99 -O3 -shared ...
    controller = CController(library, exported.nq, exported.constants)   # a Controller for the simulation
    tau = controller.compute(t, measurement, reference)   # fp_controller_step, embedded reference

The same binding as the in-simulation controller's (control/hybrid/controller_binding.py), on the
exported build, initialised with the scenario's settings (fp_scenario_settings); the
reference argument of ``compute`` is ignored by default (the embedded table is read), or
passed sample by sample with ``feed_reference=True`` (fp_controller_step_reference).
"""

from __future__ import annotations

import ctypes
import os
import subprocess
from pathlib import Path
from typing import Sequence

import numpy as np

from forgepath.control.cell.signals import Measurement, Reference
from forgepath.control.export_c.export import ExportedController
from forgepath.control.hybrid.controller_binding import ControllerBinding
from forgepath.robots.build_cache import find_compiler

SANITIZERS = ("-fsanitize=address,undefined", "-fno-sanitize-recover=all", "-fno-omit-frame-pointer", "-g")


def compiler() -> str:
    """The C compiler: $CC, else cc / gcc / clang (control/hybrid/compiled_function.py)."""
    found = find_compiler("c")
    if found is not None:
        return found
    raise RuntimeError("no C compiler found (install gcc, e.g. `apt install gcc`, or set CC)")


def build_shared_library(
    exported: ExportedController, flags: Sequence[str] = ("-O3",), name: str = "libforgepath_controller.so"
) -> Path:
    """Compile the exported sources into ``<directory>/build/<name>`` (-std=c99 and `flags`);
    returns its path. The strict warnings are the Makefile's (tests build it with make).

    Raises:
        subprocess.CalledProcessError: the compiler failed (its output is in the exception).
    """
    build = exported.directory / "build"
    build.mkdir(exist_ok=True)
    output, partial = build / name, build / f".{name}.partial"
    command = [compiler(), "-std=c99", *flags, "-fPIC", "-shared", *exported.compiler_inputs(), "-o", str(partial),
               "-lm"]  # fmt: skip
    subprocess.run(command, check=True, capture_output=True, text=True)
    os.replace(partial, output)
    return output


class CController:
    """An instance of the exported controller (a Controller for control.simulation.run).

    Args:
        library: path of the shared library (build_shared_library).
        nq, constants: its joints and QP constants (ExportedController.nq, .constants).
        feed_reference: pass ``compute``'s reference to the C controller each step
            (fp_controller_step_reference) instead of its embedded table.
        upcoming_contact: with feed_reference, maps a segment index to the contact the next
            segment asks for (control/simulation/reference.py upcoming_contacts).
    """

    def __init__(self, library: str | Path, nq: int, constants: int, feed_reference: bool = False,
                 upcoming_contact=None):  # fmt: skip
        self.binding = b = ControllerBinding(library, nq, constants, upcoming_contact)
        self.nq = nq
        self.feed_reference = feed_reference
        lib = b.lib
        self._step = ctypes.CDLL(str(library)).fp_controller_step  # (no argtypes: see ControllerBinding)
        lib.fp_reference_at.argtypes = [ctypes.c_void_p, ctypes.c_double, ctypes.c_void_p]
        lib.fp_reference_duration.restype = lib.fp_reference_period.restype = ctypes.c_double
        self.settings = b.settings_type.in_dll(lib, "fp_scenario_settings")
        b.init(self.settings)
        self.last_info: dict = {}

    @property
    def duration(self) -> float:
        return float(self.binding.lib.fp_reference_duration())

    @property
    def period(self) -> float:
        return float(self.binding.lib.fp_reference_period())

    def reset(self) -> None:
        self.binding.reset()

    def set_payload(self, parameters: np.ndarray) -> int:
        return self.binding.set_payload(parameters)

    def request_stop(self) -> None:
        self.binding.request_stop()

    def embedded_reference(self, t: float) -> dict[str, np.ndarray]:
        """fp_reference_at: the embedded reference at t as arrays (rotation 3x3)."""
        b = self.binding
        # its own fp_reference (the doubles, then the two int flags in the last slot), not the
        # binding's: load rewrites that one's flags only when they change
        written = np.zeros(b.reference.size + 1)
        status = b.lib.fp_reference_at(b.address, float(t), written.ctypes.data)
        if status != 0:
            raise ValueError(f"fp_reference_at returned {status}")
        n, r, flags = self.nq, written[:-1], written[-1:].view(np.int32)
        names = [("q", n), ("qd", n), ("qdd", n), ("position", 3), ("rotation", 9), ("twist", 6), ("accel", 6),
                 ("normal", 3), ("point", 3), ("stiffness", 1), ("force", 1), ("force_rate", 1), ("force_accel", 1),
                 ("upcoming_normal", 3), ("upcoming_point", 3), ("upcoming_stiffness", 1), ("upcoming_force", 1),
                 ("upcoming_force_rate", 1), ("upcoming_force_accel", 1)]  # fmt: skip
        out, k = {}, 0
        for name, size in names:
            out[name] = r[k : k + size] if size > 1 else np.array(r[k])
            k += size
        out["rotation"] = out["rotation"].reshape(3, 3)
        out["in_contact"], out["upcoming"] = (int(x) for x in flags)
        return out

    def compute(self, t: float, measurement: Measurement, reference: Reference | None = None) -> np.ndarray:
        """Joint torques (N m) from the C controller for this measurement."""
        b = self.binding
        if self.feed_reference and reference is not None:
            b.load(measurement, reference)
            b.step(t, measurement.t)
        else:
            b.q[:], b.qd[:], b.wrench[:] = measurement.q, measurement.qd, measurement.wrench
            a = b._arguments
            self._step(a[0], ctypes.c_double(t), a[3], a[4], a[5], a[6])
        self.last_info = b.info()
        return b.tau.copy()
