"""The controller's model of the arm at one state, from the robot's generated casadi.Functions.

Every controller step needs the same few terms: the joint-space mass matrix and bias torques
(eq. 1: M, V_m qd + N with N = friction + gravity), the tool Jacobian and dJ/dt qd (eq. 4, 7),
the tool pose and twist, and the wrist wrench moved to the TCP. ``model_terms`` writes them as
CasADi expressions of (q, qd, wrench) built from the functions Pinocchio generated
(``robot.dynamics()``); the hybrid controller's C step calls them compiled, inside its QP data
(control/hybrid/qp.py) and as ``controller_terms`` for its damped hold and stop, and
``ControllerModel`` evaluates them numerically (compiled too, control/hybrid/compiled_function.py)
for the computed-torque baseline. One compiled call costs about 1 us, where CasADi's virtual
machine takes 15-30 us and calling the five generated functions with numpy arguments ~250 us.
"""

from __future__ import annotations

from dataclasses import dataclass, fields
from typing import Any

import casadi
import numpy as np

from forgepath.control.cell.wrist_sensor import sensor_to_tool_matrix
from forgepath.control.hybrid.compiled_function import bind_buffers, compiled, output_arrays
from forgepath.robots import Robot
from forgepath.robots.payload import PAYLOAD_SIZE

__all__ = ["PAYLOAD_SIZE", "ControllerModel", "ModelTerms", "model_terms", "model_terms_function"]


@dataclass(frozen=True)
class ModelTerms:
    """The model at joint state (q, qd) with the measured wrist wrench (numpy arrays, or CasADi
    expressions of the same shapes when building compiled functions).

    Attributes:
        q, qd: the joint state, rad, rad/s (n,).
        mass_matrix: M(q), kg m^2 (n, n), armature included, nominal (no payload).
        bias: C(q, qd) qd + g(q) + friction(qd), N m (n,): everything but M qdd and the
            external wrench in eq. 6.
        jacobian: tool Jacobian, (6, n), LOCAL_WORLD_ALIGNED at the TCP (linear rows first).
        jacobian_dot_v: dJ/dt qd, the tool's classical acceleration at zero qdd, (6,)
            [m/s^2, rad/s^2], LOCAL_WORLD_ALIGNED.
        tool_position: TCP position, m, world frame (3,).
        tool_rotation: tool orientation, world frame (3, 3).
        tool_twist: J qd, [v (m/s), omega (rad/s)] (6,), LOCAL_WORLD_ALIGNED.
        wrench_tool: wrist reading moved to the tool frame, torque about the TCP (6,).
        wrench: the same wrench (tool side on arm side) in world axes about the TCP (6,):
            what J^T multiplies in eq. 6.
    """

    q: Any
    qd: Any
    mass_matrix: Any
    bias: Any
    jacobian: Any
    jacobian_dot_v: Any
    tool_position: Any
    tool_rotation: Any
    tool_twist: Any
    wrench_tool: Any
    wrench: Any

    @property
    def nv(self) -> int:
        return int(self.q.shape[0])


def model_terms(robot: Robot, q, qd, wrench_sensor) -> ModelTerms:
    """ModelTerms as CasADi expressions of `q`, `qd` (n) and the wrist reading `wrench_sensor`
    (6, sensor frame), on the nominal model of `robot` (no payload: what lies beyond the
    wrist sensor is measured, control/hybrid/dynamics_constraint.py)."""
    dyn = robot.dynamics()
    no_payload = casadi.DM.zeros(PAYLOAD_SIZE)
    pose = dyn.fk(q)
    rotation = pose[:3, :3]
    jacobian = dyn.jacobian(q)
    wrench_tool = casadi.DM(sensor_to_tool_matrix(robot)) @ wrench_sensor
    return ModelTerms(
        q=q,
        qd=qd,
        mass_matrix=dyn.mass_matrix(q, no_payload),
        bias=dyn.nonlinear_effects(q, qd, no_payload) + dyn.friction(qd),
        jacobian=jacobian,
        jacobian_dot_v=dyn.jacobian_dot_v(q, qd),
        tool_position=pose[:3, 3],
        tool_rotation=rotation,
        tool_twist=jacobian @ qd,
        wrench_tool=wrench_tool,
        wrench=casadi.vertcat(rotation @ wrench_tool[:3], rotation @ wrench_tool[3:]),
    )


def model_terms_function(robot: Robot) -> casadi.Function:
    """casadi.Function ``controller_terms(q, v, wrench_sensor) -> (every ModelTerms field but
    q, qd)``, outputs named as the fields."""
    n = robot.nq
    q, v, wrench = casadi.SX.sym("q", n), casadi.SX.sym("v", n), casadi.SX.sym("wrench", 6)
    terms = model_terms(robot, q, v, wrench)
    names = [f.name for f in fields(ModelTerms) if f.name not in ("q", "qd")]
    return casadi.Function("controller_terms", [q, v, wrench], [getattr(terms, k) for k in names],
                           ["q", "v", "wrench_sensor"], names)  # fmt: skip


class ControllerModel:
    """Evaluates the ModelTerms numerically through a preallocated CasADi buffer.

    Holds the buffers (state), so one instance per controller. Outputs are copied into the
    returned ModelTerms, which therefore stay valid after the next call.

    Args:
        robot: the model the controller runs on.
        compile: evaluate the Function compiled to C (cached) rather than in CasADi's VM.
    """

    def __init__(self, robot: Robot, compile: bool = True):
        self.robot = robot
        self.symbolic = model_terms_function(robot)
        self.function = compiled(self.symbolic) if compile else self.symbolic
        n = robot.nq
        self._q, self._v, self._wrench = np.zeros(n), np.zeros(n), np.zeros(6)
        self._names = self.symbolic.name_out()
        # CasADi writes matrices column-major into C-contiguous buffers of shape (cols, rows);
        # their transposes are the matrices as numpy reads them.
        self._outputs = output_arrays(self.symbolic)
        self._buffer, self._trigger = bind_buffers(self.function, (self._q, self._v, self._wrench), self._outputs)

    def __call__(self, q: np.ndarray, qd: np.ndarray, wrench: np.ndarray | None = None) -> ModelTerms:
        """The terms at joint positions `q` (rad), velocities `qd` (rad/s) and the wrist
        reading `wrench` (6, sensor frame; default zero)."""
        self._q[:] = q
        self._v[:] = qd
        self._wrench[:] = 0.0 if wrench is None else wrench
        self._trigger()
        values = {name: out.T.copy() if out.ndim == 2 else out.copy() for name, out in zip(self._names, self._outputs)}
        return ModelTerms(q=self._q.copy(), qd=self._v.copy(), **values)
