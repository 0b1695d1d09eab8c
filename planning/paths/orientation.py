"""Orientation profiles: the tool rotation as a function of the progress lambda in [0, 1].

A profile is evaluated at the progress along its move (0 at the start, 1 at the end) and
returns rotations (world frame, 3x3) with their angular velocity and acceleration per unit of
progress, expressed in the world frame. A `Move` rescales these to the path parameter.

Three profiles cover forging and casting cells:

- `FixedOrientation`: the tool keeps its rotation (transfer moves, straight deburring).
- `slerp_orientation`: shortest rotation from one orientation to another at a constant axis.
- `tilt_orientation`: rotation about a fixed world axis through the TCP by a given angle, which
  may exceed 180 deg (a ladle tilting while it pours).

The last two are the same curve on SO(3), R(lambda) = exp(h(lambda) phi) R0 with a constant world
rotation vector phi, so both are a `RotationSweep`. The easing h is linear (constant angular
rate) or "smooth" (quintic: angular rate and acceleration are zero at both ends, so the move
joins anything without a jump in angular velocity).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal, NamedTuple, Protocol

import numpy as np
import pinocchio as pin
from scipy.spatial.transform import Rotation

from forgepath.planning.paths.curve import as_point, as_unit_vector

Easing = Literal["linear", "smooth"]

# Largest slope of the quintic smoothstep h(x) = 10x^3 - 15x^4 + 6x^5 (at x = 1/2).
_SMOOTH_PEAK_SLOPE = 1.875


class OrientationPoints(NamedTuple):
    """Samples of an orientation profile at progress values lambda (N,).

    Attributes:
        rotation: (N, 3, 3) tool rotations in the world frame.
        rate: (N, 3) angular velocity per unit lambda, world frame, rad.
        rate_derivative: (N, 3) derivative of `rate` with respect to lambda, world frame, rad.
    """

    rotation: np.ndarray
    rate: np.ndarray
    rate_derivative: np.ndarray


class OrientationProfile(Protocol):
    """What a `Move` needs from an orientation profile."""

    @property
    def start(self) -> np.ndarray:
        """Rotation at lambda = 0 (3, 3)."""
        ...

    @property
    def end(self) -> np.ndarray:
        """Rotation at lambda = 1 (3, 3)."""
        ...

    @property
    def angle(self) -> float:
        """Angle turned from start to end along the profile, rad (>= 0)."""
        ...

    @property
    def peak_rate(self) -> float:
        """Largest angular speed per unit lambda, rad."""
        ...

    def evaluate(self, progress: np.ndarray) -> OrientationPoints: ...

    def window(self, lower: float, upper: float) -> "OrientationProfile":
        """The part of the profile between progress `lower` and `upper`, as a profile over [0, 1]."""
        ...


def as_rotation(value, name: str) -> np.ndarray:
    """A read-only proper rotation matrix (3, 3); refuses matrices that are not rotations."""
    matrix = np.array(value, dtype=float)
    if matrix.shape != (3, 3):
        raise ValueError(f"{name} must be a 3x3 rotation matrix, got shape {matrix.shape}")
    if not np.allclose(matrix @ matrix.T, np.eye(3), atol=1e-6) or np.linalg.det(matrix) < 0:
        raise ValueError(f"{name} is not a rotation matrix (R R^T != I or det R < 0)")
    # Re-orthonormalise so that tiny input errors do not accumulate along the path.
    matrix = Rotation.from_matrix(matrix).as_matrix()
    matrix.setflags(write=False)
    return matrix


def ease(progress: np.ndarray, easing: Easing) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Easing h(x) and its first two derivatives, for x in [0, 1]."""
    x = np.asarray(progress, dtype=float)
    if easing == "linear":
        return x, np.ones_like(x), np.zeros_like(x)
    if easing == "smooth":
        return (
            x**3 * (10.0 - 15.0 * x + 6.0 * x**2),
            30.0 * x**2 * (1.0 - x) ** 2,
            60.0 * x * (1.0 - x) * (1.0 - 2.0 * x),
        )
    raise ValueError(f"unknown easing '{easing}' (expected 'linear' or 'smooth')")


@dataclass(frozen=True, eq=False)
class FixedOrientation:
    """The tool keeps `rotation` (3x3, world frame) along the whole move."""

    rotation: np.ndarray

    def __post_init__(self) -> None:
        object.__setattr__(self, "rotation", as_rotation(self.rotation, "FixedOrientation rotation"))

    @property
    def start(self) -> np.ndarray:
        return self.rotation

    @property
    def end(self) -> np.ndarray:
        return self.rotation

    angle = 0.0
    peak_rate = 0.0

    def evaluate(self, progress: np.ndarray) -> OrientationPoints:
        n = np.asarray(progress).reshape(-1).size
        return OrientationPoints(np.broadcast_to(self.rotation, (n, 3, 3)).copy(), np.zeros((n, 3)), np.zeros((n, 3)))

    def window(self, lower: float, upper: float) -> "FixedOrientation":
        return self


@dataclass(frozen=True, eq=False)
class RotationSweep:
    """R(lambda) = exp(h(x) phi) R0 with x = lower + (upper - lower) lambda.

    Attributes:
        origin: R0, the rotation where the easing h is 0 (3, 3).
        rotation_vector: phi, the world-frame rotation vector turned over the full easing (3,), rad.
        easing: "linear" (constant angular rate) or "smooth" (zero rate at both ends).
        lower, upper: the part of the easing this profile covers (0 and 1 unless it is a window
            of a longer profile, as in a blended polyline).
    """

    origin: np.ndarray
    rotation_vector: np.ndarray
    easing: Easing = "linear"
    lower: float = 0.0
    upper: float = 1.0

    def __post_init__(self) -> None:
        object.__setattr__(self, "origin", as_rotation(self.origin, "RotationSweep origin"))
        object.__setattr__(self, "rotation_vector", as_point(self.rotation_vector, "RotationSweep rotation vector"))
        ease(0.0, self.easing)  # validates the name
        if not 0.0 <= self.lower < self.upper <= 1.0:
            raise ValueError(f"RotationSweep window [{self.lower}, {self.upper}] is not inside [0, 1]")

    @property
    def start(self) -> np.ndarray:
        return self.evaluate(np.array([0.0])).rotation[0]

    @property
    def end(self) -> np.ndarray:
        return self.evaluate(np.array([1.0])).rotation[0]

    @property
    def angle(self) -> float:
        h_lower, h_upper = ease(np.array([self.lower, self.upper]), self.easing)[0]
        return float(np.linalg.norm(self.rotation_vector) * (h_upper - h_lower))

    @property
    def peak_rate(self) -> float:
        span = self.upper - self.lower
        slope = 1.0 if self.easing == "linear" else _SMOOTH_PEAK_SLOPE
        return float(np.linalg.norm(self.rotation_vector) * span * slope)

    def evaluate(self, progress: np.ndarray) -> OrientationPoints:
        span = self.upper - self.lower
        h, dh, ddh = ease(self.lower + span * np.asarray(progress, dtype=float).reshape(-1), self.easing)
        turn = Rotation.from_rotvec(h[:, None] * self.rotation_vector)
        rotation = (turn * Rotation.from_matrix(self.origin)).as_matrix().reshape(-1, 3, 3)
        # A constant world axis: the angular velocity is h' phi, its derivative h'' phi.
        return OrientationPoints(
            rotation, (span * dh)[:, None] * self.rotation_vector, (span**2 * ddh)[:, None] * self.rotation_vector
        )

    def window(self, lower: float, upper: float) -> "RotationSweep":
        span = self.upper - self.lower
        return RotationSweep(
            self.origin, self.rotation_vector, self.easing, self.lower + span * lower, self.lower + span * upper
        )


def slerp_orientation(start, end, easing: Easing = "linear") -> RotationSweep:
    """Shortest rotation from `start` to `end` (3x3, world frame) about one constant axis.

    This is the spherical linear interpolation (scipy's `Slerp` gives the same rotations for
    linear easing). Raises ValueError for a half turn, whose axis is ambiguous: use
    `tilt_orientation` with an explicit axis instead.
    """
    start = as_rotation(start, "slerp start")
    end = as_rotation(end, "slerp end")
    rotation_vector = pin.log3(end @ start.T)  # world frame: end = exp(phi) start
    if np.linalg.norm(rotation_vector) > np.pi - 1e-6:
        raise ValueError("slerp over a half turn is ambiguous: give the axis with tilt_orientation")
    return RotationSweep(start, rotation_vector, easing)


def tilt_orientation(start, axis, angle: float, easing: Easing = "linear") -> RotationSweep:
    """Rotate `start` (3x3, world frame) by `angle` (rad, right-handed) about the world `axis`.

    The axis passes through the TCP: the tool turns about its tip, the position curve of the
    move is unaffected. Any angle is allowed, also beyond a half turn.
    """
    return RotationSweep(start, float(angle) * as_unit_vector(axis, "tilt axis"), easing)
