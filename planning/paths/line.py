"""Line: the straight TCP path from one point to another (or a point, for pure rotations)."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from forgepath.planning.paths.curve import CurvePoints, as_point


@dataclass(frozen=True, eq=False)
class Line:
    """A straight line from `start` to `end` (world frame, m).

    `start == end` is allowed: the TCP stays put, which is how a pure-orientation move is built.
    """

    start: np.ndarray
    end: np.ndarray
    direction: np.ndarray = field(init=False, repr=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "start", as_point(self.start, "Line start"))
        object.__setattr__(self, "end", as_point(self.end, "Line end"))
        chord = self.end - self.start
        length = np.linalg.norm(chord)
        direction = chord / length if length > 0 else np.zeros(3)
        direction.setflags(write=False)
        object.__setattr__(self, "direction", direction)

    @property
    def length(self) -> float:
        """Length, m."""
        return float(np.linalg.norm(self.end - self.start))

    def evaluate(self, sigma: np.ndarray) -> CurvePoints:
        """Points at distances `sigma` (N,) m from the start."""
        sigma = np.asarray(sigma, dtype=float).reshape(-1)
        tangent = np.broadcast_to(self.direction, (sigma.size, 3)).copy()
        return CurvePoints(self.start + sigma[:, None] * self.direction, tangent, np.zeros((sigma.size, 3)))
