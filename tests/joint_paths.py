"""Joint paths and independent limit checks for the time-parametrization tests.

The paths are cubic splines through a few joint waypoints (toppra.SplineInterpolator) with s
the chord length in joint space, standing in for the JointPath that IK produces. The checks
recompute every limited quantity from scratch (numeric Pinocchio RNEA on a model with the
payload appended, the friction law, finite differences of the tool position), so the tests
do not take forgepath.planning.timing.verify's word for it.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import toppra

import forgepath.robots as fr
from forgepath.planning.timing.constraints import ToolTangent
from forgepath.robots.dynamics import FRICTION_SMOOTHING

PAYLOAD_20KG = fr.Payload(mass=20.0, com=(0.0, 0.0, 0.1))

# A fast sweep of the stretched, loaded smec6: joint 1 torque-limited while it speeds up,
# velocity-limited in between.
SMEC6_SWEEP = [
    [-1.5, 0.9, -0.6, 0.0, 0.3, 0.0],
    [-0.5, 1.1, -0.9, 0.8, -0.4, 1.0],
    [0.5, 0.9, -0.5, -0.6, 0.6, -1.0],
    [1.5, 1.2, -1.0, 0.4, -0.2, 0.8],
]
SMEC6_WAVY = [
    [0.0, 0.3, 0.2, 0.0, 0.4, 0.0],
    [0.6, 0.7, -0.3, 1.2, -0.6, 1.6],
    [1.1, 0.1, 0.5, -0.4, 0.9, -0.8],
    [1.7, 0.8, -0.4, 1.0, -0.3, 1.2],
    [2.2, 0.2, 0.6, -0.8, 0.7, -1.4],
    [2.8, 0.6, -0.1, 0.3, 0.0, 0.5],
]
UR5_WAVY = [
    [0.0, -1.5, 1.5, -1.5, -1.5, 0.0],
    [1.0, -1.0, 0.6, -0.5, -0.5, 1.5],
    [1.8, -2.0, 2.0, -2.3, -1.2, -0.5],
    [2.6, -1.0, 0.9, -0.7, 0.3, 1.0],
    [3.2, -1.6, 1.7, -1.8, -0.9, -0.6],
]


def spline_path(waypoints) -> toppra.SplineInterpolator:
    """Cubic spline through joint waypoints, s = chord length in joint space (rad)."""
    waypoints = np.asarray(waypoints, dtype=float)
    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(waypoints, axis=0), axis=1))])
    return toppra.SplineInterpolator(s, waypoints)


def tool_position(robot: fr.Robot, q: np.ndarray) -> np.ndarray:
    model = robot.model
    data = model.createData()
    out = []
    for x in np.atleast_2d(q):
        pin.framesForwardKinematics(model, data, x)
        out.append(data.oMf[robot.tool_frame_id].translation.copy())
    return np.array(out)


def tool_rotation(robot: fr.Robot, q: np.ndarray) -> np.ndarray:
    model = robot.model
    data = model.createData()
    out = []
    for x in np.atleast_2d(q):
        pin.framesForwardKinematics(model, data, x)
        out.append(data.oMf[robot.tool_frame_id].rotation.copy())
    return np.array(out)


def numeric_tool_speeds(robot: fr.Robot, q: np.ndarray, qd: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Tool frame speeds at each sample (m/s, rad/s) by numeric Pinocchio: the norms of the
    frame velocity's halves, LOCAL_WORLD_ALIGNED (not planning's tool_speeds)."""
    data = robot.model.createData()
    linear, angular = [], []
    for a, b in zip(q, qd):
        pin.forwardKinematics(robot.model, data, a, b)
        v = pin.getFrameVelocity(robot.model, data, robot.tool_frame_id, pin.LOCAL_WORLD_ALIGNED)
        linear.append(np.linalg.norm(v.linear))
        angular.append(np.linalg.norm(v.angular))
    return np.array(linear), np.array(angular)


def finite_difference_tool_tangent(robot: fr.Robot, path, step: float = 1e-5) -> ToolTangent:
    """|dp/ds| and |omega_s| from forward kinematics by central differences in s."""
    lo, hi = path.path_interval

    def around(s):
        s = np.atleast_1d(np.asarray(s, dtype=float))
        a, b = np.clip(s - step, lo, hi), np.clip(s + step, lo, hi)
        return a, b, b - a

    def linear(s):
        a, b, ds = around(s)
        return np.linalg.norm(tool_position(robot, path(b)) - tool_position(robot, path(a)), axis=1) / ds

    def angular(s):
        a, b, ds = around(s)
        ra, rb = tool_rotation(robot, path(a)), tool_rotation(robot, path(b))
        return np.array([np.linalg.norm(pin.log3(y @ x.T)) for x, y in zip(ra, rb)]) / ds

    return ToolTangent(linear=linear, angular=angular)


def independent_usage(
    robot: fr.Robot,
    t: np.ndarray,
    q: np.ndarray,
    qd: np.ndarray,
    qdd: np.ndarray,
    payloads: np.ndarray,
) -> dict[str, float]:
    """Largest |value| / limit of velocity, acceleration and torque over the samples.

    `payloads` (m, 10) is the payload carried at each sample; the torque is computed with a
    numeric model that has exactly that payload appended at the tool (one model per distinct
    payload, so keep the number of distinct payloads small) plus the friction law.
    """
    limits = robot.limits
    tau = np.zeros_like(q)
    unique, inverse = np.unique(np.round(payloads, 12), axis=0, return_inverse=True)
    for k, params in enumerate(unique):
        payload = fr.Payload.none() if params[0] == 0 else fr.Payload.from_dynamic_parameters(params)
        model = robot.model_with_payload(payload)
        data = model.createData()
        for i in np.flatnonzero(inverse.ravel() == k):
            tau[i] = pin.rnea(model, data, q[i], qd[i], qdd[i])
    tau += robot.friction_viscous * qd + robot.friction_coulomb * np.tanh(qd / FRICTION_SMOOTHING)
    finite = np.isfinite(limits.acceleration_max)
    acceleration = np.abs(qdd[:, finite]) / limits.acceleration_max[finite]
    return {
        "velocity": float(np.max(np.abs(qd) / limits.velocity_max)),
        "acceleration": float(np.max(acceleration)) if finite.any() else 0.0,
        "torque": float(np.max(np.abs(tau) / limits.torque_max)),
        "position_low": float(np.max(limits.position_min - q)),
        "position_high": float(np.max(q - limits.position_max)),
    }
