"""Jerk-limited re-timing of a joint path: an Ipopt NLP over the path-speed profile.

toppra has no jerk limits (its issue #133): its path acceleration jumps at every grid point.
This module finds a rest-to-rest time scaling of the same path with bounded joint jerk,
warm-started from TOPP-RA's, and reports how much longer it takes.

The profile (``jerk_profile.RestToRestProfile``) and the problem (``jerk_nlp.JerkNLP``): b =
sdot^2 and a = sddot on an even grid, joint velocity, acceleration, torque (with payload and
friction), jerk and the tool speed caps imposed at the grid points, the jerk rows with the
whole range of the path's q''' on their interval. The solution is played as a C^2 piecewise
quintic s(t) and checked densely like TOPP-RA's result (``topp.dense_check``, with jerk);
where a limit is exceeded between grid points, that interval's limit is lowered by the
overshoot and the NLP solved again, warm-started.
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass

import numpy as np

import forgepath.robots as fr
from forgepath.planning.timing.constraints import (
    ACCELERATION,
    JERK,
    TOOL_ANGULAR_SPEED,
    TOOL_LINEAR_SPEED,
    TORQUE,
    VELOCITY,
    ToolSpeedCap,
    ToolTangent,
)
from forgepath.planning.timing.inverse_dynamics import (
    InverseDynamics,
    contact_force_vectors,
    end_payloads,
    payload_parameters,
)
from forgepath.planning.timing.jerk_nlp import (
    FAMILIES,
    SCREEN_BELOW,
    SPEED_FRACTIONS,
    JerkNLP,
    JerkPathData,
    JointLimitsForNLP,
    row_table,
)
from forgepath.planning.timing.jerk_profile import RestToRestProfile
from forgepath.planning.timing.motion_limits import default_motion_limits, with_acceleration_max
from forgepath.planning.timing.report import ACTIVE_THRESHOLD, NONE_ACTIVE, SolveStats, piece_report
from forgepath.planning.timing.topp import dense_check
from forgepath.planning.timing.trajectory import PathPiece, path_breakpoints, path_derivative
from forgepath.robots.dynamics import FRICTION_SMOOTHING

logger = logging.getLogger(__name__)

_ENVELOPE_SAMPLES = 5  # evenly spaced samples of q''' inside each interval (besides the knots)


class JerkRetimingError(RuntimeError):
    """Ipopt found no jerk-limited time scaling, or its result kept failing the dense check."""


@dataclass(frozen=True)
class JerkSettings:
    """How the jerk-limited re-timing runs.

    Attributes:
        intervals: grid intervals of the NLP (evenly spaced in s).
        margin: fraction by which every limit is lowered for the NLP (its constraints sit at
            the grid points, and the quintic played back differs slightly).
        sampling_slack: the dense check passes when every usage is below 1 - sampling_slack
            (room for peaks between its samples); else the overshooting intervals are
            tightened by the overshoot and the NLP solved again.
        samples, samples_per_interval: dense check (as in ToppSettings).
        max_iterations: NLP solves at most.
        ipopt_max_iter: Ipopt iterations per solve.
        ipopt_print_level: 0 (quiet) .. 12; anything above 0 also prints CasADi's timings.
    """

    intervals: int = 200
    margin: float = 1e-3
    sampling_slack: float = 5e-5
    samples: int = 20_000
    samples_per_interval: int = 8
    max_iterations: int = 8
    ipopt_max_iter: int = 3000
    ipopt_print_level: int = 0


def third_derivative_range(path, grid: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Smallest and largest q''' (N, n) inside each interval of `grid`.

    Exact for splines (q''' is constant between the path's breakpoints: one sample in each
    stretch between breakpoints and grid points covers every value), sampled for other paths.
    """
    n = len(grid) - 1
    events = np.union1d(grid, path_breakpoints(path))
    stretch_mids = 0.5 * (events[:-1] + events[1:])
    even = (grid[:-1, None] + np.diff(grid)[:, None] * np.linspace(0.0, 1.0, _ENVELOPE_SAMPLES)[None, :]).ravel()
    s = np.concatenate([stretch_mids, even])
    index = np.clip(np.searchsorted(grid, s, side="right") - 1, 0, n - 1)
    d3 = path_derivative(path, np.clip(s, grid[0], grid[-1]), 3)
    low = np.full((n, d3.shape[1]), np.inf)
    high = np.full((n, d3.shape[1]), -np.inf)
    np.minimum.at(low, index, d3)
    np.maximum.at(high, index, d3)
    return low, high


def jerk_path_data(path, grid, robot: fr.Robot, payloads, tool_speed_cap, tool_tangent, dynamics,
                   contact_forces=()) -> JerkPathData:  # fmt: skip
    """Path derivatives, torque coefficients (per payload and contact force) and speed caps on
    the NLP grid."""
    q, dq, ddq = path(grid), path(grid, 1), path(grid, 2)
    torque = [dynamics.rnea_terms(q, dq, ddq, payload, force) for payload in payloads
              for force in contact_forces or (None,)]  # fmt: skip
    low, high = third_derivative_range(path, grid)
    inside = grid[:-1, None] + np.diff(grid)[:, None] * np.array(SPEED_FRACTIONS)[None, :]
    caps = _speed_caps(path, grid, robot, tool_speed_cap, tool_tangent)
    caps_inside = {f: c.reshape(inside.shape) for f, c in _speed_caps(path, inside.ravel(), robot, tool_speed_cap,
                                                                       tool_tangent).items()}  # fmt: skip
    return JerkPathData(grid, dq, ddq, low, high, tuple(torque), caps, caps_inside)


def _speed_caps(path, s, robot, tool_speed_cap, tool_tangent) -> dict[str, np.ndarray]:
    """Largest b = sdot^2 that each speed-type limit allows at path positions s."""
    with np.errstate(divide="ignore"):
        caps = {VELOCITY: np.min((robot.limits.velocity_max / np.abs(path(s, 1))) ** 2, axis=1)}
        if tool_speed_cap is not None and tool_speed_cap.is_capped:
            caps[TOOL_LINEAR_SPEED] = (tool_speed_cap.linear / tool_tangent.linear(s)) ** 2
            caps[TOOL_ANGULAR_SPEED] = (tool_speed_cap.angular / tool_tangent.angular(s)) ** 2
    return caps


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
    contact_forces: tuple[np.ndarray, ...] = (),
) -> PathPiece:
    """Rest-to-rest time scaling of `path` with joint jerk <= jerk_max (rad/s^3) and every other
    limit kept (velocity, acceleration, torque with payload, tool speed caps).

    Args:
        jerk_max: joint jerk limits, rad/s^3 (default: default_motion_limits).
        warm_start: TOPP-RA's piece on the same path (recommended: its duration is also the
            reference reported in ``report.stats.reference_duration``).
        acceleration_max: rad/s^2 instead of the robot's (inf: unconstrained).
    Other arguments as for ``forgepath.planning.timing.topp.parametrize_path``.

    Raises:
        JerkRetimingError: Ipopt fails, or the dense check still fails after
            settings.max_iterations solves.
    """
    t_start = time.perf_counter()
    seconds = {"setup": 0.0, "solve": 0.0, "verify": 0.0}
    start = payload_parameters(payload_start)
    end = start if payload_end is None else payload_parameters(payload_end)
    payloads = end_payloads(start, end)
    if jerk_max is None:
        jerk_max = default_motion_limits(robot, start).jerk_max
    jerk_max = np.asarray(jerk_max, dtype=float)
    if acceleration_max is not None:
        robot = with_acceleration_max(robot, acceleration_max)
    capped = tool_speed_cap is not None and tool_speed_cap.is_capped
    if capped and tool_tangent is None:
        tool_tangent = ToolTangent.from_kinematics(robot, path, tool_speed_cap.tcp)
    dynamics = InverseDynamics(robot)
    lo, hi = path.path_interval
    grid = np.linspace(lo, hi, settings.intervals + 1)

    tic = time.perf_counter()
    contact_forces = contact_force_vectors(contact_forces)
    data = jerk_path_data(path, grid, robot, payloads, tool_speed_cap if capped else None, tool_tangent, dynamics,
                          contact_forces)  # fmt: skip
    friction = dynamics.friction
    limits = JointLimitsForNLP(
        acceleration_max=np.asarray(robot.limits.acceleration_max, dtype=float),
        torque_max=np.asarray(robot.limits.torque_max, dtype=float),
        jerk_max=jerk_max,
        friction_viscous=np.asarray(robot.friction_viscous if friction else np.zeros(robot.nq), dtype=float),
        friction_coulomb=np.asarray(robot.friction_coulomb if friction else np.zeros(robot.nq), dtype=float),
        friction_smoothing=FRICTION_SMOOTHING,
    )
    table = row_table(data, limits)
    include = table.a_priori_usage >= SCREEN_BELOW
    x0 = _warm_start(path, grid, warm_start, robot)
    seconds["setup"] = time.perf_counter() - tic

    scale = np.full((settings.intervals, len(FAMILIES)), 1.0 - settings.margin)
    reference_duration = warm_start.duration if warm_start is not None else float("nan")
    nlp = None
    for iteration in range(1, settings.max_iterations + 1):
        if nlp is None:
            tic = time.perf_counter()
            nlp = JerkNLP(data, limits, table, include, settings.ipopt_max_iter, settings.ipopt_print_level)
            seconds["setup"] += time.perf_counter() - tic
        tic = time.perf_counter()
        x, success, status = nlp.solve(x0, scale)
        seconds["solve"] += time.perf_counter() - tic
        if not success:
            raise JerkRetimingError(f"Ipopt: {status}")
        x0 = x
        profile = RestToRestProfile(grid, *nlp.profile_arrays(x))
        scaling = profile.time_scaling()
        piece = PathPiece(path, scaling, grid, start, end, tool_speed_cap, contact_forces, jerk_limited=True,
                          kind="jerk-limited")  # fmt: skip
        tic = time.perf_counter()
        check = dense_check(robot, piece, settings.samples, settings.samples_per_interval, dynamics, jerk_max)
        seconds["verify"] += time.perf_counter() - tic
        _, sd, _ = piece.path_state(check.usage.time)
        if np.min(sd) < -1e-9:
            raise JerkRetimingError("the quintic time scaling runs backwards along the path")
        peak = np.column_stack([np.max(check.peak[f], axis=1) for f in FAMILIES])
        logger.debug(
            "NLP %d (%d rows): T = %.4f s, worst usage %.6f (%s), %d Ipopt iterations",
            iteration, nlp.rows, piece.duration, peak.max(), FAMILIES[int(np.argmax(peak.max(axis=0)))],
            nlp.stats.get("iter_count", -1),
        )  # fmt: skip
        if peak.max() <= 1.0 - settings.sampling_slack:
            break
        over = peak > 1.0 - settings.sampling_slack
        # Rows left out where their quantity turned out to exceed the limit: put them back
        # (and do not tighten those intervals before they have been solved with them).
        missing = np.zeros(len(table), dtype=bool)
        for f, family in enumerate(FAMILIES):
            violated = np.argwhere(check.peak[family] > 1.0 - settings.sampling_slack)
            if len(violated) and family in (ACCELERATION, TORQUE, JERK):
                rows = table.touching(violated[:, 0], f, violated[:, 1]) & ~include
                missing |= rows
                over[np.unique(table.first[rows]), f] = False
        if missing.any():
            include = include | missing
            nlp = None
        scale = np.where(over, scale * (1.0 - settings.margin) / np.maximum(peak, 1e-12), scale)
    else:
        raise JerkRetimingError(f"limits still exceeded by {100 * (peak.max() - 1):.3f} % after {iteration} solves")
    seconds["total"] = time.perf_counter() - t_start
    best = np.argmax(peak, axis=1)
    active = tuple(FAMILIES[k] if peak[i, k] >= ACTIVE_THRESHOLD else NONE_ACTIVE for i, k in enumerate(best))
    stats = SolveStats(iteration, len(grid), reference_duration, seconds)
    report = piece_report(
        "jerk-limited", piece.duration, check.usage, active, grid, piece.grid_times, stats, jerk_checked=True
    )
    return PathPiece(
        path, scaling, grid, start, end, tool_speed_cap, contact_forces, jerk_limited=True, report=report,
        kind="jerk-limited",
    )  # fmt: skip


def _warm_start(path, grid: np.ndarray, warm: PathPiece | None, robot: fr.Robot) -> np.ndarray:
    """b and a on the NLP grid from TOPP-RA's piece (or a slow constant-speed guess)."""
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
