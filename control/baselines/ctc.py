"""Joint-space computed torque control: the model-based baseline.

    tau = M(q) (qdd_ref + kv (qd_ref - qd) + kp (q_ref - q)) + C(q, qd) qd + g(q) + friction(qd)
        = rnea(q, qd, qdd_cmd, payload) + friction(qd)

with the robot's generated RNEA (one compiled CasADi call). Without model error each joint
follows e'' + kv e' + kp e = 0. No force control and no F/T sensor: the payload is in the model
only when it is known (``known_payload``), otherwise it is a disturbance, as are contact forces.
"""

from __future__ import annotations

import casadi
import numpy as np

from forgepath.control.baselines.position_hold import HoldsPositionOnStop, PositionHold
from forgepath.control.cell.signals import Measurement, Reference
from forgepath.control.hybrid.compiled_function import bind_buffers, compiled
from forgepath.control.hybrid.gains import JointPdGains
from forgepath.control.hybrid.model_terms import PAYLOAD_SIZE
from forgepath.control.registry import ControllerOptionError, pop_model_errors
from forgepath.robots import Robot


def computed_torque_function(robot: Robot) -> casadi.Function:
    """casadi.Function ``computed_torque(q, v, a, payload) -> rnea(q, v, a, payload) + friction(v)``."""
    dyn = robot.dynamics()
    n = robot.nq
    q, v, a = casadi.SX.sym("q", n), casadi.SX.sym("v", n), casadi.SX.sym("a", n)
    payload = casadi.SX.sym("payload", PAYLOAD_SIZE)
    tau = dyn.rnea(q, v, a, payload) + dyn.friction(v)
    return casadi.Function("computed_torque", [q, v, a, payload], [tau], ["q", "v", "a", "payload"], ["tau"])


class ComputedTorque(HoldsPositionOnStop):
    """Joint-space computed torque (state: only the buffers of the compiled model).

    Args:
        robot: the model the controller runs on.
        gains: per-joint PD gains of the outer loop (1/s^2, 1/s).
        known_payload: use the reference's payload in the model (else none).
        compile: evaluate the model compiled to C (cached).
    """

    def __init__(self, robot: Robot, gains: JointPdGains, known_payload: bool = False, compile: bool = True):
        self.robot = robot
        self.gains = gains
        self.kp = np.array(gains.kp)
        self.kv = np.array(gains.kv)
        self.known_payload = known_payload
        self.torque_max = np.asarray(robot.limits.torque_max, dtype=float)
        symbolic = computed_torque_function(robot)
        self.function = compiled(symbolic) if compile else symbolic
        n = robot.nq
        self._inputs = [np.zeros(n), np.zeros(n), np.zeros(n), np.zeros(PAYLOAD_SIZE)]
        self._tau = np.zeros(n)
        self._buffer, self._trigger = bind_buffers(self.function, self._inputs, [self._tau])
        self.hold = PositionHold()
        self.last_info: dict = {}

    def reset(self) -> None:
        self.hold.reset()
        self.last_info = {}

    def compute(self, t: float, state: Measurement, reference: Reference) -> np.ndarray:
        """Joint torques (N m), clipped to the torque limits."""
        reference = self.hold.reference(t, state, reference)
        q, qd = np.asarray(state.q, dtype=float), np.asarray(state.qd, dtype=float)
        command = reference.qdd + self.kv * (reference.qd - qd) + self.kp * (reference.q - q)
        self._inputs[0][:] = q
        self._inputs[1][:] = qd
        self._inputs[2][:] = command
        self._inputs[3][:] = reference.payload if self.known_payload else 0.0
        self._trigger()
        tau = np.where(np.isfinite(self._tau), self._tau, 0.0)
        clipped = np.clip(tau, -self.torque_max, self.torque_max)
        self.last_info = {"saturated": int(np.count_nonzero(clipped != tau)), **self.hold.info()}
        return clipped


def make_ctc(plan, options: dict) -> ComputedTorque:
    """Registry factory: options ``gains`` ({"natural_frequency": w, "damping_ratio": z} or
    per-joint {"kp": [...], "kv": [...]}), ``model_mass_scale`` (links heavier by this factor
    in the controller's model), ``known_payload`` (bool); ``stiffness_scale`` is accepted and
    has no effect (no force control)."""
    from forgepath.control.hybrid.model_error import with_scaled_link_masses

    options = dict(options or {})
    gains_options = dict(options.pop("gains", {}) or {})
    model = pop_model_errors(options)
    if options:
        raise ControllerOptionError(
            f"unknown ctc option(s) {sorted(options)}; known: gains, model_mass_scale, known_payload"
        )
    n = plan.robot.nq
    try:
        if "kp" in gains_options or "kv" in gains_options:
            gains = JointPdGains(kp=gains_options["kp"], kv=gains_options["kv"])
        else:
            gains = JointPdGains.uniform(n, float(gains_options.get("natural_frequency", 20.0)),
                                         float(gains_options.get("damping_ratio", 1.0)))  # fmt: skip
    except (KeyError, TypeError, ValueError) as exc:
        raise ControllerOptionError(f"ctc gains: {exc!s} (give kp and kv per joint, or natural_frequency)") from None
    return ComputedTorque(with_scaled_link_masses(plan.robot, model.mass_scale), gains, model.known_payload)


def _register() -> None:
    from forgepath.control.registry import register

    register("ctc")(make_ctc)


_register()
