"""Joint torques a trajectory needs: numeric Pinocchio RNEA with the payload, plus friction.

Planning checks torques far more often than control does (tens of thousands of samples per
check), so this stays numeric instead of calling the robot's generated CasADi functions, whose
first use compiles C++ for minutes (and whose CasADi virtual machine takes about 5 us per
sample). It is the same model: Pinocchio's RNEA on ``robot.model`` (armature included), the
payload added at the tool frame, and the friction law of ``forgepath.robots.dynamics``
(viscous + tanh-smoothed Coulomb, joint side). Many samples at once go through
``chain_dynamics.SerialChain`` (the same recursion, vectorized over the samples); single
samples, and models it does not handle, through ``pin.rnea``.

In contact, the arm also holds the force the surface presses back with: -J^T f at the TCP
(``contact_torque``), computed by the same recursion as the gravity torque of a unit point
mass at the TCP under a "gravity" of f (a model without the links' inertias).
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pinocchio as pin

import forgepath.robots as fr
from forgepath.planning.timing.chain_dynamics import SerialChain
from forgepath.robots.dynamics import FRICTION_SMOOTHING
from forgepath.robots.payload import PAYLOAD_SIZE


def payload_parameters(payload: fr.Payload | np.ndarray | None) -> np.ndarray:
    """The 10 dynamic parameters of `payload` (a Payload, a 10-vector, or None for none)."""
    if payload is None:
        return np.zeros(PAYLOAD_SIZE)
    if isinstance(payload, fr.Payload):
        return payload.dynamic_parameters()
    params = np.asarray(payload, dtype=float).reshape(-1)
    if params.shape != (PAYLOAD_SIZE,):
        raise ValueError(f"payload parameters must be a 10-vector, got shape {params.shape}")
    return params


def end_payloads(start: np.ndarray, end: np.ndarray) -> list[np.ndarray]:
    """The payloads whose torque limits bound every payload between `start` and `end` (torque
    is linear in the parameters): both ends, or one when they are equal."""
    return [start] if np.array_equal(start, end) else [start, end]


def contact_force_vectors(forces) -> tuple[np.ndarray, ...]:
    """Contact forces (N, world axes, on the tool at the TCP) as (3,) float arrays."""
    return tuple(np.asarray(f, dtype=float).reshape(3) for f in forces)


class InverseDynamics:
    """tau = RNEA(q, qd, qdd; payload) + friction(qd) for one robot, N m joint side.

    Holds one numeric Pinocchio model (and its SerialChain) per payload seen, cached by the 10
    parameters, so evaluating the same payload again costs no model copy.
    """

    def __init__(self, robot: fr.Robot, friction: bool = True):
        self.robot = robot
        self.friction = friction
        self._models: dict[bytes, tuple[pin.Model, pin.Data, SerialChain | None]] = {}
        self._point_mass: tuple[pin.Model, pin.Data, SerialChain | None] | None = None

    def _model(self, params: np.ndarray) -> tuple[pin.Model, pin.Data, SerialChain | None]:
        key = np.round(params, 12).tobytes()
        if key not in self._models:
            payload = fr.Payload.none() if params[0] == 0.0 else fr.Payload.from_dynamic_parameters(params)
            model = self.robot.model_with_payload(payload)
            self._models[key] = (model, model.createData(), SerialChain.from_model(model))
        return self._models[key]

    def rnea_function(self, payload: fr.Payload | np.ndarray | None):
        """(q, qd, qdd) -> rigid-body torque with `payload`, no friction (toppra's inv_dyn)."""
        model, data, _ = self._model(payload_parameters(payload))
        return lambda q, qd, qdd: pin.rnea(model, data, q, qd, qdd).copy()

    def rnea(self, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray, payload: fr.Payload | np.ndarray | None = None):
        """Rigid-body torques (m, n) for samples (m, n) with one payload, no friction."""
        model, data, chain = self._model(payload_parameters(payload))
        q, qd, qdd = (np.atleast_2d(np.asarray(x, dtype=float)) for x in (q, qd, qdd))
        if chain is not None and len(q) > 1:
            return chain.rnea(q, qd, qdd)
        return np.array([pin.rnea(model, data, a, b, c) for a, b, c in zip(q, qd, qdd)]).reshape(q.shape)

    def rnea_terms(self, q: np.ndarray, dq: np.ndarray, ddq: np.ndarray, payload=None, contact_force=None):
        """Along a path q(s): the rigid-body torque is A sddot + B sdot^2 + C with A = RNEA(q, 0,
        q') - C, B = RNEA(q, q', q'') - C, C = RNEA(q, 0, 0) (gravity) plus, given a
        `contact_force`, the torque that holds it (``contact_torque``); each (m, n)."""
        zero = np.zeros_like(q)
        c = self.rnea(q, zero, zero, payload)
        a, b = self.rnea(q, zero, dq, payload) - c, self.rnea(q, dq, ddq, payload) - c
        return a, b, (c if contact_force is None else c + self.contact_torque(q, contact_force))

    def contact_torque(self, q: np.ndarray, force: np.ndarray) -> np.ndarray:
        """The joint torques (m, n) that hold `force` (3,), N, world axes, exerted on the tool at
        the TCP by the surroundings (a surface pressed on pushes back along its normal): -J^T f,
        J the TCP's linear Jacobian (LOCAL_WORLD_ALIGNED), at samples q (m, n).

        It is the gravity torque of a unit point mass at the TCP under a gravity of f (RNEA at
        rest gives -J^T m g for a mass m under gravity g), so the batched recursion computes it."""
        if self._point_mass is None:
            model = self.robot.model.copy()
            for j in range(model.njoints):
                model.inertias[j] = pin.Inertia.Zero()
            model.armature[:] = 0.0
            tool = model.frames[self.robot.tool_frame_id]
            model.inertias[tool.parentJoint] = pin.Inertia(1.0, tool.placement.translation, np.zeros((3, 3)))
            self._point_mass = (model, model.createData(), SerialChain.from_model(model))
        model, data, chain = self._point_mass
        force = np.asarray(force, dtype=float).reshape(3)
        q = np.atleast_2d(np.asarray(q, dtype=float))
        zero = np.zeros_like(q)
        if chain is not None:
            return dataclasses.replace(chain, gravity=force).rnea(q, zero, zero)
        model.gravity = pin.Motion(force, np.zeros(3))
        return np.array([pin.computeGeneralizedGravity(model, data, x) for x in q]).reshape(q.shape)

    def friction_torque(self, qd: np.ndarray) -> np.ndarray:
        """Viscous + smoothed Coulomb friction torque for joint velocities qd (..., n), N m."""
        if not self.friction:
            return np.zeros_like(qd)
        return self.robot.friction_viscous * qd + self.robot.friction_coulomb * np.tanh(qd / FRICTION_SMOOTHING)

    def torque(
        self,
        q: np.ndarray,
        qd: np.ndarray,
        qdd: np.ndarray,
        payload: fr.Payload | np.ndarray | None = None,
    ) -> np.ndarray:
        """Joint torques (m, n) for samples q, qd, qdd (m, n) carrying one payload."""
        qd = np.atleast_2d(qd)
        return self.rnea(q, qd, qdd, payload) + self.friction_torque(qd)

    def torque_varying_payload(
        self,
        q: np.ndarray,
        qd: np.ndarray,
        qdd: np.ndarray,
        payload_start: np.ndarray,
        payload_end: np.ndarray,
        fraction: np.ndarray,
    ) -> np.ndarray:
        """Joint torques (m, n) while the payload goes linearly from `payload_start` to
        `payload_end` (10-vectors); sample k carries start + fraction[k] (end - start). No
        contact force (add ``contact_torque``).

        Exact, not an approximation: RNEA is linear in the dynamic parameters, so the torque
        with the blended payload is the same blend of the torques with the two end payloads.
        """
        start = payload_parameters(payload_start)
        end = payload_parameters(payload_end)
        tau_start = self.torque(q, qd, qdd, start)
        if np.array_equal(start, end):
            return tau_start
        tau_end = self.torque(q, qd, qdd, end)
        fraction = np.asarray(fraction, dtype=float).reshape(-1, 1)
        return tau_start + fraction * (tau_end - tau_start)
