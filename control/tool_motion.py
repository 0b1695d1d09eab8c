"""The tool's motion for a joint motion: TCP pose, twist and classical acceleration.

    motion = ToolMotion(plan.robot)
    position, rotation, twist, accel = motion(q, qd, qdd)

One compiled CasADi function of the robot's generated kinematics (``robot.dynamics()``: fk,
jacobian, jacobian_dot_v), ``reference_tool_motion``: the reference generator turns the
plan's joint samples into tool targets with it, and the exported C controller calls the same
function on its embedded joint table, so both controllers get the same reference to the last
bit (tests check it against numeric Pinocchio).
"""

from __future__ import annotations

import casadi
import numpy as np

from forgepath.robots import Robot

from .compiled_function import bind_buffers, compiled, output_arrays


def reference_tool_motion_function(robot: Robot) -> casadi.Function:
    """``reference_tool_motion(q, qd, qdd) -> (position, rotation, twist, accel)``: the TCP
    position (m) and rotation (world), twist [v, omega] and classical acceleration
    [a, alpha] (LOCAL_WORLD_ALIGNED) for joints q (rad), qd (rad/s), qdd (rad/s^2)."""
    n = robot.nq
    q, qd, qdd = (casadi.SX.sym(name, n) for name in ("q", "qd", "qdd"))
    dyn = robot.dynamics()
    pose = dyn.fk(q)
    jacobian = dyn.jacobian(q)
    accel = jacobian @ qdd + dyn.jacobian_dot_v(q, qd)
    return casadi.Function("reference_tool_motion", [q, qd, qdd], [pose[:3, 3], pose[:3, :3], jacobian @ qd, accel],
                           ["q", "qd", "qdd"], ["position", "rotation", "twist", "accel"])  # fmt: skip


class ToolMotion:
    """Evaluates ``reference_tool_motion`` (compiled) through preallocated buffers."""

    def __init__(self, robot: Robot, compile: bool = True):
        self.symbolic = reference_tool_motion_function(robot)
        self.function = compiled(self.symbolic) if compile else self.symbolic
        n = robot.nq
        self._inputs = [np.zeros(n), np.zeros(n), np.zeros(n)]
        self._outputs = output_arrays(self.symbolic)  # position (3,), rotation, twist (6,), accel (6,)
        self._buffer, self._trigger = bind_buffers(self.function, self._inputs, self._outputs)

    def __call__(self, q, qd, qdd) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(position (3,), rotation (3, 3), twist (6,), accel (6,)), new arrays."""
        for buffer, value in zip(self._inputs, (q, qd, qdd)):
            buffer[:] = value
        self._trigger()
        position, rotation, twist, accel = self._outputs
        # the rotation buffer holds CasADi's column-major layout: its transpose is the matrix
        return position.copy(), rotation.T.copy(), twist.copy(), accel.copy()
