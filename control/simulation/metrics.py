"""Figures of merit of a closed-loop run, from its log.

Which steps count:

- Position and orientation errors: steps of the tool-path segments (line, arc, via) and of
  dwells, where the scenario prescribes the tool pose all along; moves are excluded (only their
  end pose is prescribed, their Cartesian path is whatever the joint interpolation gives).
  Where the reference asks for contact, only the tangential components of the position error
  count: along the normal the tool is force controlled and must move into the surface.
- Force errors: steps where the reference asks for contact.

Orientation errors are the angle of the SO(3) log of R_ref^T R (the rotation from the
reference to the actual tool frame), not Euler differences.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Protocol

import numpy as np
from scipy.spatial.transform import Rotation

from forgepath.control.hybrid import step_status
from forgepath.control.simulation.log import SimulationLog
from forgepath.robots import Robot

POSE_SEGMENT_KINDS = ("line", "arc", "via", "dwell")


class SegmentKind(Protocol):
    """What metrics need of a segment (``forgepath.planning.SegmentTiming`` has it)."""

    index: int
    kind: str


def pose_steps(log: SimulationLog, segments: Sequence[SegmentKind]) -> np.ndarray:
    """Boolean mask of the steps whose segment prescribes the tool pose (POSE_SEGMENT_KINDS)."""
    prescribed = [s.index for s in segments if s.kind in POSE_SEGMENT_KINDS]
    return np.isin(log["segment"], prescribed)


def position_errors(log: SimulationLog) -> np.ndarray:
    """Per-step TCP position error (m), tangential only where the reference asks for contact."""
    error = log["tool_pos"] - log["tool_pos_ref"]
    normal = log["contact_normal_ref"]
    # n is zero without contact, so this removes the normal part only in contact.
    error = error - np.sum(error * normal, axis=1, keepdims=True) * normal
    return np.linalg.norm(error, axis=1)


def orientation_errors(log: SimulationLog) -> np.ndarray:
    """Per-step angle (rad) of the rotation from the reference to the actual tool frame."""
    relative = np.einsum("nji,njk->nik", log["tool_rot_ref"], log["tool_rot"])
    if not len(relative):
        return np.zeros(0)
    # |log(R)| through scipy's quaternion conversion: exact near 0 and near pi, where
    # arccos((tr R - 1) / 2) loses half the digits.
    return Rotation.from_matrix(relative).magnitude()


def _rms(x: np.ndarray) -> float:
    return float(np.sqrt(np.mean(np.square(x)))) if x.size else float("nan")


def _max(x: np.ndarray) -> float:
    return float(np.max(x)) if x.size else float("nan")


def _contact_runs(mask: np.ndarray) -> list[slice]:
    """Contiguous runs of True in `mask`."""
    edges = np.flatnonzero(np.diff(np.concatenate([[0], mask.astype(np.int8), [0]])))
    return [slice(a, b) for a, b in zip(edges[::2], edges[1::2])]


def _lagging_a_fall(force: np.ndarray, reference: np.ndarray) -> np.ndarray:
    """Steps where the force is still coming down to a reference that fell (a step or ramp
    down): from a fall with the force above the reference until the force first reaches it."""
    lagging = np.zeros(len(force), dtype=bool)
    active = False
    for k in range(1, len(force)):
        if reference[k] < reference[k - 1] and force[k] > reference[k]:
            active = True
        elif force[k] <= reference[k]:
            active = False
        lagging[k] = active
    return lagging


def force_overshoot_pct(log: SimulationLog) -> float:
    """Largest force above the setpoint, as % of the setpoint, over the contact phases.

    For each contiguous phase with a contact reference: max(force_n - force_n_ref) from the
    phase start (impact, loading) until the setpoint last stands at its largest value,
    relative to that value (the level the force is brought to, e.g. 150 N after a 0 -> 150 N
    ramp). A force lagging a falling setpoint is a tracking error (rms_force_error_N), not an
    overshoot: the unloading ramp at the end is left out, and so is, after a step or ramp down
    within the phase (150 -> 60 N between two segments), the force's way down until it first
    reaches the setpoint. 0 if the force never exceeds the setpoint; NaN without contact phases.
    """
    worst = float("nan")
    for run in _contact_runs(log["contact_ref"]):
        reference = log["force_n_ref"][run]
        setpoint = float(np.max(reference))
        if setpoint <= 0.0:
            continue
        loaded = slice(0, int(np.flatnonzero(reference >= setpoint * (1.0 - 1e-9))[-1]) + 1)
        force, reference = log["force_n"][run][loaded], reference[loaded]
        excess = np.where(_lagging_a_fall(force, reference), 0.0, force - reference)
        pct = 100.0 * max(float(np.max(excess)), 0.0) / setpoint
        worst = pct if np.isnan(worst) else max(worst, pct)
    return worst


def joint_limit_violations(log: SimulationLog, robot: Robot) -> int:
    """Number of steps with some joint outside its position range."""
    q = log["q"]
    outside = (q < robot.limits.position_min) | (q > robot.limits.position_max)
    return int(np.count_nonzero(outside.any(axis=1)))


def failed_solves(log: SimulationLog) -> float:
    """Steps whose QP failed and were held by the fallback (not those of a
    protective stop); NaN for a controller without a QP (no ``status`` in its info)."""
    if "status" not in log.controller_info or "qp_status" not in log.controller_info:
        return float("nan")
    return float(np.count_nonzero(log.controller_info["status"] == step_status.QP_FAILED))


def _percentile(log: SimulationLog, key: str, p: float) -> float:
    if key not in log:
        return float("nan")
    values = log[key]
    values = values[np.isfinite(values)]
    return float(np.percentile(values, p)) if values.size else float("nan")


def fault_report(log: SimulationLog) -> list[dict]:
    """The injected faults, JSON-ready: each fault's ``describe`` (kind, at and end in s, its
    parameters) and, from the log, ``first_active_s`` / ``last_active_s`` (step times; None if
    it never acted within the run) and ``active_s`` (time it acted)."""
    from forgepath.control.faults import describe

    report = []
    active = log["fault_active"] if log.faults else np.zeros((len(log), 0), dtype=bool)
    t = log["t"]
    for i, fault in enumerate(log.faults):
        steps = np.flatnonzero(active[:, i])
        entry = {"index": i, **describe(fault)}
        entry["first_active_s"] = float(t[steps[0]]) if steps.size else None
        entry["last_active_s"] = float(t[steps[-1]]) if steps.size else None
        entry["active_s"] = float(steps.size * log.control_dt)
        report.append(entry)
    return report


def unplanned_contact_report(log: SimulationLog) -> list[dict]:
    """The unplanned contacts of a run, JSON-ready, one entry per pair of bodies in contact
    (in the order they first touched): ``bodies`` (two MuJoCo body names, sorted), ``t_first``
    and ``t_last`` (s, the first and last step with that contact), ``peak_force_N`` (its
    largest normal force), ``duration_s`` (time in contact)."""
    if "unplanned_contact_geoms" not in log or not len(log):
        return []
    geoms, force, t = log["unplanned_contact_geoms"], log["unplanned_contact_pair_force_n"], log["t"]
    rows, slots = np.nonzero(geoms[:, :, 0] >= 0)
    names = log.geom_bodies
    found: dict[tuple[str, str], dict] = {}
    for k, j in zip(rows, slots):
        g1, g2 = (int(v) for v in geoms[k, j])
        bodies = tuple(sorted((names[g1], names[g2]))) if names else (str(g1), str(g2))
        entry = found.get(bodies)
        if entry is None:
            entry = found[bodies] = {"bodies": list(bodies), "t_first": float(t[k]), "t_last": float(t[k]),
                                     "peak_force_N": 0.0, "_steps": set()}  # fmt: skip
        entry["t_last"] = float(t[k])
        entry["peak_force_N"] = max(entry["peak_force_N"], float(force[k, j]))
        entry["_steps"].add(int(k))
    report = sorted(found.values(), key=lambda e: e["t_first"])
    for entry in report:
        entry["duration_s"] = len(entry.pop("_steps")) * log.control_dt
    return report


def event_unit(kind: str, index: int) -> str:
    """The unit of a supervision event's value and threshold (its rule's, docs/controllers.md):
    index is the joint or wrench component, -1 none."""
    if kind == "collision":
        return "N m" if index >= 0 else "N"  # a joint's torque residual, or the tool's force
    if kind == "ft_range":
        return "N" if index < 3 else "N m"
    return {"force_limit": "N", "tracking": "m", "qp_failures": "failed solves", "ft_frozen": "steps", "ft_dropout": "steps",
            "ft_nonfinite": "steps", "encoder_jump": "rad", "surface_missing": "m", "force_tracking": "N",
            "model_error": "N m", "stop_requested": "rad/s", "payload_mismatch": "N",
            "implied_force": "N"}.get(kind, "")  # fmt: skip


def protective_stop_report(log: SimulationLog) -> dict | None:
    """The controller's first supervision event (its ``event`` log column), JSON-ready:
    ``kind`` (step_status.EVENT_KINDS), ``t`` (s), ``value``, ``threshold``, ``unit`` (theirs), ``index``
    (joint or wrench component, -1 none); None without one."""
    if "event" not in log or not len(log):
        return None
    events = np.nan_to_num(np.asarray(log["event"], dtype=float))
    steps = np.flatnonzero(events > 0)
    if not steps.size:
        return None
    k = int(steps[0])
    value = lambda key: float(log[key][k]) if key in log else float("nan")  # noqa: E731
    kind, index = step_status.EVENT_KINDS.get(int(events[k]), str(int(events[k]))), int(value("event_index"))
    return {"kind": kind, "t": value("event_t"), "value": value("event_value"), "threshold": value("event_threshold"),
            "unit": event_unit(kind, index), "index": index}  # fmt: skip


def compute_metrics(log: SimulationLog, robot: Robot, segments: Sequence[SegmentKind]) -> dict[str, float]:
    """Figures of merit of a run (plain floats and ints, JSON-ready).

    Args:
        log: the run's log.
        robot: the robot simulated (joint ranges).
        segments: the plan's segment timings (``plan.segments``), for which steps prescribe
            the tool pose.

    Returns:
        rms_position_error_mm, max_position_error_mm: TCP position error (tangential only in
            contact), over the pose-prescribing segments.
        rms_orientation_error_deg, max_orientation_error_deg: over the same steps.
        rms_force_error_N, max_force_N, force_overshoot_pct: over the contact-reference steps.
        torque_saturation_s: time with some motor commanded beyond its Table 1 max torque.
        nan_hold_s: time a non-finite command was replaced by the damped hold.
        joint_limit_violations: steps with a joint outside its range.
        failed_solves: steps whose QP failed and the fallback held the arm (NaN without a QP);
            failures_before_stop of them in a row make a protective stop instead.
        qp_solve_us_p50, qp_solve_us_p99: the controller's reported QP time (NaN if none).
        step_us_p50, step_us_p99: wall time of controller.compute (of the C step, called from C, for
            the steps the loop runs in C), microseconds.
        realtime_factor: simulated time / wall time.
        simulated_s: simulated time; diverged: 1 if the simulation blew up, else 0.
        program_halted_at_s: only when a protective stop halted the cell's program, the time
            of the first pick, place or pour it did not make.
        faults: only for a run with injected faults, the list of :func:`fault_report` (not a
            number: the one entry that is not).
        max_obstacle_force_N: only with unplanned obstacles, the largest contact force on them.
        unplanned_contact_peak_force_N: the largest total normal force of unplanned contacts
            (0 when there were none).
        unplanned_contacts: only when there were some, the list of
            :func:`unplanned_contact_report` (bodies, t_first, t_last, peak_force_N, duration_s).
    """
    on_pose = pose_steps(log, segments)
    contact = log["contact_ref"]
    position = position_errors(log)[on_pose]
    orientation = np.degrees(orientation_errors(log)[on_pose])
    force_error = (log["force_n"] - log["force_n_ref"])[contact]
    dt = log.control_dt
    metrics = {
        "rms_position_error_mm": 1e3 * _rms(position),
        "max_position_error_mm": 1e3 * _max(position),
        "rms_orientation_error_deg": _rms(orientation),
        "max_orientation_error_deg": _max(orientation),
        "rms_force_error_N": _rms(force_error),
        "max_force_N": _max(log["force_n"][contact]),
        "force_overshoot_pct": force_overshoot_pct(log),
        "torque_saturation_s": float(np.count_nonzero(log["saturated"].any(axis=1)) * dt),
        "nan_hold_s": float(np.count_nonzero(log["nan_hold"]) * dt),
        "joint_limit_violations": joint_limit_violations(log, robot),
        "failed_solves": failed_solves(log),
        "qp_solve_us_p50": _percentile(log, "qp_solve_us", 50),
        "qp_solve_us_p99": _percentile(log, "qp_solve_us", 99),
        "step_us_p50": _percentile(log, "step_us", 50),
        "step_us_p99": _percentile(log, "step_us", 99),
        "realtime_factor": float(log.realtime_factor),
        "simulated_s": float(log.duration),
        "diverged": int(log.diverged_at is not None),
    }
    unplanned = log["unplanned_contact_force_n"] if "unplanned_contact_force_n" in log else np.zeros(0)
    metrics["unplanned_contact_peak_force_N"] = float(np.max(unplanned)) if unplanned.size else 0.0
    contacts = unplanned_contact_report(log)
    if contacts:
        metrics["unplanned_contacts"] = contacts
    stop = protective_stop_report(log)
    if stop is not None:
        metrics["protective_stop"] = stop
    if log.program_halted_at is not None:  # the stop halted the cell's program (loop.py)
        metrics["program_halted_at_s"] = float(log.program_halted_at)
    if log.faults:
        metrics["faults"] = fault_report(log)
        if "obstacle_force_n" in log:
            metrics["max_obstacle_force_N"] = _max(log["obstacle_force_n"])
    return metrics
