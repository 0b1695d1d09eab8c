"""The closed loop: a controller drives the simulated cell, every control period.

    for each control step k (t = k * control_dt):
        payload body <- payload_schedule(t)                  (pick, place, pour; payload faults)
        cell faults at t (surfaces moved, removed, stiffer; obstacles)      (FaultInjector)
        sensors at t (mj_forward, with the torque still held from step k-1)
        measurement = delay(sensor faults(noise(encoders, wrist F/T)))
        tau_cmd = controller.compute(t, measurement, reference(t))
        ctrl = tau / gear, clipped to Table 1 by MuJoCo      (a non-finite tau: damped hold)
        control_dt / physics_dt physics steps (mj_step), the torque held (zero-order hold)

Reading the sensors after mj_forward (rather than what the last mj_step left) makes the wrist
F/T reading at t that of the state at t under the torque actually acting at t, as a real sensor
sampled just before the new command is sent.

Usage::

    log = run(cell, controller, reference, duration=2.0, settings=SimulationSettings(seed=1),
              payload_schedule=plan.trajectory.payload)
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from numbers import Real
from typing import Protocol

import mujoco
import numpy as np

from forgepath.control.cell.cell import MAX_UNPLANNED_PAIRS, PAYLOAD_SIZE, Cell
from forgepath.control.cell.sensing import MeasurementChannel, SensorNoise
from forgepath.control.cell.signals import CONTACT_FORCE, CONTACT_NORMAL, Measurement, Reference
from forgepath.control.faults import Fault, FaultInjector
from forgepath.control.simulation.fast_loop import FastLoop
from forgepath.control.simulation.log import SimulationLog

MAX_PHYSICS_DT = 0.001  # s: the physics step may not exceed 1 ms
PROGRESS_EVERY_S = 0.25  # s of simulated time between progress reports
# MuJoCo warnings meaning the state blew up (MuJoCo then resets the data and goes on silently).
DIVERGENCE_WARNINGS = (
    mujoco.mjtWarning.mjWARN_BADQACC,
    mujoco.mjtWarning.mjWARN_BADQPOS,
    mujoco.mjtWarning.mjWARN_BADQVEL,
)

PayloadSchedule = Callable[[np.ndarray], np.ndarray]
"""Payload over time: times (N,) in s -> (N, 10) Pinocchio dynamic parameters in the tool
frame, zeros when nothing is carried (``plan.trajectory.payload``)."""

ReferenceSource = Callable[[float], Reference]
"""The plan at time t (s): ``reference(t) -> Reference``."""


class Controller(Protocol):
    """What the loop needs from a controller (``reset`` and ``last_info`` are optional)."""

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


def _diverged(warnings: np.ndarray) -> bool:
    """Whether MuJoCo reported a diverging state (`warnings`: mjData's warning counters)."""
    return bool(warnings[_BAD_QACC] or warnings[_BAD_QPOS] or warnings[_BAD_QVEL])  # not a fancy index: 5x faster


def _step_after_forward(cell: Cell, warnings: np.ndarray) -> None:
    """``mj_step`` (Euler) for a state whose forward dynamics ran since it last changed
    (cell.forward() before the command): the position and velocity stages (kinematics,
    collisions, inertia, bias forces: most of a step) do not depend on the command and are
    not computed again, only the acceleration stage with the new command, then the
    integration: the same stages in the same order as mj_step, so the same numbers.
    `warnings`: the live view of mjData's warning counters (reading it anew costs more than
    the stages saved); a state mj_checkPos / mj_checkVel reset is computed in full."""
    model, data = cell.model, cell.data
    before = warnings[_BAD_QPOS] + warnings[_BAD_QVEL]
    mujoco.mj_checkPos(model, data)
    mujoco.mj_checkVel(model, data)
    if warnings[_BAD_QPOS] + warnings[_BAD_QVEL] != before:  # reset: nothing computed is valid
        mujoco.mj_forward(model, data)
    else:
        mujoco.mj_forwardSkip(model, data, _VELOCITY_STAGE, 0)
    mujoco.mj_checkAcc(model, data)
    mujoco.mj_Euler(model, data)


_BAD_QACC, _BAD_QPOS, _BAD_QVEL = (int(w) for w in DIVERGENCE_WARNINGS)
_VELOCITY_STAGE = int(mujoco.mjtStage.mjSTAGE_VEL)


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
            log's ``fault_active`` says which were active at each step.

    Returns:
        The log. If MuJoCo reports a diverging state, the run stops there and the log says when
        (``diverged_at``).
    """
    model = cell.model
    cell.set_physics_step(settings.physics_dt)
    sub = settings.physics_steps_per_control
    steps = int(round(duration / settings.control_dt))
    n = cell.nq
    dt = settings.control_dt

    physics_times = np.arange(steps * sub) * settings.physics_dt
    if payload_schedule is None:
        payloads = np.zeros((len(physics_times), PAYLOAD_SIZE))
    else:
        payloads = np.asarray(payload_schedule(physics_times), dtype=float).reshape(len(physics_times), PAYLOAD_SIZE)
    injector = FaultInjector(faults, cell, settings.seed, steps)
    faulty = bool(injector)
    payloads = injector.true_payloads(physics_times, payloads) if faulty else payloads  # what is really carried

    # Rows at which the payload changes: set_payload (a comparison of 10 numbers and, on a
    # change, mj_setConst) runs only there.
    payload_changes = np.ones(len(payloads), dtype=bool)
    payload_changes[1:] = np.any(payloads[1:] != payloads[:-1], axis=1)

    first = reference(0.0)
    q0 = np.asarray(first.q if initial_q is None else initial_q, dtype=float)
    cell.set_payload(payloads[0] if len(payloads) else np.zeros(PAYLOAD_SIZE))
    cell.reset(q0, None if initial_qd is None else np.asarray(initial_qd, dtype=float))
    if hasattr(controller, "reset"):
        controller.reset()
    channel = MeasurementChannel(settings.noise, int(settings.delay_samples), settings.seed, injector)
    damping = _hold_damping(cell, settings.hold_speed_fraction)
    surface_index = {name: i for i, name in enumerate(cell.surfaces)}
    log = _Recorder(steps, n)
    a = log.arrays
    # a controller that keeps its own record of each step (the C step's fp_step_info) is not
    # asked for a dict of it each step
    info_recorder = controller.info_recorder(steps) if hasattr(controller, "info_recorder") else None
    last_finite = np.zeros(n)
    rows = steps
    diverged_at = None

    # the log's columns, bound once (a dict look-up per entry and step costs ~10 us a step)
    times, q_log, qd_log, q_meas, qd_meas, wrench_log, wrench_true, tau_cmd_log, tau_log = (
        a[key] for key in ("t", "q", "qd", "q_meas", "qd_meas", "wrench", "wrench_true", "tau_cmd", "tau")
    )
    tool_pos, tool_rot, tool_pos_ref, tool_rot_ref, force_n, in_contact, contact_surface = (
        a[key] for key in ("tool_pos", "tool_rot", "tool_pos_ref", "tool_rot_ref", "force_n", "in_contact",
                           "contact_surface"))  # fmt: skip
    contact_ref, force_n_ref, contact_normal_ref, segment, payload_mass, saturated, step_us, nan_hold = (
        a[key] for key in ("contact_ref", "force_n_ref", "contact_normal_ref", "segment", "payload_mass",
                           "saturated", "step_us", "nan_hold"))  # fmt: skip
    warnings = cell.data.warning.number  # a live view of the counters (a new one costs ~10 us)
    euler = model.opt.integrator == mujoco.mjtIntegrator.mjINT_EULER
    report_every = max(1, int(round(PROGRESS_EVERY_S / dt)))
    fast = FastLoop.build(cell, controller, reference, channel, faulty, a, info_recorder, settings, damping)
    if fast is not None:
        # the steps C may run: none of their physics steps changes the payload, and their
        # reference is on the grid (not past the plan's end)
        in_c = ~payload_changes.reshape(steps, sub).any(axis=1) & (np.arange(steps) * dt <= reference.duration)
        in_c[::report_every] = False  # a progress report
    wall_start = time.perf_counter()
    k = steps_in_c = 0
    while k < steps:
        if fast is not None and k > 0 and in_c[k]:
            grid = reference.grid_rows(k)
            if grid.same_as_previous[k - grid.start]:
                # the stretch k .. end-1: in C, within the chunk, the plan going on as before
                last = min(grid.start + len(grid.times), steps)
                goes_on = in_c[k + 1 : last] & grid.same_as_previous[k + 1 - grid.start : last - grid.start]
                end = k + 1 + (len(goes_on) if goes_on.all() else int(np.argmin(goes_on)))
                reached, diverged, last_finite = fast.run(k, end, grid, last_finite)
                steps_in_c += reached - k
                controller.stepped_in_c()
                done, plan_rows = slice(k, reached), slice(k - grid.start, reached - grid.start)
                tool_pos_ref[done], tool_rot_ref[done] = grid.position[plan_rows], grid.rotation[plan_rows]
                segment[done] = grid.segment[plan_rows]
                pressing = grid.pressing[plan_rows]
                contact_ref[done] = pressing
                force_n_ref[done] = np.where(pressing, grid.contact[plan_rows, CONTACT_FORCE], 0.0)
                contact_normal_ref[done] = np.where(pressing[:, None], grid.contact[plan_rows, CONTACT_NORMAL], 0.0)
                if diverged:  # at the end of step reached - 1
                    rows, diverged_at = reached, (reached - 1) * dt + dt
                    break
                k = reached
                continue
        t = k * dt
        if progress is not None and k % report_every == 0:
            progress(t, duration)
        if payload_changes[k * sub]:
            cell.set_payload(payloads[k * sub])
        if faulty:
            injector.on_cell(k, t)
        cell.forward()
        if faulty:
            injector.on_sensed(k)
        q, qd = cell.encoders()
        wrench = cell.wrist_wrench()
        measured = channel.sample(Measurement(t, q, qd, wrench))
        ref = reference(t)

        tic = time.perf_counter_ns()
        tau_cmd = np.asarray(controller.compute(t, measured, ref), dtype=float)
        step_us[k] = (time.perf_counter_ns() - tic) * 1e-3
        if info_recorder is not None:
            info_recorder.record(k)
        else:
            log.info_entry(k, getattr(controller, "last_info", None))
        if tau_cmd.shape != (n,):
            raise ValueError(f"controller returned torques of shape {tau_cmd.shape}, expected ({n},)")

        # A NaN (or inf) must never reach MuJoCo: it would poison the whole state.
        if math.isfinite(tau_cmd.sum()):  # a NaN or inf anywhere makes the sum non-finite
            tau_sent = tau_cmd
            last_finite = tau_cmd
        else:
            tau_sent = last_finite - damping * measured.qd
            nan_hold[k] = True
        saturated[k] = cell.command_torque(tau_sent)

        times[k] = t
        q_log[k], qd_log[k] = q, qd
        q_meas[k], qd_meas[k] = measured.q, measured.qd
        wrench_log[k], wrench_true[k] = measured.wrench, wrench
        tau_cmd_log[k] = tau_cmd
        tool_pos[k], tool_rot[k] = cell.tool_pose()
        tool_pos_ref[k], tool_rot_ref[k] = ref.position, ref.rotation
        contact = cell.tool_contact()
        force_n[k] = contact.force_n
        in_contact[k] = contact.in_contact
        contact_surface[k] = -1 if contact.surface is None else surface_index[contact.surface]
        if ref.contact is not None:
            contact_ref[k] = True
            force_n_ref[k] = ref.contact.force
            contact_normal_ref[k] = ref.contact.normal
        segment[k] = ref.segment
        cell.set_segment(ref.segment)
        unplanned = cell.unplanned_contacts()
        if unplanned.pairs:
            a["unplanned_contact_force_n"][k] = unplanned.force_n
            for j, (g1, g2, f) in enumerate(unplanned.pairs):
                a["unplanned_contact_geoms"][k, j] = g1, g2
                a["unplanned_contact_pair_force_n"][k, j] = f
        payload_mass[k] = cell.payload[0]

        for j in range(sub):
            if j > 0 and payload_changes[k * sub + j]:
                cell.set_payload(payloads[k * sub + j])
            if j == 0 and euler:
                _step_after_forward(cell, warnings)
            else:
                cell.step()
            if j == 0:  # qfrc_actuator of the step just taken: the torque held over this period
                tau_log[k] = cell.applied_torque()
        if _diverged(warnings):
            rows, diverged_at = k + 1, t + dt
            break
        k += 1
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
    )
