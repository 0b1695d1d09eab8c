"""The robot's symbolic dynamics as casadi.Functions (Pinocchio's algorithms on casadi::SX)."""

from __future__ import annotations

from dataclasses import dataclass, fields
from pathlib import Path

import casadi
import numpy as np

# Coulomb friction is smoothed as coulomb * tanh(v / FRICTION_SMOOTHING) so that the friction
# model stays differentiable for optimisation and control; 0.01 rad/s is well below any
# commanded speed, so the smoothing changes the friction torque only while reversing.
FRICTION_SMOOTHING = 0.01  # rad/s


@dataclass(frozen=True)
class Dynamics:
    """casadi.Functions of one robot, joint order as in ``robot.model``.

    Inputs: q (rad), v (rad/s), a (rad/s^2), tau (N m) and ``payload``: the payload's 10
    Pinocchio dynamic parameters ``[m, m c, I_origin]`` in the tool frame (zeros: no payload).
    All spatial quantities are in the world frame; Jacobians are 6 x n, LOCAL_WORLD_ALIGNED
    (linear velocity of the tool point first, then angular velocity).
    """

    fk: casadi.Function  # fk(q) -> 4x4 homogeneous tool pose in the world frame
    jacobian: casadi.Function  # jacobian(q) -> 6 x n
    jacobian_dot_v: casadi.Function  # jacobian_dot_v(q, v) -> 6: dJ/dt v (m/s^2, rad/s^2)
    mass_matrix: casadi.Function  # mass_matrix(q, payload) -> n x n, armature included
    nonlinear_effects: casadi.Function  # nonlinear_effects(q, v, payload) -> n: C(q, v) v + g(q)
    gravity: casadi.Function  # gravity(q, payload) -> n
    friction: casadi.Function  # friction(v) -> n: viscous and (smoothed) Coulomb friction torque
    rnea: casadi.Function  # rnea(q, v, a, payload) -> n: inverse dynamics, N m
    aba: casadi.Function  # aba(q, v, tau, payload) -> n: forward dynamics, rad/s^2
    rpy_rate_map: casadi.Function  # rpy_rate_map(q) -> 3x3 T of eq. 5: d(rpy)/dt = T omega
    tool_rpy: casadi.Function  # tool_rpy(q) -> 3: roll, pitch, yaw of the tool (rad)
    payload_regressor: casadi.Function  # (q, v, a) -> n x 10: rnea(.., p) - rnea(.., 0) = Y p
    directory: Path  # where the serialized functions live (for C code generation)

    def functions(self) -> dict[str, casadi.Function]:
        """Every casadi.Function, by name."""
        return {f.name: getattr(self, f.name) for f in fields(self) if f.name != "directory"}


def friction_function(coulomb: np.ndarray, viscous: np.ndarray) -> casadi.Function:
    """friction(v) = viscous * v + coulomb * tanh(v / FRICTION_SMOOTHING), joint side."""
    v = casadi.SX.sym("v", len(coulomb))
    tau = casadi.DM(viscous) * v + casadi.DM(coulomb) * casadi.tanh(v / FRICTION_SMOOTHING)
    return casadi.Function("friction", [v], [tau], ["v"], ["tau"])


def load_dynamics(directory: Path, coulomb: np.ndarray, viscous: np.ndarray) -> Dynamics:
    """Load the generated functions from `directory` and add the friction model."""
    loaded = {p.stem: casadi.Function.load(str(p)) for p in Path(directory).glob("*.casadi")}
    return Dynamics(friction=friction_function(coulomb, viscous), directory=Path(directory), **loaded)
