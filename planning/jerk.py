"""Jerk-limited re-timing of a joint path: a CasADi NLP (Ipopt) over the path parametrization.

toppra has no jerk limits (its issue #133): its path acceleration jumps at every grid point.
This module finds a time scaling of the same path with bounded joint jerk, warm-started from
TOPP-RA's, and reports how much longer it takes.

Unknowns, on an even grid s_0 < ... < s_N of the path: b_k = sdot^2 and a_k = sddot at the
grid points (a = db/ds / 2). Between grid points a is linear in s, so b is quadratic and
C^1, the path jerk d(sddot)/dt = a'(s) sdot is bounded, and consistency reads
b_k+1 - b_k = h (a_k + a_k+1). A rest-to-rest motion cannot leave rest that way (with a = 0
at rest, sdot ~ s and the time to leave s_0 diverges), so the first and last intervals use
the exact profile of constant path jerk from (to) rest: s = j t^3 / 6, which gives
b_1 = 1.5 h a_1 and a duration sqrt(6 h / a_1) for the interval.

Constraints, at both ends and the middle of every interval, as fractions of the limits:
joint velocity q' sdot, acceleration q' a + q'' b, jerk sdot (q''' b + 3 q'' a) + q' sdddot,
torque (RNEA terms A a + B b + C from numeric Pinocchio, plus friction, for each payload at
the ends of the piece), and the tool speed caps. Objective: the duration (Simpson's rule on
1 / sdot inside, exact on the end intervals).

The result is played as a C^2 piecewise quintic s(t) through the grid points' (s, sdot,
sddot) at their times (scipy BPoly), then checked densely like TOPP-RA's result; where a limit
is exceeded, that interval's limit is lowered and the NLP solved again, warm-started.
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass

import casadi as ca
import numpy as np
from scipy.interpolate import BPoly

import forgepath.robots as fr
from forgepath.robots.dynamics import FRICTION_SMOOTHING

from .constraints import ACCELERATION, JERK, TOOL_ANGULAR_SPEED, TOOL_LINEAR_SPEED, TORQUE, VELOCITY
from .constraints import ToolSpeedCap, ToolTangent
from .inverse_dynamics import InverseDynamics, payload_parameters
from .motion_limits import default_motion_limits, with_acceleration_max
from .report import ACTIVE_THRESHOLD, NONE_ACTIVE, SolveStats, piece_report
from .topp import dense_check
from .trajectory import PathPiece, path_derivative

logger = logging.getLogger(__name__)

FAMILIES = (VELOCITY, ACCELERATION, TORQUE, JERK, TOOL_LINEAR_SPEED, TOOL_ANGULAR_SPEED)
_B_MIN = 1e-10  # (path units / s)^2: keeps sdot away from 0 inside the path
_GAUSS_NODES, _GAUSS_WEIGHTS = np.polynomial.legendre.leggauss(8)


class JerkRetimingError(RuntimeError):
    """Ipopt found no jerk-limited time scaling, or its result kept failing the dense check."""


@dataclass(frozen=True)
class JerkSettings:
    """How the jerk-limited re-timing runs.

    Attributes:
        intervals: grid intervals of the NLP (evenly spaced in s).
        margin: fraction by which every limit is lowered for the NLP (its constraints sit at
            three points per interval, and the quintic played back differs slightly).
        sampling_slack: the dense check passes when every usage is below 1 - sampling_slack
            (room for peaks between its samples); else the overshooting intervals are
            tightened to 1 - margin and the NLP solved again.
        samples, samples_per_interval: dense check (as in ToppSettings).
        max_iterations: NLP solves at most.
        ipopt_max_iter: Ipopt iterations per solve.
    """

    intervals: int = 100
    margin: float = 1e-3
    sampling_slack: float = 5e-5
    samples: int = 20_000
    samples_per_interval: int = 8
    max_iterations: int = 8
    ipopt_max_iter: int = 3000


@dataclass(frozen=True)
class _Points:
    """Path data at the three points (left, middle, right) of each interval: arrays (N, ...)."""

    s: np.ndarray  # (3, N)
    dq: np.ndarray  # (3, N, n)
    ddq: np.ndarray
    dddq: np.ndarray
    torque_a: list[np.ndarray]  # per payload: (3, N, n) coefficients of sddot
    torque_b: list[np.ndarray]  # of sdot^2
    torque_c: list[np.ndarray]  # constant (gravity)
    tool_rate: np.ndarray  # (3, N, 2): |dp/ds|, |omega_s|


def _path_points(path, grid, robot, payloads, tool_tangent, dynamics) -> _Points:
    s = np.stack([grid[:-1], 0.5 * (grid[:-1] + grid[1:]), grid[1:]])
    flat = s.ravel()
    q, dq, ddq = path(flat), path(flat, 1), path(flat, 2)
    dddq = path_derivative(path, flat, 3)
    shape = (3, len(grid) - 1, robot.nq)
    zero = np.zeros(robot.nq)
    ta, tb, tc = [], [], []
    for payload in payloads:
        rnea = dynamics.rnea_function(payload)
        c = np.array([rnea(x, zero, zero) for x in q])
        a = np.array([rnea(x, zero, v) for x, v in zip(q, dq)]) - c
        b = np.array([rnea(x, v, w) for x, v, w in zip(q, dq, ddq)]) - c
        ta.append(a.reshape(shape))
        tb.append(b.reshape(shape))
        tc.append(c.reshape(shape))
    if tool_tangent is None:
        rate = np.zeros((len(flat), 2))
    else:
        rate = np.column_stack([tool_tangent.linear(flat), tool_tangent.angular(flat)])
    return _Points(s, dq.reshape(shape), ddq.reshape(shape), dddq.reshape(shape), ta, tb, tc, rate.reshape(3, -1, 2))


def _profile(b_inner: ca.SX, a_inner: ca.SX, h: float):
    """sdot^2, sddot, sdddot / sdot... at the (left, middle, right) points of every interval.

    Returns lists over the three point kinds of (b, a, sddd) column vectors (N x 1), with
    sddd the path jerk d(sddot)/dt there, and the duration expression."""
    b = ca.vertcat(0, b_inner, 0)
    a = ca.vertcat(0, a_inner, 0)
    n = b.shape[0] - 1
    cube_root_half = 0.5 ** (1.0 / 3.0)
    # End intervals: constant path jerk from / to rest.
    j_first = a[1] ** 1.5 / np.sqrt(6 * h)
    j_last = (-a[n - 1]) ** 1.5 / np.sqrt(6 * h)
    first = (
        (ca.SX(0), ca.SX(0), j_first),
        (0.75 * h * a[1] * cube_root_half, a[1] * cube_root_half, j_first),
        (b[1], a[1], j_first),
    )
    last = (
        (b[n - 1], a[n - 1], j_last),
        (-0.75 * h * a[n - 1] * cube_root_half, a[n - 1] * cube_root_half, j_last),
        (ca.SX(0), ca.SX(0), j_last),
    )
    k = list(range(1, n - 1))
    k1 = list(range(2, n))
    bl, br, al, ar = b[k], b[k1], a[k], a[k1]
    bm = 0.5 * (bl + br) + h * (al - ar) / 4
    am = 0.5 * (al + ar)
    slope = (ar - al) / h
    inner = ((bl, al, slope * ca.sqrt(bl)), (bm, am, slope * ca.sqrt(bm)), (br, ar, slope * ca.sqrt(br)))
    points = [
        tuple(ca.vertcat(first[p][q], inner[p][q], last[p][q]) for q in range(3)) for p in range(3)
    ]  # fmt: skip
    duration = ca.sqrt(6 * h / a[1]) + ca.sqrt(6 * h / (-a[n - 1]))
    duration += ca.sum1(h / 6 * (1 / ca.sqrt(bl) + 4 / ca.sqrt(bm) + 1 / ca.sqrt(br)))
    consistency = ca.vertcat(b[1] - 1.5 * h * a[1], b[n - 1] + 1.5 * h * a[n - 1], br - bl - h * (al + ar))
    return points, duration, consistency, bm


def _knot_times(b: np.ndarray, a: np.ndarray, h: float) -> np.ndarray:
    """Times at the grid points of the b-a profile: exact on the end intervals, 8-point
    Gauss-Legendre quadrature of the integral of ds / sdot inside."""
    n = len(b) - 1
    dt = np.zeros(n)
    dt[0] = np.sqrt(6 * h / a[1])
    dt[-1] = np.sqrt(6 * h / -a[n - 1])
    sigma = 0.5 * h * (_GAUSS_NODES + 1)
    for k in range(1, n - 1):
        bs = b[k] + 2 * a[k] * sigma + (a[k + 1] - a[k]) / h * sigma**2
        dt[k] = 0.5 * h * np.sum(_GAUSS_WEIGHTS / np.sqrt(np.maximum(bs, _B_MIN)))
    return np.concatenate([[0.0], np.cumsum(dt)])


def _time_scaling(grid: np.ndarray, b: np.ndarray, a: np.ndarray) -> BPoly:
    """s(t): C^2 piecewise quintic through (s_k, sdot_k, sddot_k) at the grid points' times."""
    h = grid[1] - grid[0]
    t = _knot_times(b, a, h)
    values = np.column_stack([grid, np.sqrt(np.maximum(b, 0.0)), a])
    return BPoly.from_derivatives(t, values)


def jerk_limited_piece(
    path,
    robot: fr.Robot,
    jerk_max: np.ndarray | None = None,
    payload_start: fr.Payload | np.ndarray | None = None,
    payload_end: fr.Payload | np.ndarray | None = None,
    tool_speed_cap: ToolSpeedCap | None = None,
    tool_tangent: ToolTangent | None = None,
    warm_start: PathPiece | None = None,
    acceleration_max: np.ndarray | None = None,
    settings: JerkSettings = JerkSettings(),
) -> PathPiece:
    """Rest-to-rest time scaling of `path` with joint jerk <= jerk_max (rad/s^3) and every other
    limit kept (velocity, acceleration, torque with payload, tool speed caps).

    Args:
        jerk_max: joint jerk limits, rad/s^3 (default: default_motion_limits).
        warm_start: TOPP-RA's piece on the same path (recommended: its duration is also the
            reference reported in ``report.stats.reference_duration``).
        acceleration_max: rad/s^2 instead of the robot's (inf: unconstrained).
    Other arguments as for ``forgepath.planning.topp.parametrize_path``.
    """
    t_start = time.perf_counter()
    seconds = {"setup": 0.0, "solve": 0.0, "verify": 0.0}
    start = payload_parameters(payload_start)
    end = start if payload_end is None else payload_parameters(payload_end)
    payloads = [start] if np.array_equal(start, end) else [start, end]
    if jerk_max is None:
        jerk_max = default_motion_limits(robot, start).jerk_max
    jerk_max = np.asarray(jerk_max, dtype=float)
    if acceleration_max is not None:
        robot = with_acceleration_max(robot, acceleration_max)
    if tool_speed_cap is not None and tool_speed_cap.is_capped and tool_tangent is None:
        tool_tangent = ToolTangent.from_kinematics(robot, path, tool_speed_cap.tcp)
    capped = tool_speed_cap is not None and tool_speed_cap.is_capped
    dynamics = InverseDynamics(robot)
    limits = robot.limits
    n_int = settings.intervals
    lo, hi = path.path_interval
    grid = np.linspace(lo, hi, n_int + 1)
    h = float(grid[1] - grid[0])

    tic = time.perf_counter()
    pts = _path_points(path, grid, robot, payloads, tool_tangent if capped else None, dynamics)
    b_var = ca.SX.sym("b", n_int - 1)
    a_var = ca.SX.sym("a", n_int - 1)
    points, duration, consistency, b_mid = _profile(b_var, a_var, h)
    n = robot.nq
    # Rows, each block one entry per interval point, with the two intervals a row belongs to
    # (a grid point is the right end of one interval and the left end of the next): its bound
    # is the smaller of their tightened limits. Jerk jumps at grid points, so its rows are per
    # interval at both ends; the other quantities are continuous and need each point once.
    rows: dict[str, list[tuple[ca.SX, np.ndarray, np.ndarray]]] = {f: [] for f in FAMILIES}
    k = np.arange(n_int)
    owners = (
        (np.maximum(k - 1, 0), k),  # left ends = grid points 0 .. N-1
        (k, k),  # middles
        (k, k),  # right ends (only the last one for continuous quantities)
    )
    for p, (b, a, sddd) in enumerate(points):
        root = ca.sqrt(b)
        first = 0 if p < 2 else n_int - 1  # continuous quantities: each grid point once

        def add(family, expression, first=first, p=p):
            rows[family].append((expression[first:n_int], owners[p][0][first:], owners[p][1][first:]))

        for j in range(n):
            dq, ddq, dddq = (ca.DM(x[p][:, j]) for x in (pts.dq, pts.ddq, pts.dddq))
            qd = dq * root
            add(VELOCITY, qd / limits.velocity_max[j])
            if np.isfinite(limits.acceleration_max[j]):
                add(ACCELERATION, (dq * a + ddq * b) / limits.acceleration_max[j])
            jerk = (root * (dddq * b + 3 * ddq * a) + dq * sddd) / jerk_max[j]
            rows[JERK].append((jerk, owners[p][0] if p != 0 else k, k))
            friction = limits_friction(robot, dynamics, qd, j)
            for ta, tb, tc in zip(pts.torque_a, pts.torque_b, pts.torque_c):
                tau = ca.DM(ta[p][:, j]) * a + ca.DM(tb[p][:, j]) * b + ca.DM(tc[p][:, j]) + friction
                add(TORQUE, tau / limits.torque_max[j])
        if capped:
            add(TOOL_LINEAR_SPEED, ca.DM(pts.tool_rate[p][:, 0]) * root / tool_speed_cap.linear)
            add(TOOL_ANGULAR_SPEED, ca.DM(pts.tool_rate[p][:, 1]) * root / tool_speed_cap.angular)
    families = [f for f in FAMILIES if rows[f]]
    g_limits = ca.vertcat(*[block[0] for f in families for block in rows[f]])
    row_first = np.concatenate([block[1] for f in families for block in rows[f]])
    row_second = np.concatenate([block[2] for f in families for block in rows[f]])
    row_family = np.concatenate([np.full(len(block[1]), families.index(f)) for f in families for block in rows[f]])
    g = ca.vertcat(consistency, b_mid, g_limits)
    x = ca.vertcat(b_var, a_var)
    solver = ca.nlpsol(
        "jerk_retiming",
        "ipopt",
        {"x": x, "f": duration, "g": g},
        {"ipopt.print_level": 0, "print_time": False, "ipopt.sb": "yes", "ipopt.max_iter": settings.ipopt_max_iter},
    )
    n_eq, n_mid = consistency.shape[0], b_mid.shape[0]
    lbx = np.concatenate([np.full(n_int - 1, _B_MIN), np.full(n_int - 1, -np.inf)])
    ubx = np.full(2 * (n_int - 1), np.inf)
    lbx[n_int - 1] = 1e-9  # a_1 > 0: the motion starts
    ubx[-1] = -1e-9  # a_N-1 < 0: and stops
    x0 = _warm_start(path, grid, warm_start, robot, start)
    seconds["setup"] = time.perf_counter() - tic

    scale = np.full((n_int, len(families)), 1.0 - settings.margin)
    reference_duration = warm_start.duration if warm_start is not None else float("nan")
    for iteration in range(1, settings.max_iterations + 1):
        bound = np.minimum(scale[row_first, row_family], scale[row_second, row_family])
        lbg = np.concatenate([np.zeros(n_eq), np.full(n_mid, _B_MIN), -bound])
        ubg = np.concatenate([np.zeros(n_eq), np.full(n_mid, np.inf), bound])
        tic = time.perf_counter()
        solution = solver(x0=x0, lbx=lbx, ubx=ubx, lbg=lbg, ubg=ubg)
        status = solver.stats()["return_status"]
        seconds["solve"] += time.perf_counter() - tic
        if not solver.stats()["success"]:
            raise JerkRetimingError(f"Ipopt: {status}")
        x0 = np.asarray(solution["x"]).ravel()
        b_sol = np.concatenate([[0.0], x0[: n_int - 1], [0.0]])
        a_sol = np.concatenate([[0.0], x0[n_int - 1 :], [0.0]])
        scaling = _time_scaling(grid, b_sol, a_sol)
        piece = PathPiece(path, scaling, grid, start, end, tool_speed_cap, jerk_limited=True, kind="jerk-limited")
        tic = time.perf_counter()
        check = dense_check(robot, piece, settings.samples, settings.samples_per_interval, dynamics, jerk_max)
        seconds["verify"] += time.perf_counter() - tic
        _, sd, _ = piece.path_state(check.usage.time)
        if np.min(sd) < -1e-9:
            raise JerkRetimingError("the quintic time scaling runs backwards along the path")
        peak = np.column_stack([np.max(check.peak[f], axis=1) for f in families])
        logger.debug("NLP %d: T = %.4f s, worst usage %.6f", iteration, piece.duration, peak.max())
        if peak.max() <= 1.0 - settings.sampling_slack:
            break
        over = peak > 1.0 - settings.sampling_slack
        scale = np.where(over, np.minimum(scale, scale * (1.0 - settings.margin) / np.maximum(peak, 1e-12)), scale)
    else:
        raise JerkRetimingError(f"limits still exceeded by {100 * (peak.max() - 1):.3f} % after {iteration} solves")
    seconds["total"] = time.perf_counter() - t_start
    use = np.column_stack([np.max(check.peak[f], axis=1) for f in families])
    best = np.argmax(use, axis=1)
    active = tuple(families[k] if use[i, k] >= ACTIVE_THRESHOLD else NONE_ACTIVE for i, k in enumerate(best))
    stats = SolveStats(iteration, len(grid), reference_duration, seconds)
    report = piece_report(
        "jerk-limited", piece.duration, check.usage, active, grid, piece.grid_times, stats, jerk_checked=True
    )
    return PathPiece(
        path, scaling, grid, start, end, tool_speed_cap, jerk_limited=True, report=report, kind="jerk-limited"
    )


def limits_friction(robot: fr.Robot, dynamics: InverseDynamics, qd: ca.SX, joint: int) -> ca.SX:
    """Friction torque of one joint at joint speed qd (the robot's law, as a CasADi expression)."""
    if not dynamics.friction:
        return ca.SX.zeros(qd.shape)
    return robot.friction_viscous[joint] * qd + robot.friction_coulomb[joint] * ca.tanh(qd / FRICTION_SMOOTHING)


def _warm_start(path, grid: np.ndarray, warm: PathPiece | None, robot: fr.Robot, payload: np.ndarray) -> np.ndarray:
    """b and a on the NLP grid from TOPP-RA's piece (or a slow constant-speed guess)."""
    n_int = len(grid) - 1
    h = grid[1] - grid[0]
    if warm is None:
        speed = np.full(len(grid), 0.5 * np.min(robot.limits.velocity_max / np.max(np.abs(path(grid, 1)), axis=0)))
        b = speed**2
    else:
        b = np.interp(grid, warm.gridpoints, warm.time_scaling(warm.grid_times, 1) ** 2)
    b[0] = b[-1] = 0.0
    a = np.gradient(b, h) / 2
    a[1] = max(a[1], 1e-6)
    a[-2] = min(a[-2], -1e-6)
    b = np.maximum(b, 1e-6)
    b[1] = 1.5 * h * a[1]
    b[-2] = -1.5 * h * a[-2]
    return np.concatenate([b[1:-1], a[1:-1]])
