"""Independent joint PID control: the paper's baseline (each joint a separate SISO loop).

    tau_i = kp_i e_i + ki_i int(e_i) dt + kd_i de_i/dt,   e = q_ref - q,  de/dt = qd_ref - qd

No model, no coupling, no force control: contact forces, gravity and the payload are
disturbances that the integral action works off. Anti-windup by conditional integration: the
integral does not grow while the joint's torque is saturated in the direction the error
pushes it, and its contribution is bounded by the torque limit, so a long saturation does not
leave an integral to unwind afterwards.
"""

from __future__ import annotations

import numpy as np

from forgepath.control.baselines.position_hold import HoldsPositionOnStop, PositionHold
from forgepath.control.cell.signals import Measurement, Reference
from forgepath.control.hybrid.gains import PidGains
from forgepath.control.registry import MODEL_OPTIONS, ControllerOptionError, pop_model_errors
from forgepath.robots import Robot


def default_pid_gains(robot: Robot, q: np.ndarray, bandwidth: float = 20.0) -> PidGains:
    """PID gains from each joint's own inertia at configuration `q` (mass-matrix diagonal,
    armature included): a critically damped PD at `bandwidth` rad/s with a slower integral."""
    import pinocchio as pin

    data = robot.model.createData()
    inertia = np.diag(pin.crba(robot.model, data, np.asarray(q, dtype=float))).copy()
    return PidGains.from_inertia(inertia, bandwidth=bandwidth)


class JointPid(HoldsPositionOnStop):
    """Independent joint PID with anti-windup (state: the integrals and the last time).

    Args:
        gains: per-joint gains.
        torque_max: joint torque limits, N m (n,); the output is clipped to them.
    """

    def __init__(self, gains: PidGains, torque_max: np.ndarray):
        self.gains = gains
        self.kp = np.array(gains.kp)
        self.ki = np.array(gains.ki)
        self.kd = np.array(gains.kd)
        self.torque_max = np.asarray(torque_max, dtype=float)
        if not (len(self.kp) == len(self.torque_max)):
            raise ValueError(f"gains for {len(self.kp)} joints, torque limits for {len(self.torque_max)}")
        # The integral term alone may not exceed the torque limit.
        with np.errstate(divide="ignore"):
            self.integral_max = np.where(self.ki > 0, self.torque_max / self.ki, 0.0)
        self.hold = PositionHold()
        self.reset()

    def reset(self) -> None:
        self.hold.reset()
        self.integral = np.zeros_like(self.kp)
        self._last_t: float | None = None
        self.last_info: dict = {}

    def compute(self, t: float, state: Measurement, reference: Reference) -> np.ndarray:
        """Joint torques (N m) from the joint errors."""
        reference = self.hold.reference(t, state, reference)
        error = np.asarray(reference.q, dtype=float) - np.asarray(state.q, dtype=float)
        error_rate = np.asarray(reference.qd, dtype=float) - np.asarray(state.qd, dtype=float)
        dt = 0.0 if self._last_t is None else max(t - self._last_t, 0.0)
        self._last_t = t
        unsaturated = self.kp * error + self.ki * self.integral + self.kd * error_rate
        tau = np.clip(unsaturated, -self.torque_max, self.torque_max)
        # Integrate unless saturated with the error pushing further into saturation.
        winding_up = (tau != unsaturated) & (np.sign(error) == np.sign(unsaturated))
        self.integral = np.where(winding_up, self.integral, self.integral + error * dt)
        self.integral = np.clip(self.integral, -self.integral_max, self.integral_max)
        tau = np.where(np.isfinite(tau), tau, 0.0)
        self.last_info = {"saturated": int(np.count_nonzero(tau != unsaturated)), **self.hold.info()}
        return tau


def make_pid(plan, options: dict) -> JointPid:
    """Registry factory: options ``gains`` = {"kp": [...], "ki": [...], "kd": [...]} (per joint)
    or {"bandwidth": w} for the inertia-based defaults at the plan's start. The model errors
    (``model_mass_scale``, ``stiffness_scale``, ``known_payload``) are accepted, checked, and
    have no effect: PID uses no model of the robot, the payload or the environment."""
    options = dict(options or {})
    gains_options = dict(options.pop("gains", {}) or {})
    pop_model_errors(options)
    if options:
        raise ControllerOptionError(
            f"unknown pid option(s) {sorted(options)}; known: gains, {', '.join(MODEL_OPTIONS)}"
        )
    unknown = set(gains_options) - {"kp", "ki", "kd", "bandwidth"}
    if unknown:
        raise ControllerOptionError(f"unknown pid gain(s) {sorted(unknown)}; known: kp, ki, kd, bandwidth")
    q0 = plan.trajectory.sample(np.array([0.0]))[0][0]
    try:
        gains = default_pid_gains(plan.robot, q0, float(gains_options.pop("bandwidth", 20.0)))
        if gains_options:
            gains = PidGains(**{k: gains_options.get(k, getattr(gains, k)) for k in ("kp", "ki", "kd")})
    except (TypeError, ValueError) as exc:
        raise ControllerOptionError(f"pid gains: {exc}") from None
    return JointPid(gains, plan.robot.limits.torque_max)


def _register() -> None:
    from forgepath.control.registry import register

    register("pid")(make_pid)


_register()
