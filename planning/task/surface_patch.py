"""SurfacePatch: a plane patch of the cell the tool presses on (die, workpiece, mould).

A plain value of the planning layer: the face builds it from the scenario's surface, the
simulated cell (control/cell/scene.py) mounts it on a spring, the reference (control/simulation/reference.py)
reads its normal, point and stiffness, and the planner can check a path against it.

Frames: world z up; lengths in m, stiffness in N/m.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

UNIT_TOLERANCE = 1e-9  # |norm - 1| and |x . normal| accepted for the unit, orthogonal axes
DEFAULT_THICKNESS = 0.05  # m: the solid behind a surface patch (a die face, a fixture plate)


def _vector(values, size: int, what: str) -> tuple[float, ...]:
    out = tuple(float(v) for v in values)
    if len(out) != size or not all(math.isfinite(v) for v in out):
        raise ValueError(f"{what} must be {size} finite numbers, got {values!r}")
    return out


@dataclass(frozen=True)
class SurfacePatch:
    """A plane patch: centre, frame, extent and the stiffness of the material behind it.

    Attributes:
        name: the surface's name (what a ``SegmentContact`` refers to).
        position: the patch centre, a point on the plane, m, world frame (3,).
        normal: unit outward normal, from the material towards the tool, world frame (3,).
            A contact presses along -normal.
        x_axis: unit in-plane axis of the patch frame, world frame (3,), orthogonal to
            `normal`; the frame is (x_axis, y_axis = normal x x_axis, normal).
        stiffness: environment stiffness k_e, N/m: contact force f = k_e * penetration (> 0).
        size: extent (m) along x_axis and y_axis, centred on `position`; None = unbounded.
        thickness: m, depth of the solid behind the patch, along -normal (for collision
            checking, ``planning.collision.surface_solid``; > 0).
    """

    name: str
    position: tuple[float, float, float]
    normal: tuple[float, float, float]
    x_axis: tuple[float, float, float]
    stiffness: float
    size: tuple[float, float] | None = None
    thickness: float = DEFAULT_THICKNESS

    def __post_init__(self) -> None:
        set_ = object.__setattr__
        set_(self, "position", _vector(self.position, 3, "position"))
        set_(self, "normal", _vector(self.normal, 3, "normal"))
        set_(self, "x_axis", _vector(self.x_axis, 3, "x_axis"))
        set_(self, "stiffness", float(self.stiffness))
        n, x = np.array(self.normal), np.array(self.x_axis)
        if abs(np.linalg.norm(n) - 1.0) > UNIT_TOLERANCE or abs(np.linalg.norm(x) - 1.0) > UNIT_TOLERANCE:
            raise ValueError(f"surface '{self.name}': normal and x_axis must be unit vectors")
        if abs(float(n @ x)) > UNIT_TOLERANCE:
            raise ValueError(f"surface '{self.name}': x_axis must lie in the plane (orthogonal to the normal)")
        if not self.stiffness > 0.0:
            raise ValueError(f"surface '{self.name}': stiffness must be > 0 N/m, got {self.stiffness}")
        set_(self, "thickness", float(self.thickness))
        if not (math.isfinite(self.thickness) and self.thickness > 0.0):
            raise ValueError(f"surface '{self.name}': thickness must be > 0 m, got {self.thickness}")
        if self.size is not None:
            size = _vector(self.size, 2, "size")
            if not min(size) > 0.0:
                raise ValueError(f"surface '{self.name}': size must be > 0 m, got {size}")
            set_(self, "size", size)

    @property
    def y_axis(self) -> tuple[float, float, float]:
        """The second in-plane axis, normal x x_axis (unit), world frame."""
        y = np.cross(np.array(self.normal), np.array(self.x_axis))
        return (float(y[0]), float(y[1]), float(y[2]))

    def rotation(self) -> np.ndarray:
        """3x3 rotation of the patch frame in the world frame: columns x_axis, y_axis, normal."""
        z = np.array(self.normal)
        x = np.array(self.x_axis)
        return np.column_stack([x, np.cross(z, x), z])

    def signed_distance(self, point) -> float:
        """Distance (m) of `point` (world) from the plane, positive on the normal's side."""
        return float(np.subtract(point, self.position) @ np.array(self.normal))


__all__ = ["SurfacePatch"]
