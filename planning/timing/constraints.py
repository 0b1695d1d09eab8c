"""Path constraints for TOPP-RA: joint velocity, joint acceleration, joint torque with payload,
and tool speed caps, as toppra constraint objects that forgepath can tighten per grid interval.

toppra imposes a constraint only at its grid points, so the time-parametrized trajectory
overshoots its limits between them (see ``forgepath.planning.timing.topp``). Every constraint here
therefore carries, besides the nominal limit, a *tightening* on the grid it is solved on:

- speed-type constraints (joint velocity, tool speed) bound the squared path speed
  x = sdot^2 from above; their tightening is an extra cap on x per grid point;
- row-type constraints (joint acceleration: toppra's own class, wrapped; joint torque with
  friction: forgepath's) have rows ``+-value_j <= limit_j`` whose limit is lowered per grid
  interval and joint.

``forgepath.planning.timing.topp`` decides the tightening from a dense check of each solution; the
constraints only know how to apply it (``with_tightening``) and how to update it from what
the check found (``tighten``).

Units: the path parameter s is whatever the path uses (m of tool arc length for forgepath's
Cartesian paths), sdot in s per second; limits in rad/s, rad/s^2, N m, m/s and rad/s.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass
from typing import Callable

import numpy as np
import pinocchio as pin
import toppra.constraint as tc
from toppra.constants import JVEL_MAXSD

import forgepath.robots as fr
from forgepath.planning.timing.inverse_dynamics import InverseDynamics, end_payloads, payload_parameters
from forgepath.robots.dynamics import FRICTION_SMOOTHING

# Families of limits, as forgepath.planning.timing.verify names them.
VELOCITY = "velocity"
ACCELERATION = "acceleration"
TORQUE = "torque"
JERK = "jerk"
TOOL_LINEAR_SPEED = "tool_linear_speed"
TOOL_ANGULAR_SPEED = "tool_angular_speed"
TOOL_SPEED = "tool_speed"  # the constraint that enforces both tool speed families

_X_CEILING = JVEL_MAXSD**2  # toppra's own ceiling on sdot^2 where nothing bounds it


@dataclass(frozen=True)
class ToolSpeedCap:
    """Speed limits of the tool centre point on one path segment.

    Attributes:
        linear: largest linear speed of the tool point, m/s (inf: no cap).
        angular: largest angular speed of the tool, rad/s (inf: no cap).
        tcp: the tool point the caps are for, as (frame name, pin.SE3 offset from that frame),
            the same form as solve_path_ik's `tcp`; None: the robot's tool frame.
    """

    linear: float = np.inf
    angular: float = np.inf
    tcp: tuple[str, pin.SE3] | None = None

    def __post_init__(self) -> None:
        if not (self.linear > 0 and self.angular > 0):
            raise ValueError(f"tool speed caps must be positive, got {self.linear} m/s, {self.angular} rad/s")

    @property
    def is_capped(self) -> bool:
        return bool(np.isfinite(self.linear) or np.isfinite(self.angular))


SpeedPerPathUnit = Callable[[np.ndarray], np.ndarray]  # s (m,) -> (m,) non-negative


@dataclass(frozen=True)
class ToolTangent:
    """How fast the tool moves per unit of path parameter, as functions of s.

    Attributes:
        linear: s -> |dp/ds|, tool point speed per unit s (1 where s is the tool arc length).
        angular: s -> |omega_s|, tool angular speed per unit s (rad per unit s).

    With these, a tool speed cap v reads |dp/ds| sdot <= v, and an angular cap w reads
    |omega_s| sdot <= w. forgepath's Cartesian paths give both analytically.
    """

    linear: SpeedPerPathUnit
    angular: SpeedPerPathUnit

    @classmethod
    def from_samples(cls, s: np.ndarray, linear: np.ndarray, angular: np.ndarray) -> "ToolTangent":
        """From values at path positions `s` (increasing), linearly interpolated in between."""
        s, linear, angular = (np.asarray(x, dtype=float) for x in (s, linear, angular))
        return cls(linear=lambda x: np.interp(x, s, linear), angular=lambda x: np.interp(x, s, angular))

    @classmethod
    def from_kinematics(cls, robot: fr.Robot, path, tcp: tuple[str, pin.SE3] | None = None) -> "ToolTangent":
        """Exact for a joint path: the tool twist per unit s is J(q(s)) q'(s), with J the
        LOCAL_WORLD_ALIGNED Jacobian of `tcp` (default the robot's tool frame)."""

        last: dict[bytes, tuple[np.ndarray, np.ndarray]] = {}  # linear and angular come in pairs

        def speeds(s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
            s = np.atleast_1d(np.asarray(s, dtype=float))
            key = s.tobytes()
            if key not in last:
                last.clear()
                last[key] = tool_speeds(robot, path(s), path(s, 1), tcp)
            return last[key]

        return cls(linear=lambda s: speeds(s)[0], angular=lambda s: speeds(s)[1])


def tool_speeds(
    robot: fr.Robot, q: np.ndarray, qd: np.ndarray, tcp: tuple[str, pin.SE3] | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """Linear speed (m,) of the tool point `tcp` (default the robot's tool frame) and angular
    speed (m,) of the tool, m/s and rad/s: the norms of tool_twist's halves, for all samples
    (m, n) at once."""
    return _speed_kinematics(robot, tcp).speeds(q, qd)


_SPEED_KINEMATICS: dict[tuple, tuple[fr.Robot, object]] = {}  # a dense check asks again and again


def _speed_kinematics(robot: fr.Robot, tcp: tuple[str, pin.SE3] | None):
    """ToolKinematics of `tcp` on `robot`, kept for the last few (robot, tcp) pairs (building
    one copies the model: about 2 ms, as long as the speeds of 5 000 samples)."""
    from forgepath.planning.ik.tool_kinematics import ToolKinematics  # the TCP as the path IK defines it

    key = (id(robot), None if tcp is None else (tcp[0], tcp[1].homogeneous.tobytes()))
    cached = _SPEED_KINEMATICS.get(key)
    if cached is None or cached[0] is not robot:
        if len(_SPEED_KINEMATICS) >= 8:
            _SPEED_KINEMATICS.pop(next(iter(_SPEED_KINEMATICS)))
        cached = _SPEED_KINEMATICS[key] = (robot, ToolKinematics.for_robot(robot, tcp))
    return cached[1]


def tool_twist(robot: fr.Robot, q: np.ndarray, qd: np.ndarray, tcp: tuple[str, pin.SE3] | None = None) -> np.ndarray:
    """Twist (m, 6) = J(q) qd of the tool point `tcp` (default the robot's tool frame),
    LOCAL_WORLD_ALIGNED: linear velocity of the point (m/s), then angular velocity (rad/s)."""
    from forgepath.planning.ik.tool_kinematics import ToolKinematics  # the TCP as the path IK defines it

    kinematics = ToolKinematics.for_robot(robot, tcp)
    q, qd = np.atleast_2d(q), np.atleast_2d(qd)
    return np.array([kinematics.pose_and_jacobian(a)[1] @ b for a, b in zip(q, qd)]).reshape(-1, 6)


class _GridCache:
    """The last value computed for one (path, grid): a tightened constraint is solved again
    and again on the same grid, and what depends only on the path there need not be
    recomputed (RNEA terms, tool rates)."""

    def __init__(self):
        self._key: tuple | None = None
        self._value = None

    def get(self, path, gridpoints: np.ndarray, compute: Callable[[], object]):
        key = (id(path), np.asarray(gridpoints, dtype=float).tobytes())
        if key != self._key:
            self._value, self._key = compute(), key
        return self._value


class LimitConstraint(tc.LinearConstraint):
    """A toppra linear constraint that enforces one family of limits and can be tightened.

    Subclasses implement toppra's ``compute_constraint_params`` with ``self.tightening``
    applied, ``initial_tightening`` and ``tighten`` (the update rule).
    """

    family: str  # name for reports: velocity, acceleration, torque, tool_speed
    evidence_families: tuple[str, ...]  # verify families whose columns make up the evidence

    def __init__(self, family: str, dof: int, evidence_families: tuple[str, ...]):
        super().__init__()
        self.family = family
        self.evidence_families = evidence_families
        self.dof = dof
        self.tightening: np.ndarray | None = None
        self._format_string = f"    forgepath {family} limit\n"

    def with_tightening(self, tightening: np.ndarray | None) -> "LimitConstraint":
        """A copy of this constraint with `tightening` (its shape depends on the subclass)."""
        out = copy.copy(self)
        out.tightening = None if tightening is None else np.array(tightening, dtype=float)
        return out

    def initial_tightening(self, n_gridpoints: int, margin: float) -> np.ndarray:
        """The tightening that solves for limits lowered by the fraction `margin`."""
        raise NotImplementedError

    def tighten(self, tightening: np.ndarray, evidence: "IntervalEvidence", margin: float) -> np.ndarray:
        """A tighter `tightening` that brings every interval whose peak exceeds 1 - margin / 2
        down to 1 - margin (peaks and margin are fractions of the nominal limit)."""
        raise NotImplementedError


@dataclass(frozen=True)
class IntervalEvidence:
    """What dense sampling found on each grid interval of one solution, per family component.

    Attributes:
        peak: (N, m) largest |value| / limit inside interval i (ends included).
        ends: (N, m) largest |value| / limit at the two ends of interval i.
        x: (N + 1,) the solution's sdot^2 at the grid points.
    """

    peak: np.ndarray
    ends: np.ndarray
    x: np.ndarray


class SpeedConstraint(LimitConstraint):
    """Bounds on quantities proportional to the path speed: rate_k(s) * sdot <= limit_k.

    In toppra's terms an upper bound on x = sdot^2 at each grid point:
    x <= min_k (limit_k / rate_k(s))^2, and x <= cap_i, the tightening.

    Args:
        family: name of the limit family.
        rates: (path, s (m,)) -> (m, k) non-negative rates, the quantity per unit sdot.
        limits: (k,) limits, in the quantity's unit.
    """

    def __init__(
        self,
        family: str,
        dof: int,
        evidence_families: tuple[str, ...],
        rates: Callable[[object, np.ndarray], np.ndarray],
        limits: np.ndarray,
    ):
        super().__init__(family, dof, evidence_families)
        self.rates = rates
        self.limits = np.asarray(limits, dtype=float).reshape(-1)
        self._rates_on_grid = _GridCache()  # shared by the tightened copies

    def compute_constraint_params(self, path, gridpoints, *args, **kwargs):
        def rates() -> np.ndarray:
            return np.abs(np.asarray(self.rates(path, gridpoints), dtype=float)).reshape(len(gridpoints), -1)

        rate = self._rates_on_grid.get(path, gridpoints, rates)
        with np.errstate(divide="ignore", invalid="ignore"):
            x_max = np.min(np.where(rate > 0, (self.limits / rate) ** 2, np.inf), axis=1)
        if self.tightening is not None:
            factor, caps = self.tightening[0], self.tightening[1:]
            x_max = np.minimum(x_max * factor**2, caps)
        xbound = np.zeros((len(gridpoints), 2))
        xbound[:, 1] = np.minimum(x_max, _X_CEILING)
        return None, None, None, None, None, None, xbound

    def initial_tightening(self, n_gridpoints: int, margin: float) -> np.ndarray:
        # [limit factor, cap on x at each grid point]
        return np.concatenate([[1.0 - margin], np.full(n_gridpoints, np.inf)])

    def tighten(self, tightening, evidence, margin):
        # On interval i the quantity is rate(s) sqrt(x(s)) with x linear between x_i and x_i+1:
        # capping both ends at x / peak^2 scales it down by exactly the overshoot.
        peak = np.max(evidence.peak, axis=1)
        out = np.array(tightening, dtype=float)
        caps = out[1:]
        for i in np.flatnonzero(peak > 1.0 - margin / 2):
            factor = ((1.0 - margin) / peak[i]) ** 2
            caps[i] = min(caps[i], evidence.x[i] * factor)
            caps[i + 1] = min(caps[i + 1], evidence.x[i + 1] * factor)
        return out


class PerIntervalRowsConstraint(LimitConstraint):
    """Base of constraints whose rows are +-value_j <= limit_j (toppra's row layout: per grid
    point [+joint 1..n, -joint 1..n], and with the interpolation discretization the same again
    for the interval's far end). The tightening (N + 1, dof) lowers the limit of joint j on
    grid interval i, as a fraction of the nominal limit, at both ends of the interval.

    The rows are handed to toppra in its "identical" form: a' u + b' x + c' <= 0 with a' = F a,
    c' = F c - g folded in per grid point, and F = I, g = 0 the same at every point. toppra's
    seidel wrapper multiplies out an identical F for all points at once, but a per-point F
    (which a per-point tightening of g would otherwise need) row by row in Python: about 15 ms
    per solve at 1 000 grid points."""

    def __init__(self, family: str, dof: int, evidence_families: tuple[str, ...]):
        super().__init__(family, dof, evidence_families)
        self.identical = True

    def _rows(self, a, b, c, F, g, ubound=None, xbound=None):
        """(a, b, c, F, g), F (k, m) or (N + 1, k, m) and g (k,) or (N + 1, k), in toppra's
        identical form, the tightening applied and rows without a finite limit dropped."""
        n = len(a)
        g = self._tightened_g(np.asarray(g, dtype=float), n)
        keep = np.isfinite(g[0])
        if F.ndim == 2 and np.all(np.count_nonzero(F[keep], axis=1) == 1):
            # +-unit rows (toppra's and forgepath's row constraints): pick and sign columns
            # instead of a matrix product, which OpenBLAS runs multithreaded from about 1 000
            # grid points on and which then waits for busy cores (10 ms instead of 20 us).
            column = np.argmax(F[keep] != 0, axis=1)
            sign = F[keep][np.arange(len(column)), column]
            rows = [x[:, column] * sign for x in (a, b, c)]
        elif F.ndim == 2:
            rows = [x @ F[keep].T for x in (a, b, c)]
        else:
            rows = [np.einsum("nkm,nm->nk", F[:, keep], x) for x in (a, b, c)]
        k = int(np.count_nonzero(keep))
        return rows[0], rows[1], rows[2] - g[:, keep], np.eye(k), np.zeros(k), ubound, xbound

    def _tightened_g(self, g: np.ndarray, n_gridpoints: int) -> np.ndarray:
        g = np.broadcast_to(g, (n_gridpoints, g.shape[-1]))
        if self.tightening is None:
            return np.ascontiguousarray(g)
        joint = np.arange(g.shape[1]) % self.dof
        return g * self.tightening[:, joint]

    def initial_tightening(self, n_gridpoints: int, margin: float) -> np.ndarray:
        return np.full((n_gridpoints, self.dof), 1.0 - margin)

    def tighten(self, tightening, evidence, margin):
        # Lower the limit at both ends of interval i by the overshoot found inside it, measured
        # from what the solution actually uses there (so the change bites even where another
        # constraint was the binding one at the grid points).
        out = np.array(tightening, dtype=float)
        over = evidence.peak > 1.0 - margin / 2
        target = np.minimum(out[:-1], evidence.ends) - (evidence.peak - (1.0 - margin))
        out[:-1] = np.where(over, np.minimum(out[:-1], target), out[:-1])
        out[-1] = out[-2]  # toppra's last stage repeats the last point
        return np.maximum(out, 0.0)


class RowConstraint(PerIntervalRowsConstraint):
    """One of toppra's constraints (rows +-value_j <= limit_j), made tightenable.

    Rows with an infinite limit are dropped (toppra's solver wants finite bounds), so a robot
    without acceleration limits simply has no acceleration rows.
    """

    def __init__(self, family: str, inner: tc.LinearConstraint, limits: np.ndarray):
        super().__init__(family, inner.dof, (family,))
        self.inner = inner
        self.limits = np.asarray(limits, dtype=float)
        self.discretization_type = inner.discretization_type

    def compute_constraint_params(self, path, gridpoints, *args, **kwargs):
        a, b, c, F, g, ubound, xbound = self.inner.compute_constraint_params(path, gridpoints)
        return self._rows(a, b, c, F, g, ubound, xbound)


def joint_velocity_constraint(velocity_max: np.ndarray) -> SpeedConstraint:
    """|q'_j(s)| sdot <= velocity_max_j (rad/s)."""
    velocity_max = np.asarray(velocity_max, dtype=float)
    return SpeedConstraint(VELOCITY, len(velocity_max), (VELOCITY,), lambda path, s: path(s, 1), velocity_max)


def joint_acceleration_constraint(acceleration_max: np.ndarray) -> RowConstraint | None:
    """|q'(s) sddot + q''(s) sdot^2|_j <= acceleration_max_j (rad/s^2); None if all are inf.

    Uses toppra's interpolation discretization, which imposes the limit at both ends of each
    interval with that interval's path acceleration.
    """
    acceleration_max = np.asarray(acceleration_max, dtype=float)
    if not np.any(np.isfinite(acceleration_max)):
        return None
    inner = tc.JointAccelerationConstraint(acceleration_max, tc.DiscretizationType.Interpolation)
    return RowConstraint(ACCELERATION, inner, acceleration_max)


class TorqueConstraint(PerIntervalRowsConstraint):
    """|tau_j| <= torque_max_j along the path, tau = RNEA(q, qd, qdd; payload) + friction(qd),
    plus, pressing on a surface, the torque that holds its force on the tool (``contact_force``,
    N, world axes: -J^T f, InverseDynamics.contact_torque).

    With qd = q' sdot and qdd = q' sddot + q'' sdot^2, RNEA is a u + b x + c in toppra's terms
    (u = sddot, x = sdot^2). Friction is not: viscous friction fv q' sdot = fv q' sqrt(x) is
    concave in x. It is replaced by linear bounds that hold for every x, so the constraint is
    never optimistic about friction: for the row where friction adds to |tau|, the tangent of
    sqrt at the reference speed x_ref (sqrt(x) <= (x + x_ref) / (2 sqrt(x_ref))), exact at
    x_ref; for the row where it subtracts, the chord over [0, x_cap] (sqrt(x) >= x /
    sqrt(x_cap)), x_cap the joint velocity limit's bound on x. Coulomb friction fc tanh(qd/eps)
    is bounded by fc where it adds to |tau|; where it subtracts, it is counted at the reference
    speed, fc tanh(|q'| sqrt(x_ref) / eps): nothing at rest, where every path starts and ends,
    and fc once the joint moves (below a few hundredths of a rad/s the dense check decides).

    The reference x_ref (``reference_x``, one value per grid point) is set by the caller, e.g.
    to the previous solution (forgepath.planning.timing.topp does); by default x_cap.
    """

    def __init__(
        self,
        robot: fr.Robot,
        payload: fr.Payload | np.ndarray | None = None,
        torque_max: np.ndarray | None = None,
        dynamics: InverseDynamics | None = None,
        contact_force: np.ndarray | None = None,
    ):
        self.torque_max = robot.limits.torque_max if torque_max is None else np.asarray(torque_max, dtype=float)
        self.dynamics = InverseDynamics(robot) if dynamics is None else dynamics
        self.velocity_max = np.asarray(robot.limits.velocity_max, dtype=float)
        self.payload = payload_parameters(payload)
        self.contact_force = None if contact_force is None else np.asarray(contact_force, dtype=float).reshape(3)
        self.reference_x: np.ndarray | None = None
        self._terms_on_grid = _GridCache()  # RNEA terms, shared by the tightened copies
        super().__init__(TORQUE, robot.nq, (TORQUE,))
        self.discretization_type = tc.DiscretizationType.Interpolation
        if self.dynamics.friction:
            self.coulomb = np.asarray(robot.friction_coulomb, dtype=float)
            self.viscous = np.asarray(robot.friction_viscous, dtype=float)
        else:
            self.coulomb = self.viscous = np.zeros(robot.nq)

    def with_reference(self, reference_x: np.ndarray | None) -> "TorqueConstraint":
        """A copy whose friction bound is exact at path speeds sqrt(reference_x)."""
        out = copy.copy(self)
        out.reference_x = None if reference_x is None else np.asarray(reference_x, dtype=float)
        return out

    def compute_constraint_params(self, path, gridpoints, *args, **kwargs):
        dof = self.dof
        dq = path(gridpoints, 1)
        a, b, c = self._terms_on_grid.get(
            path, gridpoints,
            lambda: self.dynamics.rnea_terms(path(gridpoints), dq, path(gridpoints, 2), self.payload, self.contact_force),
        )  # fmt: skip
        with np.errstate(divide="ignore"):
            x_cap = np.min(np.where(dq != 0, (self.velocity_max / np.abs(dq)) ** 2, np.inf), axis=1)
        x_cap = np.minimum(x_cap, _X_CEILING)[:, None]
        x_given = x_cap if self.reference_x is None else np.asarray(self.reference_x, dtype=float).reshape(-1, 1)
        x_ref = np.clip(x_given, 1e-6 * x_cap, x_cap)  # the tangent of sqrt needs x_ref > 0
        viscous = self.viscous * dq  # friction per unit sdot, N m s
        tangent_b, tangent_c = viscous / (2 * np.sqrt(x_ref)), viscous * np.sqrt(x_ref) / 2
        chord_b = viscous / np.sqrt(x_cap)
        adds = np.sign(dq)  # the sign friction has: +1 where it adds to +tau
        # Coulomb friction fc tanh(qd / eps): at most fc where it adds to |tau|; where it
        # subtracts, only what the reference speed gives (none at rest, where the path starts
        # and ends: counting on fc there overshot the torque limit by fc at every stop).
        coulomb = self.coulomb * adds
        speed_at_reference = np.abs(dq) * np.sqrt(np.clip(x_given, 0.0, x_cap))
        coulomb_at_reference = coulomb * np.tanh(speed_at_reference / FRICTION_SMOOTHING)
        # Upper model of tau (for tau <= tau_max) and lower model (for -tau <= tau_max).
        b_up = b + np.where(adds > 0, tangent_b, chord_b)
        c_up = c + np.where(adds > 0, tangent_c, 0.0) + np.where(adds > 0, coulomb, coulomb_at_reference)
        b_lo = b + np.where(adds < 0, tangent_b, chord_b)
        c_lo = c + np.where(adds < 0, tangent_c, 0.0) + np.where(adds < 0, coulomb, coulomb_at_reference)
        F = np.zeros((2 * dof, 2 * dof))
        F[:dof, :dof] = np.eye(dof)
        F[dof:, dof:] = -np.eye(dof)
        g = np.concatenate([self.torque_max, self.torque_max])
        a_i, b_i, c_i, F_i, g_i, _, _ = tc.canlinear_colloc_to_interpolate(
            np.hstack([a, a]), np.hstack([b_up, b_lo]), np.hstack([c_up, c_lo]), F, g, None, None,
            gridpoints, identical=True,
        )  # fmt: skip
        return self._rows(a_i, b_i, c_i, F_i, g_i)


def joint_torque_constraint(
    robot: fr.Robot,
    payload: fr.Payload | np.ndarray | None = None,
    torque_max: np.ndarray | None = None,
    dynamics: InverseDynamics | None = None,
    contact_force: np.ndarray | None = None,
) -> TorqueConstraint:
    """|tau_j| <= torque_max_j (N m, default Table 1 peak torque, joint side), tau from the
    robot's dynamics with `payload`, its friction and the `contact_force` held (N, world axes,
    on the tool at the TCP; see TorqueConstraint)."""
    return TorqueConstraint(robot, payload, torque_max, dynamics, contact_force)


def tool_speed_constraint(cap: ToolSpeedCap, tangent: ToolTangent, dof: int) -> SpeedConstraint | None:
    """|dp/ds| sdot <= cap.linear and |omega_s| sdot <= cap.angular; None if uncapped."""
    if not cap.is_capped:
        return None
    limits = np.array([cap.linear, cap.angular])

    def rates(path, s):
        return np.column_stack([tangent.linear(s), tangent.angular(s)])

    return SpeedConstraint(TOOL_SPEED, dof, (TOOL_LINEAR_SPEED, TOOL_ANGULAR_SPEED), rates, limits)


class _BatchedJointTorqueConstraint(tc.JointTorqueConstraint):
    """toppra's JointTorqueConstraint, its RNEA terms computed for all grid points at once.

    The same constraint and numbers (collocation, Coulomb friction fc sign(q')); toppra's own
    compute_constraint_params calls inv_dyn three times per grid point from Python, which is
    as long as the solve itself at 1 000 grid points."""

    def __init__(self, dynamics: InverseDynamics, payload: np.ndarray, tau_lim: np.ndarray, fs_coef: np.ndarray):
        super().__init__(dynamics.rnea_function(payload), tau_lim, fs_coef)
        self._dynamics = dynamics
        self._payload = payload
        self._terms_on_grid = _GridCache()

    def compute_constraint_params(self, path, gridpoints, *args, **kwargs):
        if path.dof != self.get_dof():
            raise ValueError(f"wrong dimension: constraint dof {self.get_dof()}, path dof {path.dof}")
        dof = path.dof
        dq = path(gridpoints, 1)
        a, b, c = self._terms_on_grid.get(
            path, gridpoints,
            lambda: self._dynamics.rnea_terms(path(gridpoints), dq, path(gridpoints, 2), self._payload),
        )  # fmt: skip
        F = np.vstack([np.eye(dof), -np.eye(dof)])
        g = np.concatenate([self.tau_lim[:, 1], -self.tau_lim[:, 0]])
        c = c + self.fs_coef * np.sign(dq)
        if self.discretization_type == tc.DiscretizationType.Interpolation:
            return tc.canlinear_colloc_to_interpolate(a, b, c, F, g, None, None, gridpoints, identical=True)
        return a, b, c, F, g, None, None


def plain_toppra_constraints(
    robot: fr.Robot,
    payload: fr.Payload | np.ndarray | None = None,
    tool_speed_cap: ToolSpeedCap | None = None,
    tool_tangent: ToolTangent | None = None,
    acceleration_max: np.ndarray | None = None,
    dynamics: InverseDynamics | None = None,
) -> list:
    """The same limits with toppra's own constraint classes, as a user of toppra would write
    them (velocity; acceleration, interpolation scheme; torque with Coulomb friction, toppra's
    default collocation scheme): the reference that forgepath's result is compared with.
    Tool speed caps, which toppra has no class for, use the untightened SpeedConstraint."""
    dynamics = InverseDynamics(robot) if dynamics is None else dynamics
    accel = np.asarray(robot.limits.acceleration_max if acceleration_max is None else acceleration_max, dtype=float)
    torque_max = robot.limits.torque_max
    constraints = [
        tc.JointVelocityConstraint(robot.limits.velocity_max),
        _BatchedJointTorqueConstraint(
            dynamics, payload_parameters(payload),
            np.column_stack([-torque_max, torque_max]),
            robot.friction_coulomb if dynamics.friction else np.zeros(robot.nq),
        ),
    ]  # fmt: skip
    if np.all(np.isfinite(accel)):
        constraints.append(tc.JointAccelerationConstraint(accel, tc.DiscretizationType.Interpolation))
    elif np.any(np.isfinite(accel)):
        constraints.append(joint_acceleration_constraint(accel))
    if tool_speed_cap is not None and tool_speed_cap.is_capped:
        constraints.append(tool_speed_constraint(tool_speed_cap, tool_tangent, robot.nq))
    return constraints


def path_constraints(
    robot: fr.Robot,
    payload_start: fr.Payload | np.ndarray | None = None,
    payload_end: fr.Payload | np.ndarray | None = None,
    tool_speed_cap: ToolSpeedCap | None = None,
    tool_tangent: ToolTangent | None = None,
    acceleration_max: np.ndarray | None = None,
    dynamics: InverseDynamics | None = None,
    contact_forces: tuple[np.ndarray, ...] = (),
) -> list[LimitConstraint]:
    """Every constraint of one path segment: Table 1 joint limits, torque with the payload and
    the contact force, and the segment's tool speed caps.

    A payload that changes along the segment (a pouring ladle) is bounded by a torque
    constraint for each end payload: torque is linear in the payload parameters, so keeping
    both keeps every payload in between. The same holds for the force the tool presses with:
    one torque constraint for each of `contact_forces` (N, world axes, on the tool at the TCP:
    the extremes of the segment's force profile), for each payload.

    Args:
        acceleration_max: joint acceleration limits, rad/s^2 (default: the robot's, inf skipped).
        tool_tangent: |dp/ds| and |omega_s| along the path, required with a tool speed cap
            (from the Cartesian path, or ToolTangent.from_kinematics(robot, path, cap.tcp)).
    """
    dynamics = InverseDynamics(robot) if dynamics is None else dynamics
    start = payload_parameters(payload_start)
    end = start if payload_end is None else payload_parameters(payload_end)
    accel = robot.limits.acceleration_max if acceleration_max is None else acceleration_max
    constraints: list[LimitConstraint | None] = [
        joint_velocity_constraint(robot.limits.velocity_max),
        joint_acceleration_constraint(accel),
    ]
    for payload in end_payloads(start, end):
        for force in contact_forces or (None,):
            constraints.append(joint_torque_constraint(robot, payload, dynamics=dynamics, contact_force=force))
    if tool_speed_cap is not None and tool_speed_cap.is_capped:
        if tool_tangent is None:
            raise ValueError("a tool speed cap needs the tool tangent (ToolTangent.from_kinematics(robot, path))")
        constraints.append(tool_speed_constraint(tool_speed_cap, tool_tangent, robot.nq))
    return [c for c in constraints if c is not None]
