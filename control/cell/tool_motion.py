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

from forgepath.control.hybrid.compiled_function import bind_buffers, compiled, output_arrays
from forgepath.robots import Robot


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
        self._maps: dict[int, tuple] = {}  # sample count -> mapped function's buffers and trigger

    def samples(self, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray) -> tuple[np.ndarray, ...]:
        """The motion of N joint samples at once ((N, n) each), one call of the mapped function:
        (position (N, 3), rotation (N, 3, 3), twist (N, 6), accel (N, 6)), new read-only
        arrays; each row equals what ``__call__`` gives for that sample, to the last bit (the
        same compiled function, evaluated sample by sample)."""
        count = len(q)
        if count not in self._maps:
            mapped = self.function.map(count)
            # (N, n) C-ordered is (n, N) column-major: each column one sample, as map wants them
            inputs = [np.zeros((count, len(q[0]))) for _ in range(3)]
            outputs = output_arrays(mapped)
            self._maps[count] = (inputs, outputs, *bind_buffers(mapped, inputs, outputs))
        inputs, outputs, _, trigger = self._maps[count]
        for buffer, value in zip(inputs, (q, qd, qdd)):
            buffer[:] = value
        trigger()
        position, rotation, twist, accel = outputs
        # rotation holds the (3, 3N) output column-major: per sample its 3x3 block transposed
        rotations = rotation.reshape(count, 3, 3).transpose(0, 2, 1)
        out = tuple(np.array(x) for x in (position, rotations, twist, accel))  # copies: the buffers are reused
        for array in out:
            array.setflags(write=False)
        return out

    def __call__(self, q, qd, qdd) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(position (3,), rotation (3, 3), twist (6,), accel (6,)), new arrays."""
        for buffer, value in zip(self._inputs, (q, qd, qdd)):
            buffer[:] = value
        self._trigger()
        position, rotation, twist, accel = self._outputs
        # the rotation buffer holds CasADi's column-major layout: its transpose is the matrix
        return position.copy(), rotation.T.copy(), twist.copy(), accel.copy()
