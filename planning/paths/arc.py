"""Arc: a circular TCP path, from three points or from centre, axis and angle."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

from forgepath.planning.paths.curve import CurvePoints, as_point, as_unit_vector


@dataclass(frozen=True, eq=False)
class Arc:
    """A circular arc in world coordinates.

    The arc starts at `start` and turns by `angle` (rad, right-handed about `axis`, may be
    negative or exceed 2 pi) around the line through `centre` along `axis`.

    Attributes:
        centre: a point on the rotation axis (3,), m; it is moved along the axis into the
            plane of `start`, so that it is the centre of the circle.
        axis: unit rotation axis (3,).
        start: first point (3,), m.
        angle: signed turning angle, rad.
    """

    centre: np.ndarray
    axis: np.ndarray
    start: np.ndarray
    angle: float

    def __post_init__(self) -> None:
        axis = as_unit_vector(self.axis, "Arc axis")
        start = as_point(self.start, "Arc start")
        centre = as_point(self.centre, "Arc centre")
        # Project the centre into the plane of the circle: then start - centre is the radius.
        centre = centre + np.dot(start - centre, axis) * axis
        centre.setflags(write=False)
        object.__setattr__(self, "axis", axis)
        object.__setattr__(self, "start", start)
        object.__setattr__(self, "centre", centre)
        object.__setattr__(self, "angle", float(self.angle))
        if self.radius < 1e-9:
            raise ValueError("Arc start lies on the axis: the radius is zero")
        if self.angle == 0.0:
            raise ValueError("Arc angle is zero; use a Line")

    @classmethod
    def through(cls, start, via, end) -> "Arc":
        """The arc from `start` through `via` to `end` (world frame, m)."""
        p0, p1, p2 = as_point(start, "Arc start"), as_point(via, "Arc via"), as_point(end, "Arc end")
        normal = np.cross(p1 - p0, p2 - p1)
        if np.linalg.norm(normal) < 1e-9 * max(1.0, np.linalg.norm(p2 - p0) ** 2):
            raise ValueError(f"Arc points {p0}, {p1}, {p2} are collinear or coincide: no unique circle")
        axis = normal / np.linalg.norm(normal)
        # Circumcentre of the triangle (standard formula, relative to p2).
        a, b = p0 - p2, p1 - p2
        axb = np.cross(a, b)
        centre = p2 + np.cross(np.dot(a, a) * b - np.dot(b, b) * a, axb) / (2.0 * np.dot(axb, axb))
        r0, r2 = p0 - centre, p2 - centre
        # With the axis chosen so that start -> via -> end turns positively, the angle from
        # start to end (through via) lies in (0, 2 pi).
        angle = np.arctan2(np.dot(axis, np.cross(r0, r2)), np.dot(r0, r2)) % (2.0 * np.pi)
        return cls(centre=centre, axis=axis, start=p0, angle=angle)

    @property
    def radius(self) -> float:
        """Radius, m."""
        return float(np.linalg.norm(self.start - self.centre))

    @property
    def length(self) -> float:
        """Arc length, m."""
        return self.radius * abs(self.angle)

    @property
    def end(self) -> np.ndarray:
        """Last point (3,), m."""
        return self.evaluate(np.array([self.length])).position[0]

    def evaluate(self, sigma: np.ndarray) -> CurvePoints:
        """Points at arc lengths `sigma` (N,) m from the start."""
        sigma = np.asarray(sigma, dtype=float).reshape(-1)
        radius = self.radius
        turn = np.sign(self.angle)
        radial = Rotation.from_rotvec((turn * sigma / radius)[:, None] * self.axis).apply(self.start - self.centre)
        radial = radial.reshape(-1, 3)
        tangent = turn * np.cross(self.axis, radial) / radius
        return CurvePoints(self.centre + radial, tangent, -radial / radius**2)
