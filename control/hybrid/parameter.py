"""An input of the controller's compiled QP data: a CasADi symbol with a name and a shape.

Tasks and limits are written once, as CasADi expressions of the model terms and of their own
parameters; the hybrid controller compiles all of them into one C function (control/hybrid/qp.py)
that its C step calls (control/hybrid/controller_c/). A Parameter is one input: ``symbol`` appears in
the expressions, and the C step's ``fp_qp_parameters`` has a member of the same name. A
*constant* parameter (gains, weights, limits) carries its value: it is written once by
``fp_controller_init`` from the settings (``fp_settings.qp_constants``), not every step, so
that one compiled library serves every value.
"""

from __future__ import annotations

import casadi
import numpy as np


class Parameter:
    """A named (rows x cols) input of the compiled QP data function.

    Args:
        name: a C identifier (the member of ``fp_qp_parameters``).
        rows, cols: shape; matrices are column-major in C (CasADi's layout).
        value: for a constant parameter, its value ((rows,), (rows, cols) or a scalar).
        constant: set once from the settings rather than by the step.
    """

    def __init__(self, name: str, rows: int, cols: int = 1, value=None, constant: bool = False):
        self.name = name
        self.shape = (rows, cols)
        self.symbol = casadi.SX.sym(name, rows, cols)
        self.constant = constant
        self.value = (
            None
            if value is None
            else np.broadcast_to(
                np.asarray(value, dtype=float).reshape(-1) if cols == 1 else np.asarray(value, dtype=float),
                (rows,) if cols == 1 else self.shape,
            ).copy()
        )

    @property
    def size(self) -> int:
        return self.shape[0] * self.shape[1]

    def flat_value(self) -> np.ndarray:
        """The value in C's (column-major) order."""
        if self.value is None:
            raise ValueError(f"parameter {self.name} has no value")
        return self.value.T.reshape(-1) if self.shape[1] > 1 else self.value


def constant(name: str, value) -> Parameter:
    """A constant vector parameter holding `value`."""
    value = np.atleast_1d(np.asarray(value, dtype=float))
    return Parameter(name, value.size, value=value, constant=True)
