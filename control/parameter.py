"""A value that a compiled controller function reads each step: a CasADi symbol and its buffer.

Tasks and limits are written once, as CasADi expressions of the model terms and of their own
parameters (targets, gains, contact command); the hybrid controller compiles all of them into
one function (control/qp.py). A Parameter is one such input: ``symbol`` appears in the
expressions, ``set()`` writes the numeric value into the buffer the compiled function reads
(bound once with ``Function.buffer``), so setting a target costs a copy, not a call.
"""

from __future__ import annotations

import casadi
import numpy as np


class Parameter:
    """A named (rows x cols) input of the compiled controller function.

    Matrices are stored column-major (CasADi's layout) in ``buffer``; ``set`` and ``value``
    take and give them the numpy way.
    """

    def __init__(self, name: str, rows: int, cols: int = 1, value: np.ndarray | float | None = None):
        self.name = name
        self.shape = (rows, cols)
        self.symbol = casadi.SX.sym(name, rows, cols)
        # (cols, rows) C-ordered memory is (rows, cols) column-major.
        self.buffer = np.zeros((cols, rows)) if cols > 1 else np.zeros(rows)
        if value is not None:
            self.set(value)

    def set(self, value: np.ndarray | float) -> None:
        """Write `value` (shape (rows,), (rows, cols) or a scalar) into the buffer."""
        if self.shape[1] > 1:
            self.buffer[:] = np.asarray(value, dtype=float).T
        else:
            self.buffer[:] = value

    @property
    def value(self) -> np.ndarray:
        """The current value, (rows,) or (rows, cols)."""
        return self.buffer.T.copy() if self.shape[1] > 1 else self.buffer.copy()
