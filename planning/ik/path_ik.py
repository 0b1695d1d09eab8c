"""Inverse kinematics: Cartesian paths to joint paths, and single Cartesian goals to joint positions.

Method (per-sample damped Gauss-Newton, warm-started along the path, see `damped_ik`):
the path is sampled at most `max_step_length` (20 mm) and `max_step_angle` (3 deg) apart;
each sample starts from the previous solution extrapolated along the path, which keeps the
arm on the configuration of `q_start` (branches are separated by singularities, and a
solution that changes branch is reported, not followed). Steps that would move a joint by
more than `max_joint_step` are halved, and no joint may move faster than `max_joint_rate`
(rad per m of s): near a singularity the wrist then turns at that rate and the tool lags
behind the path instead of the joints spinning. The joint samples are interpolated by a C2
spline (`JointPath`) whose forward kinematics is checked midway between samples; where it
leaves half the tolerance, samples are inserted, up to `max_refinements` rounds.

Where the robot cannot follow within the tolerances (0.1 mm, 0.1 deg by default), `IKError`
says at which s, in which segment, and why: out of reach, joint limit, singularity, or a
configuration flip. With `on_deviation="report"` the joint path is returned instead, with the
stretches listed in `JointPath.deviations`.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, replace
from typing import Literal

import numpy as np
import pinocchio as pin
from scipy.spatial.transform import Rotation

from forgepath.planning.ik.configuration import ArmConfiguration, name_singularity
from forgepath.planning.ik.damped_ik import SampleSolution, damping_squared, solve_sample
from forgepath.planning.ik.joint_path import JointPath
from forgepath.planning.ik.settings import IKSettings
from forgepath.planning.ik.tool_kinematics import ToolKinematics
from forgepath.planning.paths.cartesian_path import CartesianPath
from forgepath.planning.paths.deviation import Deviation
from forgepath.planning.paths.line import Line
from forgepath.planning.paths.moves import Move
from forgepath.planning.paths.orientation import RotationSweep

__all__ = ["IKError", "IKSettings", "solve_path_ik", "solve_pose_ik"]

# Extra samples on both sides of every join of two moves, m (spacing growing away from it).
JOIN_OFFSETS = np.array([-8e-3, -4e-3, -2e-3, 2e-3, 4e-3, 8e-3])
MIN_SAMPLE_GAP = 1e-6  # m: samples closer than this to a knot or to each other are dropped


class IKError(ValueError):
    """The robot cannot follow a path (or reach a pose) within tolerance.

    The message names the path parameter s, the segment and the reason; `deviation` holds
    them as values (None for single poses).
    """

    def __init__(self, message: str, deviation: Deviation | None = None):
        super().__init__(message)
        self.deviation = deviation

    @property
    def s(self) -> float | None:
        return None if self.deviation is None else self.deviation.s_start

    @property
    def segment_index(self) -> int | None:
        return None if self.deviation is None else self.deviation.segment_index


@dataclass(frozen=True)
class _Trouble:
    """Why one sample is not acceptable: a short `kind` (to group samples) and the details."""

    kind: str
    detail: str


def joint_bounds(robot) -> tuple[np.ndarray, np.ndarray]:
    """Joint range (rad) of a robot; unbounded joints get +-inf."""
    return np.asarray(robot.limits.position_min, dtype=float), np.asarray(robot.limits.position_max, dtype=float)


def diagnose(robot, solution: SampleSolution, lower: np.ndarray, upper: np.ndarray, settings: IKSettings,
             rate_limited: bool = False) -> _Trouble:  # fmt: skip
    """Why `solution` misses its target: joint limit, out of reach, singularity, or no convergence.

    `rate_limited` says that the joint-rate bound of the path tracker was active.
    """
    at_lower = np.flatnonzero(solution.q <= lower + 1e-9)
    at_upper = np.flatnonzero(solution.q >= upper - 1e-9)
    if at_lower.size or at_upper.size:
        names = robot.joint_names
        stops = [f"{names[j]} at its lower limit {np.degrees(lower[j]):.1f} deg" for j in at_lower]
        stops += [f"{names[j]} at its upper limit {np.degrees(upper[j]):.1f} deg" for j in at_upper]
        return _Trouble("joint limit", "joint limit: " + ", ".join(stops))
    if solution.min_singular_value < settings.damping_threshold and solution.jacobian.shape == (6, 6):
        weights = settings.error_weights
        singularity = name_singularity(solution.jacobian, solution.jacobian * weights[:, None])
        if singularity.startswith("elbow"):
            return _Trouble("out of reach", f"out of reach: at or beyond the edge of the workspace ({singularity})")
        return _Trouble(singularity.split(" (")[0], f"{singularity}: {_LAG}")
    if solution.min_singular_value < settings.damping_threshold:
        return _Trouble("singularity", f"singularity: {_LAG}")
    if rate_limited:
        too_fast = f"the joints would have to move faster than {settings.max_joint_rate:g} rad/m"
        return _Trouble("joint rate", f"{too_fast}: {_LAG}")
    return _Trouble("no convergence", "out of reach or no convergence: Gauss-Newton stalled away from the target")


_LAG = "the joint motion is damped and bounded, the tool lags behind the path"


def _configuration(jacobian: np.ndarray) -> ArmConfiguration | None:
    if jacobian.shape != (6, 6):
        return None  # branches are labelled for 6-axis arms only
    return ArmConfiguration.from_jacobian(jacobian)


def _flip_detail(changed: list[str]) -> str:
    words = {
        "wrist": "the wrist flips (q5 passes 0: the wrist axes' triple product changes sign)",
        "arm": "the arm changes branch (the elbow or shoulder passes its singularity)",
    }
    return "configuration flip: " + " and ".join(words[c] for c in changed)


class _Tracker:
    """Marches the IK along a path; holds the samples and the troubles found so far."""

    def __init__(self, robot, path: CartesianPath, kinematics: ToolKinematics, settings: IKSettings,
                 on_deviation: str, allow_configuration_change: bool):  # fmt: skip
        self.robot = robot
        self.path = path
        self.kinematics = kinematics
        self.settings = settings
        self.raise_on_trouble = on_deviation == "raise"
        self.allow_configuration_change = allow_configuration_change
        self.lower, self.upper = joint_bounds(robot)
        self.s: list[float] = []
        self.solutions: list[SampleSolution] = []
        self.troubles: list[_Trouble | None] = []
        # Samples where damping or the rate bound acted depend on the samples before them, so
        # inserting samples between them would not give a consistent spline: they are checked,
        # not refined.
        self.history_dependent: list[bool] = []
        self.reference: ArmConfiguration | None = None
        self.targets: dict[float, pin.SE3] = {}

    # -- sampling ---------------------------------------------------------------------------
    def initial_grid(self, samples: int | None) -> np.ndarray:
        """Sample positions: uniform per move (or `samples` over the path), with all breakpoints."""
        path, settings = self.path, self.settings
        if samples is not None:
            if samples < 2:
                raise ValueError("samples must be at least 2")
            grid = np.linspace(0.0, path.length, samples)
        else:
            pieces = []
            for start, move in zip(path.breakpoints, path.moves):
                step = settings.max_step_length
                if move.peak_angular_rate > 0:
                    step = min(step, settings.max_step_angle / move.peak_angular_rate)
                count = max(1, int(np.ceil(move.length / step - 1e-9)))
                pieces.append(start + np.linspace(0.0, move.length, count + 1))
            grid = np.concatenate(pieces)
        knots = np.concatenate([path.breakpoints, [path.length]])
        # Where two moves join, the path's curvature jumps (a line into a blend arc), which the
        # C2 joint spline can only smooth over: samples closer together there keep its slope
        # dq/ds true to the path's tangent, not only its positions.
        joins = path.breakpoints[1:]
        graded = (joins[:, None] + JOIN_OFFSETS[None, :]).ravel()
        graded = graded[(graded > 0.0) & (graded < path.length)]
        others = np.unique(np.concatenate([grid, graded]))
        near_knot = np.min(np.abs(others[:, None] - knots[None, :]), axis=1) < MIN_SAMPLE_GAP
        samples = np.unique(np.concatenate([others[~near_knot], knots]))
        crowded = np.concatenate([[False], np.diff(samples) < MIN_SAMPLE_GAP]) & ~np.isin(samples, knots)
        return samples[~crowded]

    def target(self, s: float) -> pin.SE3:
        """The TCP pose at s; those of the initial grid come from one vectorised evaluation."""
        cached = self.targets.get(s)
        return cached if cached is not None else self.path.pose(s)

    def cache_targets(self, grid: np.ndarray) -> None:
        d = self.path.derivatives(grid)
        self.targets = {s: pin.SE3(rotation, position) for s, rotation, position in zip(grid, d.rotation, d.position)}

    # -- marching ---------------------------------------------------------------------------
    def start(self, q_start: np.ndarray) -> None:
        q_start = np.asarray(q_start, dtype=float)
        if q_start.shape != (self.kinematics.nq,):
            raise ValueError(f"q_start must have {self.kinematics.nq} entries, got shape {q_start.shape}")
        outside = np.flatnonzero((q_start < self.lower - 1e-9) | (q_start > self.upper + 1e-9))
        if outside.size:
            names = ", ".join(self.robot.joint_names[j] for j in outside)
            raise ValueError(f"q_start is outside the joint range ({names})")
        _, jacobian = self.kinematics.pose_and_jacobian(q_start)
        if jacobian.shape == (6, 6):
            seed = ArmConfiguration.from_jacobian(jacobian)
            self.reference = seed if seed.arm != 0 and seed.wrist != 0 else None
        solution = solve_sample(self.kinematics, self.target(0.0), q_start, self.lower, self.upper, self.settings)
        self.accept(0.0, solution)

    def march(self, grid: np.ndarray) -> None:
        """Solve the samples of `grid` after the first, halving steps where joints move fast."""
        settings = self.settings
        pending = list(grid[:0:-1])  # a stack: next sample last
        velocity = np.zeros(self.kinematics.nq)
        while pending:
            s_next = pending[-1]
            s_prev, q_prev = self.s[-1], self.solutions[-1].q
            step = s_next - s_prev
            solution, rate_limited = self.solve_after(q_prev, s_next, step, q_prev + velocity * step)
            jump = float(np.max(np.abs(solution.q - q_prev)))
            if jump > settings.max_joint_step and step > 2 * settings.min_step_length:
                pending.append(0.5 * (s_prev + s_next))
                continue
            pending.pop()
            velocity = (solution.q - q_prev) / step
            self.accept(s_next, solution, rate_limited)

    def solve_after(self, q_prev: np.ndarray, s: float, step: float, q_guess: np.ndarray):
        """The sample at s, `step` (m) after the sample q_prev, with the joint-rate bound.

        Returns the solution and whether the rate bound holds it back.
        """
        reach = self.settings.max_joint_rate * step
        box_lower = np.maximum(self.lower, q_prev - reach)
        box_upper = np.minimum(self.upper, q_prev + reach)
        solution = solve_sample(self.kinematics, self.target(s), q_guess, box_lower, box_upper, self.settings, q_prev)
        held = (solution.q <= box_lower + 1e-9) & (box_lower > self.lower)
        held |= (solution.q >= box_upper - 1e-9) & (box_upper < self.upper)
        return solution, bool(np.any(held))

    def accept(self, s: float, solution: SampleSolution, rate_limited: bool = False) -> None:
        trouble = None
        if not solution.within(self.settings):
            trouble = diagnose(self.robot, solution, self.lower, self.upper, self.settings, rate_limited)
        configuration = _configuration(solution.jacobian)
        if configuration is not None and configuration.arm != 0 and configuration.wrist != 0:
            if self.reference is None:
                self.reference = configuration
            changed = configuration.differences(self.reference)
            if changed:
                self.reference = configuration  # report the flip once, where it happens
                if not self.allow_configuration_change:
                    flip = _flip_detail(changed)
                    trouble = _Trouble("configuration flip", flip) if trouble is None else (
                        _Trouble(trouble.kind, f"{trouble.detail}; {flip}"))  # fmt: skip
        self.history_dependent.insert(
            int(np.searchsorted(self.s, s)),
            rate_limited or solution.min_singular_value < self.settings.damping_threshold,
        )
        self.insert(s, solution, trouble)

    def insert(self, s: float, solution: SampleSolution, trouble: _Trouble | None) -> None:
        index = int(np.searchsorted(self.s, s))
        self.s.insert(index, s)
        self.solutions.insert(index, solution)
        self.troubles.insert(index, trouble)
        if trouble is not None and self.raise_on_trouble:
            deviation = self.deviation_at(index, index, trouble)
            raise IKError(f"IK cannot follow the path at {deviation}", deviation)

    def deviation_at(self, first: int, last: int, trouble: _Trouble) -> Deviation:
        segment = self.path.segment_index(self.s[first])
        chosen = self.solutions[first : last + 1]
        return Deviation(
            s_start=self.s[first], s_end=self.s[last], segment_index=segment,
            segment=self.path.moves[segment].describe(),
            position_error=max(c.position_error for c in chosen),
            orientation_error=max(c.orientation_error for c in chosen), reason=trouble.detail,
        )  # fmt: skip

    def deviations(self) -> list[Deviation]:
        """Runs of consecutive troubled samples, one deviation each.

        The reason is that of the run's first sample (where the trouble starts); other kinds of
        trouble further on in the run are named after it.
        """
        found, k = [], 0
        while k < len(self.s):
            if self.troubles[k] is None:
                k += 1
                continue
            last = k
            while last + 1 < len(self.s) and self.troubles[last + 1] is not None:
                last += 1
            first_trouble = self.troubles[k]
            later = sorted({t.kind for t in self.troubles[k : last + 1]} - {first_trouble.kind})
            detail = first_trouble.detail + (f" (further on: {', '.join(later)})" if later else "")
            found.append(self.deviation_at(k, last, _Trouble(first_trouble.kind, detail)))
            k = last + 1
        return found

    # -- joint path -------------------------------------------------------------------------
    def joint_path(self, extra: list[Deviation] = ()) -> JointPath:
        s = np.array(self.s)
        corner_index = [int(np.argmin(np.abs(s - c))) for c in self.path.corners]
        cuts = [0, *corner_index, len(s) - 1]
        slopes = []
        for first, last in zip(cuts[:-1], cuts[1:]):
            # One-sided Cartesian derivatives: the run starts in the move after a corner and
            # ends in the move before the next one.
            start_segment = self.path.segment_index(s[first])
            end_segment = self.path.segment_index(s[last]) - (1 if last != len(s) - 1 else 0)
            slopes.append((self.slope(first, start_segment), self.slope(last, end_segment)))
        return JointPath(s, np.array([c.q for c in self.solutions]), slopes, self.path.breakpoints,
                         self.path.corners, [*self.deviations(), *extra])  # fmt: skip

    def slope(self, index: int, segment: int) -> np.ndarray:
        """dq/ds at sample `index` from the Cartesian derivatives of `segment` (damped inverse)."""
        settings = self.settings
        solution = self.solutions[index]
        d = self.path.derivatives(self.s[index], segment=segment)
        weights = settings.error_weights
        jacobian = solution.jacobian * weights[:, None]
        twist = weights * np.concatenate([d.tangent, d.angular_rate])
        damping = damping_squared(solution.min_singular_value, settings)
        normal = jacobian.T @ jacobian + (damping + 1e-12) * np.eye(jacobian.shape[1])
        return np.linalg.solve(normal, jacobian.T @ twist)

    def refine(self) -> JointPath:
        """Insert samples where the joint spline's FK leaves the tolerance between samples."""
        settings = self.settings
        for _ in range(settings.max_refinements):
            joint_path = self.joint_path()
            bad, mids, q_mids = self.interpolation_misses(joint_path, settings.verify_fraction, slopes=True)
            if bad.size == 0:
                return joint_path
            for k, s_mid, q_mid in sorted(zip(bad, mids, q_mids), key=lambda item: -item[0]):
                # From the right end backwards, so that the indices k of the left samples hold.
                solution, rate_limited = self.solve_after(self.solutions[k].q, s_mid, s_mid - self.s[k], q_mid)
                trouble = None
                if not solution.within(settings):
                    trouble = diagnose(self.robot, solution, self.lower, self.upper, settings, rate_limited)
                self.history_dependent.insert(k + 1, rate_limited)
                self.insert(s_mid, solution, trouble)
        joint_path = self.joint_path()
        bad, mids, _ = self.interpolation_misses(joint_path, 1.0)
        if bad.size == 0:
            return joint_path
        misses = [self.interpolation_deviation(joint_path, s_mid) for s_mid in mids]
        if self.raise_on_trouble:
            raise IKError(f"IK cannot follow the path at {misses[0]}", misses[0])
        return self.joint_path(misses)

    def interpolation_misses(self, joint_path: JointPath, fraction: float, slopes: bool = False):
        """Intervals (by left sample index) whose midpoint misses `fraction` of the tolerance,
        or with `slopes`, whose TCP velocity there, J(q) dq/ds, misses the path's tangent and
        rotation rate by more than `tangent_tolerance` (weighted like the pose errors).

        The slope matters beyond the position: where J dq/ds is longer than the path's unit
        tangent, a tool speed cap holds the whole piece back by that much (with a long tool,
        0.1 mm of position error can come with 1 % of speed error).

        Intervals next to a troubled sample are skipped (their error is already reported), and
        with fraction < 1 also those between history-dependent samples (they are not refined).
        """
        s = np.array(self.s)
        mids = 0.5 * (s[:-1] + s[1:])
        q_mids = joint_path.q(mids)
        positions, rotations = self.kinematics.poses(q_mids)
        wanted = self.path.derivatives(mids)
        position_error = np.linalg.norm(positions - wanted.position, axis=1)
        orientation_error = _rotation_distance(rotations, wanted.rotation)
        miss = (position_error > fraction * self.settings.position_tolerance) | (
            orientation_error > fraction * self.settings.orientation_tolerance
        )
        if slopes:
            miss |= self.slope_errors(joint_path, mids, q_mids, wanted) > self.settings.tangent_tolerance
        troubled = np.array([t is not None for t in self.troubles])
        miss &= ~(troubled[:-1] | troubled[1:])
        if fraction < 1.0:
            held = np.array(self.history_dependent)
            miss &= ~(held[:-1] & held[1:])
        bad = np.flatnonzero(miss)
        return bad, mids[bad], q_mids[bad]

    def slope_errors(self, joint_path: JointPath, s: np.ndarray, q: np.ndarray, wanted) -> np.ndarray:
        """|W (J(q) dq/ds - [dp/ds, omega_s])| at path positions s (joint positions q)."""
        weights = self.settings.error_weights
        dq = joint_path.dq(s)
        twist = np.array([self.kinematics.pose_and_jacobian(x)[1] @ v for x, v in zip(q, dq)]).reshape(-1, 6)
        target = np.column_stack([wanted.tangent, wanted.angular_rate])
        return np.linalg.norm((twist - target) * weights, axis=1)

    def interpolation_deviation(self, joint_path: JointPath, s_mid: float) -> Deviation:
        position, rotation = self.kinematics.poses(joint_path.q(np.array([s_mid])))
        wanted = self.path.derivatives(s_mid)
        segment = self.path.segment_index(s_mid)
        reason = "the joint spline leaves the tolerance between samples (joint motion too fast to interpolate)"
        left = self.solutions[int(np.searchsorted(self.s, s_mid)) - 1]
        if left.min_singular_value < self.settings.damping_threshold and left.jacobian.shape == (6, 6):
            weights = self.settings.error_weights
            reason += f", near a {name_singularity(left.jacobian, left.jacobian * weights[:, None])}"
        return Deviation(
            s_mid, s_mid, segment, self.path.moves[segment].describe(),
            float(np.linalg.norm(position[0] - wanted.position)),
            float(_rotation_distance(rotation, wanted.rotation[None])[0]), reason,
        )  # fmt: skip


def _rotation_distance(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Angles (N,) of the rotations a_k b_k^T, rad (the norm of the SO(3) log).

    Through scipy's rotation vector rather than arccos of the trace, which loses all
    precision below about 1e-8 rad.
    """
    return np.linalg.norm(Rotation.from_matrix(a @ np.swapaxes(b, 1, 2)).as_rotvec(), axis=1)


def solve_path_ik(
    robot,
    path: CartesianPath,
    q_start: np.ndarray,
    samples: int | None = None,
    *,
    tcp: tuple[str, pin.SE3] | None = None,
    settings: IKSettings | None = None,
    on_deviation: Literal["raise", "report"] = "raise",
    allow_configuration_change: bool = False,
) -> JointPath:
    """Joint path that moves the TCP along `path`, on the arm configuration of `q_start`.

    Args:
        robot: a `forgepath.robots.Robot` (any serial arm; configuration checks need 6 axes).
        path: the Cartesian path of the TCP (world frame).
        q_start: joint positions (rad) that seed the first sample and fix the arm configuration
            (elbow and wrist branch); it need not be exactly on the path start.
        samples: number of uniformly spaced IK samples; default: adaptive, at most
            `settings.max_step_length` and `settings.max_step_angle` apart. Either way samples
            are added where the joint spline would leave the tolerance.
        tcp: (frame name, pin.SE3 offset from that frame), e.g. ("flange", tool); default the
            robot's tool frame.
        settings: tolerances, sampling and damping (`IKSettings`).
        on_deviation: "raise" an IKError at the first sample out of tolerance, or "report" the
            stretches in `JointPath.deviations` and return the damped joint path.
        allow_configuration_change: accept (smooth) changes of elbow or wrist branch, e.g. a
            straight line exactly through q5 = 0.

    Raises:
        IKError: where (s, segment) and why (out of reach, joint limit, singularity,
            configuration flip) the path cannot be followed within tolerance.
    """
    if on_deviation not in ("raise", "report"):
        raise ValueError(f"on_deviation must be 'raise' or 'report', got {on_deviation!r}")
    settings = IKSettings() if settings is None else settings
    tracker = _Tracker(robot, path, ToolKinematics.for_robot(robot, tcp), settings, on_deviation,
                       allow_configuration_change)  # fmt: skip
    grid = tracker.initial_grid(samples)
    tracker.cache_targets(grid)
    tracker.start(q_start)
    tracker.march(grid)
    return tracker.refine()


def solve_pose_ik(
    robot,
    target: pin.SE3,
    q_seed: np.ndarray,
    *,
    tcp: tuple[str, pin.SE3] | None = None,
    settings: IKSettings | None = None,
    keep_configuration: bool = True,
    search: Literal["local", "global"] = "local",
    is_valid: Callable[[np.ndarray], bool] | None = None,
) -> np.ndarray:
    """Joint positions (rad) that put the TCP at `target` (world frame), near `q_seed`.

    With search="local": solves directly from the seed (damped Gauss-Newton inside the joint
    range); if that fails or lands on another arm configuration while `keep_configuration` is
    set, follows the straight line and slerp from the seed's TCP pose to the target instead,
    which stays on the seed's branch. For the start of a Cartesian path that must stay on
    the seed's branch.

    With search="global" (joint-space moves to a pose): every arm configuration, shoulder,
    elbow and wrist branches and 2 pi equivalents (`global_ik`: analytic for 6R arms with a
    spherical wrist such as smec6, multi-start numeric otherwise), inside the joint range and
    accepted by the optional `is_valid(q)` (e.g. collision-free); the one nearest the seed in
    joint distance weighted by the joint speed limits. `keep_configuration` does not apply.

    Raises:
        IKError: why the target cannot be reached (out of reach, joint limit, singularity,
            only on another configuration); with search="global" an `UnreachablePoseError`
            (a subclass) with the closest pose reached, only when no configuration reaches it.
    """
    if search == "global":
        from forgepath.planning.ik.global_ik import solve_pose_ik_global  # global_ik imports this module

        return solve_pose_ik_global(robot, target, q_seed, tcp=tcp, is_valid=is_valid, settings=settings)
    if search != "local":
        raise ValueError(f"search must be 'local' or 'global', got {search!r}")
    if is_valid is not None:
        raise ValueError("is_valid needs search='global'")
    settings = IKSettings() if settings is None else settings
    kinematics = ToolKinematics.for_robot(robot, tcp)
    lower, upper = joint_bounds(robot)
    q_seed = np.clip(np.asarray(q_seed, dtype=float), lower, upper)
    direct = solve_sample(kinematics, target, q_seed, lower, upper, replace(settings, max_iterations=200))
    seed_configuration = _configuration(kinematics.pose_and_jacobian(q_seed)[1])
    direct_configuration = _configuration(direct.jacobian)
    same_branch = not keep_configuration or seed_configuration is None or direct_configuration == seed_configuration
    if direct.within(settings) and same_branch:
        return direct.q

    seed_pose = kinematics.pose(q_seed)
    approach = CartesianPath([
        Move(Line(seed_pose.translation, target.translation),
             RotationSweep(seed_pose.rotation, pin.log3(target.rotation @ seed_pose.rotation.T)))
    ])  # fmt: skip
    try:
        joint_path = solve_path_ik(robot, approach, q_seed, tcp=tcp, settings=settings)
        return joint_path.q_grid[-1]
    except IKError as failure:
        fraction = failure.s / approach.length if failure.s is not None else 0.0
        approach_note = f"the straight approach from the seed stops {100 * fraction:.0f}% of the way: "
        approach_note += failure.deviation.reason
    if direct.within(settings):
        raise IKError(
            "the target is reachable only on another arm configuration "
            f"({_flip_detail(direct_configuration.differences(seed_configuration))}); {approach_note}"
        )
    raise IKError(
        f"cannot reach the target pose (p = {np.round(target.translation, 4).tolist()} m): {approach_note}; "
        f"solving directly from the seed misses by {direct.position_error * 1e3:.2f} mm / "
        f"{np.degrees(direct.orientation_error):.2f} deg "
        f"({diagnose(robot, direct, lower, upper, settings).detail})"
    )
