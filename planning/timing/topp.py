"""Time-optimal path parametrization: TOPP-RA, then a dense check that tightens it until every
limit holds everywhere, not only at TOPP-RA's grid points.

Why: toppra imposes each constraint at its grid points only. Between two grid points the
trajectory has constant path acceleration u_i and x = sdot^2 linear in s, while q'(s) and
q''(s) keep changing, so joint velocity, acceleration, torque and tool speed overshoot their
limits inside the intervals: measured (bench/bench_time_parametrization.py) up to +7.7 %
velocity and +10 % acceleration at 50 grid points on the UR5, still +0.75 % acceleration at
400; on a path from IK (a blended polyline, hundreds of spline knots) +137 % acceleration at 50.
toppra's torque constraint also has no viscous friction, which alone is +2.6 % of joint 1's
peak torque on smec6.

The fix works on the causes:
1. the grid contains the path's breakpoints (spline knots, where q'' has corners);
2. the torque constraint (``constraints.TorqueConstraint``) bounds friction exactly;
3. TOPP-RA is solved with every limit lowered by a small ``margin``, then re-sampled densely
   (evenly in time, at every breakpoint, and inside every grid interval, both ends included)
   and each limit's usage computed with ``forgepath.planning.timing.verify``;
4. where an interval overshoots a lot, it is split (the grid is too coarse where the path
   bends); where it overshoots a little, that constraint's limit is lowered on that interval by
   the overshoot (each constraint knows how: ``LimitConstraint.tighten``); solve again.
The loop ends when the dense check passes. Only intervals that overshoot are changed, so the
duration stays within about 1 % of plain TOPP-RA's on the same grid (1.0104 the worst measured,
at 50 grid points; 1.0003 at 400).
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass

import numpy as np
import toppra.algorithm as ta_algorithm

import forgepath.robots as fr
from forgepath.planning.timing.constraints import (
    IntervalEvidence,
    LimitConstraint,
    ToolSpeedCap,
    ToolTangent,
    TorqueConstraint,
    path_constraints,
    plain_toppra_constraints,
)
from forgepath.planning.timing.inverse_dynamics import (
    InverseDynamics,
    contact_force_vectors,
    end_payloads,
    payload_parameters,
)
from forgepath.planning.timing.motion_limits import with_acceleration_max
from forgepath.planning.timing.report import ACTIVE_THRESHOLD, NONE_ACTIVE, SolveStats, piece_report
from forgepath.planning.timing.trajectory import PathPiece, path_breakpoints
from forgepath.planning.timing.verify import DEFAULT_SAMPLES, LimitUsage, piece_usage

logger = logging.getLogger(__name__)


class TimeParametrizationError(RuntimeError):
    """The path cannot be time-parametrized within the limits (or the solver failed)."""


@dataclass(frozen=True)
class ToppSettings:
    """How the dense check and tightening run.

    Attributes:
        gridpoints: initial number of grid points, evenly spaced in s (the path's breakpoints
            are added).
        margin: fraction by which every limit is lowered for the solver, so that re-sampling
            at other instants than the check's still finds every limit kept.
        samples: evenly spaced samples in time of the dense check.
        samples_per_interval: extra samples inside every grid interval (ends included).
        refine_above: overshoot (fraction of the limit) above which an interval is split
            rather than tightened.
        max_gridpoints: no splitting beyond this many grid points.
        max_refinements: rounds of splitting at most (overshoots that splitting does not
            shrink, e.g. friction near standstill, are then tightened away).
        max_iterations: solves before giving up.
    """

    gridpoints: int = 200
    margin: float = 1e-4
    samples: int = DEFAULT_SAMPLES
    samples_per_interval: int = 8
    refine_above: float = 0.01
    max_gridpoints: int = 2000
    max_refinements: int = 4
    max_iterations: int = 15


def uniform_gridpoints(path, n: int) -> np.ndarray:
    """n grid points evenly spaced over the path interval."""
    lo, hi = path.path_interval
    return np.linspace(lo, hi, n)


END_REFINEMENT = 6  # grid points halving the first and the last interval towards the path's ends


def initial_gridpoints(path, n: int, max_breakpoints: int) -> np.ndarray:
    """n evenly spaced grid points plus the path's breakpoints, as toppra's own grid proposal
    has them (unless the path has more than max_breakpoints of them), plus points at h / 2,
    h / 4, ... h / 2^END_REFINEMENT from both ends (h the even spacing).

    Why the ends: a piece starts and ends at rest, and TOPP-RA's path acceleration is constant
    on each interval, so the speed cannot reach a cap before the first grid point; with an
    even spacing of 10 mm, a 0.4 m/s tool speed cap was reached after 50 ms instead of 12 ms.
    """
    grid = uniform_gridpoints(path, n)
    if n >= 2:
        lo, hi = path.path_interval
        h = (hi - lo) / (n - 1)
        offsets = h * 0.5 ** np.arange(1, END_REFINEMENT + 1)
        grid = np.unique(np.concatenate([grid, lo + offsets, hi - offsets]))
    breakpoints = path_breakpoints(path)
    if 0 < len(breakpoints) <= max_breakpoints:
        inside = np.union1d(grid[1:-1], breakpoints)
        # no two points closer than 1e-9 of the length (a breakpoint on a grid point)
        tolerance = 1e-9 * (grid[-1] - grid[0])
        inside = inside[(inside - grid[0] > tolerance) & (grid[-1] - inside > tolerance)]
        inside = inside[np.concatenate([[True], np.diff(inside) > tolerance])]
        grid = np.concatenate([grid[:1], inside, grid[-1:]])
    return grid


def solve_toppra(
    path,
    constraints: list,
    gridpoints: np.ndarray,
    sd_start: float = 0.0,
    sd_end: float = 0.0,
) -> np.ndarray:
    """Plain TOPP-RA: path speeds sdot at `gridpoints` (s per second).

    Raises TimeParametrizationError if toppra finds no parametrization.
    """
    grid = np.asarray(gridpoints, dtype=float)
    instance = ta_algorithm.TOPPRA(constraints, path, gridpoints=grid, solver_wrapper="seidel")
    _, sd, _ = instance.compute_parameterization(sd_start, sd_end)
    code = instance.problem_data.return_code
    if sd is None or code != ta_algorithm.ParameterizationReturnCode.Ok:
        raise TimeParametrizationError(f"TOPP-RA failed: {code}")
    return np.asarray(sd, dtype=float)


def toppra_piece(
    path,
    constraints: list,
    gridpoints: np.ndarray,
    sd_start: float = 0.0,
    sd_end: float = 0.0,
    **piece_fields,
) -> PathPiece:
    """Plain TOPP-RA as a PathPiece (constant path acceleration per interval), unchecked."""
    sd = solve_toppra(path, constraints, gridpoints, sd_start, sd_end)
    return PathPiece.from_gridpoint_speeds(path, gridpoints, sd, kind="topp-ra", **piece_fields)


@dataclass(frozen=True)
class DenseCheck:
    """Dense usage of one solution, and its largest usage per grid interval and family."""

    usage: LimitUsage
    peak: dict[str, np.ndarray]  # family -> (N, k)
    ends: dict[str, np.ndarray]  # family -> (N, k), at the two ends of each interval

    def worst_per_interval(self) -> np.ndarray:
        return np.max(np.column_stack([np.max(p, axis=1) for p in self.peak.values()]), axis=1)


def dense_check(
    robot: fr.Robot,
    piece: PathPiece,
    samples: int,
    samples_per_interval: int,
    dynamics: InverseDynamics,
    jerk_max: np.ndarray | None = None,
) -> DenseCheck:
    """Sample `piece` evenly in time (`samples`), at the ends of every grid interval, at the
    path's breakpoints, and inside every grid interval that fewer than `samples_per_interval`
    of the even samples fall into; attribute samples to intervals by time.

    Inside, an interval gets `samples_per_interval` - 2 evenly spaced samples, which with its
    ends are length / (samples_per_interval - 1) apart. One that holds `samples_per_interval`
    even samples already has them at most that far apart (the even spacing times
    samples_per_interval - 1 fits into it), so leaving its interior samples out never makes
    the check coarser; on long, slow intervals it saves most of them.
    """
    breaks = piece.grid_times
    n = len(breaks) - 1
    # Evenly in time, and where the path's own pieces meet (the joint acceleration can have a
    # corner there, with its peak between any two even samples).
    knots = piece.time_at(path_breakpoints(piece.path))
    even = np.concatenate([np.linspace(0.0, piece.duration, samples), knots])
    even_index = np.clip(np.searchsorted(breaks, even, side="right") - 1, 0, n - 1)
    # Both ends of each interval: the left end of the next interval has another path
    # acceleration, so the right end is sampled just before it.
    lengths = np.diff(breaks)
    ends = np.column_stack([breaks[:-1], breaks[:-1] + lengths * (1.0 - 1e-9)]).ravel()
    inside_fractions = np.linspace(0.0, 1.0, samples_per_interval)[1:-1]
    sparse = np.flatnonzero(np.bincount(even_index, minlength=n) < samples_per_interval)
    inside = (breaks[sparse, None] + lengths[sparse, None] * inside_fractions[None, :]).ravel()
    t = np.concatenate([ends, inside, even])
    index = np.concatenate([np.repeat(np.arange(n), 2), np.repeat(sparse, len(inside_fractions)), even_index])
    usage = piece_usage(robot, piece, t, jerk_max, dynamics)
    order = np.argsort(index, kind="stable")
    starts = np.searchsorted(index[order], np.arange(n))  # every interval has its two ends
    peak, end_peaks = {}, {}
    for family in ("velocity", "acceleration", "torque", "jerk", "tool_linear_speed", "tool_angular_speed"):
        values = usage.of(family)
        peak[family] = np.maximum.reduceat(values[order], starts, axis=0)
        end_peaks[family] = values[: 2 * n].reshape(n, 2, -1).max(axis=1)
    return DenseCheck(usage, peak, end_peaks)


def active_per_interval(check: DenseCheck, families: dict[str, tuple[str, ...]]) -> tuple[str, ...]:
    """Name of the constraint that uses the most of its limit on each interval, if it uses at
    least ACTIVE_THRESHOLD of it, else 'none'."""
    names = list(families)
    use = np.column_stack([np.max(np.column_stack([check.peak[f] for f in families[name]]), axis=1) for name in names])
    best = np.argmax(use, axis=1)
    return tuple(names[b] if use[i, b] >= ACTIVE_THRESHOLD else NONE_ACTIVE for i, b in enumerate(best))


def _evidence(constraint: LimitConstraint, check: DenseCheck, x: np.ndarray) -> IntervalEvidence:
    peak = np.column_stack([check.peak[f] for f in constraint.evidence_families])
    ends = np.column_stack([check.ends[f] for f in constraint.evidence_families])
    return IntervalEvidence(peak=peak, ends=ends, x=x)


def _refine(gridpoints: np.ndarray, split: np.ndarray, tightenings: list[np.ndarray], constraints, margin: float):
    """Insert the midpoint of every interval in `split`; split intervals restart untightened."""
    new_points = 0.5 * (gridpoints[split] + gridpoints[split + 1])
    position = np.searchsorted(gridpoints, new_points)
    grid = np.insert(gridpoints, position, new_points)
    refined = []
    for constraint, tightening in zip(constraints, tightenings):
        fresh = constraint.initial_tightening(len(grid), margin)
        if tightening.ndim == 2:  # per interval (row constraints): keep unsplit intervals' values
            old_stage = np.searchsorted(gridpoints, grid, side="right") - 1
            old_stage = np.clip(old_stage, 0, len(gridpoints) - 1)
            keep = ~np.isin(old_stage, split)
            fresh[keep] = tightening[old_stage[keep]]
        else:  # [factor, caps per grid point] (speed constraints): keep caps at old points
            old = np.isin(grid, gridpoints)
            fresh[1:][old] = tightening[1:]
            fresh[0] = tightening[0]
        refined.append(fresh)
    return grid, refined


def check_joint_range(path, robot: fr.Robot, samples: int = 2001) -> None:
    """Raise TimeParametrizationError if the joint path leaves the robot's joint range: no
    time scaling can fix that, so the path has to be planned again."""
    lo, hi = path.path_interval
    s = np.linspace(lo, hi, samples)
    q = path(s)
    outside = (q < robot.limits.position_min) | (q > robot.limits.position_max)
    if outside.any():
        k, j = np.argwhere(outside)[0]
        raise TimeParametrizationError(
            f"the path leaves the joint range: joint {j + 1} at {q[k, j]:.4f} rad for s = {s[k]:.4f} "
            f"(range {robot.limits.position_min[j]:.4f} .. {robot.limits.position_max[j]:.4f} rad)"
        )


def check_holdable(robot: fr.Robot, q: np.ndarray, payloads, contact_forces, dynamics: InverseDynamics,
                   s: np.ndarray | None = None) -> None:  # fmt: skip
    """Raise TimeParametrizationError if at some joint position of `q` (m, n; at path positions
    `s`, if given) the joint torque at rest (gravity with each payload, each contact force held,
    N, world axes) is beyond the torque limit: no time scaling can fix that (TOPP-RA only says
    the instance is not controllable)."""
    q = np.atleast_2d(q)
    zero = np.zeros_like(q)
    for payload in payloads:
        gravity = dynamics.rnea(q, zero, zero, payload)
        for force in contact_forces or (None,):
            held = gravity if force is None else gravity + dynamics.contact_torque(q, force)
            usage = np.abs(held) / robot.limits.torque_max
            if usage.max() > 1.0:
                k, j = np.unravel_index(np.argmax(usage), usage.shape)
                pressing = "" if force is None else f" and holding {np.linalg.norm(force):.0f} N of contact force"
                where = "" if s is None else f" at s = {s[k]:.4f}"
                raise TimeParametrizationError(
                    f"at rest{where}, carrying the payload{pressing} takes {abs(held[k, j]):.0f} N m on joint "
                    f"{j + 1}, beyond its {robot.limits.torque_max[j]:.0f} N m"
                )


def parametrize_path(
    path,
    robot: fr.Robot,
    payload_start: fr.Payload | np.ndarray | None = None,
    payload_end: fr.Payload | np.ndarray | None = None,
    tool_speed_cap: ToolSpeedCap | None = None,
    tool_tangent: ToolTangent | None = None,
    sd_start: float = 0.0,
    sd_end: float = 0.0,
    gridpoints: int | np.ndarray | None = None,
    acceleration_max: np.ndarray | None = None,
    settings: ToppSettings = ToppSettings(),
    contact_forces: tuple[np.ndarray, ...] = (),
) -> PathPiece:
    """Time-optimal PathPiece along `path` that keeps every limit at every instant.

    Args:
        path: toppra-style joint path q(s) (``path(s, order)``, ``path_interval``, ``dof``);
            forgepath's ``JointPath.as_toppra_path()``.
        robot: limits (Table 1), dynamics and tool frame.
        payload_start, payload_end: payload carried at the start and end of the piece (Payload
            or 10 dynamic parameters); end defaults to start.
        tool_speed_cap: the segment's tool speed caps (m/s, rad/s); None for none.
        tool_tangent: |dp/ds| and |omega_s| along the path; default: from the robot's
            Jacobian along the joint path.
        sd_start, sd_end: path speed at the ends (s per second).
        gridpoints: initial grid: a count (evenly spaced, plus the path's breakpoints) or
            increasing s values; default settings.gridpoints.
        acceleration_max: joint acceleration limits (rad/s^2) instead of the robot's.
        contact_forces: pressing on a surface, the force it pushes the tool back with (N, world
            axes, at the TCP; each (3,)) at the extremes of the force profile: the torque
            constraint holds it (``path_constraints``).

    Returns:
        The piece; ``piece.report`` says which constraint is active on which grid interval,
        the peak usage of each limit, and ``report.stats`` the reference duration of plain
        TOPP-RA on the initial grid and the time spent per stage.

    Raises:
        TimeParametrizationError: the path leaves the joint range, cannot be held even at rest
            (``check_holdable``), has no parametrization, or the check still fails after
            settings.max_iterations solves.
    """
    t_start = time.perf_counter()
    seconds = {"constraints": 0.0, "reference": 0.0, "solve": 0.0, "verify": 0.0}
    check_joint_range(path, robot)
    dynamics = InverseDynamics(robot)
    start = payload_parameters(payload_start)
    end = start if payload_end is None else payload_parameters(payload_end)
    if tool_speed_cap is not None and tool_speed_cap.is_capped and tool_tangent is None:
        tool_tangent = ToolTangent.from_kinematics(robot, path, tool_speed_cap.tcp)
    contact_forces = contact_force_vectors(contact_forces)
    s = np.linspace(*path.path_interval, 501)
    check_holdable(robot, path(s), end_payloads(start, end), contact_forces, dynamics, s)
    constraints = path_constraints(robot, start, end, tool_speed_cap, tool_tangent, acceleration_max, dynamics,
                                   contact_forces)  # fmt: skip
    if acceleration_max is not None:
        # Planning with other acceleration limits than the robot's means checking those.
        robot = with_acceleration_max(robot, acceleration_max)
    report_families = {c.family: c.evidence_families for c in constraints}
    if gridpoints is None:
        gridpoints = settings.gridpoints
    if np.isscalar(gridpoints):
        grid = initial_gridpoints(path, int(gridpoints), settings.max_gridpoints // 2)
    else:
        grid = np.asarray(gridpoints, dtype=float)
    piece_fields = dict(payload_start=start, payload_end=end, tool_speed_cap=tool_speed_cap,
                        contact_forces=contact_forces)  # fmt: skip

    tic = time.perf_counter()
    plain = plain_toppra_constraints(robot, start, tool_speed_cap, tool_tangent, acceleration_max, dynamics)
    reference = toppra_piece(path, plain, grid, sd_start, sd_end, **piece_fields)
    seconds["reference"] = time.perf_counter() - tic
    x_reference = reference.time_scaling(reference.grid_times, 1) ** 2  # friction bounds exact here
    tightenings = [c.initial_tightening(len(grid), settings.margin) for c in constraints]
    refinements = 0
    for iteration in range(1, settings.max_iterations + 1):
        tic = time.perf_counter()
        tightened = [_prepared(c, w, x_reference) for c, w in zip(constraints, tightenings)]
        sd = solve_toppra(path, tightened, grid, sd_start, sd_end)
        piece = PathPiece.from_gridpoint_speeds(path, grid, sd, kind="path", **piece_fields)
        seconds["solve"] += time.perf_counter() - tic
        tic = time.perf_counter()
        check = dense_check(robot, piece, settings.samples, settings.samples_per_interval, dynamics)
        seconds["verify"] += time.perf_counter() - tic
        worst = check.worst_per_interval()
        logger.debug(
            "solve %d: %d grid points, worst usage %.6f, T = %.4f s", iteration, len(grid), worst.max(), piece.duration
        )
        if worst.max() <= 1.0 - settings.margin / 2:
            break
        x = sd**2
        split = np.flatnonzero(worst > 1.0 + settings.refine_above)
        room = settings.max_gridpoints - len(grid)
        if len(split) and room > 0 and refinements < settings.max_refinements:
            # Large overshoots come from the grid being too coarse where the path bends:
            # more grid points there fix the cause (and cost no time, unlike tightening).
            refinements += 1
            split = np.sort(split[np.argsort(-worst[split])][:room])
            old_grid = grid
            grid, tightenings = _refine(grid, split, tightenings, constraints, settings.margin)
            x_reference = np.interp(grid, old_grid, x)
            continue
        tic = time.perf_counter()
        tightenings = [c.tighten(w, _evidence(c, check, x), settings.margin) for c, w in zip(constraints, tightenings)]
        x_reference = x
        seconds["constraints"] += time.perf_counter() - tic
    else:
        raise TimeParametrizationError(
            f"limits still exceeded by {100 * (worst.max() - 1):.3f} % after {settings.max_iterations} solves"
        )
    seconds["total"] = time.perf_counter() - t_start
    active = active_per_interval(check, report_families)
    stats = SolveStats(iteration, len(grid), reference.duration, seconds)
    report = piece_report("path", piece.duration, check.usage, active, grid, piece.grid_times, stats)
    return PathPiece.from_gridpoint_speeds(path, grid, sd, kind="path", report=report, **piece_fields)


def _prepared(constraint: LimitConstraint, tightening: np.ndarray, x_reference: np.ndarray) -> LimitConstraint:
    out = constraint.with_tightening(tightening)
    if isinstance(out, TorqueConstraint):
        out = out.with_reference(x_reference)
    return out
