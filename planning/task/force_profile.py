"""Force profiles: the desired normal contact force over a contact segment.

Forces are in N, magnitudes pressing along -normal of the surface (>= 0); times in s from the
start of the segment. A profile is a plain value the reference (control/simulation/reference.py) and the
exported C controller (control/export_c/reference_table.py) evaluate.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Union

import numpy as np


def _force(value, what: str) -> float:
    value = float(value)
    if not (math.isfinite(value) and value >= 0.0):
        raise ValueError(f"{what} must be a finite force >= 0 N, got {value}")
    return value


@dataclass(frozen=True)
class ForceRamp:
    """Normal force going linearly from `initial` to `final` over `duration`, then held.

    Attributes:
        initial, final: N, pressing along -normal (>= 0).
        duration: s from the segment start (> 0).
    """

    initial: float
    final: float
    duration: float

    def __post_init__(self) -> None:
        object.__setattr__(self, "initial", _force(self.initial, "initial"))
        object.__setattr__(self, "final", _force(self.final, "final"))
        duration = float(self.duration)
        if not (math.isfinite(duration) and duration > 0.0):
            raise ValueError(f"ramp duration must be > 0 s, got {duration}")
        object.__setattr__(self, "duration", duration)

    def at(self, t):
        """Desired normal force (N) at time t (s) after the segment start; t may be an array
        of times (the forces at each, as an array)."""
        s = np.minimum(np.maximum(np.asarray(t, dtype=float) / self.duration, 0.0), 1.0)
        return self.initial + s * (self.final - self.initial)


@dataclass(frozen=True)
class ForceHold:
    """Constant normal force `value`, N (pressing along -normal, >= 0)."""

    value: float

    def __post_init__(self) -> None:
        object.__setattr__(self, "value", _force(self.value, "value"))

    def at(self, t):
        """Desired normal force (N) at any time t (s); for an array of times, an array."""
        return np.full(np.shape(t), self.value) if np.ndim(t) else self.value


ForceProfile = Union[ForceRamp, ForceHold]
"""The force profiles a contact segment can ask for."""

__all__ = ["ForceHold", "ForceProfile", "ForceRamp"]
