"""Jerk-limited joint-space motions with Ruckig: point-to-point moves, stopping, rejoining.

- ``move``: from a state (at rest by default) to a joint goal (at rest by default). Cartesian
  goals are turned into joint goals by IK before this (forgepath.planning.ik.path_ik).
- ``stop``: from any state (q, qd, qdd) to standstill as fast as the limits allow (Ruckig's
  velocity interface); what control does when something goes wrong.
- ``rejoin``: from any state to the state a reference trajectory has at a later time, arriving
  exactly when the reference is there, so the reference can be resumed from that time.

Ruckig knows joint velocity, acceleration and jerk limits but no torques. Every result is
therefore sampled densely, its torques computed with the robot's dynamics and payload
(numeric Pinocchio RNEA + friction), and while some torque exceeds Table 1's torque_max the
acceleration and jerk limits are scaled down and Ruckig is run again.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass
from typing import Callable

import numpy as np
import ruckig

import forgepath.robots as fr
from forgepath.planning.timing.constraints import ToolSpeedCap, tool_speeds
from forgepath.planning.timing.inverse_dynamics import InverseDynamics, payload_parameters
from forgepath.planning.timing.motion_limits import MotionLimits, default_motion_limits
from forgepath.planning.timing.trajectory import RuckigInput, RuckigPiece, Trajectory

_OK = (ruckig.Result.Working, ruckig.Result.Finished)
logger = logging.getLogger(__name__)


CAP_ATTEMPTS = 4  # slow-downs of a move for its tool speed caps (the first one nearly always suffices)
CAP_SAMPLES = 2000  # samples of a move for its peak tool speeds
CAP_MARGIN = 1e-3  # below the caps by this share: the peak can fall between two samples


class MotionError(RuntimeError):
    """Ruckig found no trajectory, or none whose torques fit the robot's limits."""


@dataclass(frozen=True)
class JointState:
    """Joint position (rad), velocity (rad/s) and acceleration (rad/s^2)."""

    position: np.ndarray
    velocity: np.ndarray | None = None
    acceleration: np.ndarray | None = None

    def __post_init__(self) -> None:
        position = np.asarray(self.position, dtype=float).reshape(-1)
        object.__setattr__(self, "position", position)
        for name in ("velocity", "acceleration"):
            value = getattr(self, name)
            value = np.zeros_like(position) if value is None else np.asarray(value, dtype=float).reshape(-1)
            if value.shape != position.shape:
                raise ValueError(f"{name} has {value.shape[0]} entries, position {position.shape[0]}")
            object.__setattr__(self, name, value)

    @classmethod
    def at_rest(cls, position: np.ndarray) -> "JointState":
        return cls(position)


def _state(value: JointState | np.ndarray) -> JointState:
    return value if isinstance(value, JointState) else JointState(value)


@dataclass(frozen=True)
class TorqueFit:
    """How Ruckig results are fitted to the torque limits.

    Attributes:
        samples: evenly spaced samples per check (Ruckig's phase switch times are added).
        margin: fraction of torque_max kept free, for samples between the checked ones.
        max_rounds: Ruckig runs at most.
    """

    samples: int = 4000
    margin: float = 2e-3
    max_rounds: int = 20


@dataclass(frozen=True)
class Rejoin:
    """A way back onto a reference trajectory.

    Attributes:
        piece: the Ruckig piece from the current state to the reference's state.
        reference_time: time on the reference at which the piece arrives there, s; continue
            with the reference from this time.
    """

    piece: RuckigPiece
    reference_time: float


def _input(limits: MotionLimits, robot: fr.Robot, start: JointState) -> ruckig.InputParameter:
    n = len(start.position)
    inp = ruckig.InputParameter(n)
    inp.current_position = start.position.tolist()
    inp.current_velocity = start.velocity.tolist()
    inp.current_acceleration = start.acceleration.tolist()
    inp.max_velocity = limits.velocity_max.tolist()
    inp.max_acceleration = limits.acceleration_max.tolist()
    inp.max_jerk = limits.jerk_max.tolist()
    inp.min_position = robot.limits.position_min.tolist()
    inp.max_position = robot.limits.position_max.tolist()
    return inp


def _calculate(inp: ruckig.InputParameter, retries: int = 3) -> tuple[ruckig.Trajectory, RuckigInput]:
    """Ruckig's trajectory for `inp`, and the inputs that gave it (a RuckigPiece keeps them, to
    compute the trajectory again when it is unpickled).

    Ruckig's profile search occasionally fails on inputs at the edge of its numerical cases
    ("error in step 1"); then it is asked again with the jerk limit lowered by 0.01 %, which
    stays within the limits and moves off the edge (the inputs returned are those of the run
    that succeeded). (Only on joints whose target acceleration is zero: elsewhere the jerk
    limit may be exactly what the target needs, see _admitting.)"""
    jerk = np.array(inp.max_jerk)
    free = np.array(inp.target_acceleration) == 0.0
    for attempt in range(retries + 1):
        trajectory = ruckig.Trajectory(inp.degrees_of_freedom)
        try:
            result = ruckig.Ruckig(inp.degrees_of_freedom).calculate(inp, trajectory)
        except ruckig.RuckigError as error:
            result, message = None, str(error).strip()
        else:
            message = str(result)
        if result in _OK:
            return trajectory, RuckigInput.of(inp)  # `inp` as it succeeded: its jerk possibly lowered
        inp.max_jerk = np.where(free, jerk * (1.0 - 1e-4 * (attempt + 1)), jerk).tolist()
    raise MotionError(f"Ruckig: {message}")


def phase_switch_times(trajectory: ruckig.Trajectory) -> np.ndarray:
    """Times at which some joint's jerk changes (Ruckig's profile phases, brake included)."""
    times = [0.0, trajectory.duration]
    for section in trajectory.profiles:
        for profile in section:
            brake = list(profile.brake.t) if profile.brake.duration > 0 else []
            offsets = np.cumsum(brake + list(profile.t))
            times.extend(offsets.tolist())
    times = np.asarray(times)
    return np.unique(np.clip(times, 0.0, trajectory.duration))


def _fit_torque(
    robot: fr.Robot,
    build: Callable[[MotionLimits], ruckig.InputParameter],
    limits: MotionLimits,
    payload_start: np.ndarray,
    payload_end: np.ndarray,
    fit: TorqueFit,
    required: bool = True,
) -> RuckigPiece:
    """Run Ruckig, check its torques densely, scale acceleration and jerk down until they fit.

    If the start state itself needs more torque than the limit, that torque is the limit of
    the joint for the rest of the motion (nothing can lower it at the first instant).

    The first scale comes from splitting each sampled torque into the part that does not
    depend on the acceleration (gravity, velocity terms, friction) and the part that does:
    scaling the acceleration by k turns the torque into tau_static + k tau_accel. Then a few
    bisection steps between the largest scale that failed and the smallest that fitted bring
    the peak torque close to the limit. Jerk is scaled by k^1.5, which keeps the shape of a
    profile that is only slowed down. Where the torque is too high even without acceleration,
    velocity and acceleration come down together.

    Ruckig plans each joint on its own, so coupling can defeat every scaling (a fast arm whose
    velocity terms load the wrist beyond its limit while the wrist's own acceleration, which
    compensated them, ramps to zero). Then MotionError, or with ``required=False`` the run with
    the smallest peak torque (logged as a warning).
    """
    dynamics = InverseDynamics(robot)
    torque_max = robot.limits.torque_max * (1.0 - fit.margin)
    velocity_scale, k, k_failed = 1.0, 1.0, None
    best: RuckigPiece | None = None
    least: tuple[float, RuckigPiece] | None = None
    for _ in range(fit.max_rounds):
        trial = limits.scaled(velocity=velocity_scale, acceleration=k, jerk=k**1.5)
        trajectory, inputs = _calculate(build(trial))
        piece = RuckigPiece(trajectory, trial, payload_start, payload_end, inputs=inputs)
        t = np.unique(np.concatenate([np.linspace(0.0, piece.duration, fit.samples), phase_switch_times(trajectory)]))
        q, qd, qdd = piece.sample(t)
        fraction = t / piece.duration if piece.duration > 0 else np.zeros_like(t)
        tau = dynamics.torque_varying_payload(q, qd, qdd, payload_start, payload_end, fraction)
        # The start state is given: if it already needs more than the limit (a stop after a
        # fault), no limits change that; the rest of the motion must not need more than it.
        torque_max = np.maximum(torque_max, np.abs(tau[0]) * (1.0 + 1e-9))
        over = np.abs(tau) > torque_max
        if not over.any():
            best = piece
            if k_failed is None or k_failed / k < 1.02:
                return best
            k = np.sqrt(k * k_failed)  # bisect (geometrically) towards the limit
            continue
        peak = float(np.max(np.abs(tau) / torque_max))
        if least is None or peak < least[0]:
            least = (peak, piece)
        k_failed = k
        static = dynamics.torque_varying_payload(q, qd, np.zeros_like(qdd), payload_start, payload_end, fraction)
        room = torque_max - np.abs(static)
        if np.any(room[over] <= 0):
            velocity_scale *= 0.9
            k, k_failed = 0.9 * k, None
            continue
        estimate = float(np.min(room[over] / np.abs(tau - static)[over]))
        k = k * min(max(estimate, 0.5), 0.99)
        if best is not None and k <= best.limits.acceleration_max[0] / limits.acceleration_max[0]:
            return best
    if best is not None:
        return best
    if not required and least is not None:
        logger.warning("no Ruckig limits fit the torque limits; the motion needs %.1f %% of them", 100 * least[0])
        return least[1]
    raise MotionError(f"no Ruckig trajectory within torque limits after {fit.max_rounds} runs")


def _limits(robot: fr.Robot, limits: MotionLimits | None, payload: np.ndarray) -> MotionLimits:
    return default_motion_limits(robot, payload) if limits is None else limits


def move(
    robot: fr.Robot,
    start: JointState | np.ndarray,
    goal: JointState | np.ndarray,
    payload_start: fr.Payload | np.ndarray | None = None,
    payload_end: fr.Payload | np.ndarray | None = None,
    limits: MotionLimits | None = None,
    fit: TorqueFit = TorqueFit(),
    tool_speed_cap: ToolSpeedCap | None = None,
) -> RuckigPiece:
    """Time-optimal jerk-limited move in joint space from `start` to `goal` (joint positions in
    rad, or JointStates; arrays mean at rest), within `limits` (default:
    default_motion_limits), the joint range, and Table 1 torque with the payload; with
    `tool_speed_cap`, also within the tool's speed caps (m/s, rad/s).

    A move from rest to rest is slowed for the caps by lowering the limits it was timed with
    (after the torque fit) by k, k^2 and k^3 (velocity, acceleration, jerk): the time-optimal
    move within those is the same joint path run 1/k times slower, so its peak tool speeds are
    k times the fast one's.
    """
    start, goal = _state(start), _state(goal)
    p0 = payload_parameters(payload_start)
    p1 = p0 if payload_end is None else payload_parameters(payload_end)

    def build(lim: MotionLimits) -> ruckig.InputParameter:
        inp = _input(lim, robot, start)
        inp.target_position = goal.position.tolist()
        inp.target_velocity = goal.velocity.tolist()
        inp.target_acceleration = goal.acceleration.tolist()
        return inp

    piece = _fit_torque(robot, build, _limits(robot, limits, p0), p0, p1, fit)
    if tool_speed_cap is not None and tool_speed_cap.is_capped:
        for _ in range(CAP_ATTEMPTS):
            k = _tool_speed_scale(robot, piece, tool_speed_cap)
            if k >= 1.0:
                break
            # the limits the torque fit left, scaled: slower, the torques only fall
            piece = _fit_torque(robot, build, piece.limits.scaled(k, k**2, k**3), p0, p1, fit)
        else:
            if _tool_speed_scale(robot, piece, tool_speed_cap) < 1.0:
                raise MotionError(f"no move within the tool speed caps {tool_speed_cap.linear:g} m/s, "
                                  f"{tool_speed_cap.angular:g} rad/s after {CAP_ATTEMPTS} slow-downs")  # fmt: skip
    return RuckigPiece(piece.trajectory, piece.limits, p0, p1, tool_speed_cap=tool_speed_cap, kind="move",
                       inputs=piece.inputs)  # fmt: skip


def _tool_speed_scale(robot: fr.Robot, piece: RuckigPiece, cap: ToolSpeedCap) -> float:
    """1 when the move keeps `cap` at CAP_SAMPLES samples, else the factor (< 1) to slow it by."""
    q, qd, _ = piece.sample(np.linspace(0.0, piece.duration, CAP_SAMPLES))
    linear, angular = tool_speeds(robot, q, qd, cap.tcp)
    ratio = max(float(linear.max()) / cap.linear, float(angular.max()) / cap.angular)
    return 1.0 if ratio <= 1.0 - CAP_MARGIN else (1.0 - CAP_MARGIN) / ratio


def stop(
    robot: fr.Robot,
    state: JointState,
    payload: fr.Payload | np.ndarray | None = None,
    limits: MotionLimits | None = None,
    fit: TorqueFit = TorqueFit(),
) -> RuckigPiece:
    """Bring the robot from `state` to standstill (zero velocity and acceleration) as fast as
    `limits` and the torque limits allow (Ruckig's velocity control interface). Where it
    stops is wherever braking takes it; the joint range is checked by verify, not enforced.
    A stop is always returned: if no scaling makes its torques fit (see _fit_torque), the one
    with the smallest peak torque, with a warning; check it with verify."""
    p = payload_parameters(payload)
    nominal = _limits(robot, limits, p)

    def build(lim: MotionLimits) -> ruckig.InputParameter:
        inp = _input(_braking_in_time(lim, state, nominal), robot, state)
        inp.control_interface = ruckig.ControlInterface.Velocity
        inp.target_velocity = np.zeros(robot.nq).tolist()
        inp.target_acceleration = np.zeros(robot.nq).tolist()
        return inp

    piece = _fit_torque(robot, build, nominal, p, p, fit, required=False)
    limits = _braking_in_time(piece.limits, state, nominal)
    return RuckigPiece(piece.trajectory, limits, p, p, kind="stop", inputs=piece.inputs)


def _braking_in_time(limits: MotionLimits, state: JointState, nominal: MotionLimits) -> MotionLimits:
    """`limits` with the jerk raised, where the torque fit lowered it too far, to what takes
    the start's acceleration away before the joint passes its velocity limit.

    Ruckig's velocity interface does not bound the velocity on the way: an acceleration a,
    ramped to zero at jerk j, still changes the velocity by a^2 / (2 j) in its direction, so a
    jerk scaled down with the acceleration (k^1.5) can carry a joint far beyond its limit
    (through zero and on, where a opposes the motion). Never above the `nominal` jerk limit
    (a state that needs more is beyond saving)."""
    v, a = state.velocity, state.acceleration
    room = nominal.velocity_max - np.sign(a) * v  # velocity room in the direction a pushes
    needed = np.where(room > 0, a**2 / (2 * np.maximum(room, 1e-300)), 0.0) * (1 + 1e-6)
    jerk = np.maximum(limits.jerk_max, np.minimum(needed, nominal.jerk_max))
    return MotionLimits(limits.velocity_max, limits.acceleration_max, jerk)


def _admitting(limits: MotionLimits, target: JointState, nominal: MotionLimits) -> MotionLimits:
    """`limits`, raised where needed to admit the target's own velocity and acceleration
    (Ruckig refuses targets beyond its limits; a reference state is within the robot's).

    Ruckig also refuses a target it cannot reach without passing the velocity limit: ramping
    an acceleration a from (or to) 0 at jerk j changes the velocity by a^2 / (2 j), so arriving
    with acceleration a means having been faster by that much. The jerk limit is raised, where
    it is lower (after a torque fit, say), to what the reference itself needed there, but
    not above the `nominal` jerk limit when the reference was within it."""
    velocity_max = np.maximum(limits.velocity_max, np.abs(target.velocity) * (1 + 1e-9))
    a = target.acceleration
    room = velocity_max - np.abs(target.velocity)  # either direction, before or after
    needed = np.where(room > 0, a**2 / (2 * np.maximum(room, 1e-300)), 0.0)
    # a hair above what is needed (Ruckig's own check rounds), unless that passes nominal
    within = needed <= nominal.jerk_max * (1 + 1e-6)
    needed = np.where(within, np.minimum(needed * (1 + 1e-6), nominal.jerk_max), needed * (1 + 1e-6))
    return MotionLimits(
        velocity_max=velocity_max,
        acceleration_max=np.maximum(limits.acceleration_max, np.abs(a) * (1 + 1e-9)),
        jerk_max=np.maximum(limits.jerk_max, needed),
    )


def _reference_state(reference: Trajectory, t: float) -> JointState:
    q, qd, qdd = (x[0] for x in reference.sample(np.array([t])))
    return JointState(q, qd, qdd)


def _catch_up_time(
    robot: fr.Robot, state: JointState, reference: Trajectory, time: float, limits: MotionLimits
) -> float:
    """Smallest T found for which Ruckig reaches reference(time + T) within T (kinematics only).

    Fixed-point iteration T <- duration(target(time + T)) first (it converges when the robot
    is faster than the reference); if it stalls (the reference runs away at full speed), or
    Ruckig refuses a target (at the edge of its numerics: a reference riding its velocity
    limit), bracket by growing T and bisect. T is always finite (it becomes Ruckig's minimum
    duration).
    """

    def natural(horizon: float) -> float:
        target = _reference_state(reference, min(time + horizon, reference.duration))
        inp = _input(_admitting(limits, target, limits), robot, state)
        inp.target_position = target.position.tolist()
        inp.target_velocity = target.velocity.tolist()
        inp.target_acceleration = target.acceleration.tolist()
        try:
            return _calculate(inp)[0].duration
        except MotionError:  # a target on the edge of Ruckig's numerics: try another time
            return np.inf

    def feasible(horizon: float) -> bool:
        return natural(horizon) <= horizon + 1e-9 or time + horizon >= reference.duration

    horizon, last = natural(0.0), 0.0
    for _ in range(8):
        if not np.isfinite(horizon):
            break
        if feasible(horizon):
            return horizon
        last, horizon = horizon, natural(horizon)
    if not np.isfinite(horizon):  # Ruckig refused that target: search on from the last finite T
        horizon = max(last, 1e-3)
    low, high = horizon, 1.5 * horizon
    while not feasible(high):
        low, high = high, 1.5 * high
    for _ in range(30):
        if high - low < 1e-6:
            break
        middle = 0.5 * (low + high)
        low, high = (low, middle) if feasible(middle) else (middle, high)
    return high


def rejoin(
    robot: fr.Robot,
    state: JointState,
    reference: Trajectory,
    time: float,
    payload: fr.Payload | np.ndarray | None = None,
    limits: MotionLimits | None = None,
    fit: TorqueFit = TorqueFit(),
    max_rounds: int = 4,
) -> Rejoin:
    """From `state` at reference time `time` (s) to the state the reference has when the
    motion ends, arriving together with it.

    The reference keeps moving while the robot rejoins, so the target depends on the duration
    T: the smallest T for which Ruckig reaches reference(time + T) within T is searched
    (kinematics only), then Ruckig runs with minimum_duration = T, so that it arrives exactly
    then, and is fitted to the torque limits; if that fit had to slow it down, the search runs
    again with the slower limits. If the reference ends first, the target is its final state.

    Where the reference state itself needs more (its velocity, acceleration, or the jerk to
    have reached that acceleration below the velocity limit) than `limits`, the limits are
    raised to it for that joint: a TOPP-RA reference does not limit jerk.
    """
    p = payload_parameters(payload)
    lim = _limits(robot, limits, p)
    for _ in range(max_rounds):
        horizon = _catch_up_time(robot, state, reference, time, lim)
        for _ in range(10):
            arrival = min(time + horizon, reference.duration)
            target = _reference_state(reference, arrival)

            def build(l: MotionLimits, target=target, horizon=horizon) -> ruckig.InputParameter:
                inp = _input(_admitting(l, target, lim), robot, state)
                inp.target_position = target.position.tolist()
                inp.target_velocity = target.velocity.tolist()
                inp.target_acceleration = target.acceleration.tolist()
                inp.minimum_duration = horizon
                return inp

            try:
                piece = _fit_torque(robot, build, lim, p, p, fit)
                break
            except MotionError:
                # A time-optimal reference rides its limits, and a target exactly on them can
                # be at the edge of Ruckig's numerics ("error in step 1"): aim a little later.
                if arrival >= reference.duration:
                    raise
                horizon += max(1e-3, 0.01 * horizon)
        else:
            raise MotionError("Ruckig found no way onto the reference near the catch-up time")
        if piece.duration <= horizon + 1e-9 or arrival >= reference.duration:
            return Rejoin(
                RuckigPiece(piece.trajectory, piece.limits, p, p, kind="rejoin", inputs=piece.inputs), arrival
            )
        lim = piece.limits
    raise MotionError(f"could not catch up with the reference in {max_rounds} rounds")
