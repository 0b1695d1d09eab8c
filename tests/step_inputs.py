"""Inputs for one hybrid controller step (a state, a reference at it, the payload) and the
model error its observer should see, computed independently: the robot's generated dynamics
functions on numpy values and the wrist reading moved with numeric Pinocchio."""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from forgepath.control.cell.signals import ContactReference, Reference
from forgepath.control.cell.wrist_sensor import sensor_in_tool

PAYLOAD = np.array([20.0, 0.0, 0.0, 2.4, 0.5, 0.0, 0.0, 0.5, 0.0, 0.2])  # 20 kg, com 0.12 m along z
DT = 0.001


def state(robot, seed):
    rng = np.random.default_rng(seed)
    q = np.asarray(robot.neutral, dtype=float) + rng.normal(scale=0.2, size=robot.nq)
    return q, rng.normal(scale=0.3, size=robot.nq), np.array([5.0, -3.0, -190.0, 2.0, -1.0, 0.5])


def reference_at(robot, q, contact=None):
    """A reference at the measured state (pressing on a horizontal surface under the TCP)."""
    data = robot.model.createData()
    pin.framesForwardKinematics(robot.model, data, q)
    pose = data.oMf[robot.tool_frame_id]
    if contact is not None:
        contact = ContactReference(np.array([0.0, 0.0, 1.0]), pose.translation - [0, 0, 0.001], 1e5, 50.0)
    n = robot.nq
    return Reference(0.0, q, np.zeros(n), np.zeros(n), pose.translation.copy(), pose.rotation.copy(), np.zeros(6),
                     np.zeros(6), contact, PAYLOAD)  # fmt: skip


def model_error(robot, q0, v0, wrench0, v, tau, dt):
    """tau - (rnea(q0, v0, (v - v0) / dt) + friction(v0) - J^T w): the generated dynamics
    functions on numpy values, the wrench moved with pinocchio.SE3."""
    dyn = robot.dynamics()
    data = robot.model.createData()
    pin.framesForwardKinematics(robot.model, data, q0)
    R = data.oMf[robot.tool_frame_id].rotation
    in_tool = sensor_in_tool(robot).act(pin.Force(wrench0))
    w = np.concatenate([R @ in_tool.linear, R @ in_tool.angular])
    J = np.array(dyn.jacobian(q0))
    model = np.array(dyn.rnea(q0, v0, (v - v0) / dt, np.zeros(10))).ravel() + np.array(dyn.friction(v0)).ravel()
    return tau - (model - J.T @ w)
