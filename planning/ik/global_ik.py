"""Global inverse kinematics of single TCP poses: every arm configuration, then the nearest.

`solve_pose_ik` (planning/ik/path_ik.py) marches from the seed and stays on its branch; a pose that
is reachable only with another shoulder, elbow or wrist branch, or only beyond a wrist
singularity (the tool tilted 90 deg from the start), is reported unreachable there. This
module finds every solution:

- **Analytic**, for 6R arms of the usual industrial class (smec6): J1 perpendicular to J2,
  J2 parallel to J3, and a spherical wrist (the axes of J4, J5, J6 meet in one point, the
  wrist centre W). `SphericalWristArm.from_kinematics` checks this on the model at q = 0 and
  reads the geometry off it (shoulder offset, lateral offset, upper arm, forearm with its
  elbow offset, W in the TCP frame), so any TCP offset works. Then:
  W from the TCP pose; J1 = atan2 of W minus the lateral offset's angle, with W in front of
  or behind the base axis (shoulder branches); J2, J3 by the law of cosines in the arm plane
  (elbow branches); J4, J5 from the direction of the J6 axis (Paden-Kahan subproblem 2: two
  wrist branches) and J6 from the rest of the wrist rotation (subproblem 1). Up to 8
  solutions, each checked with Pinocchio forward kinematics.
- **Numeric multi-start**, for other arms (UR5/UR10: their wrist axes do not meet): damped
  Gauss-Newton inside the joint range (`damped_ik.solve_sample`) from a deterministic set of
  seeds: the start, branch-like seeds (J1 towards or away from the target, elbow bent either
  way, wrist +-90 deg) and the first points of a Halton sequence over the joint range.

Solutions are then widened by +-2 pi on joints whose range allows it (smec6's J4 and J6 span
700 deg), kept only inside the joint range and where the optional `is_valid(q)` (e.g.
collision-free) accepts them, and ordered by joint distance from the start, weighted by the
joint speed limits: the key is max_j |dq_j| / v_max_j, the time the slowest joint needs at
top speed (a lower bound of the move's duration), then sqrt(sum_j (dq_j / v_max_j)^2) to
break ties (the wrist choices when J1 dominates).

When no branch reaches the pose, `UnreachablePoseError` gives the closest pose reached inside
the joint range (position mm, orientation deg, from the best damped Gauss-Newton result of
all seeds) and why (out of the arm's reach, outside the joint range, rejected by is_valid).
"""

from __future__ import annotations

import itertools
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from typing import Literal

import numpy as np
import pinocchio as pin
from scipy.stats import qmc

from forgepath.planning.ik.damped_ik import SampleSolution, solve_sample
from forgepath.planning.ik.path_ik import IKError
from forgepath.planning.ik.settings import IKSettings
from forgepath.planning.ik.tool_kinematics import ToolKinematics

__all__ = [
    "PoseSolution",
    "SphericalWristArm",
    "UnreachablePoseError",
    "pose_ik_solutions",
    "solve_pose_ik_global",
]

# How exactly an analytic solution must reproduce the target (FK check), m and rad: the
# closed form is exact to rounding (~1e-15 m); a larger miss means the geometry checks let
# through an arm the formulas do not describe, and the solution is dropped.
ANALYTIC_CHECK = 1e-9
GEOMETRY_TOLERANCE = 1e-9  # axes parallel / perpendicular / intersecting, of unit vectors and m
HALTON_SEEDS = 24  # quasi-random seeds of the numeric multi-start (besides start and branch seeds)
DUPLICATE = 1e-6  # rad: solutions closer than this (max norm) are one
SHORT_ITERATIONS = 25  # damped Gauss-Newton iterations from every seed ...
POLISH_BELOW = 0.05  # ... and POLISH_ITERATIONS more where the weighted miss is below this, m
POLISH_ITERATIONS = 100


class UnreachablePoseError(IKError):
    """No arm configuration puts the TCP at the pose (inside the joint range, accepted by
    is_valid).

    Attributes:
        position_error: closest TCP position reached inside the joint range, m.
        orientation_error: the orientation error there, rad.
        q_closest: the joints of that closest pose.
        reason: why, in words (out of reach, joint range, is_valid).
    """

    def __init__(self, message: str, position_error: float, orientation_error: float,
                 q_closest: np.ndarray | None, reason: str):  # fmt: skip
        super().__init__(message)
        self.position_error = position_error
        self.orientation_error = orientation_error
        self.q_closest = q_closest
        self.reason = reason


@dataclass(frozen=True)
class PoseSolution:
    """One IK solution of a pose.

    Attributes:
        q: joint positions, rad (inside the joint range).
        branch: its configuration in words: "front/elbow up/wrist +" (analytic; shoulder
            front or back of the base axis, elbow above or below the shoulder-wrist line,
            sign of the wrist's middle angle) or "numeric".
        time_at_top_speed: max_j |q_j - q_start_j| / v_max_j, s (the ordering key).
        weighted_distance: sqrt(sum_j ((q_j - q_start_j) / v_max_j)^2), s (the tie-breaker).
    """

    q: np.ndarray
    branch: str
    time_at_top_speed: float = 0.0
    weighted_distance: float = 0.0


def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.linalg.norm(v)


def _wrap(angle: float) -> float:
    """Angle in (-pi, pi]."""
    return float(-((-angle + np.pi) % (2 * np.pi) - np.pi))


def _rotation_angle(axis: np.ndarray, u: np.ndarray, v: np.ndarray, default: float = 0.0) -> float:
    """Paden-Kahan subproblem 1: the angle about unit `axis` that turns u towards v (both taken
    perpendicular to the axis); `default` when u or v lies on the axis (any angle does)."""
    u_perp = u - axis * (axis @ u)
    v_perp = v - axis * (axis @ v)
    if np.linalg.norm(u_perp) < 1e-12 or np.linalg.norm(v_perp) < 1e-12:
        return default
    return float(np.arctan2(axis @ np.cross(u_perp, v_perp), u_perp @ v_perp))


def _two_rotations(w1: np.ndarray, w2: np.ndarray, p: np.ndarray, q: np.ndarray) -> list[np.ndarray]:
    """Paden-Kahan subproblem 2: the points c = exp(w2 t2) p = exp(-w1 t1) q (0, 1 or 2 of
    them) for unit axes w1, w2 through the origin and |p| = |q|."""
    k = float(w1 @ w2)
    alpha = (k * (w2 @ p) - w1 @ q) / (k * k - 1.0)
    beta = (k * (w1 @ q) - w2 @ p) / (k * k - 1.0)
    cross = np.cross(w1, w2)
    gamma_sq = (p @ p - alpha**2 - beta**2 - 2 * alpha * beta * k) / (cross @ cross)
    if gamma_sq < -1e-10:
        return []
    gamma = np.sqrt(max(gamma_sq, 0.0))
    base = alpha * w1 + beta * w2
    return [base + gamma * cross, base - gamma * cross]


def _axis_rotation(axis: np.ndarray, angle: float) -> np.ndarray:
    return pin.exp3(axis * angle)


def _line_intersection(points: list[np.ndarray], directions: list[np.ndarray]) -> tuple[np.ndarray, float]:
    """The point nearest to all lines (least squares) and its largest distance to one of them."""
    a = np.zeros((3, 3))
    b = np.zeros(3)
    for p, d in zip(points, directions):
        projector = np.eye(3) - np.outer(d, d)
        a += projector
        b += projector @ p
    centre = np.linalg.lstsq(a, b, rcond=None)[0]
    miss = max(float(np.linalg.norm((np.eye(3) - np.outer(d, d)) @ (centre - p))) for p, d in zip(points, directions))
    return centre, miss


@dataclass(frozen=True)
class SphericalWristArm:
    """Geometry of a 6R arm with J1 _|_ J2 || J3 and a spherical wrist, read off its model at q = 0.

    Coordinates are those of joint 1's frame at q = 0 (origin on the J1 axis), in the basis
    e_z (J1 axis), e_n (J2 axis), e_r = e_n x e_z (radial); the arm plane is spanned by
    e_r and e_z and rotated by q1 about e_z.

    Attributes:
        frame1: joint 1's placement (world) at q = 0.
        basis: rows e_r, e_n, e_z in frame-1 coordinates.
        shoulder: J2's origin (r, z) in the arm plane.
        lateral: e_n component of the wrist centre (offset across the arm plane), m.
        upper_arm: J2 -> J3 origin (r, z) at q = 0 (rotated by q2).
        forearm: J3 -> wrist centre (r, z) at q = 0 (rotated by q2 + q3; it includes the elbow
            offset, e.g. smec6's (0.80, 0.12)).
        axis_signs: signs of J2 and J3 axes along e_n.
        wrist_in_tcp: the wrist centre in the TCP frame.
        wrist_axes: J4, J5, J6 axes in link 3's frame with q4 = q5 = q6 = 0.
        tcp_in_link3: TCP rotation in link 3's frame with q4 = q5 = q6 = 0.
    """

    kinematics: ToolKinematics = field(repr=False)
    frame1: pin.SE3
    basis: np.ndarray
    shoulder: np.ndarray
    lateral: float
    upper_arm: np.ndarray
    forearm: np.ndarray
    axis_signs: tuple[float, float]
    wrist_in_tcp: np.ndarray
    wrist_axes: tuple[np.ndarray, np.ndarray, np.ndarray]
    tcp_in_link3: np.ndarray

    @classmethod
    def from_kinematics(cls, kinematics: ToolKinematics) -> "SphericalWristArm | None":
        """The arm's geometry, or None when it is not of this class (see `why_not`)."""
        try:
            return cls._build(kinematics)
        except _NotThisClass:
            return None

    @staticmethod
    def why_not(kinematics: ToolKinematics) -> str | None:
        """Why the analytic solution does not apply to this arm (None: it does)."""
        try:
            SphericalWristArm._build(kinematics)
        except _NotThisClass as exc:
            return str(exc)
        return None

    @classmethod
    def _build(cls, kinematics: ToolKinematics) -> "SphericalWristArm":
        model = kinematics.model
        if model.nq != 6 or model.njoints != 7 or any(model.parents[i] != i - 1 for i in range(1, 7)):
            raise _NotThisClass("not a serial chain of 6 one-axis joints")
        if any(model.nqs[i] != 1 or not model.joints[i].shortname().startswith("JointModelR") for i in range(1, 7)):
            raise _NotThisClass("not all joints are revolute")
        data = model.createData()
        q0 = np.zeros(6)
        pin.computeJointJacobians(model, data, q0)
        pin.updateFramePlacements(model, data)
        jacobian = pin.getJointJacobian(model, data, 6, pin.WORLD)
        axes = [_unit(jacobian[3:, j]) for j in range(6)]
        origins = [data.oMi[j + 1].translation.copy() for j in range(6)]
        tol = GEOMETRY_TOLERANCE
        if abs(axes[0] @ axes[1]) > tol:
            raise _NotThisClass("J2 is not perpendicular to J1")
        if np.linalg.norm(np.cross(axes[1], axes[2])) > tol:
            raise _NotThisClass("J3 is not parallel to J2")
        centre, miss = _line_intersection(origins[3:], axes[3:])
        if miss > tol:
            raise _NotThisClass(f"the wrist axes J4, J5, J6 do not meet in one point (they miss by {miss:.3g} m)")
        if abs(axes[3] @ axes[4]) > tol or abs(axes[4] @ axes[5]) > tol:
            raise _NotThisClass("J5 is not perpendicular to J4 and J6")
        frame1 = pin.SE3(data.oMi[1])
        to_1 = frame1.inverse()
        e_z = frame1.rotation.T @ axes[0]
        e_n = frame1.rotation.T @ axes[1]
        e_r = np.cross(e_n, e_z)
        basis = np.array([e_r, e_n, e_z])

        def plane(point_world: np.ndarray) -> np.ndarray:
            return basis @ (to_1.act(point_world))

        j2, j3, w = plane(origins[1]), plane(origins[2]), plane(centre)
        tcp = pin.SE3(data.oMf[kinematics.frame_id])
        link3 = data.oMi[3]
        arm = cls(
            kinematics=kinematics, frame1=frame1, basis=basis,
            shoulder=j2[[0, 2]], lateral=float(w[1]),
            upper_arm=(j3 - j2)[[0, 2]], forearm=(w - j3)[[0, 2]],
            axis_signs=(1.0, float(np.sign(axes[2] @ axes[1]))),
            wrist_in_tcp=tcp.inverse().act(centre),
            wrist_axes=tuple(link3.rotation.T @ a for a in axes[3:]),
            tcp_in_link3=link3.rotation.T @ tcp.rotation,
        )  # fmt: skip
        if np.linalg.norm(arm.upper_arm) < 1e-6 or np.linalg.norm(arm.forearm) < 1e-6:
            raise _NotThisClass("upper arm or forearm of zero length")
        return arm

    def wrist_centre(self, target: pin.SE3) -> np.ndarray:
        """The wrist centre of a TCP pose, world frame."""
        return target.act(self.wrist_in_tcp)

    def solve(self, target: pin.SE3, q_preferred: np.ndarray | None = None) -> tuple[list[PoseSolution], str | None]:
        """All solutions (up to 8, angles in (-pi, pi], joint range not applied) and, when there
        are none, why (the wrist centre's distance from the shoulder against the arm's reach).

        `q_preferred` picks the free angles at a wrist singularity (J4 at q5 = 0) and at the
        shoulder singularity (J1 with the wrist centre on the base axis).
        """
        preferred = np.zeros(6) if q_preferred is None else np.asarray(q_preferred, dtype=float)
        w = self.basis @ self.frame1.inverse().act(self.wrist_centre(target))
        horizontal_sq = w[0] ** 2 + w[1] ** 2
        radial_sq = horizontal_sq - self.lateral**2
        if radial_sq < -1e-12:
            return [], (f"the wrist centre is {np.sqrt(horizontal_sq) * 1e3:.1f} mm from the base axis, inside the "
                        f"arm's lateral offset {abs(self.lateral) * 1e3:.1f} mm")  # fmt: skip
        radial = np.sqrt(max(radial_sq, 0.0))
        heading = np.arctan2(w[1], w[0])
        a, b = self.upper_arm, self.forearm
        la, lb = np.linalg.norm(a), np.linalg.norm(b)
        solutions: list[PoseSolution] = []
        reach_notes = []
        for shoulder_name, rho in (("front", radial), ("back", -radial)):
            if radial < 1e-12:
                q1 = preferred[0]  # the wrist centre on the base axis: any q1
            else:
                q1 = heading - np.arctan2(self.lateral, rho)
            p = np.array([rho, w[2]]) - self.shoulder
            cosine = (p @ p - la**2 - lb**2) / (2 * la * lb)
            if abs(cosine) > 1.0 + 1e-12:
                distance = np.linalg.norm(p)
                reach_notes.append(f"{shoulder_name}: the wrist centre is {distance * 1e3:.1f} mm from the shoulder, "
                                   f"the arm reaches {abs(la - lb) * 1e3:.1f} .. {(la + lb) * 1e3:.1f} mm")  # fmt: skip
                continue
            bend = np.arccos(np.clip(cosine, -1.0, 1.0))
            for elbow_name, sign in (("elbow up", 1.0), ("elbow down", -1.0)):
                # |p|^2 = la^2 + lb^2 + 2 la lb cos(ang(a) - ang(b) + q3): the planar rotation
                # about e_n by t turns the (r, z) angle by -t.
                q3_plane = sign * bend - _angle(a) + _angle(b)
                v = a + _planar_rotation(q3_plane) @ b
                q2_plane = _angle(v) - _angle(p)
                q123 = np.array([_wrap(q1), _wrap(self.axis_signs[0] * q2_plane), _wrap(self.axis_signs[1] * q3_plane)])
                for wrist_name, q456 in self._wrist(q123, target.rotation, preferred):
                    q = np.concatenate([q123, q456])
                    solutions.append(PoseSolution(q, f"{shoulder_name}/{elbow_name}/{wrist_name}"))
        checked = [s for s in solutions if self._exact(s.q, target)]
        return checked, (None if checked else "; ".join(reach_notes) or "no solution")

    def _wrist(self, q123: np.ndarray, rotation: np.ndarray, preferred: np.ndarray):
        model, data = self.kinematics.model, self.kinematics.data
        pin.forwardKinematics(model, data, np.concatenate([q123, np.zeros(3)]))
        wanted = data.oMi[3].rotation.T @ rotation @ self.tcp_in_link3.T
        a4, a5, a6 = self.wrist_axes
        found = []
        for index, c in enumerate(_two_rotations(a4, a5, a6, wanted @ a6)):
            q4 = _rotation_angle(a4, c, wanted @ a6, default=preferred[3])
            q5 = _rotation_angle(a5, a6, _axis_rotation(a4, -q4) @ wanted @ a6)
            rest = (_axis_rotation(a4, q4) @ _axis_rotation(a5, q5)).T @ wanted
            u = _unit(np.cross(a6, [1.0, 0.0, 0.0] if abs(a6[0]) < 0.9 else [0.0, 1.0, 0.0]))
            q6 = _rotation_angle(a6, u, rest @ u)
            found.append((("wrist +" if q5 >= 0 else "wrist -"), np.array([_wrap(q4), _wrap(q5), _wrap(q6)])))
        if len(found) == 2 and np.max(np.abs(found[0][1] - found[1][1])) < DUPLICATE:
            found = found[:1]  # at the wrist singularity both branches are the same
        return found

    def _exact(self, q: np.ndarray, target: pin.SE3) -> bool:
        pose = self.kinematics.pose(q)
        position = np.linalg.norm(pose.translation - target.translation)
        orientation = np.linalg.norm(pin.log3(target.rotation @ pose.rotation.T))
        return bool(position < ANALYTIC_CHECK and orientation < ANALYTIC_CHECK)


class _NotThisClass(ValueError):
    pass


def _angle(v: np.ndarray) -> float:
    """Angle of a vector (r, z) of the arm plane, from e_r towards e_z."""
    return float(np.arctan2(v[1], v[0]))


def _planar_rotation(t: float) -> np.ndarray:
    """A rotation by t about e_n, on (r, z) coordinates: (r, z) -> (r cos t + z sin t, z cos t - r sin t)."""
    c, s = np.cos(t), np.sin(t)
    return np.array([[c, s], [-s, c]])


def _periodic_variants(q: np.ndarray, lower: np.ndarray, upper: np.ndarray) -> list[np.ndarray]:
    """q with each joint shifted by multiples of 2 pi that stay inside its range (the
    combinations of all of them); empty when some joint has no value inside its range."""
    options = []
    for value, lo, hi in zip(q, lower, upper):
        base = _wrap(value)
        shifts = [base + 2 * np.pi * k for k in range(-3, 4)]
        inside = [x for x in shifts if lo - 1e-12 <= x <= hi + 1e-12]
        if not inside:
            return []
        options.append([float(np.clip(x, lo, hi)) for x in inside])
    return [np.array(c) for c in itertools.product(*options)]


def _distance_key(q: np.ndarray, q_start: np.ndarray, speed: np.ndarray) -> tuple[float, float]:
    scaled = np.abs(q - q_start) / speed
    return float(np.max(scaled)), float(np.linalg.norm(scaled))


def _branch_seeds(kinematics: ToolKinematics, target: pin.SE3, q_start: np.ndarray,
                  lower: np.ndarray, upper: np.ndarray) -> list[np.ndarray]:  # fmt: skip
    """J1 towards / away from the target, elbow bent either way, wrist +-90 deg (others from
    the start): 8 seeds that land on different branches of 6-axis arms."""
    n = kinematics.nq
    if n < 5:
        return []
    model, data = kinematics.model, kinematics.data
    pin.forwardKinematics(model, data, np.zeros(n))
    base = data.oMi[1].inverse().act(target.translation)
    heading = float(np.arctan2(base[1], base[0]))
    seeds = []
    for turn, elbow, wrist in itertools.product((0.0, np.pi), (1.0, -1.0), (1.0, -1.0)):
        q = q_start.copy()
        q[0] = _wrap(heading + turn)
        q[2] = elbow * np.pi / 2
        q[4] = wrist * np.pi / 2
        seeds.append(np.clip(q, lower, upper))
    return seeds


def _halton_seeds(lower: np.ndarray, upper: np.ndarray, count: int) -> np.ndarray:
    """The first `count` points (after the origin) of the unscrambled Halton sequence over the
    joint range (clipped to +-pi): deterministic and evenly spread."""
    lo, hi = np.maximum(lower, -np.pi), np.minimum(upper, np.pi)
    points = qmc.Halton(d=lower.size, scramble=False).random(count + 1)[1:]
    return lo + points * (hi - lo)


def _numeric_solutions(kinematics: ToolKinematics, target: pin.SE3, q_start: np.ndarray, lower: np.ndarray,
                       upper: np.ndarray, settings: IKSettings) -> tuple[list[PoseSolution], SampleSolution]:  # fmt: skip
    """Multi-start damped Gauss-Newton; returns the solutions and the closest result of all."""
    seeds = [q_start, *_branch_seeds(kinematics, target, q_start, lower, upper),
             *_halton_seeds(lower, upper, HALTON_SEEDS)]  # fmt: skip
    # Two stages: a short run from every seed, then more iterations only for the runs that
    # came near the target; runs stuck at the joint range (each step a BVLS solve) stop early.
    short = replace(settings, max_iterations=SHORT_ITERATIONS)
    polish = replace(settings, max_iterations=POLISH_ITERATIONS)
    weights = settings.error_weights

    def miss(result: SampleSolution) -> float:
        return float(np.hypot(result.position_error, weights[3] * result.orientation_error))

    found: list[PoseSolution] = []
    closest: SampleSolution | None = None
    for seed in seeds:
        result = solve_sample(kinematics, target, seed, lower, upper, short)
        if not result.within(settings, 1e-3) and miss(result) < POLISH_BELOW:
            result = solve_sample(kinematics, target, result.q, lower, upper, polish)
        if closest is None or miss(result) < miss(closest):
            closest = result
        if result.within(settings):
            found.append(PoseSolution(result.q, "numeric"))
    return found, closest


def _unique(solutions: list[PoseSolution]) -> list[PoseSolution]:
    kept: list[PoseSolution] = []
    for s in solutions:
        if all(np.max(np.abs(s.q - k.q)) > DUPLICATE for k in kept):
            kept.append(s)
    return kept


@dataclass(frozen=True)
class _Search:
    solutions: list[PoseSolution]
    method: str
    exact_count: int  # exact solutions before the joint range and is_valid
    outside_range: int
    rejected: int
    reach_note: str | None
    closest: SampleSolution | None


def _search(robot, target: pin.SE3, q_start: np.ndarray, tcp, is_valid, settings: IKSettings,
            method: str) -> _Search:  # fmt: skip
    kinematics = ToolKinematics.for_robot(robot, tcp)
    lower = np.asarray(robot.limits.position_min, dtype=float)
    upper = np.asarray(robot.limits.position_max, dtype=float)
    speed = np.asarray(robot.limits.velocity_max, dtype=float)
    q_start = np.asarray(q_start, dtype=float)
    if q_start.shape != (kinematics.nq,):
        raise ValueError(f"q_start must have {kinematics.nq} entries, got shape {q_start.shape}")
    arm = SphericalWristArm.from_kinematics(kinematics) if method in ("auto", "analytic") else None
    if method == "analytic" and arm is None:
        raise ValueError(f"no analytic IK for {robot.name}: {SphericalWristArm.why_not(kinematics)}")
    closest = None
    reach_note = None
    if arm is not None:
        raw, reach_note = arm.solve(target, q_start)
        used = "analytic"
    else:
        raw, closest = _numeric_solutions(kinematics, target, np.clip(q_start, lower, upper), lower, upper, settings)
        used = "numeric"
    # One representative in (-pi, pi] per solution, then its 2 pi equivalents in the range
    # (distinct representatives have distinct equivalents).
    raw = _unique([replace(s, q=np.array([_wrap(x) for x in s.q])) for s in raw])
    inside = []
    for solution in raw:
        inside += [PoseSolution(q, solution.branch) for q in _periodic_variants(solution.q, lower, upper)]
    outside = sum(1 for s in raw if not _periodic_variants(s.q, lower, upper))
    accepted = [s for s in inside if is_valid is None or is_valid(s.q)]
    ordered = sorted(
        (replace(s, time_at_top_speed=k[0], weighted_distance=k[1])
         for s, k in ((s, _distance_key(s.q, q_start, speed)) for s in accepted)),
        key=lambda s: (round(s.time_at_top_speed, 9), s.weighted_distance),
    )  # fmt: skip
    return _Search(ordered, used, len(raw), outside, len(inside) - len(accepted), reach_note, closest)


def pose_ik_solutions(
    robot,
    target: pin.SE3,
    q_start: np.ndarray,
    *,
    tcp: tuple[str, pin.SE3] | None = None,
    is_valid: Callable[[np.ndarray], bool] | None = None,
    settings: IKSettings | None = None,
    method: Literal["auto", "analytic", "numeric"] = "auto",
) -> list[PoseSolution]:
    """Every solution of a TCP pose inside the joint range (and accepted by `is_valid`),
    nearest to `q_start` first (joint distance weighted by the speed limits, module docstring).

    Args:
        robot: a `forgepath.robots.Robot`.
        target: TCP pose, world frame.
        q_start: the joint positions the move starts from, rad.
        tcp: (frame name, offset) instead of the robot's tool frame.
        is_valid: optional filter, e.g. collision-free (`is_valid(q) -> bool`).
        settings: tolerances of the numeric solutions (IKSettings).
        method: "analytic" (6R arms with a spherical wrist; ValueError for others),
            "numeric" (multi-start), or "auto": analytic where it applies.
    """
    settings = IKSettings() if settings is None else settings
    return _search(robot, target, q_start, tcp, is_valid, settings, method).solutions


def solve_pose_ik_global(
    robot,
    target: pin.SE3,
    q_start: np.ndarray,
    *,
    tcp: tuple[str, pin.SE3] | None = None,
    is_valid: Callable[[np.ndarray], bool] | None = None,
    settings: IKSettings | None = None,
    method: Literal["auto", "analytic", "numeric"] = "auto",
) -> np.ndarray:
    """The solution of a TCP pose nearest to `q_start` on any arm configuration (see
    `pose_ik_solutions` for the arguments).

    Raises:
        UnreachablePoseError: no configuration reaches the pose inside the joint range (or
            is_valid rejects all that do); the message gives the closest pose reached
            (position mm, orientation deg) and why.
    """
    settings = IKSettings() if settings is None else settings
    found = _search(robot, target, q_start, tcp, is_valid, settings, method)
    if found.solutions:
        return found.solutions[0].q.copy()
    if found.exact_count and found.outside_range == found.exact_count:
        reason = f"all {found.exact_count} configurations that reach it are outside the joint range"
    elif found.exact_count:
        reason = (f"{found.exact_count} configurations reach it: {found.outside_range} outside the joint range, "
                  f"is_valid rejects the other {found.rejected} (with their 2 pi equivalents)")  # fmt: skip
    elif found.method == "analytic":
        reason = f"out of reach ({found.reach_note})"
    else:
        reason = "no configuration reaches it (out of reach, or only outside the joint range)"
    closest = found.closest
    if closest is None:  # analytic: the closest pose inside the joint range from the multi-start
        kinematics = ToolKinematics.for_robot(robot, tcp)
        lower = np.asarray(robot.limits.position_min, dtype=float)
        upper = np.asarray(robot.limits.position_max, dtype=float)
        q0 = np.clip(np.asarray(q_start, dtype=float), lower, upper)
        _, closest = _numeric_solutions(kinematics, target, q0, lower, upper, settings)
    if closest.within(settings) and found.exact_count:
        where = "the pose itself is reached only by configurations rejected above"
    else:
        where = (f"the closest pose reached inside the joint range misses by {closest.position_error * 1e3:.1f} mm "
                 f"and {np.degrees(closest.orientation_error):.1f} deg")  # fmt: skip
    position = np.round(target.translation, 4).tolist()
    raise UnreachablePoseError(
        f"the target pose (p = {position} m) is unreachable: {reason}; {where}",
        closest.position_error, closest.orientation_error, closest.q.copy(), reason,
    )  # fmt: skip
