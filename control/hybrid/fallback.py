"""What the hybrid controller does when its QP fails: a defined, finite, limited torque.

Two stages, both computed from the controller's own model terms and the measured wrench:

1. Hold, from the first failed step: the torque last sent is sent again (its friction feed
   forward taken at this step), as a drive holds its command over a missed cycle, and the QP
   is tried again next step. A single failed solve (a hiccup of the solver) so costs one
   period of a held torque. Braking at once instead (the damped hold below) stepped the
   torque by kd M qd, thousands of N m in a fast move, which the collision residual then read
   as a collision (bench/RESULTS.md, session 18). Before any torque was sent, and for a
   non-finite input before it, the damped hold: tau = h - J^T w - M kd qd (compensate
   gravity, friction, Coriolis and the wrench beyond the sensor, and brake every joint with
   the rate kd), clipped to the torque limits.
2. Stop within limits, after ``failures_before_stop`` consecutive failures: each joint brakes
   from its measured velocity and acceleration to rest along the time-optimal jerk-limited
   profile (at most three constant-jerk phases, closed form: ``fp_stop_plan`` in the C step)
   within the joint's velocity, acceleration and jerk limits (``stop_limits``), tracked in
   joint space by computed torque and then held. This stage latches until ``reset()``: a QP
   that keeps failing means the plan and the robot no longer agree, and restarting is the
   operator's decision.

Whatever happens, the torque is finite: non-finite terms are replaced (by the damped hold, then
by zero) before anything leaves the controller.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from forgepath.control.hybrid.gains import PdGains
from forgepath.robots import Robot


@dataclass(frozen=True)
class FallbackSettings:
    """Settings of the fallback.

    Attributes:
        hold_damping: 1/s, braking rate of the damped hold (joint velocities decay as
            exp(-hold_damping t) while the torques suffice), used before any torque was sent.
        failures_before_stop: consecutive failed QP steps before the stop trajectory starts:
            also how many periods a torque is held, open loop (1 to 20).
        stop_gains: joint PD gains tracking the stop trajectory.
        stop_acceleration_fraction: the stop's acceleration limit, as a fraction of the
            acceleration the torque limits give the unloaded arm in its worst sampled pose (Table 1's
            rotor-only bound is far beyond what the arm reaches); its jerk limit is the
            planner's (planning.motion_limits.default_motion_limits).
    """

    hold_damping: float = 20.0
    failures_before_stop: int = 5
    stop_gains: PdGains = PdGains.critically_damped(20.0)
    stop_acceleration_fraction: float = 0.5


def stop_limits(robot: Robot, settings: FallbackSettings) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Velocity, acceleration and jerk limits of the stop (rad/s, rad/s^2, rad/s^3)."""
    from forgepath.planning.timing.motion_limits import default_motion_limits, torque_based_acceleration_max

    motion = default_motion_limits(robot)
    reachable = np.minimum(motion.acceleration_max, torque_based_acceleration_max(robot, None))
    acceleration = settings.stop_acceleration_fraction * reachable
    return np.asarray(robot.limits.velocity_max, dtype=float), acceleration, np.asarray(motion.jerk_max, dtype=float)
