"""The contact force from the wrist F/T reading: the payload's own wrench taken out.

The wrist sensor measures everything beyond it: the contact and the payload's weight and
inertia (control.signals.Measurement). The force loop needs the contact alone:

    contact wrench (tool frame) = wrench_tool - Phi(R, twist, accel, g) p

with Phi the payload wrench regressor (control/payload_estimation.py) at the tool's measured
motion (the acceleration from differentiated joint velocities, low-pass filtered) and p the
payload the controller knows or has estimated. One compiled CasADi function computes this
together with the tool pose and twist that the contact switch needs, and the regressor at the
unfiltered acceleration for the estimator (which filters it together with the wrench: both
sides of its regression must pass through the same filter).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import NamedTuple

import casadi
import numpy as np

from forgepath.robots import Robot

from .compiled_function import bind_buffers, compiled, output_arrays
from .model_terms import PAYLOAD_SIZE, model_terms
from .payload_estimation import payload_wrench_regressor


class ToolMeasurement(NamedTuple):
    """The measurement as the force loop sees it (world frame unless said otherwise).

    Attributes:
        position: TCP position, m (3,). rotation: tool orientation (3, 3).
        twist: tool twist [v, omega] (6,), LOCAL_WORLD_ALIGNED.
        regressor: payload wrench regressor Phi (6, 10), tool frame, at the unfiltered
            acceleration.
        wrench_tool: wrist reading in the tool frame, torque about the TCP (6,).
        contact_force: force the surroundings exert on the tool, payload removed, N (3,).
    """

    position: np.ndarray
    rotation: np.ndarray
    twist: np.ndarray
    regressor: np.ndarray
    wrench_tool: np.ndarray
    contact_force: np.ndarray


def tool_measurement_function(robot: Robot) -> casadi.Function:
    """casadi.Function ``tool_measurement(q, v, a, a_filtered, wrench, payload)`` -> the
    ToolMeasurement fields; a is the joint acceleration from differentiated velocities,
    a_filtered the same low-pass filtered, wrench the wrist reading (sensor frame)."""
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
    contact = terms.wrench_tool - regressor(a_filtered) @ payload
    outputs = {
        "position": terms.tool_position,
        "rotation": terms.tool_rotation,
        "twist": terms.tool_twist,
        "regressor": Phi,
        "wrench_in_tool": terms.wrench_tool,
        "contact_force": terms.tool_rotation @ contact[:3],
    }
    return casadi.Function("tool_measurement", [q, v, a, a_filtered, wrench, payload], list(outputs.values()),
                           ["q", "v", "a", "a_filtered", "wrench_sensor", "payload"], list(outputs))  # fmt: skip


class ToolMeasurementModel:
    """Evaluates ``tool_measurement`` (compiled) through preallocated buffers.

    Args:
        robot: the model the controller runs on.
        compile: evaluate it compiled to C (cached).
        shared: arrays (q, qd, qdd, qdd_filtered, wrench) that a caller keeps up to date itself
            (a controller's own state buffers), read in place by ``evaluate`` instead of
            copied in each step; None: buffers of its own, filled by ``__call__``.
    """

    def __init__(self, robot: Robot, compile: bool = True, shared: Sequence[np.ndarray] | None = None):
        self.symbolic = tool_measurement_function(robot)
        self.function = compiled(self.symbolic) if compile else self.symbolic
        n = robot.nq
        q, qd, qdd, qdd_filtered, wrench = (
            (np.zeros(n), np.zeros(n), np.zeros(n), np.zeros(n), np.zeros(6)) if shared is None else shared
        )
        self._inputs = [q, qd, qdd, qdd_filtered, wrench, np.zeros(PAYLOAD_SIZE)]
        self._outputs = output_arrays(self.symbolic)
        self._buffer, self._trigger = bind_buffers(self.function, self._inputs, self._outputs)

    def __call__(self, q, qd, qdd, qdd_filtered, wrench, payload) -> ToolMeasurement:
        """The measurement (arrays valid until the next call) at joints q (rad), qd (rad/s), acceleration qdd and its filtered value (rad/s^2),
        wrist reading `wrench` (sensor frame) and assumed `payload` (10 parameters, tool frame)."""
        for buffer, value in zip(self._inputs, (q, qd, qdd, qdd_filtered, wrench)):
            buffer[:] = value
        return self.evaluate(payload)

    def evaluate(self, payload) -> ToolMeasurement:
        """The measurement for the joint state, accelerations and wrist reading now in the input
        buffers (``shared``, or the last ``__call__``'s) and the assumed `payload`."""
        self._inputs[5][:] = payload
        self._trigger()
        o = self._outputs
        # Views of the output buffers (no copies: this runs every control step); the next call
        # overwrites them.
        return ToolMeasurement(o[0], o[1].T, o[2], o[3].T, o[4], o[5])
