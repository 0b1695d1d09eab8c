"""The rigid-body dynamics of the arm as the QP's equality constraint (paper eq. 6).

    M(q) qdd + V_m(q, qd) qd + N(q, qd) + J^T(q) f = tau                        (eq. 6)

The model is the arm up to the wrist force/torque sensor; what lies beyond it (tool, payload,
and the contact) acts on the arm through the sensor's wrench, which is measured. With w the
wrench the tool side exerts on the arm side (Measurement.wrench, moved to the TCP in world
axes), f = -w is what the arm exerts on its "environment", and eq. 6 reads

    [M  -I] [qdd; tau] = -(C qd + g + friction) - d_hat + J^T w,

with d_hat the model error a disturbance observer estimates (zero with the exact model).

On a contact stiffer than the force loop can follow, the step replaces part of the measured
normal contact force in w by the force it commands (``force_offset``, docs/force_control.md):
the arm then applies that force instead of compensating, one period late, a reading that
rises as fast as the stiff spring lets it (a positive feedback that runs away beyond
k_e T^2 / 2 > m_eff).

Writing the equality with the measured wrench is what makes the motion loop independent of
the payload: its weight and inertia reach the arm only through the sensor, so they are
compensated as measured (one control period late for the inertial part, a delayed feedback of
gain below 1 since the payload is lighter than the arm's reflected inertia). Only the force
loop needs the payload's own wrench taken out of the reading (control/hybrid/payload_estimation.py).
"""

from __future__ import annotations

import casadi
import numpy as np

from forgepath.control.hybrid.limits import Constraint
from forgepath.control.hybrid.model_terms import ModelTerms


class RigidBodyDynamics:
    """Equality rows [M -I] x = -h + J^T w over x = [qdd, tau] (n rows), CasADi expressions."""

    def __init__(self, nv: int):
        self.nv = nv
        structure = np.zeros((nv, 2 * nv), dtype=bool)
        structure[:, :nv] = True  # M is dense in general: keep every entry in the sparsity
        structure[:, nv:] = np.eye(nv, dtype=bool)
        self.structure = structure

    def compute_qp_equality(self, terms: ModelTerms, disturbance=None, force_offset=None) -> Constraint:
        """Rows for the state of `terms`, whose ``wrench`` (6,) [force (N), torque (N m)] is
        what the tool side exerts on the arm, at the TCP, world axes. `disturbance` (n,), N m,
        is the estimated model error d_hat added to the bias (control/hybrid/disturbance_observer.py).
        `force_offset` (3,), N, world axes, at the TCP, is added to the wrench's force."""
        G = casadi.horzcat(terms.mass_matrix, -casadi.DM.eye(self.nv))
        rhs = terms.jacobian.T @ terms.wrench - terms.bias
        if force_offset is not None:
            rhs = rhs + terms.jacobian[:3, :].T @ force_offset
        if disturbance is not None:
            rhs = rhs - disturbance
        return Constraint(G, rhs, rhs, self.structure)
