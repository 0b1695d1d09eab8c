"""The contact force from the wrist F/T reading: the payload's own wrench taken out.

The wrist sensor measures everything beyond it: the contact and the payload's weight and
inertia (control.signals.Measurement). The force loop needs the contact alone:

    contact wrench (tool frame) = wrench_tool - Phi(R, twist, accel, g) p

with Phi the payload wrench regressor (control/hybrid/payload_estimation.py) at the tool's measured
motion (the acceleration from differentiated joint velocities, low-pass filtered; until force
control the C step adds back what that filter holds back of its commanded acceleration,
``acceleration_estimate``) and p the payload the controller knows or has estimated. One
compiled CasADi function computes this together with the tool pose and twist that the contact
switch needs, and the regressor at the unfiltered acceleration for the estimator (which
filters it together with the wrench: both sides of its regression must pass through the same
filter).
"""

from __future__ import annotations

import casadi
import numpy as np

from forgepath.control.cell.wrist_sensor import sensor_in_tool
from forgepath.control.hybrid.model_terms import model_terms
from forgepath.control.hybrid.payload_estimation import payload_wrench_regressor
from forgepath.robots import Robot
from forgepath.robots.payload import PAYLOAD_SIZE


def tool_measurement_function(robot: Robot) -> casadi.Function:
    """casadi.Function ``tool_measurement(q, v, a, a_filtered, wrench, payload)``: a is the
    joint acceleration from differentiated velocities, a_filtered the same low-pass filtered,
    wrench the wrist reading (sensor frame). Outputs (world frame unless said otherwise): TCP
    position, m (3,); tool rotation (3, 3); tool twist [v, omega] (6,), LOCAL_WORLD_ALIGNED;
    the payload wrench regressor Phi (6, 10), tool frame, at the unfiltered acceleration; the
    wrist reading in the tool frame, torque about the TCP (6,); the force the surroundings
    exert on the tool, payload removed, N (3,); the payload wrench regressor at a_filtered in
    the sensor frame (6, 10): times a payload, the reading that payload alone gives. The
    protective stop asks for it at the acceleration it commands, and compensates it instead of
    the reading (the step itself leaves it out); the TCP Jacobian (6, n), LOCAL_WORLD_ALIGNED,
    column-major in C (the supervision's force along the normal from joint torques)."""
    n = robot.nq
    q, v, a = casadi.SX.sym("q", n), casadi.SX.sym("v", n), casadi.SX.sym("a", n)
    a_filtered = casadi.SX.sym("a_filtered", n)
    wrench, payload = casadi.SX.sym("wrench", 6), casadi.SX.sym("payload", PAYLOAD_SIZE)
    terms = model_terms(robot, q, v, wrench)
    gravity = casadi.DM(np.asarray(robot.model.gravity.linear, dtype=float))

    def regressor(joint_acceleration):
        accel = terms.jacobian @ joint_acceleration + terms.jacobian_dot_v
        return payload_wrench_regressor(terms.tool_rotation, terms.tool_twist, accel, gravity)

    Phi = regressor(a)
    Phi_filtered = regressor(a_filtered)
    contact = terms.wrench_tool - Phi_filtered @ payload
    tool_to_sensor = casadi.DM(sensor_in_tool(robot).inverse().toDualActionMatrix())
    outputs = {
        "position": terms.tool_position,
        "rotation": terms.tool_rotation,
        "twist": terms.tool_twist,
        "regressor": Phi,
        "wrench_in_tool": terms.wrench_tool,
        "contact_force": terms.tool_rotation @ contact[:3],
        "payload_regressor_sensor": tool_to_sensor @ Phi_filtered,
        "jacobian": terms.jacobian,
    }
    return casadi.Function("tool_measurement", [q, v, a, a_filtered, wrench, payload], list(outputs.values()),
                           ["q", "v", "a", "a_filtered", "wrench_sensor", "payload"], list(outputs))  # fmt: skip
