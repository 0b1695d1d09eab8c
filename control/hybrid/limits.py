"""Limits of the hybrid controller's QP, each a small class (after mink's limits).

The QP's variables are x = [qdd (n), tau (n)] (rad/s^2, N m). A limit returns a Constraint
``lower <= G x <= upper`` for the measured state, as CasADi expressions of the model terms
(compiled with the tasks, control/hybrid/qp.py); G's sparsity never changes (OSQP's structure is
fixed at setup), only its values and the bounds do.

Joint position and velocity limits become bounds on qdd over a short look-ahead horizon: the
acceleration chosen now must not carry the joint past its limit within the horizon if held
(velocity), or if held from the current velocity (position). The torque limit is Table 1's
maximum torque on the joint side. Whether the three can be met together is the QP's
feasibility: when they cannot, the C step falls back (control/hybrid/fallback.py).
"""

from __future__ import annotations

import abc
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from forgepath.control.hybrid.model_terms import ModelTerms
from forgepath.control.hybrid.parameter import Parameter, constant


@dataclass(frozen=True)
class Constraint:
    """``lower <= G x <= upper`` over x = [qdd, tau]; lower == upper rows are equalities.

    Attributes:
        G: (k, 2n).
        lower, upper: (k,); +-inf for one-sided rows.
        structure: (k, 2n) bool, the entries of G that may be nonzero at any state (the
            sparsity OSQP is set up with); None means the nonzeros of this G.
    """

    G: Any
    lower: Any
    upper: Any
    structure: np.ndarray | None = field(default=None, compare=False)

    def pattern(self) -> np.ndarray:
        """(k, 2n) bool structure: the declared one, or the nonzeros of a numeric G."""
        return (np.asarray(self.G, dtype=float) != 0.0) if self.structure is None else self.structure


def _select(n: int, block: int) -> np.ndarray:
    """[I 0] (block 0, qdd) or [0 I] (block 1, tau), (n, 2n)."""
    G = np.zeros((n, 2 * n))
    G[:, block * n : (block + 1) * n] = np.eye(n)
    return G


class Limit(abc.ABC):
    """A set of inequalities on x = [qdd, tau] that depends on the measured state.

    ``parameters``: the constant Parameters its expressions read (its bounds, set at init
    from their values, so that other bounds need no recompiling); a limit may also write its
    numbers into the expressions (then they are part of the compiled library).
    """

    parameters: tuple[Parameter, ...] = ()

    @abc.abstractmethod
    def compute_qp_inequalities(self, terms: ModelTerms) -> Constraint:
        """The limit's rows at the state of `terms`."""


class TorqueLimit(Limit):
    """|tau_i| <= torque_max_i, joint side (paper Table 1 maximum torque through the gear)."""

    def __init__(self, torque_max: np.ndarray):
        self.torque_max = np.asarray(torque_max, dtype=float)
        self.bound = constant("torque_limit", self.torque_max)
        self.parameters = (self.bound,)

    def compute_qp_inequalities(self, terms: ModelTerms) -> Constraint:
        bound = self.bound.symbol
        return Constraint(_select(len(self.torque_max), 1), -bound, bound)


class JointPositionLimit(Limit):
    """q_min <= q + qd h + qdd h^2 / 2 <= q_max over the look-ahead `horizon` h (s).

    As bounds on qdd: 2 (q_min - q - qd h) / h^2 <= qdd <= 2 (q_max - q - qd h) / h^2. The
    bound's width 2 (q_max - q_min) / h^2 is always positive, and a planned stop at a limit
    (deceleration v^2 / 2d over the remaining distance d) always satisfies it.
    """

    def __init__(self, position_min: np.ndarray, position_max: np.ndarray, horizon: float = 0.1):
        if horizon <= 0.0:
            raise ValueError(f"horizon must be > 0 s, got {horizon}")
        self.position_min = np.asarray(position_min, dtype=float)
        self.position_max = np.asarray(position_max, dtype=float)
        self.horizon = float(horizon)
        self._G = _select(len(self.position_min), 0)
        self.bounds = (constant("position_min", self.position_min), constant("position_max", self.position_max),
                       constant("position_horizon", self.horizon))  # fmt: skip
        self.parameters = self.bounds

    def compute_qp_inequalities(self, terms: ModelTerms) -> Constraint:
        low, high, h = (p.symbol for p in self.bounds)
        drift = terms.q + terms.qd * h
        scale = 2.0 / (h * h)
        lower = scale * (low - drift)
        upper = scale * (high - drift)
        return Constraint(self._G, lower, upper)


class JointVelocityLimit(Limit):
    """|qd + qdd h| <= velocity_max over the look-ahead `horizon` h (s), as bounds on qdd."""

    def __init__(self, velocity_max: np.ndarray, horizon: float = 0.02):
        if horizon <= 0.0:
            raise ValueError(f"horizon must be > 0 s, got {horizon}")
        self.velocity_max = np.asarray(velocity_max, dtype=float)
        self.horizon = float(horizon)
        self._G = _select(len(self.velocity_max), 0)
        self.bounds = (constant("velocity_max", self.velocity_max), constant("velocity_horizon", self.horizon))
        self.parameters = self.bounds

    def compute_qp_inequalities(self, terms: ModelTerms) -> Constraint:
        v_max, h = (p.symbol for p in self.bounds)
        return Constraint(self._G, (-v_max - terms.qd) / h, (v_max - terms.qd) / h)
