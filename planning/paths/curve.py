"""Position curves: the tool centre point position as a function of its own arc length.

A curve knows nothing of orientation or of the path parameter; a `Move` couples a curve with
an orientation profile and maps the path parameter onto both.
"""

from __future__ import annotations

from typing import NamedTuple, Protocol

import numpy as np


class CurvePoints(NamedTuple):
    """Samples of a position curve at arc lengths sigma (m), world frame.

    Attributes:
        position: (N, 3) points, m.
        tangent: (N, 3) dp/dsigma, unit vectors (zero on a curve of zero length).
        curvature: (N, 3) d2p/dsigma2, 1/m (points to the centre of curvature).
    """

    position: np.ndarray
    tangent: np.ndarray
    curvature: np.ndarray


class PositionCurve(Protocol):
    """What a `Move` needs from a curve: its length and its points by arc length."""

    @property
    def length(self) -> float:
        """Arc length, m."""
        ...

    @property
    def start(self) -> np.ndarray:
        """First point (3,), m."""
        ...

    @property
    def end(self) -> np.ndarray:
        """Last point (3,), m."""
        ...

    def evaluate(self, sigma: np.ndarray) -> CurvePoints:
        """Points, tangents and curvature vectors at arc lengths `sigma` (N,), m."""
        ...


def as_point(value, name: str) -> np.ndarray:
    """A read-only float (3,) array, so that frozen dataclasses holding it stay frozen."""
    point = np.array(value, dtype=float).reshape(-1)
    if point.shape != (3,) or not np.all(np.isfinite(point)):
        raise ValueError(f"{name} must be 3 finite numbers, got {value!r}")
    point.setflags(write=False)
    return point


def as_unit_vector(value, name: str) -> np.ndarray:
    """A read-only unit (3,) array; zero vectors are refused."""
    vector = as_point(value, name)
    norm = np.linalg.norm(vector)
    if norm < 1e-12:
        raise ValueError(f"{name} must not be the zero vector")
    unit = vector / norm
    unit.setflags(write=False)
    return unit
