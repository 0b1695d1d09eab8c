"""Faults of the workpiece and fixture surfaces: removed, moved, locally stiffer or softer.

The surface keeps its planned values in the plan (``SurfacePatch``) and in what the controller
is given (``Reference.contact``); only the simulated cell changes.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from forgepath.control.faults.window import Fault, WindowedFault


@dataclass(frozen=True, kw_only=True)
class SurfaceRemoved(Fault):
    """The surface is gone from `at` on (the workpiece breaks away from the fixture): its plate
    stops colliding and is hidden, so the contact force drops to 0.

    Attributes:
        surface: the surface's name (``Cell.surfaces``).
        at: s, when it goes.
    """

    kind: str = field(init=False, default="surface_removed", repr=False)
    surface: str


@dataclass(frozen=True, kw_only=True)
class SurfaceMoved(Fault):
    """The surface is displaced by `offset` from `at` on (0: a casting misplaced from the start;
    later: it shifts in the fixture, a step).

    Attributes:
        surface: the surface's name.
        offset: m, (3,) displacement in the world frame (e.g. (0, 0, 0.003): 3 mm higher, so a
            tool coming down touches 3 mm earlier).
        at: s, when it moves.
    """

    kind: str = field(init=False, default="surface_moved", repr=False)
    surface: str
    offset: tuple[float, float, float]

    def __post_init__(self) -> None:
        super().__post_init__()
        offset = tuple(float(v) for v in self.offset)
        if len(offset) != 3 or not all(math.isfinite(v) for v in offset):
            raise ValueError(f"offset must be 3 finite lengths (m), got {self.offset}")
        object.__setattr__(self, "offset", offset)


@dataclass(frozen=True, kw_only=True)
class StiffnessChange(WindowedFault):
    """The surface's stiffness k_e is `factor` times the planned one over a time window and,
    if `center` is given, only while the tool tip is within `radius` of it (a burr or a flash
    lump: a local step; a short window: a spike).

    The cell keeps each plate's natural frequency and damping ratio (``CellOptions``): the
    plate's mass and damping scale with the stiffness too.

    Attributes:
        surface: the surface's name.
        factor: k_e multiplier, > 0 (3: three times stiffer; 0.5: softer).
        at, duration: s, the time window (duration None: until the end).
        center: m, (3,) world point of the region (on the surface), or None: everywhere.
        radius: m, the region is the disc of this radius about `center` in the surface plane
            (the TCP's distance from `center` with the normal component removed).
    """

    kind: str = field(init=False, default="stiffness_change", repr=False)
    surface: str
    factor: float
    center: tuple[float, float, float] | None = None
    radius: float = 0.0

    def __post_init__(self) -> None:
        super().__post_init__()
        if not (math.isfinite(self.factor) and self.factor > 0.0):
            raise ValueError(f"factor must be a finite number > 0, got {self.factor}")
        if self.center is not None:
            center = tuple(float(v) for v in self.center)
            if len(center) != 3 or not all(math.isfinite(v) for v in center):
                raise ValueError(f"center must be 3 finite lengths (m), got {self.center}")
            object.__setattr__(self, "center", center)
            if not (math.isfinite(self.radius) and self.radius > 0.0):
                raise ValueError(f"a region needs a radius > 0 m, got {self.radius}")

    def in_region(self, point: np.ndarray, normal: np.ndarray) -> bool:
        """Whether `point` (m, world) lies over the region (always, without a region)."""
        if self.center is None:
            return True
        d = np.asarray(point, dtype=float) - np.asarray(self.center)
        d = d - (d @ normal) * normal
        return bool(d @ d <= self.radius * self.radius)
