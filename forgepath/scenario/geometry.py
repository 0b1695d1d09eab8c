"""Geometry of scenario paths: tool frames, rotations and circular arcs (world frame, SI).

Pure math on tuples and numpy; knows nothing of YAML or pydantic. Planning can use the same
functions to build its paths, so the loader's checks and the planned path cannot disagree.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

Vec3 = tuple[float, float, float]
Matrix3 = tuple[Vec3, Vec3, Vec3]

# Below these, a leg or a turn is treated as no motion at all (0.1 mm; 0.01 deg).
MIN_LENGTH = 1e-4
MIN_ANGLE = math.radians(0.01)


def as_vec3(values) -> Vec3:
    a, b, c = (float(v) for v in np.asarray(values, dtype=float).reshape(3))
    return (a, b, c)


def as_matrix3(matrix) -> Matrix3:
    m = np.asarray(matrix, dtype=float).reshape(3, 3)
    return (as_vec3(m[0]), as_vec3(m[1]), as_vec3(m[2]))


def rpy_matrix(rpy: Vec3) -> np.ndarray:
    """R = Rz(yaw) Ry(pitch) Rx(roll) for rpy = (roll, pitch, yaw) in rad (pinocchio.rpy)."""
    return pin.rpy.rpyToMatrix(np.asarray(rpy, dtype=float))


def axis_angle_matrix(axis: Vec3, angle: float) -> np.ndarray:
    """Rotation by `angle` (rad, right-handed) about the unit `axis`."""
    return pin.exp3(np.asarray(axis, dtype=float) * angle)


def rotation_angle(a: np.ndarray, b: np.ndarray) -> float:
    """Angle (rad) of the rotation taking orientation `a` to `b` (SO(3) log, not Euler)."""
    return float(np.linalg.norm(pin.log3(np.asarray(a).T @ np.asarray(b))))


@dataclass(frozen=True)
class Frame:
    """A tool pose in the world frame.

    Attributes:
        position: m, world frame.
        rotation: 3x3 rotation matrix (rows), columns are the tool axes in world coordinates.
    """

    position: Vec3
    rotation: Matrix3

    @classmethod
    def from_se3(cls, placement: pin.SE3) -> "Frame":
        return cls(as_vec3(placement.translation), as_matrix3(placement.rotation))

    @classmethod
    def from_rpy(cls, position: Vec3, rpy: Vec3) -> "Frame":
        return cls(as_vec3(position), as_matrix3(rpy_matrix(rpy)))

    def rotation_matrix(self) -> np.ndarray:
        return np.array(self.rotation)

    def se3(self) -> pin.SE3:
        return pin.SE3(self.rotation_matrix(), np.array(self.position))

    def rpy(self) -> Vec3:
        """(roll, pitch, yaw) in rad, R = Rz(yaw) Ry(pitch) Rx(roll)."""
        return as_vec3(pin.rpy.matrixToRpy(self.rotation_matrix()))

    def with_position(self, position) -> "Frame":
        return Frame(as_vec3(position), self.rotation)

    def with_rotation(self, rotation) -> "Frame":
        return Frame(self.position, as_matrix3(rotation))


def distance(a, b) -> float:
    return float(np.linalg.norm(np.subtract(a, b)))


@dataclass(frozen=True)
class ArcGeometry:
    """A circular arc in the world frame (m, rad).

    The point at path parameter s in [0, 1] is ``center + R(axis, s * angle) (start - center)``.

    Attributes:
        center: circle centre (in the plane of the arc).
        axis: unit normal of the arc's plane; the arc turns right-handed about it.
        radius: m.
        angle: swept angle, rad, in (0, 2 pi].
        start, end: end points.
    """

    center: Vec3
    axis: Vec3
    radius: float
    angle: float
    start: Vec3
    end: Vec3

    @property
    def length(self) -> float:
        return self.radius * self.angle

    def point(self, s: float) -> Vec3:
        """Position at path parameter s in [0, 1]."""
        offset = np.subtract(self.start, self.center)
        return as_vec3(np.add(self.center, axis_angle_matrix(self.axis, s * self.angle) @ offset))


class ArcError(ValueError):
    """The arc's points do not define a circle (coincident or collinear points, zero radius)."""


def arc_through_points(start: Vec3, via: Vec3, end: Vec3) -> ArcGeometry:
    """The arc from `start` through `via` to `end`.

    Raises:
        ArcError: if two points coincide or the three are collinear.
    """
    p0, p1, p2 = (np.asarray(p, dtype=float) for p in (start, via, end))
    for a, b, what in ((p0, p1, "start and via"), (p1, p2, "via and to"), (p0, p2, "start and to")):
        if np.linalg.norm(a - b) < MIN_LENGTH:
            raise ArcError(f"{what} points coincide (zero-length arc)")
    u, v = p1 - p0, p2 - p0
    normal = np.cross(u, v)
    # |u x v| / (|u| |v|) is the sine of the angle at the start: ~0 means the points are on a line.
    if np.linalg.norm(normal) < 1e-6 * np.linalg.norm(u) * np.linalg.norm(v):
        raise ArcError("the three points (start, via, to) are collinear: no circle passes through them")
    axis = normal / np.linalg.norm(normal)
    # Circumcentre of the triangle p0 p1 p2.
    uu, vv, uv = u @ u, v @ v, u @ v
    denom = 2.0 * (uu * vv - uv**2)
    center = p0 + (vv * (uu - uv) * u + uu * (vv - uv) * v) / denom
    r0, r2 = p0 - center, p2 - center
    angle = math.atan2(float(axis @ np.cross(r0, r2)), float(r0 @ r2))
    if angle <= 0.0:  # the axis makes start -> via -> end turn positively; the end is past pi
        angle += 2.0 * math.pi
    return ArcGeometry(as_vec3(center), as_vec3(axis), float(np.linalg.norm(r0)), angle, as_vec3(p0), as_vec3(p2))


def arc_around_center(
    start: Vec3, center: Vec3, axis: Vec3, angle: float, plane_tolerance: float = 1e-3
) -> ArcGeometry:
    """The arc from `start` turning `angle` (rad, right-handed, sign flips the axis) about the
    line through `center` along `axis`.

    Raises:
        ArcError: if the start lies on the axis, off the arc's plane by more than
            `plane_tolerance` (m; the centre should be given in the plane of the arc), or the
            angle is zero or more than a full turn.
    """
    axis_v = np.asarray(axis, dtype=float)
    axis_v = axis_v / np.linalg.norm(axis_v)
    if abs(angle) < MIN_ANGLE:
        raise ArcError("the arc angle is zero (zero-length arc)")
    if abs(angle) > 2.0 * math.pi + 1e-9:
        raise ArcError(f"the arc angle {math.degrees(angle):.1f} deg is more than a full turn")
    if angle < 0.0:
        axis_v, angle = -axis_v, -angle
    offset = np.subtract(start, center)
    off_plane = float(offset @ axis_v)
    if abs(off_plane) > plane_tolerance:
        raise ArcError(
            f"the arc starts {off_plane * 1e3:.1f} mm off the plane through the centre normal to the axis "
            "(give the centre in the plane of the arc)"
        )
    radial = offset - off_plane * axis_v
    radius = float(np.linalg.norm(radial))
    if radius < MIN_LENGTH:
        raise ArcError("the arc starts on its axis (zero radius)")
    center_in_plane = np.asarray(start, dtype=float) - radial
    end = center_in_plane + axis_angle_matrix(as_vec3(axis_v), angle) @ radial
    return ArcGeometry(as_vec3(center_in_plane), as_vec3(axis_v), radius, float(angle), as_vec3(start), as_vec3(end))
