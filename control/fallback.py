"""What the hybrid controller does when its QP fails: a defined, finite, limited torque.

Two stages, both computed from the controller's own model terms and the measured wrench:

1. Damped hold, from the first failed step: tau = h - J^T w - M kd qd (compensate gravity,
   friction, Coriolis and the wrench beyond the sensor, and brake every joint with the rate
   kd), clipped to the torque limits. It needs no solver, so it is always available; a single
   failed solve (a hiccup of the solver) costs one step of it and the QP is tried again next
   step.
2. Stop within limits, after ``failures_before_stop`` consecutive failures: a Ruckig stop
   trajectory from the measured state to standstill, fitted to the torque limits by planning
   (``forgepath.planning.ruckig_moves.stop``), tracked in joint space by computed torque and
   then held. This stage latches until ``reset()``: a QP that keeps failing means the plan
   and the robot no longer agree, and restarting is the operator's decision.

Whatever happens, the torque is finite: non-finite terms are replaced (by the damped hold, then
by zero) before anything leaves the controller.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

import numpy as np

from forgepath.robots import Robot

from .gains import PdGains
from .model_terms import ModelTerms

logger = logging.getLogger(__name__)


@dataclass(frozen=True)
class FallbackSettings:
    """Settings of the fallback.

    Attributes:
        hold_damping: 1/s, braking rate of the damped hold (joint velocities decay as
            exp(-hold_damping t) while the torques suffice).
        failures_before_stop: consecutive failed QP steps before the stop trajectory starts.
        stop_gains: joint PD gains tracking the stop trajectory.
    """

    hold_damping: float = 20.0
    failures_before_stop: int = 5
    stop_gains: PdGains = PdGains.critically_damped(20.0)


def finite_or(tau: np.ndarray, replacement: np.ndarray) -> np.ndarray:
    """`tau` where finite, `replacement` elsewhere (and 0 where that is not finite either)."""
    tau = np.where(np.isfinite(tau), tau, replacement)
    return np.where(np.isfinite(tau), tau, 0.0)


def plausible_payload(parameters: np.ndarray) -> np.ndarray:
    """A physically valid payload close to `parameters` (an estimate may not be one): the
    parameters themselves if they are, else their mass (>= 0) and centre of mass with a
    compact body's inertia, for the stop's torque fit."""
    from forgepath.robots import Payload, RobotError

    parameters = np.asarray(parameters, dtype=float)
    try:
        return Payload.from_dynamic_parameters(parameters).dynamic_parameters()
    except (RobotError, ValueError):
        mass = max(float(parameters[0]), 0.0)
        if not np.isfinite(mass) or mass == 0.0:
            return np.zeros(10)
        com = np.clip(parameters[1:4] / mass, -1.0, 1.0)
        return Payload(mass=mass, com=tuple(com)).dynamic_parameters()


class SafeFallback:
    """Damped hold, then a stop within limits (state: failure count, the stop trajectory).

    Args:
        robot: the robot the controller models (for the stop's torque fit).
        torque_max: joint torque limits, N m (n,).
        settings: see FallbackSettings.
    """

    def __init__(self, robot: Robot, torque_max: np.ndarray, settings: FallbackSettings = FallbackSettings()):
        self.robot = robot
        self.torque_max = np.asarray(torque_max, dtype=float)
        self.settings = settings
        self.reset()

    def reset(self) -> None:
        self.consecutive_failures = 0
        self.total_failures = 0
        self.stop_piece = None
        self.stop_start = 0.0
        self.stop_failed = False  # planning the stop failed: the damped hold stays on

    @property
    def stopping(self) -> bool:
        """True once the stop trajectory has been engaged (latched until reset)."""
        return self.stop_piece is not None

    def clip(self, tau: np.ndarray) -> np.ndarray:
        return np.clip(tau, -self.torque_max, self.torque_max)

    def damped_hold(self, terms: ModelTerms, wrench: np.ndarray) -> np.ndarray:
        """tau = h - J^T w - M kd qd, clipped; w the wrench on the arm at the TCP (world)."""
        brake = terms.mass_matrix @ (-self.settings.hold_damping * terms.qd)
        tau = terms.bias - terms.jacobian.T @ wrench + brake
        hold = finite_or(tau, terms.bias)
        return self.clip(hold)

    def record_success(self) -> None:
        self.consecutive_failures = 0

    def torque(
        self, t: float, terms: ModelTerms, wrench: np.ndarray, qdd: np.ndarray, payload: np.ndarray
    ) -> np.ndarray:
        """The fallback torque after a failed step (or while stopping), N m, finite, limited.

        Args:
            t: time, s.
            terms: model at the measured state.
            wrench: wrench on the arm at the TCP, world axes (as in the dynamics equality).
            qdd: the current joint acceleration estimate (start of the stop), rad/s^2.
            payload: the payload the controller assumes (10,), for the stop's torque fit.
        """
        if not self.stopping:
            self.consecutive_failures += 1
            self.total_failures += 1
            if self.consecutive_failures >= self.settings.failures_before_stop and not self.stop_failed:
                self._engage_stop(t, terms, qdd, payload)
        if self.stopping:
            return self._track_stop(t, terms, wrench)
        return self.damped_hold(terms, wrench)

    def _engage_stop(self, t: float, terms: ModelTerms, qdd: np.ndarray, payload: np.ndarray) -> None:
        from forgepath.planning.ruckig_moves import JointState, stop

        try:
            qdd = np.where(np.isfinite(qdd), qdd, 0.0)
            self.stop_piece = stop(self.robot, JointState(terms.q, terms.qd, qdd), plausible_payload(payload))
            self.stop_start = t
            logger.warning("QP failed %d steps in a row at t=%.4f s: stopping within limits in %.3f s",
                           self.consecutive_failures, t, self.stop_piece.duration)  # fmt: skip
        except Exception as exc:  # any failure to plan the stop leaves the damped hold on
            logger.error("stop trajectory failed at t=%.4f s (%s); keeping the damped hold", t, exc)
            self.stop_piece = None
            self.stop_failed = True

    def _track_stop(self, t: float, terms: ModelTerms, wrench: np.ndarray) -> np.ndarray:
        q, qd, qdd = (x[0] for x in self.stop_piece.sample(np.array([t - self.stop_start])))
        g = self.settings.stop_gains
        command = qdd + g.kv * (qd - terms.qd) + g.kp * (q - terms.q)
        tau = terms.mass_matrix @ command + terms.bias - terms.jacobian.T @ wrench
        return self.clip(finite_or(tau, self.damped_hold(terms, wrench)))
