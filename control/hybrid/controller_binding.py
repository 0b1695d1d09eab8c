"""The C step's ctypes binding: one fp_controller in a built library, its buffers bound once.

    step = ControllerBinding(build_library(code), nq, n_constants)   # controller_library.py
    step.init(settings)                      # an fp_settings (settings_type): gains, limits, ...
    step.load(measurement, reference)        # into the bound buffers
    status = step.step(t)                    # fp_controller_step_measured on them
    step.info()                              # the last fp_step_info, as a dict

The library (controller_library.py) is the simulation's build of the C step or an exported
folder's; the structs this binding mirrors with ctypes are declared there once, for the
headers and the mirrors both.
"""

from __future__ import annotations

import ctypes
from pathlib import Path

import numpy as np

from forgepath.control.cell.signals import CONTACT_SIZE, reference_fields
from forgepath.control.hybrid import step_status
from forgepath.control.hybrid.controller_library import info_fields, info_type, settings_type
from forgepath.control.registry import ControllerOptionError


class ControllerBinding:
    """One fp_controller instance in a loaded library, with the step's buffers bound once.

    Args:
        library: the shared library (build_library, or an exported folder's build).
        nq: joints.
        constants: FP_QP_CONSTANTS of that library's settings.

    The buffers: ``q``, ``qd``, ``wrench`` (inputs), ``reference`` (the fp_reference's
    doubles, in the header's order) with ``reference_flags`` (in_contact, upcoming), ``tau``.
    ``inputs`` is one array over q, qd, wrench and the reference doubles, so that a caller
    can fill all of them with one np.concatenate(..., out=binding.inputs).
    """

    def __init__(self, library: str | Path, nq: int, constants: int, upcoming_contact=None):
        self.library = Path(library)
        self.upcoming_contact = upcoming_contact
        self._upcoming: dict[int, tuple[np.ndarray, int]] = {}
        self._flags = (-1, -1)
        self.nq = n = nq
        self.lib = lib = ctypes.CDLL(str(self.library))
        self.settings_type = settings_type(n, constants)
        void = ctypes.c_void_p
        lib.fp_controller_size.restype = ctypes.c_size_t
        for name in ("fp_controller_init", "fp_controller_set_settings", "fp_controller_set_payload",
                     "fp_controller_qp"):  # fmt: skip
            getattr(lib, name).argtypes = [void, void]
        lib.fp_controller_reset.argtypes = [void]
        lib.fp_controller_request_stop.argtypes = [void]
        # one joint's stop profile (control/hybrid/stop_envelope.py brakes with them)
        lib.fp_stop_plan.argtypes, lib.fp_stop_plan.restype = [ctypes.c_double] * 6 + [void], ctypes.c_int
        lib.fp_stop_sample_times.argtypes = [void, void, ctypes.c_int, ctypes.c_int, void]
        lib.fp_stop_sample_times.restype = None
        lib.fp_settings_problem.argtypes, lib.fp_settings_problem.restype = [void], ctypes.c_char_p
        # called without argtypes, on prebuilt pointer objects: converting seven arguments per
        # call costs more than the call itself
        self._step = ctypes.CDLL(str(self.library)).fp_controller_step_measured
        self.memory = ctypes.create_string_buffer(int(lib.fp_controller_size()))
        self.address = ctypes.addressof(self.memory)
        # fp_reference's doubles (joint and tool, contact, upcoming contact); its two ints follow
        reference_doubles = sum(count for _, kind, count, _ in reference_fields(n) if kind == "double")
        self.buffer = np.zeros(2 * n + 6 + reference_doubles + 1 + n)
        b = self.buffer
        self.q, self.qd, self.wrench = b[:n], b[n : 2 * n], b[2 * n : 2 * n + 6]
        self.inputs = b[: 2 * n + 6 + reference_doubles]
        self.reference = b[2 * n + 6 : 2 * n + 6 + reference_doubles]
        self.reference_flags = b[2 * n + 6 + reference_doubles : 2 * n + 7 + reference_doubles].view(np.int32)
        self.tau = b[2 * n + 7 + reference_doubles :]
        address = b.ctypes.data
        self._arguments = tuple(void(x) for x in (self.address, 0, address + 8 * (2 * n + 6), address,
                                                  address + 8 * n, address + 16 * n, self.tau.ctypes.data))  # fmt: skip
        # what the step did, read in place (fp_controller_last_info): no second call a step
        lib.fp_controller_last_info.restype = void
        lib.fp_controller_last_info.argtypes = [void]
        info_struct = info_type(n)
        self.info_address = lib.fp_controller_last_info(self.address)
        raw = (ctypes.c_char * ctypes.sizeof(info_struct)).from_address(self.info_address)
        self.info_ints = np.frombuffer(raw, dtype=np.int32, count=7)
        self._stopping = [name for name, _, _, _ in info_fields(n)].index("stopping")  # one of those ints
        self.info_record = np.frombuffer(raw, dtype=np.dtype(info_struct), count=1)  # the same bytes, by field

    def init(self, settings: ctypes.Structure) -> None:
        self._settings = settings
        status = self.lib.fp_controller_init(self.address, ctypes.addressof(settings))
        if status != 0:  # the options were checked for type and sign before; the C knows the rest
            problem = self.lib.fp_settings_problem(ctypes.addressof(settings))
            raise ControllerOptionError(
                f"the C step refused the settings (fp_controller_init: status {status}): {problem.decode()}"
            )

    def reset(self) -> None:
        self.lib.fp_controller_reset(self.address)

    def set_payload(self, parameters: np.ndarray) -> int:
        p = np.ascontiguousarray(parameters, dtype=float).reshape(10)
        return int(self.lib.fp_controller_set_payload(self.address, p.ctypes.data))

    def request_stop(self) -> None:
        self.lib.fp_controller_request_stop(self.address)

    @property
    def stopping(self) -> bool:
        """The last step was in the protective stop (fp_step_info's latched ``stopping``)."""
        return bool(self.info_ints[self._stopping])

    def step(self, t: float, t_measured: float | None = None) -> int:
        """fp_controller_step_measured on the buffers, the measurement sampled at `t_measured`
        (s; None: at t). What it did: info_ints and info_record, views of the controller's
        fp_step_info. Returns the status."""
        a = self._arguments
        return self._step(a[0], ctypes.c_double(t), ctypes.c_double(t if t_measured is None else t_measured),
                          a[2], a[3], a[4], a[5], a[6])  # fmt: skip

    def _upcoming_block(self, segment: int) -> tuple[np.ndarray, int]:
        block = self._upcoming.get(segment)
        if block is None:
            c = None if self.upcoming_contact is None else self.upcoming_contact(segment)
            block = (_NO_CONTACT, 0) if c is None else (c.pack(), 1)
            self._upcoming[segment] = block
        return block

    def load(self, state, reference) -> None:
        """The measurement (q, qd, wrench) and the reference (a control.signals.Reference, its
        upcoming contact from ``upcoming_contact(segment)``) into the step's buffers."""
        r, contact = reference, reference.contact
        if contact is None:
            upcoming, flag = self._upcoming_block(r.segment)
            np.concatenate(
                (state.q, state.qd, state.wrench, r.joint_and_tool(), _NO_CONTACT, upcoming), out=self.inputs
            )
            flags = (0, flag)
        else:
            np.concatenate((state.q, state.qd, state.wrench, r.joint_and_tool(), contact.pack(), _NO_CONTACT),
                           out=self.inputs)  # fmt: skip
            flags = (1, 0)
        if flags != self._flags:
            self.reference_flags[0], self.reference_flags[1] = flags
            self._flags = flags

    def reference_rows(self, rows) -> np.ndarray:
        """The fp_reference of each row of a chunk of the control grid (a
        control.simulation.reference.GridRows): the doubles and the two flags that ``load``
        writes for that row's reference, one row of (3 n + 45) doubles each (the flags in the
        last one), for a loop that calls the step without Python."""
        count, doubles = len(rows.times), rows.packed.shape[1]
        out = np.zeros((count, self.reference.size + 1))
        out[:, :doubles] = rows.packed
        pressing = rows.pressing
        out[pressing, doubles : doubles + CONTACT_SIZE] = rows.contact[pressing]
        flags = out[:, -1:].view(np.int32)  # (in_contact, upcoming) of each row
        flags[:, 0] = pressing
        free = ~pressing
        for segment in np.unique(rows.segment[free]):
            block, flag = self._upcoming_block(int(segment))
            chosen = free & (rows.segment == segment)
            out[chosen, doubles + CONTACT_SIZE : doubles + 2 * CONTACT_SIZE] = block
            flags[chosen, 1] = flag
        return out

    @property
    def step_address(self) -> int:
        """fp_controller_step_measured's address, for C that calls it."""
        return ctypes.cast(self._step, ctypes.c_void_p).value

    def info(self) -> dict:
        """The last step's fp_step_info as a dict of numbers and arrays (``info_columns`` of
        that one record)."""
        return {key: value[0].item() if value.ndim == 1 else value[0].copy()
                for key, value in info_columns(self.info_record).items()}  # fmt: skip

    def info_recorder(self, steps: int) -> InfoRecorder:
        """A log of `steps` fp_step_info records, one copied per ``record(k)``."""
        return InfoRecorder(self.info_record, steps)

    def qp_view(self, rows: int, p_nnz: int, a_nnz: int) -> dict[str, np.ndarray]:
        """Numpy views of the last step's QP (fp_controller_qp): P_x, q, A_x, l, u, x, y."""
        view = _QpView()
        self.lib.fp_controller_qp(self.address, ctypes.addressof(view))
        n2 = 2 * self.nq
        sizes = {"P_x": p_nnz, "q": n2, "A_x": a_nnz, "l": rows, "u": rows, "x": n2, "y": rows}
        return {name: np.ctypeslib.as_array(ctypes.cast(getattr(view, name), ctypes.POINTER(ctypes.c_double)),
                                            (size,)) for name, size in sizes.items()}  # fmt: skip


_NO_CONTACT = np.zeros(CONTACT_SIZE)


def info_columns(records: np.ndarray) -> dict[str, np.ndarray]:
    """fp_step_info records (a structured array, one per step) as the columns the simulation
    logs, by name: one row per record (the event's time and values NaN where it has none)."""
    status, event = records["status"], records["event"]
    none = np.where(event != 0, 0.0, np.nan)  # NaN where no event
    return {
        "status": status,
        "qp_solve_us": records["qp_us"],
        "qp_iterations": records["qp_iterations"],
        "qp_status": records["qp_status"],
        "fallback": ((status == step_status.QP_FAILED) | (status == step_status.STOPPING)).astype(int),
        "stopping": records["stopping"],
        "phase": records["phase"],
        "normal_force": records["normal_force"],
        "contact_force": records["contact_force"],
        "force_command": records["force_command"],
        "implied_force": records["implied_force"],
        "payload_mass": records["payload"][:, 0],
        "disturbance": records["disturbance"],
        "compensated_wrench": records["compensated_wrench"],
        "c_step_us": records["step_us"],
        "event": event,
        "event_index": records["event_index"],
        "event_t": records["event_time"] + none,
        "event_value": records["event_value"] + none,
        "event_threshold": records["event_threshold"] + none,
        "force_bandwidth": records["force_bandwidth"],
        "force_share": records["force_share"],
        "friction_feedforward": records["friction_feedforward"],
    }


class InfoRecorder:
    """The C step's fp_step_info of every step of a run, kept as records and turned into the
    logged columns at the end (what ``info()`` per step and a dict per row would cost ~25 us
    a step)."""

    def __init__(self, live: np.ndarray, steps: int):
        self._live = live
        self._records = np.zeros(steps, dtype=live.dtype)

    @property
    def records(self) -> np.ndarray:
        """The records kept (a structured array, one per step), which C may fill in place."""
        return self._records

    def record(self, k: int) -> None:
        """Keep the last step's record as row `k`."""
        self._records[k] = self._live[0]

    def columns(self, rows: int) -> dict[str, np.ndarray]:
        """The first `rows` records as float columns (the loop's log of a controller's info)."""
        return {key: np.asarray(value, dtype=float) for key, value in info_columns(self._records[:rows]).items()}


class _QpView(ctypes.Structure):
    _fields_ = [(name, ctypes.c_void_p) for name in ("P_x", "q", "A_x", "l", "u", "x", "y")]
