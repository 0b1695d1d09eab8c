"""Numbers written into generated C source."""

from __future__ import annotations

import math


def c_double(x: float, what: str = "constant") -> str:
    """`x` as a C double literal: Python's shortest round-trip repr, which C compilers read back
    to the same double. ValueError for NaN or inf (no C99 literal; and a sign of bad data)."""
    x = float(x)
    if not math.isfinite(x):
        raise ValueError(f"non-finite {what}: {x}")
    return repr(x)
