"""Payload faults: what the arm really carries changes, the plan's payload schedule (what the
controller is given in ``Reference.payload``) does not."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from forgepath.control.faults.window import Fault


@dataclass(frozen=True, kw_only=True)
class PayloadDrop(Fault):
    """From `at` on the payload is `fraction_kept` of what the plan carries (0: dropped; 0.5:
    half of a billet broke off). All 10 dynamic parameters scale (same shape, less of it).

    Attributes:
        fraction_kept: in [0, 1).
        at: s.
    """

    kind: str = field(init=False, default="payload_drop", repr=False)
    fraction_kept: float = 0.0

    def __post_init__(self) -> None:
        super().__post_init__()
        if not 0.0 <= self.fraction_kept < 1.0:
            raise ValueError(f"fraction_kept must be in [0, 1), got {self.fraction_kept}")

    def apply(self, parameters: np.ndarray) -> np.ndarray:
        """(N, 10) Pinocchio dynamic parameters -> those really carried."""
        return parameters * self.fraction_kept


@dataclass(frozen=True, kw_only=True)
class PayloadSlip(Fault):
    """From `at` on the payload sits `shift` further along in the gripper (tool frame): same
    mass and inertia about its centre of mass, the centre of mass moved.

    Attributes:
        shift: m, (3,) displacement of the centre of mass in the tool (TCP) frame.
        at: s.
    """

    kind: str = field(init=False, default="payload_slip", repr=False)
    shift: tuple[float, float, float]

    def __post_init__(self) -> None:
        super().__post_init__()
        shift = tuple(float(v) for v in self.shift)
        if len(shift) != 3 or not all(math.isfinite(v) for v in shift):
            raise ValueError(f"shift must be 3 finite lengths (m), got {self.shift}")
        object.__setattr__(self, "shift", shift)

    def apply(self, parameters: np.ndarray) -> np.ndarray:
        """(N, 10) [m, m c, I_origin (xx, xy, yy, xz, yz, zz)] -> with the com moved by `shift`:
        m c' = m (c + s), and I_origin' = I_origin - m [c]x^T [c]x + m [c']x^T [c']x."""
        p = np.array(parameters, dtype=float, copy=True)
        m = p[:, 0]
        with np.errstate(divide="ignore", invalid="ignore"):
            c = np.where(m[:, None] > 0.0, p[:, 1:4] / m[:, None], 0.0)
        c_new = c + np.asarray(self.shift)
        p[:, 1:4] = m[:, None] * c_new
        for a, b in ((c, -1.0), (c_new, 1.0)):  # m (|c|^2 I - c c^T), removed then added
            x, y, z = a[:, 0], a[:, 1], a[:, 2]
            p[:, 4] += b * m * (y * y + z * z)
            p[:, 5] += b * m * (-x * y)
            p[:, 6] += b * m * (x * x + z * z)
            p[:, 7] += b * m * (-x * z)
            p[:, 8] += b * m * (-y * z)
            p[:, 9] += b * m * (x * x + y * y)
        p[m <= 0.0] = parameters[m <= 0.0]
        return p
