"""Dense check of every limit along a trajectory, by re-sampling it.

Independent of how the trajectory was made: it samples q, qd, qdd (and jerk where the piece
limits it) in time, computes the joint torque with the robot's dynamics, the payload carried
at that instant and the contact force held (each extreme of the piece's, the larger torque
counting), and the tool speed from the robot's kinematics, and divides each by its limit.
Planning uses it to tighten its own solutions; tests and control use it to check a trajectory.

Limits (joint side): position range, velocity_max, acceleration_max (skipped where inf),
torque_max (Table 1 peak torque), jerk_max (where given, on pieces that limit jerk), and each
piece's tool speed caps (m/s, rad/s; LOCAL_WORLD_ALIGNED tool twist).
"""

from __future__ import annotations

from dataclasses import dataclass, fields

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
    tool_speeds,
)
from forgepath.planning.timing.inverse_dynamics import InverseDynamics
from forgepath.planning.timing.trajectory import Piece, Trajectory

POSITION = "position"
FAMILIES = (POSITION, VELOCITY, ACCELERATION, TORQUE, JERK, TOOL_LINEAR_SPEED, TOOL_ANGULAR_SPEED)
DEFAULT_SAMPLES = 20_000


@dataclass(frozen=True)
class LimitUsage:
    """How much of each limit a trajectory uses at each sample: |value| / limit.

    1 is at the limit, above 1 violates it, 0 where a limit does not apply (inf acceleration
    limit, no jerk limit, no tool speed cap). Joint families are (m, n), tool families (m, 1).
    Position usage is |q - centre| / half range, so 1 is at either end of the joint range.
    """

    time: np.ndarray
    position: np.ndarray
    velocity: np.ndarray
    acceleration: np.ndarray
    torque: np.ndarray
    jerk: np.ndarray
    tool_linear_speed: np.ndarray
    tool_angular_speed: np.ndarray

    def of(self, family: str) -> np.ndarray:
        return getattr(self, family)

    def peak(self, family: str) -> np.ndarray:
        """Largest usage of each component (joint) of `family` over the samples."""
        values = self.of(family)
        return np.max(values, axis=0) if len(values) else np.zeros(values.shape[1])

    def peaks(self) -> dict[str, np.ndarray]:
        return {family: self.peak(family) for family in FAMILIES}

    @property
    def max_ratio(self) -> float:
        """The largest usage of any limit (<= 1: every limit kept)."""
        return max(float(np.max(self.peak(f))) for f in FAMILIES)

    def worst(self) -> tuple[str, float]:
        """The family closest to (or furthest over) its limit, and its usage."""
        return max(((f, float(np.max(self.peak(f)))) for f in FAMILIES), key=lambda item: item[1])

    def violation(self, family: str) -> float:
        """max usage - 1 of one family: <= 0 kept, e.g. 0.097 is 9.7 % over the limit."""
        return float(np.max(self.peak(family))) - 1.0

    @property
    def kept(self) -> bool:
        return self.max_ratio <= 1.0

    @classmethod
    def concatenate(cls, parts: list["LimitUsage"]) -> "LimitUsage":
        return cls(**{f.name: np.concatenate([getattr(p, f.name) for p in parts]) for f in fields(cls)})


def _ratio(value: np.ndarray, limit: np.ndarray) -> np.ndarray:
    limit = np.broadcast_to(np.asarray(limit, dtype=float), value.shape[-1:])
    # 1 / inf = 0: an infinite limit is never used
    return np.abs(value) * (1.0 / limit)


def limit_usage(
    robot: fr.Robot,
    t: np.ndarray,
    q: np.ndarray,
    qd: np.ndarray,
    qdd: np.ndarray,
    torque: np.ndarray,
    jerk: np.ndarray | None = None,
    jerk_max: np.ndarray | None = None,
    tool_speed_cap: ToolSpeedCap | None = None,
) -> LimitUsage:
    """Usage of every limit at samples (t, q, qd, qdd, torque[, jerk]), each (m, n)."""
    limits = robot.limits
    m = len(t)
    centre = 0.5 * (limits.position_max + limits.position_min)
    half_range = 0.5 * (limits.position_max - limits.position_min)
    if jerk is None or jerk_max is None:
        jerk_usage = np.zeros((m, robot.nq))
    else:
        jerk_usage = _ratio(jerk, jerk_max)
    linear = np.zeros((m, 1))
    angular = np.zeros((m, 1))
    if tool_speed_cap is not None and tool_speed_cap.is_capped:
        linear_speed, angular_speed = tool_speeds(robot, q, qd, tool_speed_cap.tcp)
        linear = (linear_speed / tool_speed_cap.linear)[:, None]
        angular = (angular_speed / tool_speed_cap.angular)[:, None]
    return LimitUsage(
        time=np.asarray(t, dtype=float),
        position=np.abs(q - centre) / half_range,
        velocity=_ratio(qd, limits.velocity_max),
        acceleration=_ratio(qdd, limits.acceleration_max),
        torque=_ratio(torque, limits.torque_max),
        jerk=jerk_usage,
        tool_linear_speed=linear,
        tool_angular_speed=angular,
    )


def piece_usage(
    robot: fr.Robot,
    piece: Piece,
    t: np.ndarray,
    jerk_max: np.ndarray | None = None,
    dynamics: InverseDynamics | None = None,
    time_offset: float = 0.0,
) -> LimitUsage:
    """Usage of every limit by one piece at its local times t (reported at t + time_offset)."""
    dynamics = InverseDynamics(robot) if dynamics is None else dynamics
    t = np.atleast_1d(np.asarray(t, dtype=float))
    q, qd, qdd = piece.sample(t)
    fraction = np.clip(t / piece.duration, 0.0, 1.0) if piece.duration > 0 else np.zeros_like(t)
    tau = dynamics.torque_varying_payload(q, qd, qdd, piece.payload_start, piece.payload_end, fraction)
    if piece.contact_forces:
        # the torque is affine in the force: at its extremes, the one furthest from zero
        held = np.stack([tau + dynamics.contact_torque(q, force) for force in piece.contact_forces])
        tau = np.take_along_axis(held, np.argmax(np.abs(held), axis=0)[None], axis=0)[0]
    jerk = piece.jerk(t) if jerk_max is not None else None
    return limit_usage(robot, t + time_offset, q, qd, qdd, tau, jerk, jerk_max, piece.tool_speed_cap)


def verify_piece(
    robot: fr.Robot,
    piece: Piece,
    samples: int = DEFAULT_SAMPLES,
    jerk_max: np.ndarray | None = None,
    dynamics: InverseDynamics | None = None,
) -> LimitUsage:
    """Usage of every limit by one piece at `samples` evenly spaced times (ends included)."""
    return piece_usage(robot, piece, np.linspace(0.0, piece.duration, samples), jerk_max, dynamics)


def verify_trajectory(
    robot: fr.Robot,
    trajectory: Trajectory,
    samples: int = DEFAULT_SAMPLES,
    jerk_max: np.ndarray | None = None,
    dynamics: InverseDynamics | None = None,
) -> LimitUsage:
    """Usage of every limit along a whole trajectory at `samples` evenly spaced times.

    Each piece is checked with its own payload and tool speed caps; jerk only on pieces that
    limit it (``piece.jerk(t)`` is not None) and only if `jerk_max` (rad/s^3) is given.
    """
    dynamics = InverseDynamics(robot) if dynamics is None else dynamics
    t = np.linspace(0.0, trajectory.duration, samples)
    index = trajectory.piece_index(t)
    starts = trajectory.start_times
    parts = []
    for k, piece in enumerate(trajectory.pieces):
        local = t[index == k] - starts[k]
        if len(local):
            parts.append(piece_usage(robot, piece, local, jerk_max, dynamics, time_offset=starts[k]))
    return LimitUsage.concatenate(parts)
