"""Online estimation of the payload from the wrist F/T sensor, to take its wrench out of the
reading before the force loop sees it.

Choice: recursive least squares on the sensor wrench with the wrench regressor of one rigid
body, not on the joint torques with the payload regressor of the arm. The wrench a payload
exerts on the flange depends only on its own 10 inertial parameters and on the tool's motion:

    w_tool = -Y(v, a - g) p          (tool frame, torque about the TCP, free motion)

with Y the body regressor (I a + v x* I v = Y(v, a) p, Pinocchio's ``bodyRegressor``), v and
a the tool's spatial velocity and acceleration in the tool frame and g gravity. The arm's own
model does not enter: the joint-torque residual tau - rnea(q, qd, qdd, 0) = Y_arm p would
attribute every error of the arm model (a link 20 % heavier, friction) to the payload, which
is exactly what the controller must be robust to; the wrench equation is exact kinematics.

Estimation runs only in free motion (a contact wrench would be taken for payload) and
rejects samples whose residual is as large as a contact would make once the estimate has
converged. Both sides of the regression pass through the same first-order low-pass filter:
a linear filter of Y p is (filtered Y) p for a constant p, so the regression stays exact while
the noise of the finite-difference acceleration is filtered. A forgetting factor follows slow
changes (a ladle emptying, a part picked up); the covariance is bounded so that directions
the motion does not excite (inertia about the vertical when the tool always points down) do
not wind up. Parameters the motion does not excite stay at the prior, which is harmless: they
are the ones that do not change the wrench in that motion either.
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi
import numpy as np

from forgepath.robots.payload import PAYLOAD_SIZE


def _skew(x):
    return casadi.vertcat(
        casadi.horzcat(0.0, -x[2], x[1]),
        casadi.horzcat(x[2], 0.0, -x[0]),
        casadi.horzcat(-x[1], x[0], 0.0),
    )


def _inertia_product(x):
    """(3, 6) L(x) with I x = L(x) [Ixx, Ixy, Iyy, Ixz, Iyz, Izz] (Pinocchio's order)."""
    return casadi.vertcat(
        casadi.horzcat(x[0], x[1], 0.0, x[2], 0.0, 0.0),
        casadi.horzcat(0.0, x[0], x[1], 0.0, x[2], 0.0),
        casadi.horzcat(0.0, 0.0, 0.0, x[0], x[1], x[2]),
    )


def body_wrench_regressor(velocity, acceleration):
    """(6, 10) Y with I a + v x* (I v) = Y p for a rigid body of dynamic parameters p
    (CasADi expressions of CasADi symbols).

    Args:
        velocity: spatial velocity [v, w] of the body frame, in that frame (6,).
        acceleration: spatial acceleration [a, alpha] of the body frame, in that frame (6,);
            subtract gravity (a - g) to include the weight.

    Same as ``pinocchio.bodyRegressor`` (checked in tests), written out with
    I a = [m a + alpha x h ; I alpha + h x a] and v x* (I v) for h = m c, so that
    CasADi can generate it together with the rest of the controller.
    """
    v, w = velocity[:3], velocity[3:]
    a, alpha = acceleration[:3], acceleration[3:]
    skew_w = _skew(w)
    force = casadi.horzcat(a + casadi.cross(w, v), _skew(alpha) + skew_w @ skew_w, casadi.SX.zeros(3, 6))
    torque = casadi.horzcat(
        casadi.SX.zeros(3, 1), _skew(casadi.cross(v, w) - a), _inertia_product(alpha) + skew_w @ _inertia_product(w)
    )
    return casadi.vertcat(force, torque)


def payload_wrench_regressor(rotation, twist, accel, gravity):
    """(6, 10) Phi with Phi p = the wrench a payload of parameters p exerts on the flange, in
    the tool frame, torque about the TCP: minus the body regressor at the tool's motion with
    gravity (CasADi expressions).

    Args:
        rotation: tool rotation in the world frame (3, 3).
        twist, accel: tool twist and classical acceleration (6, LOCAL_WORLD_ALIGNED at the TCP).
        gravity: gravity acceleration in the world frame, m/s^2 (3,).
    """
    R = rotation
    v = R.T @ twist[:3]
    w = R.T @ twist[3:]
    # Pinocchio's spatial acceleration: the classical linear acceleration minus w x v.
    a = R.T @ (accel[:3] - gravity) - casadi.cross(w, v)
    alpha = R.T @ accel[3:]
    return -body_wrench_regressor(casadi.vertcat(v, w), casadi.vertcat(a, alpha))


@dataclass(frozen=True)
class EstimatorSettings:
    """Recursive least squares settings.

    Attributes:
        prior_std: standard deviation of the prior on [m (kg), m c (kg m), I (kg m^2)]: how
            far the payload may be from the prior (zero: nothing carried) before data.
        forgetting_time: s, memory of the estimator (forgetting factor 1 - dt / time).
        filter_time: s, time constant of the low-pass filter on both sides of the regression.
        force_noise, torque_noise: N and N m, measurement noise that weighs the rows.
        outlier_force: N; once `warmup_time` of data has been used, samples whose force
            residual exceeds this are rejected (an unexpected contact, a collision).
        warmup_time: s of accepted data before outliers are rejected.
        update_period: s between estimator updates (filters run every step); the payload
            changes slowly, so updating at a few hundred Hz saves controller time.
    """

    prior_std: tuple[float, float, float] = (50.0, 10.0, 1.0)
    forgetting_time: float = 5.0
    filter_time: float = 0.01
    force_noise: float = 1.0
    torque_noise: float = 0.1
    outlier_force: float = 20.0
    warmup_time: float = 0.5
    update_period: float = 0.004


def rls_update_function() -> casadi.Function:
    """casadi.Function ``rls_update(estimate, covariance, Phi, y, forgetting, trace_limit)``
    -> (estimate, covariance, residual): one recursive least-squares step for the block of
    measurements y ~ Phi p (6 rows), with forgetting factor lambda:

        K = P Phi^T (lambda I + Phi P Phi^T)^-1,   p += K (y - Phi p),   P = (P - K Phi P) / lambda,

    P symmetrized and scaled down to `trace_limit` when its trace exceeds it. Written as CasADi
    expressions: the C step calls it compiled (fp_rls_update)."""
    estimate = casadi.SX.sym("estimate", PAYLOAD_SIZE)
    P = casadi.SX.sym("covariance", PAYLOAD_SIZE, PAYLOAD_SIZE)
    Phi = casadi.SX.sym("Phi", 6, PAYLOAD_SIZE)
    y = casadi.SX.sym("y", 6)
    forgetting = casadi.SX.sym("forgetting")
    trace_limit = casadi.SX.sym("trace_limit")
    residual = y - Phi @ estimate
    PPhiT = P @ Phi.T
    innovation = forgetting * casadi.SX.eye(6) + Phi @ PPhiT
    gain = casadi.solve(innovation, PPhiT.T).T
    updated = (P - gain @ PPhiT.T) / forgetting
    updated = 0.5 * (updated + updated.T)
    trace = casadi.trace(updated)
    updated = updated * casadi.if_else(trace > trace_limit, trace_limit / trace, 1.0)
    return casadi.Function("rls_update", [estimate, P, Phi, y, forgetting, trace_limit],
                           [estimate + gain @ residual, updated, residual],
                           ["estimate", "covariance", "Phi", "y", "forgetting", "trace_limit"],
                           ["estimate_next", "covariance_next", "residual"])  # fmt: skip


def prior_covariance(settings: EstimatorSettings) -> np.ndarray:
    """Covariance of the prior, (10, 10) diagonal: how far the payload may be from the prior."""
    m_std, c_std, i_std = settings.prior_std
    return np.diag(np.array([m_std] + [c_std] * 3 + [i_std] * 6) ** 2)


def row_weight(settings: EstimatorSettings) -> np.ndarray:
    """Weights of the 6 wrench rows in the regression, 1 / noise (1/N, 1/(N m))."""
    return 1.0 / np.array([settings.force_noise] * 3 + [settings.torque_noise] * 3)
