"""A rest-to-rest path-speed profile with bounded path jerk, and its time scaling s(t).

On an even grid s_0 < ... < s_N (spacing h) the profile holds b_k = sdot^2 and a_k = sddot at
the grid points. Inside an interval a is linear in s, so b is quadratic and C^1 and the path
jerk d(sddot)/dt = a'(s) sdot is bounded; consistency reads b_k+1 - b_k = h (a_k + a_k+1).
A motion cannot leave rest that way (with a = 0 at rest, sdot ~ s and the time to leave s_0
diverges), so the first and last intervals follow the exact profile of constant path jerk j
from (to) rest instead: s = j t^3 / 6, hence b_1 = 1.5 h a_1, j = a_1^1.5 / sqrt(6 h) and the
interval takes sqrt(6 h / a_1).

The time scaling played back is a C^2 piecewise quintic s(t) through (s_k, sdot_k, sddot_k) at
the grid points' times (scipy BPoly).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.interpolate import BPoly

_GAUSS_NODES, _GAUSS_WEIGHTS = np.polynomial.legendre.leggauss(8)
B_FLOOR = 1e-12  # (path units / s)^2: guards the quadrature's 1 / sqrt(b) against round-off


@dataclass(frozen=True)
class RestToRestProfile:
    """b = sdot^2 and a = sddot at the grid points (both 0 at the ends), arrays (N + 1,)."""

    grid: np.ndarray
    b: np.ndarray
    a: np.ndarray

    @property
    def h(self) -> float:
        return float(self.grid[1] - self.grid[0])

    def knot_times(self) -> np.ndarray:
        """Times at the grid points: exact on the end intervals, 8-point Gauss-Legendre
        quadrature of the integral of ds / sdot inside (b is quadratic there)."""
        b, a, h = self.b, self.a, self.h
        n = len(b) - 1
        dt = np.empty(n)
        dt[0] = np.sqrt(6 * h / a[1])
        dt[-1] = np.sqrt(6 * h / -a[n - 1])
        sigma = 0.5 * h * (_GAUSS_NODES + 1)  # (8,)
        k = np.arange(1, n - 1)[:, None]
        bs = b[k] + 2 * a[k] * sigma + (a[k + 1] - a[k]) / h * sigma**2
        dt[1:-1] = 0.5 * h * np.sum(_GAUSS_WEIGHTS / np.sqrt(np.maximum(bs, B_FLOOR)), axis=1)
        return np.concatenate([[0.0], np.cumsum(dt)])

    def time_scaling(self) -> BPoly:
        """s(t): C^2 piecewise quintic through (s_k, sdot_k, sddot_k) at the knot times."""
        values = np.column_stack([self.grid, np.sqrt(np.maximum(self.b, 0.0)), self.a])
        return BPoly.from_derivatives(self.knot_times(), values)
