"""One QP from tasks and constraints, as one CasADi function of the step's parameters.

    problem = assemble_qp(tasks, constraints, terms, regularization)   # symbolic
    data = QpData(problem, parameters)          # hybrid_qp_data: parameters -> OSQP's data

Variables x = [qdd (n), tau (n)]. The cost is the sum of the tasks' objectives (over qdd) plus
a tiny torque regularization that only makes the Hessian positive definite; constraints are
the dynamics equality and the limits' inequalities, stacked in the order given.

``QpData``'s function outputs exactly what OSQP takes: the values of P (upper triangle) and A
at their fixed sparsity, in CSC order, and q, l, u. The C step (control/hybrid/controller_c/) calls
it compiled, then OSQP's embedded code generated for this QP shape (control/hybrid/osqp_codegen.py),
warm-started from the prediction of its last two solutions.

OSQP's own Ruiz equilibration balances qdd (rad/s^2) against tau (N m): scaling the torque
columns by the torque limits beforehand was measured to slow ADMM down (median 130 instead of
30 iterations while torque bounds are active).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Sequence

import casadi
import numpy as np
import scipy.sparse as sp

from forgepath.control.hybrid.limits import Constraint
from forgepath.control.hybrid.model_terms import ModelTerms
from forgepath.control.hybrid.parameter import Parameter
from forgepath.control.hybrid.tasks import Task

# An iterate at the iteration cap is used when its primal residual is within this many times
# eps_abs (constraints met to ~1e-3 N m): with torque bounds active ADMM can need more
# iterations than a control period affords, and its last iterate is then still a consistent,
# limited torque, better than holding the last one. Infeasible problems never get there.
MAX_ITER_RESIDUAL_FACTOR = 100.0


@dataclass(frozen=True)
class QpSettings:
    """OSQP settings of the controller's QP.

    Attributes:
        eps_abs, eps_rel: OSQP's absolute and relative tolerances, on the residuals of the
            unscaled problem (OSQP's scaled_termination is left off).
        max_iter: iteration cap (bounded step time); an iterate at the cap is used if its
            primal residual is small (MAX_ITER_RESIDUAL_FACTOR), else the solve failed.
        check_termination: OSQP checks convergence every this many iterations. A check costs
            about as much as an iteration (residual norms, unscaling); with the predicted
            start most solves converge within 6 iterations, so 3 wastes little.
        check_dualgap: also require a small duality gap to stop. Off: the gap's dual
            objective costs a further pass over the data at every check, and the primal and
            dual residuals alone give the same torques here (see below).
        adaptive_rho_interval: iterations between OSQP's step-size (rho) updates (each a KKT
            refactorisation). A fixed count, not 0 (OSQP's "4 * check_termination"), so that
            rho is not re-estimated every few iterations of the hard solves. No timing is
            involved, so the exported C solver adapts rho at the same iterations.
        alpha: ADMM over-relaxation; 1.3 instead of OSQP's 1.6, which overshoots from a
            start this close to the solution (1.2-1.5 tried: 1.3 converges within 3
            iterations in 57 % of the solves, 1.4 in 22 %, with the same accuracy).
        predict_warm_start: start each solve from the linear extrapolation 2 s_k - s_{k-1} of
            the last two accepted solutions (primal and dual). The QP moves smoothly at the
            control rate, so the prediction is O(dt^2) off where the last solution is O(dt).
        scaling: Ruiz equilibration passes OSQP makes over the data, at setup and at every
            matrix update (so at every step, about a quarter of a microsecond a pass here).
            On paths and presses one pass does as well as 10; in fast joint moves, with
            velocity and torque bounds near, a single pass leaves the QP ill-scaled and a
            solve can take hundreds of iterations, up to the cap. Five passes keep those
            solves to tens of iterations (bench/RESULTS.md, 2026-12-24, session 16).
        torque_regularization: weight of sum (tau_i / tau_max_i)^2 in the cost; tiny, it only
            makes the Hessian positive definite (tau is fixed by the dynamics given qdd).

    Measured on the deburring run (20 kg unknown, model masses +20 %, 27 046 QPs): OSQP's
    defaults with warm start (check 5, alpha 1.6, scaling 3) took 15 / 25 iterations at the
    median / 99th percentile; these settings take 3 / 9, and the torques stay as close to a
    1e-10 solution (1.0e-5 relative at the 99th percentile; 16 and 17 QPs beyond 1e-3, all
    among the first steps and the last). The exported C step went from 10.4 / 14.5 us to
    5.5 / 9.0 us (p50 / p99, bench/bench_export_c.py, quiet machine).
    """

    eps_abs: float = 1e-5
    eps_rel: float = 1e-5
    max_iter: int = 1000
    check_termination: int = 3
    check_dualgap: bool = False
    adaptive_rho_interval: int = 25
    alpha: float = 1.3
    predict_warm_start: bool = True
    scaling: int = 5
    torque_regularization: float = 1e-9


@dataclass(frozen=True)
class QpProblem:
    """min 1/2 x^T P x + q^T x  s.t.  l <= A x <= u, with x = [qdd, tau].

    Attributes:
        P: (2n, 2n) symmetric. q: (2n,). A: (m, 2n). l, u: (m,). CasADi expressions.
        structure: (m, 2n) bool, the entries of A that may ever be nonzero.
        nv: n.
    """

    P: Any
    q: Any
    A: Any
    l: Any
    u: Any
    structure: np.ndarray
    nv: int


def assemble_qp(
    tasks: Sequence[Task],
    constraints: Sequence[Constraint],
    terms: ModelTerms,
    torque_regularization: Any = 0.0,
) -> QpProblem:
    """The controller's QP: the tasks' weighted least squares over qdd, the constraints over
    [qdd, tau] stacked in the order given (CasADi expressions of `terms` and the tasks'
    parameters). `torque_regularization` is the diagonal ((n,), a number or an expression)
    of the tau block."""
    nv = terms.nv
    H = casadi.SX.zeros(nv, nv)
    c = casadi.SX.zeros(nv, 1)
    for task in tasks:
        objective = task.compute_qp_objective(terms)
        H += objective.H
        c += objective.c
    regularization = casadi.SX(torque_regularization) * casadi.SX.ones(nv, 1)
    P = casadi.diagcat(H, casadi.diag(regularization))
    q = casadi.vertcat(c, casadi.SX.zeros(nv, 1))
    constraints = merge_constant_rows(constraints)
    return QpProblem(
        P=P,
        q=q,
        A=casadi.vertcat(*[casadi.SX(c.G) for c in constraints]),
        l=casadi.vertcat(*[casadi.SX(c.lower) for c in constraints]),
        u=casadi.vertcat(*[casadi.SX(c.upper) for c in constraints]),
        structure=np.vstack([c.pattern() for c in constraints]),
        nv=nv,
    )


def merge_constant_rows(constraints: Sequence[Constraint]) -> list[Constraint]:
    """The constraints with those of the same constant G (a numpy array, e.g. the joint
    position and velocity limits, both bounds on qdd) merged into one: their bounds
    intersected (max of the lowers, min of the uppers). The same feasible set in fewer rows,
    so a smaller KKT system for every ADMM iteration; contradicting bounds give a row with
    lower > upper, which the solver refuses (the controller then falls back)."""
    merged: list[Constraint] = []
    for constraint in constraints:
        G = constraint.G
        match = None
        if isinstance(G, np.ndarray) and constraint.structure is None:
            match = next((i for i, m in enumerate(merged) if isinstance(m.G, np.ndarray) and m.structure is None
                          and m.G.shape == G.shape and np.array_equal(m.G, G)), None)  # fmt: skip
        if match is None:
            merged.append(constraint)
            continue
        other = merged[match]
        merged[match] = Constraint(G, casadi.fmax(casadi.SX(other.lower), casadi.SX(constraint.lower)),
                                   casadi.fmin(casadi.SX(other.upper), casadi.SX(constraint.upper)))  # fmt: skip
    return merged


def _csc_indices(pattern: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(rows, cols) of the True entries of `pattern` in CSC order (column by column)."""
    cols, rows = np.nonzero(pattern.T)
    return rows, cols


def hessian_structure(nv: int) -> np.ndarray:
    """Upper triangle of P that OSQP stores: the dense qdd block and the tau diagonal."""
    pattern = np.zeros((2 * nv, 2 * nv), dtype=bool)
    pattern[:nv, :nv] = np.triu(np.ones((nv, nv), dtype=bool))
    pattern[nv:, nv:] = np.eye(nv, dtype=bool)
    return pattern


class QpData:
    """A symbolic QpProblem as one casadi.Function of its Parameters, ``hybrid_qp_data``, whose
    outputs are OSQP's data: the values of P (upper triangle) and A at their fixed sparsity
    (``p_index`` / ``a_index``, CSC order), q, l, u. The C step calls it compiled
    (fp_hybrid_qp_data); ``evaluate`` runs it in CasADi's virtual machine (tests, set-up).

    Args:
        problem: from assemble_qp.
        parameters: every Parameter the expressions depend on (state, targets, constants).
    """

    def __init__(self, problem: QpProblem, parameters: Sequence[Parameter]):
        self.nv = problem.nv
        self.structure = problem.structure
        self.p_index = _csc_indices(hessian_structure(self.nv))
        self.a_index = _csc_indices(problem.structure)
        Px = casadi.vertcat(*[problem.P[i, j] for i, j in zip(*self.p_index)])
        Ax = casadi.vertcat(*[problem.A[i, j] for i, j in zip(*self.a_index)])
        self.parameters = tuple(parameters)
        self.function = casadi.Function(
            "hybrid_qp_data", [p.symbol for p in self.parameters], [Px, problem.q, Ax, problem.l, problem.u],
            [p.name for p in self.parameters], ["P_x", "q_linear", "A_x", "lower", "upper"],
        )  # fmt: skip

    @property
    def constants(self) -> tuple[Parameter, ...]:
        return tuple(p for p in self.parameters if p.constant)

    def evaluate(self, values: dict[str, np.ndarray]) -> "QpSnapshot":
        """The data for the named parameter values (constants default to their own value)."""
        args = [np.asarray(values[p.name], dtype=float) if p.name in values else p.value for p in self.parameters]
        out = self.function(*args)
        return QpSnapshot(*(np.array(x, dtype=float).reshape(-1) for x in out))

    def matrices(self, values: "QpSnapshot") -> tuple[sp.csc_matrix, sp.csc_matrix]:
        """P (upper triangle) and A at the fixed sparsity, with the given values (entries that
        are 0 right now stay stored)."""
        n2 = 2 * self.nv
        P = sp.csc_matrix((np.ones(len(values.Px)), self.p_index), shape=(n2, n2))
        A = sp.csc_matrix((np.ones(len(values.Ax)), self.a_index), shape=self.structure.shape)
        P.data[:] = values.Px
        A.data[:] = values.Ax
        return P, A

    def setup_data(self, equality_rows: np.ndarray) -> "QpSnapshot":
        """Data OSQP's embedded code is generated from: any values at the fixed sparsity do, as
        the first step updates all of them (P's diagonal 1, A's entries 1, q 0, bounds [-1, 1],
        equality rows [0, 0], so that OSQP's rho vector knows them); it depends on the QP's
        shape only, so one generated solver serves every gain and limit."""
        rows, cols = self.p_index
        bound = np.where(equality_rows, 0.0, 1.0)
        return QpSnapshot((rows == cols).astype(float), np.zeros(2 * self.nv), np.ones(len(self.a_index[0])),
                          -bound, bound.copy())  # fmt: skip


@dataclass(frozen=True)
class QpSnapshot:
    """One QP's data in OSQP's form (Px, q, Ax, l, u)."""

    Px: np.ndarray
    q: np.ndarray
    Ax: np.ndarray
    l: np.ndarray
    u: np.ndarray


def osqp_settings(settings: QpSettings) -> dict:
    """The keyword settings OSQP is set up with (its embedded code is generated with them)."""
    s = settings
    return dict(verbose=False, eps_abs=s.eps_abs, eps_rel=s.eps_rel, max_iter=s.max_iter,
                check_termination=s.check_termination, polishing=False, warm_starting=True,
                check_dualgap=s.check_dualgap, adaptive_rho_interval=s.adaptive_rho_interval, alpha=s.alpha,
                scaling=s.scaling)  # fmt: skip
