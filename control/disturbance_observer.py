"""Joint-torque disturbance observer: what the nominal model gets wrong, estimated and fed back.

The controller's rigid-body model (eq. 6) is nominal: link masses may be off (a study runs it
20 % heavy), the friction model is smooth where the real joint sticks. Over the last control
period the model says the torque needed for the acceleration that actually happened was

    tau_model = M(q) a + C(q, qd) qd + g(q) + friction(qd) - J^T w          (a = delta qd / dt)

while tau was applied; the difference d = tau - tau_model is the model's error in that state.
Its low-pass filtered estimate d_hat enters the QP's dynamics equality,

    M qdd + h + d_hat - J^T w = tau,

so that the commanded accelerations are realised despite the error and the outer loops keep
the closed-loop behaviour of eq. 13 and eq. 20 (with the exact model d_hat stays near zero and
changes nothing). This is the time-delay estimation / disturbance observer idea; it is stable
while the model's inertia is within a factor 2 of the true one, and the filter time sets how
fast it follows a changing disturbance (and how much velocity noise it passes).
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi
import numpy as np

from forgepath.robots import Robot

from .compiled_function import compiled
from .model_terms import PAYLOAD_SIZE, model_terms


@dataclass(frozen=True)
class ObserverSettings:
    """Attributes:
    enabled: estimate and compensate the disturbance (False: the plain nominal model).
    filter_time: s, time constant of the first-order filter on the raw estimate.
    limit_fraction: the estimate is bounded by this fraction of each joint's torque limit
        (a bad measurement must not take over the command).
    """

    enabled: bool = True
    filter_time: float = 0.02
    limit_fraction: float = 0.3


def model_torque_function(robot: Robot) -> casadi.Function:
    """casadi.Function ``model_torque(q, v, a, wrench_sensor) -> rnea(q, v, a) + friction(v) - J^T w``
    on the nominal model (w: the wrist reading moved to the TCP, world axes)."""
    n = robot.nq
    q, v, a = casadi.SX.sym("q", n), casadi.SX.sym("v", n), casadi.SX.sym("a", n)
    wrench = casadi.SX.sym("wrench_sensor", 6)
    terms = model_terms(robot, q, v, wrench)
    dyn = robot.dynamics()
    tau = dyn.rnea(q, v, a, casadi.DM.zeros(PAYLOAD_SIZE)) + dyn.friction(v) - terms.jacobian.T @ terms.wrench
    return casadi.Function("model_torque", [q, v, a, wrench], [tau], ["q", "v", "a", "wrench_sensor"], ["tau"])


class DisturbanceObserver:
    """Low-pass estimate of tau - tau_model (state: the previous sample and the estimate).

    Args:
        robot: the model the controller runs on.
        torque_max: joint torque limits, N m (n,).
        settings: see ObserverSettings.
        compile: evaluate the model compiled to C (cached).
    """

    def __init__(self, robot: Robot, torque_max: np.ndarray, settings: ObserverSettings = ObserverSettings(),
                 compile: bool = True):  # fmt: skip
        self.settings = settings
        self.bound = settings.limit_fraction * np.asarray(torque_max, dtype=float)
        symbolic = model_torque_function(robot)
        self.function = compiled(symbolic) if compile else symbolic
        n = robot.nq
        self._inputs = [np.zeros(n), np.zeros(n), np.zeros(n), np.zeros(6)]
        self._tau = np.zeros(n)
        self._buffer, self._trigger = self.function.buffer()
        for i, arg in enumerate(self._inputs):
            self._buffer.set_arg(i, memoryview(arg))
        self._buffer.set_res(0, memoryview(self._tau))
        self.n = n
        self.reset()

    def reset(self) -> None:
        self.estimate = np.zeros(self.n)
        self._previous: tuple[float, np.ndarray, np.ndarray, np.ndarray] | None = None

    def update(self, t: float, q: np.ndarray, qd: np.ndarray, wrench: np.ndarray, tau_applied: np.ndarray | None):
        """Take the sample at t (joint state, wrist reading) and the torque applied since the
        previous one (None: unknown, no update); returns the estimate (n,), N m."""
        previous, self._previous = self._previous, (t, q.copy(), qd.copy(), wrench.copy())
        if not self.settings.enabled or previous is None or tau_applied is None:
            return self.estimate
        t0, q0, qd0, wrench0 = previous
        dt = t - t0
        if not dt > 0.0:
            return self.estimate
        q_in, v_in, a_in, w_in = self._inputs
        q_in[:], v_in[:], w_in[:] = q0, qd0, wrench0
        a_in[:] = (qd - qd0) / dt
        self._trigger()
        raw = tau_applied - self._tau
        if np.all(np.isfinite(raw)):
            self.estimate = self.estimate + dt / (self.settings.filter_time + dt) * (raw - self.estimate)
            self.estimate = np.clip(self.estimate, -self.bound, self.bound)
        return self.estimate
