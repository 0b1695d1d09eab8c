"""OSQP's embedded code for the controller's QP: one compiled call per control step.

On this small QP (12 variables, 18 rows) OSQP's Python extension spends about as long in its
bindings as in solving: a step is six calls into it (update q/l/u, update the matrices, warm
start, solve, read the info, read the solution), each converting its numpy arguments, and the
prediction and finiteness checks around them are numpy calls too (about 5 us of a 15 us QP
step in the controller). The same solver, generated as embedded C code for this QP shape by OSQP's own code
generator (control/osqp_embedded.py, what the C export contains) and compiled once
(cached on disk), does all of it in one ctypes call whose arguments are bound once:

    remember the previous solution or forget the history (as the caller decided from it),
    refuse crossed bounds (l > u), update q, l, u and the values of P and A,
    warm start from the prediction 2 s1 - s0 when two solutions are remembered, solve,
    copy x and y out, report status, iterations, primal residual and finiteness.

It runs the same C code as the extension on the same data in the same order, so it gives the
same iterates to the bit (tests/test_qp.py). What to accept stays with the caller
(control/qp.py TaskQp). The embedded code has no timers: the caller times the whole call.
"""

from __future__ import annotations

import ctypes
import logging
import os
import shutil
import subprocess
import tempfile
from pathlib import Path
from typing import Any, Mapping

import numpy as np
import osqp
import scipy.sparse as sp

from .compiled_function import cached_library
from .osqp_embedded import check_settings, generate_embedded_qp

logger = logging.getLogger(__name__)

PREFIX = "fpqp_"
COMPILE_FLAGS = ("-std=c99", "-O2", "-fPIC", "-shared")  # IEEE arithmetic: no -ffast-math, no FMA contraction

# The step around OSQP's embedded API (fpqp_memory.h from osqp_embedded.generate_embedded_qp).
STEP_SOURCE = r"""
#include <math.h>
#include <string.h>

#include "fpqp_memory.h"

/* The solver and the two solutions the next warm start is predicted from. Not relocatable
 * (fpqp_memory points into itself): initialised in place by fpqp_step_reset. */
typedef struct {
    fpqp_memory memory;
    double x_history[2][FPQP_N], y_history[2][FPQP_M]; /* oldest first */
    int history;
} fpqp_step_state;

/* One step's input and output, bound once by the caller. */
typedef struct {
    const double *q, *l, *u, *Px, *Ax; /* this step's data */
    double *x, *y;                     /* the solution (also what `remember` keeps next time) */
    double info[5];                    /* status, iterations, primal residual, x finite, y finite */
    int remember;                      /* in: keep the last solution (else forget them all) */
    int refused;                       /* out: 1 when l > u somewhere (nothing updated or solved) */
} fpqp_step_args;

size_t fpqp_step_size(void) { return sizeof(fpqp_step_state); }

void fpqp_step_reset(fpqp_step_state *s)
{
    fpqp_memory_init(&s->memory);
    s->history = 0;
}

static int all_finite(const double *v, int n)
{
    int i;
    for (i = 0; i < n; ++i) {
        if (!isfinite(v[i])) {
            return 0;
        }
    }
    return 1;
}

void fpqp_step(fpqp_step_state *s, fpqp_step_args *a)
{
    OSQPSolver *solver = fpqp_memory_solver(&s->memory);
    double guess_x[FPQP_N], guess_y[FPQP_M];
    int i;
    if (a->remember) {
        memcpy(s->x_history[0], s->x_history[1], sizeof s->x_history[0]);
        memcpy(s->y_history[0], s->y_history[1], sizeof s->y_history[0]);
        memcpy(s->x_history[1], a->x, sizeof s->x_history[1]);
        memcpy(s->y_history[1], a->y, sizeof s->y_history[1]);
        if (s->history < 2) {
            ++s->history;
        }
    } else {
        s->history = 0;
    }
    a->remember = 0;
    a->refused = 0;
    for (i = 0; i < FPQP_M; ++i) {
        if (a->l[i] > a->u[i]) {
            a->refused = 1; /* OSQP would keep its old data and answer the old problem */
            return;
        }
    }
    osqp_update_data_vec(solver, a->q, a->l, a->u);
    osqp_update_data_mat(solver, a->Px, OSQP_NULL, FPQP_P_NNZ, a->Ax, OSQP_NULL, FPQP_A_NNZ);
    if (s->history == 2) { /* 2 s1 - s0 in this order, as the C export computes it */
        for (i = 0; i < FPQP_N; ++i) {
            guess_x[i] = 2.0 * s->x_history[1][i] - s->x_history[0][i];
        }
        for (i = 0; i < FPQP_M; ++i) {
            guess_y[i] = 2.0 * s->y_history[1][i] - s->y_history[0][i];
        }
        osqp_warm_start(solver, guess_x, guess_y);
    }
    osqp_solve(solver);
    memcpy(a->x, solver->solution->x, sizeof(double) * FPQP_N);
    memcpy(a->y, solver->solution->y, sizeof(double) * FPQP_M);
    a->info[0] = (double)solver->info->status_val;
    a->info[1] = (double)solver->info->iter;
    a->info[2] = solver->info->prim_res;
    a->info[3] = all_finite(a->x, FPQP_N);
    a->info[4] = all_finite(a->y, FPQP_M);
}
"""


class _StepArgs(ctypes.Structure):
    _fields_ = [(name, ctypes.c_void_p) for name in ("q", "l", "u", "Px", "Ax", "x", "y")] + [
        ("info", ctypes.c_double * 5),
        ("remember", ctypes.c_int),
        ("refused", ctypes.c_int),
    ]


def build_step_library(P: sp.csc_matrix, q, A: sp.csc_matrix, l, u, settings: Mapping[str, Any]) -> Path | None:
    """The compiled step for this QP and these settings (cached by a hash of both, OSQP's
    version and the compiler), or None when it cannot be built here (no C compiler,
    FORGEPATH_NO_COMPILE, settings under which the embedded code would differ from the
    extension, or a failed build: the caller then uses the extension)."""
    try:
        check_settings(settings)
    except ValueError:
        return None
    digest = b"".join(np.ascontiguousarray(a).tobytes() for a in (P.indptr, P.indices, P.data, q, A.indptr,
                                                                    A.indices, A.data, l, u))  # fmt: skip
    key = digest + (repr(sorted(settings.items())) + osqp.__version__ + " ".join(COMPILE_FLAGS) + STEP_SOURCE).encode()
    try:
        return cached_library("osqp_step", key, lambda compiler, path: _build(P, q, A, l, u, settings, compiler, path))
    except (OSError, RuntimeError, ValueError, subprocess.CalledProcessError) as exc:
        logger.warning("building the embedded OSQP step failed (%s); using OSQP's Python extension", exc)
        return None


def _build(P, q, A, l, u, settings, compiler: str, library: Path) -> None:
    with tempfile.TemporaryDirectory(dir=library.parent) as work:
        qp = generate_embedded_qp(P, q, A, l, u, settings, Path(work) / "osqp", prefix=PREFIX)
        step = Path(work) / "fpqp_step.c"
        step.write_text(STEP_SOURCE)
        partial = Path(work) / library.name
        command = [compiler, *COMPILE_FLAGS, *(f"-I{d}" for d in qp.include_dirs), str(step), *map(str, qp.sources),
                   "-o", str(partial), "-lm"]  # fmt: skip
        subprocess.run(command, check=True, capture_output=True)
        os.replace(partial, library)  # atomic: concurrent processes see all of it or nothing
        shutil.rmtree(qp.directory, ignore_errors=True)


class EmbeddedOsqpStep:
    """The compiled step of one QP shape, with its own solver memory and argument block.

    Args:
        library: from build_step_library.
        shape: (n, m, P_nnz, A_nnz): variables, rows, stored entries of P and A.

    ``bind(q, l, u, Px, Ax)`` points the step at the arrays it reads (once, or when they
    change); ``step(remember)`` runs one step; ``x``, ``y`` (buffers, overwritten each step)
    and ``info()``, ``refused`` describe it. ``reset()`` puts the solver back to right after
    setup, without history.
    """

    def __init__(self, library: Path, shape: tuple[int, int, int, int]):
        self.shape = shape
        n, m, _, _ = shape
        self._library = ctypes.CDLL(str(library))
        self._library.fpqp_step_size.restype = ctypes.c_size_t
        self._state = ctypes.create_string_buffer(self._library.fpqp_step_size())
        self.x, self.y = np.zeros(n), np.zeros(m)
        self._args = _StepArgs()
        self._args.x, self._args.y = self.x.ctypes.data, self.y.ctypes.data
        self._bound: tuple[np.ndarray, ...] = ()
        self._call = self._library.fpqp_step
        self._call.argtypes = (ctypes.c_void_p, ctypes.c_void_p)
        self._call.restype = None
        self._call_args = (ctypes.addressof(self._state), ctypes.addressof(self._args))
        # a numpy view of the info block: one tolist() reads it (ctypes reads a value at a time)
        self._info = np.ctypeslib.as_array(self._args.info)
        self.reset()

    def bind(self, q: np.ndarray, l: np.ndarray, u: np.ndarray, Px: np.ndarray, Ax: np.ndarray) -> None:
        """Read each step's data from these arrays (kept referenced; C-contiguous float64 of
        the shape's lengths, checked: the C code reads exactly that many values)."""
        n, m, p_nnz, a_nnz = self.shape
        arrays = (q, l, u, Px, Ax)
        for name, array, size in zip(("q", "l", "u", "Px", "Ax"), arrays, (n, m, m, p_nnz, a_nnz)):
            if not (isinstance(array, np.ndarray) and array.dtype == np.float64 and array.flags["C_CONTIGUOUS"]
                    and array.shape == (size,)):  # fmt: skip
                raise ValueError(f"{name} must be a C-contiguous float64 array of shape ({size},)")
            setattr(self._args, name, array.ctypes.data)
        self._bound = arrays

    @property
    def bound(self) -> tuple[np.ndarray, ...]:
        """The arrays (q, l, u, Px, Ax) the step reads."""
        return self._bound

    def reset(self) -> None:
        self._library.fpqp_step_reset(self._state)
        self._args.remember = 0

    def step(self, remember: bool) -> None:
        """One step on the data now in the bound arrays; `remember`: keep the previous step's
        solution for the prediction (it was accepted), else forget every kept solution."""
        if not self._bound:
            raise RuntimeError("bind() the data arrays before the first step")
        self._args.remember = remember
        self._call(*self._call_args)

    @property
    def refused(self) -> bool:
        return bool(self._args.refused)

    def info(self) -> tuple[int, int, float, bool, bool]:
        """(status value, iterations, primal residual, x finite, y finite) of the last step."""
        status, iterations, residual, x_finite, y_finite = self._info.tolist()
        return int(status), int(iterations), residual, x_finite != 0.0, y_finite != 0.0
