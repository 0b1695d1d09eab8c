"""The closed loop: a controller drives the simulated cell, every control period.

    for each control step k (t = k * control_dt):
        payload body <- payload_schedule(t)                  (pick, place, pour; payload faults;
                                                              held once the controller has stopped)
        cell faults at t (surfaces moved, removed, stiffer; obstacles)      (FaultInjector)
        sensors at t (mj_forward, with the torque still held from step k-1)
        measurement = delay(sensor faults(noise(encoders, wrist F/T)))
        tau_cmd = controller.compute(t, measurement, reference(t))
        ctrl = tau / gear, clipped to Table 1 by MuJoCo      (a non-finite tau: damped hold)
        control_dt / physics_dt physics steps (mj_step), the torque held (zero-order hold)

The steps run in C (loop_c/fp_loop.c, through loop_binding.py), which calls back here only
for what needs Python: progress reports, payload changes, faults, and a controller written in
Python. The hybrid controller's C step is called from C on the steps whose reference is a row
of the plan's control grid and whose segment and payload are the last step's, so most of a
run goes without Python.

The payload schedule is the cell's program. A protective stop halts it, as a cell's program
halts with its robot: once the controller says it has stopped (its ``stopped`` attribute), the
picks, places and pours after that are not made, what the tongs hold stays held (a payload drop
or slip still happens), and the log's ``program_halted_at`` is the first one skipped.

Reading the sensors after mj_forward (rather than what the last mj_step left) makes the wrist
F/T reading at t that of the state at t under the torque actually acting at t, as a real sensor
sampled just before the new command is sent.

Usage::

    log = run(cell, controller, reference, duration=2.0, settings=SimulationSettings(seed=1),
              payload_schedule=plan.trajectory.payload)
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from numbers import Real
from typing import Protocol

import numpy as np

from forgepath.control.cell.cell import PAYLOAD_SIZE, Cell
from forgepath.control.cell.sensing import SensorNoise
from forgepath.control.cell.signals import CONTACT_FORCE, CONTACT_NORMAL, Measurement, Reference
from forgepath.control.faults import Fault, FaultInjector
from forgepath.control.simulation.log import SimulationLog
from forgepath.control.simulation.loop_binding import HOOK_BEFORE, HOOK_CONTROL, HOOK_PAYLOAD, HOOK_SENSED, LoopData

MAX_PHYSICS_DT = 0.001  # s: the physics step may not exceed 1 ms
PROGRESS_EVERY_S = 0.25  # s of simulated time between progress reports
CHUNK_STEPS = 500  # control steps per call into C, when the reference is not the control grid
MAX_UNPLANNED_PAIRS = 4  # geom pairs in unplanned contact logged per step, the hardest (fp_loop.c: <= 8)

PayloadSchedule = Callable[[np.ndarray], np.ndarray]
"""Payload over time: times (N,) in s -> (N, 10) Pinocchio dynamic parameters in the tool
frame, zeros when nothing is carried (``plan.trajectory.payload``)."""

ReferenceSource = Callable[[float], Reference]
"""The plan at time t (s): ``reference(t) -> Reference``."""


class Controller(Protocol):
    """What the loop needs from a controller. Optional: ``reset()``, ``last_info`` (a dict),
    ``request_stop()`` (the cell's safety input, for a ``StopRequest``) and ``stopped`` (bool:
    in a protective stop, which halts the cell's program)."""

    def compute(self, t: float, measurement: Measurement, reference: Reference) -> np.ndarray:
        """Joint torques (n,), N m, joint side."""
        ...


@dataclass(frozen=True)
class SimulationSettings:
    """How the loop runs.

    Attributes:
        physics_dt: MuJoCo time step, s (<= 1 ms).
        control_dt: control period, s; a whole multiple of physics_dt (1 kHz by default).
        noise_q: encoder noise std, rad.
        noise_qd: joint velocity noise std, rad/s.
        noise_wrench: F/T noise std: one value for force (N) and torque (N m) alike, or a pair
            (force N, torque N m).
        delay_samples: measurement delay in control periods (0: current sample; 1: the
            controller sees the previous period's sample).
        seed: seed of the measurement noise.
        hold_speed_fraction: the damped hold that replaces a non-finite command brakes with
            the joint's full torque at this fraction of its maximum speed (damping
            torque_max / (fraction * velocity_max) per joint, added to the last finite command).
    """

    physics_dt: float = 0.001
    control_dt: float = 0.001
    noise_q: float = 0.0
    noise_qd: float = 0.0
    noise_wrench: float | tuple[float, float] = 0.0
    delay_samples: int = 0
    seed: int = 0
    hold_speed_fraction: float = 0.1

    def __post_init__(self) -> None:
        if not 0.0 < self.physics_dt <= MAX_PHYSICS_DT:
            raise ValueError(f"physics_dt must be in (0, {MAX_PHYSICS_DT}] s, got {self.physics_dt}")
        ratio = self.control_dt / self.physics_dt
        if self.control_dt <= 0.0 or ratio < 1.0 - 1e-9 or abs(ratio - round(ratio)) > 1e-6:
            raise ValueError(
                f"control_dt ({self.control_dt} s) must be a whole multiple of physics_dt ({self.physics_dt} s)"
            )
        if not float(self.delay_samples).is_integer() or self.delay_samples < 0:
            raise ValueError(f"delay_samples must be a whole number >= 0, got {self.delay_samples}")
        if not self.hold_speed_fraction > 0.0:
            raise ValueError(f"hold_speed_fraction must be > 0, got {self.hold_speed_fraction}")
        self.noise  # noqa: B018 -- building the SensorNoise validates the noise values

    @property
    def physics_steps_per_control(self) -> int:
        return int(round(self.control_dt / self.physics_dt))

    @property
    def noise(self) -> SensorNoise:
        w = self.noise_wrench
        force, torque = (float(w), float(w)) if isinstance(w, Real) else (float(w[0]), float(w[1]))
        return SensorNoise(q=float(self.noise_q), qd=float(self.noise_qd), force=force, torque=torque)


class _Recorder:
    """Preallocated log arrays, one row per control step."""

    def __init__(self, steps: int, n: int):
        self.steps = steps
        shapes = {
            "t": (), "q": (n,), "qd": (n,), "q_meas": (n,), "qd_meas": (n,), "tau": (n,), "tau_cmd": (n,),
            "tool_pos": (3,), "tool_rot": (3, 3), "tool_pos_ref": (3,), "tool_rot_ref": (3, 3),
            "force_n": (), "force_n_ref": (), "contact_normal_ref": (3,), "wrench": (6,), "wrench_true": (6,),
            "payload_mass": (), "step_us": (),
        }  # fmt: skip
        self.arrays = {key: np.zeros((steps, *shape)) for key, shape in shapes.items()}
        for key in ("saturated",):
            self.arrays[key] = np.zeros((steps, n), dtype=bool)
        for key in ("nan_hold", "in_contact", "contact_ref"):
            self.arrays[key] = np.zeros(steps, dtype=bool)
        for key in ("segment", "contact_surface"):
            self.arrays[key] = np.zeros(steps, dtype=np.int64)
        self.arrays["unplanned_contact_force_n"] = np.zeros(steps)
        self.arrays["unplanned_contact_geoms"] = np.full((steps, MAX_UNPLANNED_PAIRS, 2), -1, dtype=np.int64)
        self.arrays["unplanned_contact_pair_force_n"] = np.zeros((steps, MAX_UNPLANNED_PAIRS))
        self.info: dict[str, np.ndarray] = {}
        self._skipped: set[str] = set()  # info keys that are not numeric

    def info_entry(self, k: int, info: dict | None) -> None:
        """Record the numeric entries (numbers, bools, numeric arrays) of a controller's info;
        an entry keeps the shape it first had (steps with another shape are left NaN)."""
        if not info:
            return
        for key, value in info.items():
            column = self.info.get(key)
            if column is None:  # a key not seen yet, or one that is not logged
                if key in self._skipped:
                    continue
                if isinstance(value, str) or (array := np.asarray(value)).dtype.kind not in "biuf":
                    self._skipped.add(key)
                    continue
                column = self.info[key] = np.full((self.steps, *array.shape), np.nan)
            try:
                column[k] = value  # a value of another shape than the first is left NaN
            except (ValueError, TypeError):
                pass

    def truncated(self, rows: int) -> tuple[dict, dict]:
        return ({k: v[:rows] for k, v in self.arrays.items()}, {k: v[:rows] for k, v in self.info.items()})


def _hold_damping(cell: Cell, fraction: float) -> np.ndarray:
    limits = cell.robot.limits
    return np.asarray(limits.torque_max) / (fraction * np.asarray(limits.velocity_max))


def run(
    cell: Cell,
    controller: Controller,
    reference: ReferenceSource,
    duration: float,
    settings: SimulationSettings = SimulationSettings(),
    payload_schedule: PayloadSchedule | None = None,
    initial_q: np.ndarray | None = None,
    initial_qd: np.ndarray | None = None,
    progress: Callable[[float, float], None] | None = None,
    faults: "Sequence[Fault]" = (),
) -> SimulationLog:
    """Run `controller` on `cell` for `duration` seconds, tracking `reference`.

    Args:
        cell: the simulated cell (its state is reset here, its time step set to physics_dt).
        controller: ``compute(t, measurement, reference) -> tau`` (N m); ``reset()`` is called
            first if it exists; numeric entries of ``last_info`` (a dict) are logged.
        reference: ``reference(t) -> Reference``.
        duration: simulated time, s; the log has round(duration / control_dt) rows.
        settings: time steps, noise, delay, seed.
        payload_schedule: payload over time (e.g. ``plan.trajectory.payload``); None: nothing
            carried. Applied at every physics step.
        initial_q, initial_qd: start state (rad, rad/s); default the reference at t = 0, at rest.
        progress: optional ``progress(t, duration)`` (simulated seconds), called every
            PROGRESS_EVERY_S of simulated time and once at the end.
        faults: faults to inject (``forgepath.control.faults``), seeded by ``settings.seed``;
            unplanned obstacles must be in the cell (``build_cell(..., obstacles=...)``). The
            log's ``fault_active`` says which were active at each step. A ``StopRequest``
            calls ``controller.request_stop()`` before its step.

    Returns:
        The log. If MuJoCo reports a diverging state, the run stops there and the log says when
        (``diverged_at``).

    Raises:
        RuntimeError: no C compiler to build the loop with (control/simulation/loop_binding.py).
    """
    cell.set_physics_step(settings.physics_dt)
    sub = settings.physics_steps_per_control
    steps = int(round(duration / settings.control_dt))
    n = cell.nq
    dt = settings.control_dt

    physics_times = np.arange(steps * sub) * settings.physics_dt
    if payload_schedule is None:
        program = np.zeros((len(physics_times), PAYLOAD_SIZE))
    else:
        program = np.asarray(payload_schedule(physics_times), dtype=float).reshape(len(physics_times), PAYLOAD_SIZE)
    injector = FaultInjector(faults, cell, settings.seed, steps, dt)
    faulty = bool(injector)
    stop_requests = injector.stop_requests()
    if stop_requests.any() and not hasattr(controller, "request_stop"):
        raise ValueError(f"a stop_request needs a controller with a protective stop input (request_stop()); "
                         f"{type(controller).__name__} has none")  # fmt: skip
    payloads = injector.true_payloads(physics_times, program) if faulty else program.copy()  # what is really carried
    # the physics steps at which the payload changes: set_payload (a comparison of 10 numbers
    # and, on a change, mj_setConst) runs only there
    payload_changes = np.ones(len(payloads), dtype=bool)
    payload_changes[1:] = np.any(payloads[1:] != payloads[:-1], axis=1)
    # and where it may change once a protective stop has halted the program (a drop, a slip)
    may_change = payload_changes | injector.payload_fault_starts(physics_times) if faulty else payload_changes
    halted_at = None  # s: the first pick, place or pour step the halted program did not make

    first = reference(0.0)
    q0 = np.asarray(first.q if initial_q is None else initial_q, dtype=float)
    cell.set_payload(payloads[0] if len(payloads) else np.zeros(PAYLOAD_SIZE))
    cell.reset(q0, None if initial_qd is None else np.asarray(initial_qd, dtype=float))
    if hasattr(controller, "reset"):
        controller.reset()
    log = _Recorder(steps, n)
    a = log.arrays
    # a controller that keeps its own record of each step (the C step's fp_step_info) is not
    # asked for a dict of it each step
    info_recorder = controller.info_recorder(steps) if hasattr(controller, "info_recorder") else None
    # the C step runs from C on the steps whose reference is a row of the control grid's
    # table and whose segment and payload are the last Python step's
    on_grid = getattr(reference, "period", None) == dt and hasattr(reference, "grid_rows")
    c_step = controller.c_step() if hasattr(controller, "c_step") and hasattr(info_recorder, "records") else None
    report_every = max(1, int(round(PROGRESS_EVERY_S / dt)))
    tool_pos_ref, tool_rot_ref, force_n_ref, contact_normal_ref, contact_ref, segment, step_us = (
        a[key] for key in ("tool_pos_ref", "tool_rot_ref", "force_n_ref", "contact_normal_ref", "contact_ref",
                           "segment", "step_us"))  # fmt: skip

    def carry(row: int) -> None:  # the payload of physics step `row`, and the log's mass from now on
        nonlocal halted_at
        if payload_changes[row] and halted_at is None and row > 0 and getattr(controller, "stopped", False):
            # the cell's program halts with the arm's protective stop: the tongs neither close
            # nor open nor does the pour go on from here (what is carried stays; faults still act)
            halted_at = float(physics_times[row])
            held = np.repeat(program[row - 1 : row], len(program) - row, axis=0)
            payloads[row:] = injector.true_payloads(physics_times[row:], held) if faulty else held
            payload_changes[row:] = np.any(payloads[row:] != payloads[row - 1 : -1], axis=1)
        if payload_changes[row]:
            cell.set_payload(payloads[row])
            loop.payload_mass = cell.payload[0]

    def before(k: int) -> None:  # HOOK_BEFORE: progress, payload, cell faults
        if progress is not None and k % report_every == 0:
            progress(k * dt, duration)
        carry(k * sub)
        if fault_cell[k]:
            injector.on_cell(k, k * dt)
        if stop_requests[k]:  # the cell's safety input, read by this step
            controller.request_stop()

    def sensed(k: int) -> int:  # HOOK_SENSED: the sensor faults on the noisy sample
        injector.on_sensed(k)
        s = loop.sample
        sample = Measurement(float(s[0]), s[1 : 1 + n].copy(), s[1 + n : 1 + 2 * n].copy(), s[1 + 2 * n :].copy())
        faulted = injector.on_measurement(sample)
        if faulted is not sample:
            s[1 : 1 + n], s[1 + n : 1 + 2 * n], s[1 + 2 * n :] = faulted.q, faulted.qd, faulted.wrench
        return injector.extra_delay(sample.t)

    def control(k: int) -> None:  # HOOK_CONTROL: the controller in Python
        nonlocal current_segment
        t = k * dt
        m = loop.measured
        measured = Measurement(float(m[0]), m[1 : 1 + n].copy(), m[1 + n : 1 + 2 * n].copy(), m[1 + 2 * n :].copy())
        ref = reference(t)
        tic = time.perf_counter_ns()
        tau = np.asarray(controller.compute(t, measured, ref), dtype=float)
        step_us[k] = (time.perf_counter_ns() - tic) * 1e-3
        if info_recorder is not None:
            info_recorder.record(k)
        else:
            log.info_entry(k, getattr(controller, "last_info", None))
        if tau.shape != (n,):
            raise ValueError(f"controller returned torques of shape {tau.shape}, expected ({n},)")
        loop.command[:] = tau
        tool_pos_ref[k], tool_rot_ref[k] = ref.position, ref.rotation
        if ref.contact is not None:
            contact_ref[k] = True
            force_n_ref[k] = ref.contact.force
            contact_normal_ref[k] = ref.contact.normal
        segment[k] = ref.segment
        if ref.segment != current_segment:
            cell.set_segment(ref.segment)
            loop.contacts_changed()
            current_segment = ref.segment

    handlers = {HOOK_BEFORE: lambda k, j: before(k), HOOK_SENSED: lambda k, j: sensed(k),
                HOOK_CONTROL: lambda k, j: control(k), HOOK_PAYLOAD: lambda k, j: carry(k * sub + j)}  # fmt: skip
    current_segment = None
    capacity = int(settings.delay_samples) + 1 + injector.max_extra_delay
    loop = LoopData(cell, settings, _hold_damping(cell, settings.hold_speed_fraction), a, capacity,
                    lambda event, k, j: handlers[event](k, j), c_step,
                    None if c_step is None else info_recorder.records)  # fmt: skip
    loop.payload_mass = cell.payload[0]
    rng = np.random.default_rng(settings.seed)  # the sensor noise's draws, 2 n + 6 a sample

    hooks = np.zeros(steps, dtype=np.uint8)
    if progress is not None:
        hooks[::report_every] |= HOOK_BEFORE
    hooks[may_change[::sub]] |= HOOK_BEFORE
    if sub > 1:
        hooks[may_change.reshape(steps, sub)[:, 1:].any(axis=1)] |= HOOK_PAYLOAD
    fault_cell, fault_sensed = injector.python_steps()
    hooks[fault_cell | stop_requests] |= HOOK_BEFORE
    hooks[fault_sensed] |= HOOK_SENSED
    if c_step is None or not on_grid:
        hooks |= HOOK_CONTROL

    wall_start = time.perf_counter()
    rows, diverged_at, steps_in_c = steps, None, 0
    k0 = 0
    while k0 < steps:
        k1, table, grid = min(k0 + CHUNK_STEPS, steps), None, None
        if c_step is not None and on_grid:
            grid = reference.grid_rows(k0)  # the grid's chunk that holds k0, as arrays
            k1 = min(grid.start + len(grid.times), steps)
            plan_rows = slice(k0 - grid.start, k1 - grid.start)
            in_c = grid.same_as_previous[plan_rows] & (grid.times[plan_rows] <= reference.duration)
            hooks[k0:k1][~in_c] |= HOOK_CONTROL
            table = c_step.reference_rows(grid)[plan_rows]
        noise = None if loop.noiseless else rng.standard_normal((k1 - k0, 2 * n + 6))
        reached = loop.run(k0, k1, hooks[k0:k1], noise, table)
        if grid is not None:
            done = np.flatnonzero((hooks[k0:reached] & HOOK_CONTROL) == 0)
            if done.size:  # the reference of the steps the C step took: the grid's rows
                steps_in_c += done.size
                controller.stepped_in_c()
                logged, plan = done + k0, done + (k0 - grid.start)
                tool_pos_ref[logged], tool_rot_ref[logged] = grid.position[plan], grid.rotation[plan]
                segment[logged] = grid.segment[plan]
                pressing = grid.pressing[plan]
                contact_ref[logged] = pressing
                force_n_ref[logged] = np.where(pressing, grid.contact[plan, CONTACT_FORCE], 0.0)
                contact_normal_ref[logged] = np.where(pressing[:, None], grid.contact[plan, CONTACT_NORMAL], 0.0)
        if loop.diverged:  # at the end of step reached - 1
            rows, diverged_at = reached, (reached - 1) * dt + dt
            break
        k0 = k1
    wall = time.perf_counter() - wall_start
    if progress is not None:
        progress(rows * dt, duration)

    arrays, info = log.truncated(rows)
    if info_recorder is not None:
        info = info_recorder.columns(rows)
    arrays.update(injector.arrays(rows))
    return SimulationLog(
        arrays=arrays,
        faults=injector.faults,
        controller_info=info,
        surface_names=tuple(cell.surfaces),
        geom_bodies=cell.geom_bodies(),
        control_dt=dt,
        realtime_factor=(rows * dt) / wall if wall > 0 else float("inf"),
        wall_time_s=wall,
        diverged_at=diverged_at,
        steps_in_c=steps_in_c,
        program_halted_at=halted_at,
    )
