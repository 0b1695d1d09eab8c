"""The SO(3) logarithm as a CasADi expression, for orientation errors in compiled functions.

log(R) is the rotation vector theta * axis with R = exp([theta axis]x), theta in [0, pi]:
theta = acos((trace R - 1) / 2) and theta axis = theta / (2 sin theta) * vee(R - R^T). The
factor theta / (2 sin theta) is replaced by its Taylor series 1/2 + theta^2 / 12 below
SMALL_ANGLE (where the quotient loses digits). Near theta = pi the axis from vee(R - R^T)
loses accuracy (both sin theta and vee vanish); the controller's orientation errors are far
from that, and pinocchio.log3 is the reference the tests compare against (to 1e-9 up to
pi - 1e-3).
"""

from __future__ import annotations

import casadi

SMALL_ANGLE = 1e-4  # rad


def log3(R):
    """Rotation vector (3,) of the 3x3 rotation `R` (a CasADi SX/MX matrix), rad."""
    cos_theta = (R[0, 0] + R[1, 1] + R[2, 2] - 1.0) / 2.0
    cos_theta = casadi.fmin(casadi.fmax(cos_theta, -1.0), 1.0)
    theta = casadi.acos(cos_theta)
    vee = casadi.vertcat(R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1])
    # Keep the division away from 0 in both branches (if_else evaluates both in SX).
    sin_theta = casadi.fmax(casadi.sin(theta), 1e-12)
    factor = casadi.if_else(theta < SMALL_ANGLE, 0.5 + theta**2 / 12.0, theta / (2.0 * sin_theta))
    return factor * vee
