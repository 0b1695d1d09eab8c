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

from forgepath.control.hybrid.model_terms import model_terms
from forgepath.robots import Robot
from forgepath.robots.payload import PAYLOAD_SIZE


@dataclass(frozen=True)
class ObserverSettings:
    """Attributes:
    enabled: estimate and compensate the disturbance (False: the plain nominal model).
    filter_time: s, time constant of the first-order filter on the raw estimate.
    limit_fraction: the estimate is bounded by this fraction of each joint's torque limit
        (a bad measurement must not take over the command).
    friction_presliding: rad. Near rest, the model's Coulomb friction is fed forward in the
        direction the reference last moved, which turns over this much of the reference's
        motion (20 urad: about 20 um at the tool), so that the observer need not wind up a
        joint's breakaway torque while it sticks (the wrist hunted at slow speeds). 0: off.
        The C step's ``friction_feedforward`` has the law.
    """

    enabled: bool = True
    filter_time: float = 0.02
    limit_fraction: float = 0.3
    friction_presliding: float = 2e-5


def model_torque(robot: Robot, q, v, a, wrench_sensor):
    """rnea(q, v, a) + friction(v) - J^T w on the nominal model (CasADi expressions; w: the
    wrist reading moved to the TCP, world axes): the torque the model says `a` needed."""
    terms = model_terms(robot, q, v, wrench_sensor)
    dyn = robot.dynamics()
    return dyn.rnea(q, v, a, casadi.DM.zeros(PAYLOAD_SIZE)) + dyn.friction(v) - terms.jacobian.T @ terms.wrench


def observer_update_function(robot: Robot) -> casadi.Function:
    """casadi.Function ``observer_update(q0, v0, wrench0, wrench1, v, dt, tau, estimate,
    filter_time, bound) -> (estimate_next, estimate_next_at_end)``: one step of the filtered
    estimate from the previous sample (q0, v0, wrench0), the velocity now and the torque applied
    over the dt (s) between them, bounded by +-bound (n,); filter_time (s) and bound are the
    settings (ObserverSettings). ``estimate_next_at_end`` is the same step with the reading at
    the interval's end (wrench1) in the model, for the collision rule (the C step's
    fpc_observer_update says why); the two share everything but the J^T w term."""
    n = robot.nq
    q0, v0, v = casadi.SX.sym("q0", n), casadi.SX.sym("v0", n), casadi.SX.sym("v", n)
    wrench0, wrench1, dt = casadi.SX.sym("wrench0", 6), casadi.SX.sym("wrench1", 6), casadi.SX.sym("dt")
    tau, estimate = casadi.SX.sym("tau", n), casadi.SX.sym("estimate", n)
    filter_time, bound = casadi.SX.sym("filter_time"), casadi.SX.sym("bound", n)

    def updated(wrench):
        raw = tau - model_torque(robot, q0, v0, (v - v0) / dt, wrench)
        step = estimate + dt / (filter_time + dt) * (raw - estimate)
        return casadi.fmin(casadi.fmax(step, -bound), bound)

    both = casadi.cse(casadi.vertcat(updated(wrench0), updated(wrench1)))  # one kinematics and RNEA
    names = ["q0", "v0", "wrench0", "wrench1", "v", "dt", "tau", "estimate", "filter_time", "bound"]
    return casadi.Function("observer_update", [q0, v0, wrench0, wrench1, v, dt, tau, estimate, filter_time, bound],
                           [both[:n], both[n:]], names, ["estimate_next", "estimate_next_at_end"])  # fmt: skip
