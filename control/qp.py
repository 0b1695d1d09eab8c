"""One QP from tasks and constraints, compiled once, solved with OSQP at fixed sparsity.

    problem = assemble_qp(tasks, constraints, terms)    # the one assembly function (symbolic)
    data = QpData(problem, parameters)                  # compiled: each step, data.evaluate()
    solution = TaskQp(settings).solve(data)             # OSQP, warm-started

Variables x = [qdd (n), tau (n)]. The cost is the sum of the tasks' objectives (over qdd) plus
a tiny torque regularization that only makes the Hessian positive definite; constraints are
the dynamics equality and the limits' inequalities, stacked in the order given.

``assemble_qp`` builds the QP's matrices as CasADi expressions of the model terms and of the
tasks' parameters. ``QpData`` turns them into one compiled C function whose outputs are
exactly what OSQP takes: the values of P (upper triangle) and A at their fixed sparsity, in
CSC order, and q, l, u. A control step then costs one call of ~2 us instead of dozens of small
numpy operations, and the same function is what the controller's C export contains.

OSQP's own Ruiz equilibration is left to balance qdd (rad/s^2) against tau (N m): scaling the
torque columns by the torque limits beforehand (``scale_torques``) was measured to slow ADMM
down (median 130 instead of 30 iterations while torque bounds are active).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import Any, NamedTuple, Sequence

import casadi
import numpy as np
import osqp
import scipy.sparse as sp

from .compiled_function import bind_buffers, compiled
from .embedded_osqp import EmbeddedOsqpStep, build_step_library
from .limits import Constraint
from .model_terms import ModelTerms
from .parameter import Parameter
from .tasks import Task

# Statuses whose x is used. "Solved inaccurate" means OSQP stopped at a looser tolerance
# than asked (scaled residuals still small); the caller checks the torques anyway.
ACCEPTED_STATUSES = (osqp.SolverStatus.OSQP_SOLVED, osqp.SolverStatus.OSQP_SOLVED_INACCURATE)
# An iterate at the iteration cap is used when its primal residual is within this many times
# eps_abs (constraints met to ~1e-3 N m): with torque bounds active ADMM can need more
# iterations than a control period affords, and its last iterate is then still a consistent,
# limited torque, better than a damped hold. Infeasible problems never get there.
MAX_ITER_RESIDUAL_FACTOR = 100.0
CROSSED_BOUNDS = "a lower bound is above its upper bound"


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
            matrix update (so at every step). One pass gives the same iterations and
            accuracy as 3 or 10 on this QP, and costs less.
        torque_regularization: weight of sum (tau_i / tau_max_i)^2 in the cost; tiny, it only
            makes the Hessian positive definite (tau is fixed by the dynamics given qdd).
        scale_torques: solve for tau / tau_max instead of tau (see the module docstring).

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
    scaling: int = 1
    torque_regularization: float = 1e-9
    scale_torques: bool = False


@dataclass(frozen=True)
class QpProblem:
    """min 1/2 x^T P x + q^T x  s.t.  l <= A x <= u, with x = [qdd, tau].

    Attributes:
        P: (2n, 2n) symmetric. q: (2n,). A: (m, 2n). l, u: (m,). CasADi expressions (from
            assemble_qp) or numpy arrays (from QpData.problem()).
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
    torque_regularization: np.ndarray | float = 0.0,
) -> QpProblem:
    """The controller's QP: the tasks' weighted least squares over qdd, the constraints over
    [qdd, tau] stacked in the order given (CasADi expressions of `terms` and the tasks'
    parameters). `torque_regularization` is the diagonal (scalar or (n,)) of the tau block."""
    nv = terms.nv
    H = casadi.SX.zeros(nv, nv)
    c = casadi.SX.zeros(nv, 1)
    for task in tasks:
        objective = task.compute_qp_objective(terms)
        H += objective.H
        c += objective.c
    regularization = casadi.DM(np.broadcast_to(np.asarray(torque_regularization, dtype=float), (nv,)).copy())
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
    """A symbolic QpProblem compiled into one function of the step's Parameters.

    After ``evaluate()``, ``Px``, ``q``, ``Ax``, ``l``, ``u`` hold the scaled problem in OSQP's
    form (values at ``p_index`` / ``a_index``, CSC order); ``column_scale`` maps the scaled
    solution back (x = column_scale * x_hat).

    Args:
        problem: from assemble_qp.
        parameters: every Parameter the expressions depend on (state and targets).
        torque_scale: (n,) torque scale of the tau columns (the limits), or None for none.
        compile: compile to C (cached) rather than run in CasADi's virtual machine.
    """

    def __init__(self, problem: QpProblem, parameters: Sequence[Parameter], torque_scale=None, compile: bool = True):
        nv = problem.nv
        self.nv = nv
        scale = np.ones(2 * nv) if torque_scale is None else np.concatenate([np.ones(nv), torque_scale])
        self.column_scale = scale
        self.scaled = torque_scale is not None
        S = casadi.DM(scale)
        P = problem.P * (S @ S.T)  # diag(S) P diag(S)
        A = problem.A * casadi.repmat(S.T, problem.A.shape[0], 1)
        q = problem.q * S
        self.structure = problem.structure
        self.p_structure = hessian_structure(nv)
        self.p_index = _csc_indices(self.p_structure)
        self.a_index = _csc_indices(self.structure)
        Px = casadi.vertcat(*[P[i, j] for i, j in zip(*self.p_index)])
        Ax = casadi.vertcat(*[A[i, j] for i, j in zip(*self.a_index)])
        self.parameters = tuple(parameters)
        symbols = [p.symbol for p in self.parameters]
        self.symbolic = casadi.Function(
            "hybrid_qp_data", symbols, [Px, q, Ax, problem.l, problem.u],
            [p.name for p in self.parameters], ["P_x", "q_linear", "A_x", "lower", "upper"],
        )  # fmt: skip
        self.function = compiled(self.symbolic) if compile else self.symbolic
        m = problem.structure.shape[0]
        self.Px, self.q, self.Ax = np.zeros(len(self.p_index[0])), np.zeros(2 * nv), np.zeros(len(self.a_index[0]))
        self.l, self.u = np.zeros(m), np.zeros(m)
        self._buffer, self._trigger = bind_buffers(self.function, [p.buffer for p in self.parameters],
                                                   (self.Px, self.q, self.Ax, self.l, self.u))  # fmt: skip

    def evaluate(self) -> None:
        """Compute the QP for the Parameters' current values."""
        self._trigger()

    def snapshot(self) -> "QpSnapshot":
        """Copies of the last evaluated data (Px, q, Ax, l, u) in OSQP's form."""
        return QpSnapshot(self.Px.copy(), self.q.copy(), self.Ax.copy(), self.l.copy(), self.u.copy())

    def problem(self) -> QpProblem:
        """The last evaluated QP as dense numpy arrays, unscaled (x = [qdd, tau])."""
        n2 = 2 * self.nv
        P = np.zeros((n2, n2))
        P[self.p_index] = self.Px
        P = P + np.triu(P, 1).T
        A = np.zeros(self.structure.shape)
        A[self.a_index] = self.Ax
        inv = 1.0 / self.column_scale
        return QpProblem(P * np.outer(inv, inv), self.q * inv, A * inv, self.l.copy(), self.u.copy(),
                         self.structure, self.nv)  # fmt: skip


@dataclass(frozen=True)
class QpSnapshot:
    """One QP's data in OSQP's form (the arrays QpData holds after ``evaluate``)."""

    Px: np.ndarray
    q: np.ndarray
    Ax: np.ndarray
    l: np.ndarray
    u: np.ndarray


class QpSolution(NamedTuple):
    """The QP's answer.

    Attributes:
        qdd: joint accelerations, rad/s^2 (n,). tau: joint torques, N m (n,).
        solved: True when x is usable: OSQP solved it (accurately or not), or stopped at the
            iteration cap with a small primal residual; and x is finite.
        status: OSQP's status text (or the error when the update was refused).
        status_value: OSQP's status number (0 when no solve happened).
        iterations: ADMM iterations.
        solve_us: OSQP's own run time (Python extension), or the whole compiled step (embedded
            code: data update, prediction, solve, copies), us.
    """

    qdd: np.ndarray
    tau: np.ndarray
    solved: bool
    status: str
    status_value: int
    iterations: int
    solve_us: float


class TaskQp:
    """OSQP solver of the controller's QP, set up on the first solve and warm-started after.

    Args:
        settings: OSQP settings.
        initial: data to set the solver up with before the first problem is loaded into it
            by an update, as the exported C controller's solver is (OSQP's code generation
            dumps a solver set up with these data): the two then take the same steps.
            None: set up with the first problem itself.
        embedded: solve with OSQP's embedded code generated and compiled for this QP (one
            call a step, control/embedded_osqp.py) when it can be built, else with OSQP's
            Python extension. Both give the same iterates to the bit; the embedded step costs
            about 5 us less per solve (a third of the extension's). Needs ``initial``.
    """

    def __init__(self, settings: QpSettings = QpSettings(), initial: QpSnapshot | None = None, embedded: bool = True):
        self.settings = settings
        self.initial = initial
        self.embedded = embedded
        self._solver: osqp.OSQP | None = None
        self._raw = None
        self._nx = 0  # number of variables (x is the first _nx entries of a solution, y the rest)
        # the last two accepted solutions [x; y] of consecutive solves, oldest first
        self._history: list[np.ndarray] = []
        # OSQP's embedded code compiled for this QP (control/embedded_osqp.py), once prepared
        self._step: EmbeddedOsqpStep | None = None
        self._step_data: QpData | None = None  # the data whose arrays it reads
        self._prepared = False
        self._remember = False  # the embedded step is to keep its last solution

    @property
    def backend(self) -> str:
        """"embedded" (OSQP's embedded code, one compiled call a step) or "extension" (OSQP's
        Python extension)."""
        return "embedded" if self._step is not None else "extension"

    def prepare(self, data: QpData) -> None:
        """Build the embedded step for `data` now (compiled once per QP and settings, cached on
        disk; about a second the first time) rather than on the first solve. Without a set-up
        QP (``initial``), a C compiler, or with settings under which the embedded code would
        differ from the extension, the extension is used."""
        if self._prepared:
            return
        self._prepared = True
        if not self.embedded or self.initial is None:
            return
        P, A = self.setup_matrices(data, self.initial)
        i = self.initial
        library = build_step_library(P, i.q, A, i.l, i.u, self.setup_settings())
        if library is not None:
            self._step = EmbeddedOsqpStep(library, (P.shape[0], A.shape[0], P.nnz, A.nnz))

    def reset(self) -> None:
        """Forget the solver (and its warm start); the next solve sets it up again."""
        self._solver = None
        self._history = []
        if self._step is not None:
            self._step.reset()  # back to right after set-up, as a new extension solver would be
        self._remember = False

    def setup_settings(self) -> dict:
        """The keyword settings the solver is set up with (also those of the C export)."""
        s = self.settings
        return dict(verbose=False, eps_abs=s.eps_abs, eps_rel=s.eps_rel, max_iter=s.max_iter,
                    check_termination=s.check_termination, polishing=False, warm_starting=True,
                    check_dualgap=s.check_dualgap, adaptive_rho_interval=s.adaptive_rho_interval, alpha=s.alpha,
                    scaling=s.scaling)  # fmt: skip

    def setup_matrices(self, data: QpData, values: QpSnapshot) -> tuple[sp.csc_matrix, sp.csc_matrix]:
        """P (upper triangle) and A at the fixed sparsity of `data`, with the given values."""
        n2 = 2 * data.nv
        P = sp.csc_matrix((np.ones(len(values.Px)), data.p_index), shape=(n2, n2))
        A = sp.csc_matrix((np.ones(len(values.Ax)), data.a_index), shape=data.structure.shape)
        # Assigned after construction so that entries that are 0 right now stay stored.
        P.data[:] = values.Px
        A.data[:] = values.Ax
        return P, A

    def _setup(self, data: QpData) -> None:
        values = self.initial if self.initial is not None else data.snapshot()
        _refuse_crossed_bounds(values.l, values.u)
        P, A = self.setup_matrices(data, values)
        self._solver = osqp.OSQP()
        self._solver.setup(P, values.q, A, values.l, values.u, **self.setup_settings())
        self._nx = P.shape[0]
        self._raw = _extension_solver(self._solver)
        if self.initial is not None:
            self._update(data)

    def solve(self, data: QpData) -> QpSolution:
        """Solve the QP last evaluated in `data`, warm-started from the previous solution."""
        self.prepare(data)
        if self._step is not None:
            return self._solve_embedded(data)
        nv = data.nv
        try:
            if self._solver is None:
                self._setup(data)  # and loads `data` when set up with `initial`
            else:
                self._update(data)
            if len(self._history) == 2:
                self._warm_start_predicted()
            solution, status, status_text, iterations, run_time, residual = self._run()
        except (ValueError, osqp.OSQPException) as exc:
            self._history = []
            return _refused(nv, str(exc), 0.0)
        usable = self._usable(status, residual)
        x = solution[: self._nx]
        # NaN or inf anywhere makes a sum non-finite (one reduction instead of a mask); x and y
        # both finite is the usual case, checked with one sum of the whole solution
        finite = math.isfinite(solution.sum())
        solved = usable and (finite or math.isfinite(x.sum()))
        if solved and finite and self.settings.predict_warm_start:
            self._history = [self._history[-1], solution] if self._history else [solution]
        else:
            self._history = []
        if data.scaled:
            x = x * data.column_scale
        return QpSolution(x[:nv], x[nv:], solved, status_text, int(status), iterations, run_time * 1e6)

    def _usable(self, status: int, primal_residual: float) -> bool:
        """Whether a solve's x may be used (before its finiteness is checked)."""
        return status in ACCEPTED_STATUSES or (
            status == osqp.SolverStatus.OSQP_MAX_ITER_REACHED
            and primal_residual <= MAX_ITER_RESIDUAL_FACTOR * self.settings.eps_abs
        )

    def _solve_embedded(self, data: QpData) -> QpSolution:
        step = self._step
        if data is not self._step_data:  # (the controller's QpData: bound once)
            step.bind(data.q, data.l, data.u, data.Px, data.Ax)
            self._step_data = data
        tic = time.perf_counter()
        step.step(self._remember)
        elapsed = time.perf_counter() - tic
        nv = data.nv
        if step.refused:
            self._remember = False
            return _refused(nv, CROSSED_BOUNDS, elapsed * 1e6)
        status, iterations, residual, x_finite, y_finite = step.info()
        usable = self._usable(status, residual)
        solved = usable and x_finite
        self._remember = solved and y_finite and self.settings.predict_warm_start
        x = step.x * data.column_scale if data.scaled else step.x.copy()
        return QpSolution(x[:nv], x[nv:], solved, _status_text(status), status, iterations, elapsed * 1e6)

    # OSQP's Python wrapper (osqp/interface.py, 1.x) spends about as long on bookkeeping as the
    # solver on this small QP: update() looks OSQP_INFTY up twice and refreshes a cache kept for
    # derivatives, solve() copies every info field into a namespace. Underneath, both call the
    # extension's solver object, which is called directly when it is there (the bounds here
    # are always finite, so the wrapper's clipping to OSQP_INFTY is not needed).
    def _update(self, data: QpData) -> None:
        raw = self._raw
        if raw is None:
            _refuse_crossed_bounds(data.l, data.u)
            self._solver.update(q=data.q, l=data.l, u=data.u, Px=data.Px, Ax=data.Ax)
            return
        # positional: pybind11 parses keyword arguments in ~3 us, longer than the update itself.
        # A crossed bound (l > u) makes OSQP keep the previous data and return 1 (after printing
        # "Problem data validation"): solving then would answer the old problem.
        if raw.update_data_vec(data.q, data.l, data.u) != 0:  # (q, l, u)
            raise ValueError(CROSSED_BOUNDS)
        raw.update_data_mat(data.Px, None, data.Ax, None)  # (P_x, P_i, A_x, A_i)

    def _warm_start_predicted(self) -> None:
        # 2 s1 - s0 in this order, as the C export computes it (bit-identical torques)
        s0, s1 = self._history
        guess = 2.0 * s1 - s0
        nx = self._nx
        if self._raw is None:
            self._solver.warm_start(x=guess[:nx], y=guess[nx:])
        else:
            self._raw.warm_start(guess[:nx], guess[nx:])

    def _run(self):
        """Solve; returns ([x; y] as a new array, status value, status text, iterations,
        run time (s), primal residual)."""
        raw = self._raw
        if raw is None:
            result = self._solver.solve(raise_error=False)
            i = result.info
            solution = np.concatenate((np.asarray(result.x, dtype=float), np.asarray(result.y, dtype=float)))
            return solution, i.status_val, str(i.status), int(i.iter), i.run_time, i.prim_res
        raw.solve()
        i = raw.info
        solution = raw.solution
        return np.concatenate((solution.x, solution.y)), i.status_val, i.status, int(i.iter), i.run_time, i.prim_res


_STATUS_TEXT = {int(s): s.name.removeprefix("OSQP_").replace("_", " ").lower() for s in osqp.SolverStatus}


def _status_text(status: int) -> str:
    """OSQP's status as text ("solved", "solved inaccurate", "max iter reached", ...)."""
    return _STATUS_TEXT.get(status) or f"status {status}"


def _refused(nv: int, reason: str, solve_us: float) -> QpSolution:
    """The answer when the solver refused the data: NaN, not solved."""
    nan = np.full(nv, np.nan)
    return QpSolution(nan, nan.copy(), False, f"update refused: {reason}", 0, 0, solve_us)


def _refuse_crossed_bounds(lower: np.ndarray, upper: np.ndarray) -> None:
    # OSQP 1.1 rejects l > u by printing "Problem data validation" and keeping the previous
    # data, without raising: solving would answer the old problem.
    if np.greater(lower, upper).any():
        raise ValueError(CROSSED_BOUNDS)


def _extension_solver(solver: osqp.OSQP):
    """The extension's solver object under OSQP's Python wrapper when it offers what
    ``TaskQp._update`` and ``_run`` call, else None."""
    raw = getattr(solver, "_solver", None)
    usable = all(hasattr(raw, name) for name in ("update_data_vec", "update_data_mat", "solution", "info"))
    return raw if usable else None
