"""Collision-free joint-space moves: a sampling-based planner (OMPL) around the obstacles,
then the same TOPP-RA and jerk-limited timing as the planner's paths.

When the straight joint path of a ``move`` collides, `plan_collision_free_move` searches the
joint space (bounds: the robot's joint range) with OMPL's RRTConnect (or BIT*/AIT*, which
keep improving the path until the time limit), shortens the result (``PathSimplifier``:
vertex reduction, shortcuts, collapsing), and lays a joint path through the waypoints that is
checked again, densely, with the same validity function. `time_collision_free_path` then
times it like ``forgepath.plan`` times a Cartesian segment's joint path: ``parametrize_path``
(TOPP-RA, every Table 1 limit checked densely), then ``jerk_limited_piece``.

The validity function is the collision checker's (planning/collision/, coal through
Pinocchio), or any callable of the same protocol: ``is_valid(q) -> bool`` is True when the
robot at q keeps at least ``clearance_margin`` (m) from every obstacle (and itself), and
``clearance(q) -> float`` the distance (m); only is_valid is needed here.

Why straight segments are safe (the motion-validity resolution). OMPL checks a motion by
states at most ``si.getStateValidityCheckingResolution() * space.getMaximumExtent()`` apart
(Euclidean joint distance). Between two joint configurations dq apart, a point of the robot
moves at most sum_j r_j |dq_j| <= |r|_2 |dq|_2 (Cauchy-Schwarz), with r_j the largest distance
of any point moved by joint j from that joint's axis (`link_reach`: the kinematic chain after
the joint plus the geometry's radius, configuration-independent). Every state of a straight
segment lies within half a checking step of a checked state, so with a step of
delta = clearance_margin / |r|_2 every point of the robot stays within margin / 2 of where it
was at a checked state, where it had at least the margin: the whole segment keeps at least
margin / 2 of clearance. For smec6 (|r|_2 = 3.9 m) and a 10 mm margin, delta = 2.6 mrad.
The joint path laid through the waypoints (a C2 spline, which leaves the straight segments
near the waypoints) is sampled at the same joint step and checked; where it collides or
leaves the joint range, the spline gets more points along the segments (it then stays closer
to them), and last the segments are kept straight, stopping at each waypoint.

Deterministic for a given seed: OMPL's random number generator is seeded with it before every
call, the planner stops at its first solution (RRTConnect), and the simplifier's random
shortcuts draw from the same generator. OMPL's log is silenced during the call, and every
OMPL object lives only inside it (nanobind reports objects still alive at interpreter exit
as leaks).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Literal

import numpy as np

import forgepath.robots as fr
from forgepath.planning.ik.joint_path import JointPath
from forgepath.planning.timing.constraints import ToolSpeedCap
from forgepath.planning.timing.jerk import JerkRetimingError, jerk_limited_piece
from forgepath.planning.timing.ruckig_moves import MotionError
from forgepath.planning.timing.topp import TimeParametrizationError, parametrize_path
from forgepath.planning.timing.trajectory import PathPiece

__all__ = [
    "CollisionFreeMoveError",
    "CollisionFreePath",
    "checking_resolution",
    "collision_free_move",
    "link_reach",
    "plan_collision_free_move",
    "time_collision_free_path",
]

DEFAULT_GEOMETRY_RADIUS = 0.25  # m: how far link geometry reaches beyond the joint frames
DENSIFY_STEPS = (None, 0.2, 0.05)  # rad: spline points along the segments (None: waypoints only)


class CollisionFreeMoveError(MotionError):
    """No collision-free joint path was found (start or goal invalid, or none in the time
    limit); `reason` says which."""

    def __init__(self, message: str, reason: str):
        super().__init__(message)
        self.reason = reason


@dataclass(frozen=True)
class CollisionFreePath:
    """A collision-free joint path from q_start to q_goal.

    Attributes:
        waypoints: (K, n) joint positions after simplification, start and goal included, rad.
        raw_waypoints: the planner's solution before simplification.
        joint_path: q(s) through the waypoints (s: joint-space arc length, rad), checked
            valid at `resolution`; its `corners` are the waypoints where the motion stops
            (none unless the smooth spline could not be made valid).
        resolution: largest Euclidean joint step between checked states, rad.
        direct: the straight segment was valid: no sampling-based planning was needed.
        seconds: time spent per stage (planner, simplify, check).
    """

    waypoints: np.ndarray
    raw_waypoints: np.ndarray
    joint_path: JointPath
    resolution: float
    direct: bool
    seconds: dict[str, float] = field(default_factory=dict)


def link_reach(robot: fr.Robot, geometry_radius: float = DEFAULT_GEOMETRY_RADIUS) -> np.ndarray:
    """r_j (m): a bound on the distance from joint j's axis of any point that joint j moves.

    The distance from joint j's origin (on its axis) to the tool frame along the chain (the
    sum of the joint placements' offsets after j and of the tool frame's, which bounds it in
    every configuration), plus `geometry_radius` for link and tool geometry beyond the joint
    frames (smec6's links are at most 0.23 m from their frame origins; hold more for a long
    payload).
    """
    model = robot.model
    tool = model.frames[robot.tool_frame_id]
    steps = [float(np.linalg.norm(model.jointPlacements[k].translation)) for k in range(1, model.njoints)]
    tail = float(np.linalg.norm(tool.placement.translation))
    return np.array([sum(steps[j + 1 :]) + tail + geometry_radius for j in range(model.nq)])


def checking_resolution(reach: np.ndarray, clearance_margin: float) -> float:
    """Joint step (rad, Euclidean) between checked states that keeps margin / 2 of clearance
    along straight segments (module docstring): clearance_margin / |reach|_2."""
    return float(clearance_margin / np.linalg.norm(reach))


def _segment_is_valid(a: np.ndarray, b: np.ndarray, is_valid, step: float) -> bool:
    count = max(1, int(np.ceil(np.linalg.norm(b - a) / step)))
    return all(is_valid(a + (b - a) * k / count) for k in range(1, count + 1))


def _ompl_plan(q_start, q_goal, lower, upper, is_valid, step, seed, time_limit, planner, simplify):
    """OMPL planning and simplification; returns (raw, simplified) waypoints and seconds.

    Every OMPL object is created and dropped here (see the module docstring)."""
    from ompl import base as ob
    from ompl import geometric as og
    from ompl import util as ou

    n = q_start.size
    level = ou.getLogLevel()
    ou.setLogLevel(ou.LOG_NONE)
    try:
        ou.RNG.setSeed(int(seed) + 1)  # OMPL ignores a seed of 0
        space = ob.RealVectorStateSpace(n)
        bounds = ob.RealVectorBounds(n)
        for j in range(n):
            bounds.setLow(j, float(lower[j]))
            bounds.setHigh(j, float(upper[j]))
        space.setBounds(bounds)
        si = ob.SpaceInformation(space)
        si.setStateValidityChecker(lambda state: bool(is_valid(np.array([state[j] for j in range(n)]))))
        si.setStateValidityCheckingResolution(step / space.getMaximumExtent())
        si.setup()
        problem = ob.ProblemDefinition(si)
        start, goal = space.allocState(), space.allocState()
        for j in range(n):
            start[j], goal[j] = float(q_start[j]), float(q_goal[j])
        problem.setStartAndGoalStates(start, goal)
        if planner == "rrtconnect":
            algorithm = og.RRTConnect(si)
        elif planner == "bitstar":
            algorithm = og.BITstar(si)
        elif planner == "aitstar":
            algorithm = og.AITstar(si)
        else:
            raise ValueError(f"planner must be 'rrtconnect', 'bitstar' or 'aitstar', got {planner!r}")
        algorithm.setProblemDefinition(problem)
        algorithm.setup()
        tic = time.perf_counter()
        algorithm.solve(float(time_limit))
        seconds = {"planner": time.perf_counter() - tic}
        if not problem.hasExactSolution():
            return None, None, seconds

        def states(path) -> np.ndarray:
            return np.array([[path.getState(k)[j] for j in range(n)] for k in range(path.getStateCount())])

        path = problem.getSolutionPath()
        raw = states(path)
        tic = time.perf_counter()
        if simplify:
            og.PathSimplifier(si).simplifyMax(path)
        simplified = states(path)
        seconds["simplify"] = time.perf_counter() - tic
        return raw, simplified, seconds
    finally:
        ou.setLogLevel(level)


def _spline_through(waypoints: np.ndarray, densify: float | None) -> JointPath:
    """A C2 joint path through the waypoints (and points along the segments `densify` apart),
    parametrized by joint-space arc length, tangent to the first and last segment."""
    points = [waypoints[0]]
    for a, b in zip(waypoints[:-1], waypoints[1:]):
        count = 1 if densify is None else max(1, int(np.ceil(np.linalg.norm(b - a) / densify)))
        points += [a + (b - a) * k / count for k in range(1, count + 1)]
    q = np.array(points)
    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(q, axis=0), axis=1))])
    first = (waypoints[1] - waypoints[0]) / np.linalg.norm(waypoints[1] - waypoints[0])
    last = (waypoints[-1] - waypoints[-2]) / np.linalg.norm(waypoints[-1] - waypoints[-2])
    return JointPath(s, q, [(first, last)], np.array([0.0]))


def _straight_segments(waypoints: np.ndarray) -> JointPath:
    """The waypoints joined by straight segments, stopping at each (corners)."""
    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(waypoints, axis=0), axis=1))])
    directions = np.diff(waypoints, axis=0) / np.diff(s)[:, None]
    return JointPath(s, waypoints, [(d, d) for d in directions], s[:-1].copy(), s[1:-1].copy())


def _path_is_valid(joint_path: JointPath, is_valid, step: float, lower, upper) -> bool:
    """Joint range and is_valid at samples at most `step` apart in joint space."""
    probe = np.linspace(joint_path.s_grid[0], joint_path.s_grid[-1], 20 * joint_path.s_grid.size + 1)
    speed = max(1.0, float(np.max(np.linalg.norm(joint_path.dq(probe), axis=1))))
    count = max(2, int(np.ceil(joint_path.length * 1.05 * speed / step)) + 1)
    s = np.unique(np.concatenate([np.linspace(joint_path.s_grid[0], joint_path.s_grid[-1], count), joint_path.s_grid]))
    q = joint_path.q(s)
    if np.any(q < lower - 1e-12) or np.any(q > upper + 1e-12):
        return False
    return all(is_valid(x) for x in q)


def plan_collision_free_move(
    robot: fr.Robot,
    q_start: np.ndarray,
    q_goal: np.ndarray,
    is_valid: Callable[[np.ndarray], bool],
    *,
    clearance_margin: float = 0.01,
    reach: np.ndarray | None = None,
    lower: np.ndarray | None = None,
    upper: np.ndarray | None = None,
    seed: int = 0,
    time_limit: float = 10.0,
    planner: Literal["rrtconnect", "bitstar", "aitstar"] = "rrtconnect",
    simplify: bool = True,
) -> CollisionFreePath:
    """A joint path from q_start to q_goal on which `is_valid` holds (module docstring).

    Args:
        robot: joint range (the search bounds) and kinematics (for `link_reach`).
        q_start, q_goal: joint positions, rad.
        is_valid: True where the robot keeps `clearance_margin` from the obstacles.
        clearance_margin: the margin is_valid keeps, m; with `reach` it sets the checking
            resolution (every straight segment keeps half of it).
        reach: r_j per joint, m (default `link_reach(robot)`).
        lower, upper: search bounds, rad (default the joint range; they must lie inside it).
        seed: OMPL's random seed (same seed, same path).
        time_limit: planner time, s; RRTConnect stops at its first solution, BIT*/AIT*
            improve theirs until the limit.
        planner: "rrtconnect" (fast), "bitstar" or "aitstar" (asymptotically optimal).
        simplify: shorten the planner's path (PathSimplifier.simplifyMax).

    Raises:
        CollisionFreeMoveError: start or goal invalid or outside the bounds, or no path in
            the time limit.
    """
    q_start = np.asarray(q_start, dtype=float)
    q_goal = np.asarray(q_goal, dtype=float)
    lower = np.asarray(robot.limits.position_min if lower is None else lower, dtype=float)
    upper = np.asarray(robot.limits.position_max if upper is None else upper, dtype=float)
    step = checking_resolution(link_reach(robot) if reach is None else np.asarray(reach, dtype=float),
                               clearance_margin)  # fmt: skip
    for name, q in (("start", q_start), ("goal", q_goal)):
        if q.shape != lower.shape:
            raise ValueError(f"q_{name} must have {lower.size} entries, got shape {q.shape}")
        if np.any(q < lower - 1e-9) or np.any(q > upper + 1e-9):
            raise CollisionFreeMoveError(f"the {name} of the move is outside the joint range", f"{name} out of range")
        if not is_valid(q):
            raise CollisionFreeMoveError(f"the {name} of the move is in collision (or closer than "
                                         f"{clearance_margin * 1e3:g} mm to an obstacle)", f"{name} invalid")  # fmt: skip
    if np.allclose(q_start, q_goal, atol=1e-12, rtol=0):
        raise ValueError("q_start and q_goal are the same: nothing to plan")
    seconds: dict[str, float] = {}
    tic = time.perf_counter()
    direct = _segment_is_valid(q_start, q_goal, is_valid, step)
    seconds["direct_check"] = time.perf_counter() - tic
    if direct:
        raw = simplified = np.array([q_start, q_goal])
    else:
        raw, simplified, ompl_seconds = _ompl_plan(np.clip(q_start, lower, upper), np.clip(q_goal, lower, upper),
                                                   lower, upper, is_valid, step, seed, time_limit, planner,
                                                   simplify)  # fmt: skip
        seconds.update(ompl_seconds)
        if raw is None:
            raise CollisionFreeMoveError(
                f"no collision-free joint path found in {time_limit:g} s ({planner}, seed {seed}): the goal may "
                "be enclosed by obstacles, or the time limit too short", "no path in the time limit",
            )  # fmt: skip
        simplified[0], simplified[-1] = q_start, q_goal
    tic = time.perf_counter()
    joint_path = None
    if len(simplified) == 2:
        joint_path = _straight_segments(simplified)
    else:
        for densify in DENSIFY_STEPS:
            candidate = _spline_through(simplified, densify)
            if _path_is_valid(candidate, is_valid, step, lower, upper):
                joint_path = candidate
                break
        if joint_path is None:
            joint_path = _straight_segments(simplified)  # the planner checked these segments
            if not _path_is_valid(joint_path, is_valid, step, lower, upper):
                raise CollisionFreeMoveError("the simplified path fails the dense re-check", "re-check failed")
    seconds["check"] = time.perf_counter() - tic
    return CollisionFreePath(simplified, raw, joint_path, step, direct, seconds)


def time_collision_free_path(
    robot: fr.Robot,
    path: CollisionFreePath,
    payload_start: fr.Payload | np.ndarray | None = None,
    payload_end: fr.Payload | np.ndarray | None = None,
    *,
    jerk_limited: bool = True,
    tool_speed_cap: ToolSpeedCap | None = None,
) -> list[PathPiece]:
    """Rest-to-rest timing of the joint path, one piece per run between stops, as
    ``forgepath.plan`` times a path segment: TOPP-RA (``parametrize_path``, every Table 1
    limit kept at dense samples, and the tool speed caps) and, with `jerk_limited`,
    ``jerk_limited_piece`` warm-started from it. The payload changes linearly along s from
    start to end.

    Raises:
        TimeParametrizationError: no timing within the limits.
    """
    from forgepath.planning.timing.inverse_dynamics import payload_parameters

    start = payload_parameters(payload_start)
    end = start if payload_end is None else payload_parameters(payload_end)
    total = path.joint_path.length
    pieces = []
    for run in path.joint_path.runs():
        f0, f1 = (
            (run.s_grid[0] - path.joint_path.s_grid[0]) / total,
            (run.s_grid[-1] - path.joint_path.s_grid[0]) / total,
        )
        p0, p1 = start + f0 * (end - start), start + f1 * (end - start)
        toppra_path = run.as_toppra_path()
        piece = parametrize_path(toppra_path, robot, p0, p1, tool_speed_cap=tool_speed_cap)
        if jerk_limited:
            try:
                piece = jerk_limited_piece(toppra_path, robot, payload_start=p0, payload_end=p1,
                                           tool_speed_cap=tool_speed_cap, warm_start=piece)  # fmt: skip
            except JerkRetimingError as exc:
                raise TimeParametrizationError(f"jerk-limited re-timing failed: {exc}") from None
        pieces.append(piece)
    return pieces


def collision_free_move(
    robot: fr.Robot,
    q_start: np.ndarray,
    q_goal: np.ndarray,
    is_valid: Callable[[np.ndarray], bool],
    payload_start: fr.Payload | np.ndarray | None = None,
    payload_end: fr.Payload | np.ndarray | None = None,
    *,
    jerk_limited: bool = True,
    tool_speed_cap: ToolSpeedCap | None = None,
    **planning,
) -> tuple[CollisionFreePath, list[PathPiece]]:
    """`plan_collision_free_move` (keyword arguments `planning`) then `time_collision_free_path`:
    the pieces of a collision-free move, at rest at both ends, for a ``Trajectory``."""
    path = plan_collision_free_move(robot, q_start, q_goal, is_valid, **planning)
    pieces = time_collision_free_path(robot, path, payload_start, payload_end, jerk_limited=jerk_limited,
                                      tool_speed_cap=tool_speed_cap)  # fmt: skip
    return path, pieces
