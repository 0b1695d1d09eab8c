"""Acceleration tasks of the hybrid controller, each a small class (after mink's tasks).

A task asks for ``jacobian @ qdd == target`` (the task-space acceleration its linear outer
loop wants, minus the drift dJ/dt qd) and contributes the weighted least-squares cost

    weight * || jacobian @ qdd - target ||^2     ->     Objective(H, c) over qdd

to the controller's QP. ``compute_jacobian`` and ``compute_target`` are written once as
CasADi expressions of the model terms and of the task's Parameters (control/hybrid/parameter.py):
targets the C step writes every step, and the gains and weight as one constant Parameter
(``<task>_gains``, set at init from the settings, so that gains change without recompiling). With feedback linearization (the QP's dynamics
equality, eq. 8) a task met exactly gives its coordinate the closed loop of the paper:
e'' + kv e' + kp e = 0 (eq. 13, 20).

Frames: world axes, tool quantities at the TCP (LOCAL_WORLD_ALIGNED), like ModelTerms.
"""

from __future__ import annotations

import abc
from dataclasses import dataclass
from typing import Any

import casadi

from forgepath.control.hybrid.gains import PdGains
from forgepath.control.hybrid.model_terms import ModelTerms
from forgepath.control.hybrid.parameter import Parameter, constant
from forgepath.control.hybrid.so3 import log3


@dataclass(frozen=True)
class Objective:
    """Quadratic cost 1/2 qdd^T H qdd + c^T qdd (constant dropped), H (n, n), c (n,)."""

    H: Any
    c: Any


class Task(abc.ABC):
    """An acceleration task: ``compute_jacobian(terms) @ qdd ~ compute_target(terms)``.

    Attributes:
        gains: the constant Parameter [weight, kp, kv, ...] the expressions read.
        parameters: the inputs the task's expressions read (targets, commands, gains).
    """

    gains: Parameter
    parameters: tuple[Parameter, ...] = ()

    @property
    def weight(self):
        return self.gains.symbol[0]

    def _gain(self, k: int):
        return self.gains.symbol[k]

    @abc.abstractmethod
    def compute_jacobian(self, terms: ModelTerms) -> Any:
        """(k, n) task Jacobian at the measured state."""

    @abc.abstractmethod
    def compute_target(self, terms: ModelTerms) -> Any:
        """(k,) what jacobian @ qdd should equal (desired task acceleration minus drift)."""

    def compute_qp_objective(self, terms: ModelTerms) -> Objective:
        """The task's weighted least-squares cost as an Objective over qdd (scaled by 2,
        which does not move the minimum): H = 2 w A^T A, c = -2 w A^T b."""
        A = self.compute_jacobian(terms)
        b = self.compute_target(terms)
        w = 2.0 * self.weight
        return Objective(w * (A.T @ A), -w * (A.T @ b))


class TangentialMotionTask(Task):
    """Tool position tracking in the directions tangent to the contacted surface (eq. 10-12).

    y_T = xdd_d + kv (xd_d - xd) + kp (x_d - x), projected onto the tangent plane
    P = I - n n^T of the force-controlled direction n; without a normal (free motion) P = I and
    the task tracks all three directions.
    """

    def __init__(self, gains: PdGains, weight: float = 1.0):
        self.gains = constant("tangential_gains", [weight, gains.kp, gains.kv])
        self.position = Parameter("tangential_position", 3)
        self.velocity = Parameter("tangential_velocity", 3)
        self.acceleration = Parameter("tangential_acceleration", 3)
        self.projector = Parameter("tangential_projector", 3, 3)
        self.parameters = (self.position, self.velocity, self.acceleration, self.projector, self.gains)

    def compute_jacobian(self, terms: ModelTerms) -> Any:
        return self.projector.symbol @ terms.jacobian[:3, :]

    def compute_target(self, terms: ModelTerms) -> Any:
        kp, kv = self._gain(1), self._gain(2)
        y = (
            self.acceleration.symbol
            + kv * (self.velocity.symbol - terms.tool_twist[:3])
            + kp * (self.position.symbol - terms.tool_position)
        )
        return self.projector.symbol @ (y - terms.jacobian_dot_v[:3])


class NormalForceTask(Task):
    """Normal force tracking through the environment's spring (eq. 15-19).

    With f = k_e (x_e - x) . n pressing into the surface, f'' = -k_e n . x'' (eq. 17), so the
    normal acceleration that gives the force error e_f = f_d - f the closed loop
    e_f'' + kv e_f' + kp e_f = 0 (eq. 20) is

        n . x''  =  -(f_d'' + kv (f_d' - f') + kp (f_d - f)) / k_e                (eq. 19)

    The force rate f' is taken from the spring model, f' = -k_e n . x', i.e. from the tool's
    velocity rather than by differentiating the force reading: the reading is noisy and
    delayed, the velocity is clean, and with the k_e assumed right the two are the same.
    An optional integral gain ki adds ki * int(f_d - f) to the bracket (third-order loop,
    stable for ki < kp kv); it removes the steady force error a model error leaves (the paper's
    law is ki = 0). While approaching, the normal direction instead tracks a position ramp
    towards the surface with the `approach_gains` (the translation gains).
    Without a command (free motion) the task's row is zero (fixed QP structure).
    """

    def __init__(self, gains: PdGains, weight: float = 1.0, approach_gains: PdGains | None = None,
                 integral_gain: float = 0.0):  # fmt: skip
        approach = gains if approach_gains is None else approach_gains
        self.gains = constant("normal_gains", [weight, gains.kp, gains.kv, integral_gain, approach.kp, approach.kv])
        self.normal = Parameter("normal", 3)
        self.stiffness = Parameter("stiffness", 1)
        self.force = Parameter("force_command", 3)  # f, f', f''
        self.measured_force = Parameter("measured_force", 2)  # [f, int(f_d - f) dt]
        # [active, approaching] (0 or 1 each), and the share of the force law kept on a contact
        # stiffer than the loop can follow (1 otherwise, docs/force_control.md)
        self.mode = Parameter("normal_mode", 3)
        self.approach = Parameter("approach", 2)  # [target height above the TCP (m), speed (m/s)]
        self.parameters = (self.normal, self.stiffness, self.force, self.measured_force, self.mode, self.approach,
                           self.gains)  # fmt: skip

    def normal_acceleration(self, terms: ModelTerms) -> Any:
        """Desired n . x'' (m/s^2) for the current command."""
        n, k = self.normal.symbol, self.stiffness.symbol
        f = self.force.symbol
        normal_velocity = n.T @ terms.tool_twist[:3]
        approaching = self.mode.symbol[1]
        height, speed = self.approach.symbol[0], self.approach.symbol[1]
        kp, kv, ki, approach_kp, approach_kv = (self._gain(k) for k in range(1, 6))
        approach = approach_kp * height + approach_kv * (-speed - normal_velocity)
        rate = -k * normal_velocity
        measured, integral = self.measured_force.symbol[0], self.measured_force.symbol[1]
        bracket = f[2] + kv * (f[1] - rate) + kp * (f[0] - measured) + ki * integral
        # on a contact stiffer than the loop can follow, the arm applies the force (the
        # dynamics constraint's offset) and this law keeps only its share, the rest of the
        # normal motion damped at kv, so that a tool off the surface does not drift
        share = self.mode.symbol[2]
        pressing = share * (-bracket / k) - (1.0 - share) * kv * normal_velocity
        return approaching * approach + (1.0 - approaching) * pressing

    def compute_jacobian(self, terms: ModelTerms) -> Any:
        return self.mode.symbol[0] * (self.normal.symbol.T @ terms.jacobian[:3, :])

    def compute_target(self, terms: ModelTerms) -> Any:
        drift = self.normal.symbol.T @ terms.jacobian_dot_v[:3]
        return self.mode.symbol[0] * (self.normal_acceleration(terms) - drift)


class OrientationTask(Task):
    """Tool orientation tracking with the SO(3) log error.

    y_R = alpha_d + kv (w_d - w) + kp log(R_d R^T), all in world axes: log(R_d R^T) is the
    rotation vector that takes the current orientation to the desired one.
    """

    def __init__(self, gains: PdGains, weight: float = 1.0):
        self.gains = constant("orientation_gains", [weight, gains.kp, gains.kv])
        self.rotation = Parameter("orientation_rotation", 3, 3)
        self.angular_velocity = Parameter("orientation_angular_velocity", 3)
        self.angular_acceleration = Parameter("orientation_angular_acceleration", 3)
        self.parameters = (self.rotation, self.angular_velocity, self.angular_acceleration, self.gains)

    def error(self, terms: ModelTerms) -> Any:
        """log(R_d R^T), rad, world axes."""
        return log3(self.rotation.symbol @ terms.tool_rotation.T)

    def compute_jacobian(self, terms: ModelTerms) -> Any:
        return terms.jacobian[3:, :]

    def compute_target(self, terms: ModelTerms) -> Any:
        kp, kv = self._gain(1), self._gain(2)
        y = (
            self.angular_acceleration.symbol
            + kv * (self.angular_velocity.symbol - terms.tool_twist[3:])
            + kp * self.error(terms)
        )
        return y - terms.jacobian_dot_v[3:]


class PostureTask(Task):
    """Joint posture tracking, qdd = qdd_d + kv (qd_d - qd) + kp (q_d - q), at a small weight.

    The arm has as many joints as the Cartesian task has rows, so this task only acts where
    those leave freedom (near singularities) and keeps the QP strictly convex there: a soft
    null-space term.
    """

    def __init__(self, nv: int, gains: PdGains, weight: float = 1e-4):
        self.gains = constant("posture_gains", [weight, gains.kp, gains.kv])
        self.q = Parameter("posture_q", nv)
        self.qd = Parameter("posture_qd", nv)
        self.qdd = Parameter("posture_qdd", nv)
        self.parameters = (self.q, self.qd, self.qdd, self.gains)

    def compute_jacobian(self, terms: ModelTerms) -> Any:
        return casadi.DM.eye(terms.nv)

    def compute_target(self, terms: ModelTerms) -> Any:
        kp, kv = self._gain(1), self._gain(2)
        return self.qdd.symbol + kv * (self.qd.symbol - terms.qd) + kp * (self.q.symbol - terms.q)
