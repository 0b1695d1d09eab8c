"""Kinematic joint limits for planning: velocity, a finite acceleration, and jerk.

Table 1 gives no jerk limit, and URDF robots often give no acceleration limit (inf), but Ruckig
and the jerk-limited re-timing need finite values of both. This module derives them.

Jerk: ``jerk_max = acceleration_max / JERK_RISE_TIME``, i.e. the full acceleration is built up in
0.05 s. Why 0.05 s: the lowest structural mode of a heavy 1.6 m arm on RV reducers is around
10 Hz; an acceleration step that rises faster than about half its period (0.05 s) excites it,
while a much slower rise wastes cycle time on every start and stop. It is a default: pass
``rise_time`` for a stiffer or softer arm.

Acceleration where the robot has none (inf, as URDF robots often): what the peak torque gives
each joint alone, ``(torque_max - |gravity|) / M_jj`` at the worst of a fixed set of
configurations, with the payload. Jerk is built on that estimate too where it is lower than
the robot's limit (smec6's acceleration limit is the bare rotor's, which the loaded arm never
reaches). Torques of the resulting trajectories are still checked afterwards (the coupling
between joints and the velocity terms are not in this estimate).
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
import pinocchio as pin

import forgepath.robots as fr
from forgepath.planning.timing.inverse_dynamics import payload_parameters

JERK_RISE_TIME = 0.05  # s, time to build up the full acceleration
_CONFIGURATION_SAMPLES = 256  # configurations for the torque-based acceleration estimate


class PayloadTooHeavyError(ValueError):
    """The robot cannot hold its payload against gravity somewhere in its joint range.

    Attributes:
        robot: the robot's name.
        joint: the joint whose torque limit gravity exceeds the most.
        gravity_torque: that joint's largest gravity torque over the sampled configurations, N m.
        torque_max: its torque limit, N m.
    """

    def __init__(self, robot: str, joint: str, gravity_torque: float, torque_max: float):
        super().__init__(robot, joint, gravity_torque, torque_max)  # pickles intact
        self.robot, self.joint = robot, joint
        self.gravity_torque, self.torque_max = gravity_torque, torque_max

    def __str__(self) -> str:
        excess = self.gravity_torque - self.torque_max
        return (
            f"robot '{self.robot}' cannot hold this payload against gravity: joint {self.joint} needs up to "
            f"{self.gravity_torque:.0f} N m, {excess:.0f} N m ({100 * excess / self.torque_max:.0f} %) more than "
            f"its {self.torque_max:.0f} N m limit"
        )


@dataclass(frozen=True)
class MotionLimits:
    """Symmetric joint-side kinematic limits, one entry per joint.

    Attributes:
        velocity_max: rad/s.
        acceleration_max: rad/s^2, finite.
        jerk_max: rad/s^3, finite.
    """

    velocity_max: np.ndarray
    acceleration_max: np.ndarray
    jerk_max: np.ndarray

    def __post_init__(self) -> None:
        for name in ("velocity_max", "acceleration_max", "jerk_max"):
            value = np.array(getattr(self, name), dtype=float)
            if not np.all(np.isfinite(value) & (value > 0)):
                raise ValueError(f"{name} must be finite and positive, got {value}")
            value.setflags(write=False)
            object.__setattr__(self, name, value)

    def scaled(self, velocity: float = 1.0, acceleration: float = 1.0, jerk: float = 1.0) -> "MotionLimits":
        """The same limits times the given factors."""
        return replace(
            self,
            velocity_max=self.velocity_max * velocity,
            acceleration_max=self.acceleration_max * acceleration,
            jerk_max=self.jerk_max * jerk,
        )


def torque_based_acceleration_max(
    robot: fr.Robot, payload: fr.Payload | np.ndarray | None = None, samples: int = _CONFIGURATION_SAMPLES
) -> np.ndarray:
    """Per joint, the smallest over sampled configurations of (torque_max - |g|) / M_jj, rad/s^2.

    The configurations are a fixed pseudo-random sample of the joint range (clipped to +-pi,
    which covers every distinct pose of a revolute joint), so the result is reproducible.
    """
    params = payload_parameters(payload)
    model = robot.model_with_payload(
        fr.Payload.none() if params[0] == 0.0 else fr.Payload.from_dynamic_parameters(params)
    )
    data = model.createData()
    lo = np.maximum(robot.limits.position_min, -np.pi)
    hi = np.minimum(robot.limits.position_max, np.pi)
    rng = np.random.default_rng(0)
    best = np.full(robot.nq, np.inf)
    worst_gravity = np.zeros(robot.nq)
    for q in rng.uniform(lo, hi, size=(samples, robot.nq)):
        inertia = np.diag(pin.crba(model, data, q))
        gravity = np.abs(pin.computeGeneralizedGravity(model, data, q))
        best = np.minimum(best, (robot.limits.torque_max - gravity) / inertia)
        worst_gravity = np.maximum(worst_gravity, gravity)
    if np.any(best <= 0):
        joint = int(np.argmax(worst_gravity - robot.limits.torque_max))
        raise PayloadTooHeavyError(
            robot.name, robot.joint_names[joint], float(worst_gravity[joint]), float(robot.limits.torque_max[joint])
        )
    return best


def default_motion_limits(
    robot: fr.Robot, payload: fr.Payload | np.ndarray | None = None, rise_time: float = JERK_RISE_TIME
) -> MotionLimits:
    """Velocity and acceleration from the robot (the torque-based estimate where it has none),
    jerk = the smaller of the robot's and the torque-based acceleration / `rise_time` (s).

    Acceleration stays the robot's own bound because moves are fitted to the torque limit
    afterwards (so they end up as fast as Table 1's torque allows); jerk uses what the loaded
    arm can really reach, since building up an acceleration it never reaches says nothing.
    """
    reachable = torque_based_acceleration_max(robot, payload)
    acceleration = np.where(np.isfinite(robot.limits.acceleration_max), robot.limits.acceleration_max, reachable)
    return MotionLimits(
        velocity_max=robot.limits.velocity_max,
        acceleration_max=acceleration,
        jerk_max=np.minimum(acceleration, reachable) / rise_time,
    )


def with_acceleration_max(robot: fr.Robot, acceleration_max: np.ndarray) -> fr.Robot:
    """The same robot with other joint acceleration limits (rad/s^2), e.g. the torque-based
    estimate for a robot file without any: planning with them means checking against them."""
    limits = replace(robot.limits, acceleration_max=np.asarray(acceleration_max, dtype=float))
    return replace(robot, limits=limits)
