"""Impact-aware approach: how fast the tool may arrive at a contact surface, and where.

A tool arriving at speed v along the normal n of a surface of stiffness k_e (N/m) hits it
with the arm's effective mass m_eff along n behind it. During the first contact transient
(a fraction of a millisecond at k_e = 1e9 N/m, tens of ms at 1e5) neither the servo loops nor
the force loop can act, so the arm is a free rigid body and the contact an undamped spring:

    m_eff x'' = -k_e x,   x(0) = 0,   x'(0) = v
    x(t) = (v / w) sin(w t),   w = sqrt(k_e / m_eff)
    peak force  k_e x_max = k_e v / w = v sqrt(k_e m_eff)

(any damping in the contact, the tool or the controller only lowers the peak, so this is the
bound to plan with). The contact segment asks for a force F_0 = force.at(0) at first touch
(0 N for the shipped scenarios, whose force ramps in from 0 N in a dwell after contact). If
the force loop brings F_0 in without overshooting it itself (the controller's share), the
impact transient adds to it by superposition, and the peak stays below the allowed
`max_force` when

    F_0 + v sqrt(k_e m_eff) <= max_force,   i.e.   v <= (max_force - F_0) / sqrt(k_e m_eff).

That is `impact_speed_limit`. Exact for F_0 = 0 (the undamped peak); for F_0 > 0 it is the
sum of the two peaks, which is what the force loop can be held to (a force step applied at
touch on an undamped spring alone would peak at 2 F_0: no approach speed fixes that).

The effective mass is the operational-space inertia of the tool point along n: an impulse P
along n at the tool point changes the joint velocities by M^-1 J^T n P, so the tool point's
speed along n by (n^T J M^-1 J^T n) P, and

    m_eff = 1 / (n^T Lambda^-1 n),   Lambda^-1 = J M^-1 J^T,

with J the linear rows (3 x n) of the LOCAL_WORLD_ALIGNED Jacobian of the tool point and M
the joint-space mass matrix with the payload carried and the reflected rotor inertias
(armature N^2 J_rotor, in ``robot.model.armature``; Pinocchio's CRBA and M^-1 include it).
With only the linear rows, the tool is free to rotate under the impulse, as it is at a point
contact. Counting the rotors fully is conservative: a compliant gear would decouple part of
them during a very short impact (a smaller m_eff, a higher allowed speed).

Where: the speed limit applies over the last `approach_distance` (m of path) of the path
that reaches the surface (``approach_pieces`` cuts its joint path there), so that a surface
found up to `approach_distance` early (casting tolerance, tracking lag) is still touched at
or below the limit.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

import forgepath.robots as fr
from forgepath.planning.ik.joint_path import JointPath
from forgepath.planning.task.segment_contact import DEFAULT_APPROACH_DISTANCE  # noqa: E402  (re-exported)
from forgepath.planning.timing.inverse_dynamics import payload_parameters

# Cuts closer than this to an IK sample are moved onto it (the zone changes by < 1 um and the
# two splines then reproduce the run's exactly).
_CUT_SNAP = 1e-6  # m


def _model_with_payload(robot: fr.Robot, payload) -> pin.Model:
    params = payload_parameters(payload)
    carried = fr.Payload.none() if params[0] == 0.0 else fr.Payload.from_dynamic_parameters(params)
    return robot.model_with_payload(carried)


def operational_inverse_inertia(robot: fr.Robot, q: np.ndarray, payload=None) -> np.ndarray:
    """Lambda^-1 = J M^-1 J^T (3 x 3, 1/kg) of the robot's tool point at `q`: J the linear rows
    of the LOCAL_WORLD_ALIGNED tool-frame Jacobian, M with `payload` (Payload, 10 dynamic
    parameters or None) and the armature."""
    model = _model_with_payload(robot, payload)
    data = model.createData()
    q = np.asarray(q, dtype=float)
    minv = pin.computeMinverse(model, data, q)
    minv = np.triu(minv) + np.triu(minv, 1).T  # Pinocchio fills the upper triangle
    jacobian = pin.computeFrameJacobian(model, data, q, robot.tool_frame_id, pin.LOCAL_WORLD_ALIGNED)[:3]
    return jacobian @ minv @ jacobian.T


def effective_mass(robot: fr.Robot, q: np.ndarray, normal, payload=None) -> float:
    """m_eff = 1 / (n^T J M^-1 J^T n), kg: the mass the tool point presents to an impact along
    the unit `normal` (world frame) at `q`, with `payload` carried and the armature."""
    n = np.asarray(normal, dtype=float)
    n = n / np.linalg.norm(n)
    return float(1.0 / (n @ operational_inverse_inertia(robot, q, payload) @ n))


def peak_impact_force(speed: float, stiffness: float, mass: float, force_at_contact: float = 0.0) -> float:
    """Peak contact force, N, of an undamped impact at `speed` (m/s) on `stiffness` (N/m) with
    `mass` (kg) behind it, on top of the force at contact: F_0 + v sqrt(k m)."""
    return float(force_at_contact + speed * math.sqrt(stiffness * mass))


def impact_speed_limit(
    robot: fr.Robot,
    q: np.ndarray,
    normal,
    stiffness: float,
    max_force: float,
    payload=None,
    force_at_contact: float = 0.0,
) -> float:
    """The fastest arrival speed along `normal` (m/s) whose impact stays below `max_force`:
    (max_force - F_0) / sqrt(k_e m_eff), m_eff = ``effective_mass(robot, q, normal, payload)``
    (derivation in the module docstring).

    Args:
        q: the joint position at first touch (the end of the approach path), rad.
        normal: the surface's outward normal, world frame.
        stiffness: k_e, N/m (> 0).
        max_force: N, the largest force allowed at impact (> force_at_contact).
        payload: carried at the touch (Payload, 10 dynamic parameters or None).
        force_at_contact: F_0, N, the force the contact asks for at first touch.
    """
    if not stiffness > 0:
        raise ValueError(f"stiffness must be > 0 N/m, got {stiffness}")
    if not max_force > force_at_contact:
        raise ValueError(f"max_force {max_force} N must exceed the force at contact {force_at_contact} N")
    mass = effective_mass(robot, q, normal, payload)
    return float((max_force - force_at_contact) / math.sqrt(stiffness * mass))


def _sub_run(run: JointPath, lo: float, hi: float) -> JointPath:
    """The run's q(s) on [lo, hi] as its own JointPath: the run's IK samples inside, its values
    and slopes at the cut points. A clamped cubic spline cut at a point with its value and
    slope there is the same function on either side, so this reproduces the run exactly."""
    keep = (run.s_grid > lo) & (run.s_grid < hi)
    s = np.concatenate([[lo], run.s_grid[keep], [hi]])
    q = np.vstack([run.q(lo)[None, :], run.q_grid[keep], run.q(hi)[None, :]])
    deviations = [d for d in run.deviations if d.s_end >= lo and d.s_start <= hi]
    return JointPath(s, q, [(run.dq(lo), run.dq(hi))], run.breakpoints, (), deviations)


def approach_pieces(runs: list[JointPath], approach_distance: float) -> list[tuple[JointPath, bool]]:
    """The runs of a path that ends on a contact surface, cut where its last
    `approach_distance` (m of path parameter) begins: (run, slowed) in order, `slowed` True for
    the runs inside the last `approach_distance`. Runs that straddle the cut are split into two
    (each starts and ends at rest, like every run)."""
    if not approach_distance > 0:
        raise ValueError(f"approach_distance must be > 0 m, got {approach_distance}")
    end = float(runs[-1].s_grid[-1])
    cut = end - approach_distance
    out: list[tuple[JointPath, bool]] = []
    for run in runs:
        lo, hi = float(run.s_grid[0]), float(run.s_grid[-1])
        if hi <= cut + _CUT_SNAP:
            out.append((run, False))
        elif lo >= cut - _CUT_SNAP:
            out.append((run, True))
        else:
            near = run.s_grid[np.argmin(np.abs(run.s_grid - cut))]
            at = float(near) if abs(near - cut) < _CUT_SNAP else cut
            out.append((_sub_run(run, lo, at), False))
            out.append((_sub_run(run, at, hi), True))
    return out


@dataclass(frozen=True)
class ApproachReport:
    """How one approach to a contact was planned (what ``Plan.summary()`` reports).

    Attributes:
        segment, contact_segment: names of the approach path and of the contact it enters.
        surface: the surface touched; stiffness: its k_e, N/m.
        effective_mass: kg along the normal at the touch pose (payload and armature included).
        max_force, force_at_contact: N, the allowed impact force and F_0.
        approach_distance: m, the length of path slowed.
        speed_cap: m/s, the segment's own linear speed cap.
        impact_speed_limit: m/s, (max_force - F_0) / sqrt(k_e m_eff).
        slowed: whether the limit is below the cap (else nothing changed).
        arrival_speed: m/s, the largest planned tool speed over the last approach_distance.
        peak_impact_force: N, F_0 + arrival_speed sqrt(k_e m_eff).
        unslowed_arrival_speed, unslowed_peak_impact_force: the same for the approach at the
            segment's cap alone.
        duration, unslowed_duration: s, of the approach segment as planned and unslowed.
    """

    segment: str
    contact_segment: str
    surface: str
    stiffness: float
    effective_mass: float
    max_force: float
    force_at_contact: float
    approach_distance: float
    speed_cap: float
    impact_speed_limit: float
    slowed: bool
    arrival_speed: float
    peak_impact_force: float
    unslowed_arrival_speed: float
    unslowed_peak_impact_force: float
    duration: float
    unslowed_duration: float

    @property
    def time_added(self) -> float:
        """s the slow-down adds to the approach."""
        return self.duration - self.unslowed_duration

    def summary(self) -> dict:
        """JSON-ready, SI units in the key names."""
        return {
            "segment": self.segment,
            "contact_segment": self.contact_segment,
            "surface": self.surface,
            "stiffness_N_per_m": self.stiffness,
            "effective_mass_kg": self.effective_mass,
            "max_force_N": self.max_force,
            "force_at_contact_N": self.force_at_contact,
            "approach_distance_m": self.approach_distance,
            "speed_cap_m_s": self.speed_cap,
            "impact_speed_limit_m_s": self.impact_speed_limit,
            "slowed": self.slowed,
            "arrival_speed_m_s": self.arrival_speed,
            "expected_peak_impact_force_N": self.peak_impact_force,
            "unslowed_arrival_speed_m_s": self.unslowed_arrival_speed,
            "unslowed_expected_peak_impact_force_N": self.unslowed_peak_impact_force,
            "approach_duration_s": self.duration,
            "unslowed_approach_duration_s": self.unslowed_duration,
            "approach_time_added_s": self.time_added,
        }


def arrival_speed(robot: fr.Robot, pieces, s_from: float, samples: int = 4000) -> float:
    """Largest tool linear speed (m/s) of path `pieces` (PathPieces, in order) where the path
    parameter is >= s_from, sampled densely in time."""
    from forgepath.planning.timing.constraints import tool_speeds

    fastest = 0.0
    for piece in pieces:
        t = np.linspace(0.0, piece.duration, samples)
        s = piece.path_state(t)[0]
        inside = s >= s_from - 1e-12
        if not inside.any():
            continue
        q, qd, _ = piece.sample(t[inside])
        fastest = max(fastest, float(np.max(tool_speeds(robot, q, qd)[0])))
    return fastest


__all__ = [
    "DEFAULT_APPROACH_DISTANCE",
    "ApproachReport",
    "approach_pieces",
    "arrival_speed",
    "effective_mass",
    "impact_speed_limit",
    "operational_inverse_inertia",
    "peak_impact_force",
]
