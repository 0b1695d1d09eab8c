"""Move: one segment of a Cartesian path, a position curve travelled with an orientation profile.

The path parameter s of a move runs from 0 to `Move.length` (m). Both the curve and the
orientation progress linearly with s:

    sigma = s * curve.length / length      (arc length on the curve, m)
    lambda = s / length                    (progress of the orientation profile, 0..1)

The default length is max(curve length, rho * angle), with rho = `orientation_radius` (m per
rad): s is the TCP arc length in metres wherever the translation dominates, and a rotation of
the tool by one radian counts as rho metres where it does not (a pure rotation has length
rho * angle). rho = 0.25 m is about the distance from the wrist centre to the TCP of a
heavy-duty handler, so one unit of s moves the tool tip and the tool flange by comparable
amounts.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from forgepath.planning.paths.curve import PositionCurve
from forgepath.planning.paths.orientation import OrientationProfile

ORIENTATION_RADIUS = 0.25  # m per rad: how much path parameter one radian of tool rotation needs


class PathDerivatives(NamedTuple):
    """Pose and its derivatives with respect to the path parameter s, world frame.

    Scalar s gives single values; an array of N values gives arrays with a leading N axis.

    Attributes:
        position: p, (3,) or (N, 3), m.
        tangent: dp/ds, dimensionless.
        curvature: d2p/ds2, 1/m.
        rotation: R, (3, 3) or (N, 3, 3).
        angular_rate: omega_s, angular velocity per unit s (dR/ds = [omega_s]x R), rad/m.
        angular_acceleration: alpha_s = d omega_s / ds, rad/m^2.
    """

    position: np.ndarray
    tangent: np.ndarray
    curvature: np.ndarray
    rotation: np.ndarray
    angular_rate: np.ndarray
    angular_acceleration: np.ndarray


@dataclass(frozen=True, eq=False)
class Move:
    """A position curve and an orientation profile travelled together over `length` of s.

    Attributes:
        curve: the TCP position curve (`Line`, `Arc`, ...).
        orientation: the tool rotation profile (`FixedOrientation`, `RotationSweep`, ...).
        length: the move's extent in path parameter, m; by default max(curve length,
            orientation_radius * orientation angle). Must be at least the curve length, so that
            |dp/ds| <= 1.
        orientation_radius: rho, m per rad (see the module docstring).
    """

    curve: PositionCurve
    orientation: OrientationProfile
    length: float | None = None
    orientation_radius: float = ORIENTATION_RADIUS

    def __post_init__(self) -> None:
        natural = max(self.curve.length, self.orientation_radius * self.orientation.angle)
        length = natural if self.length is None else float(self.length)
        if length <= 1e-12:
            raise ValueError(f"{self.describe()} neither moves nor turns the tool: its length is zero")
        if length < self.curve.length * (1.0 - 1e-9):
            raise ValueError(f"Move length {length} m is shorter than its curve ({self.curve.length} m)")
        object.__setattr__(self, "length", length)

    def describe(self) -> str:
        """A short human-readable name, e.g. 'Arc (r = 0.200 m) with RotationSweep'."""
        curve = type(self.curve).__name__
        if hasattr(self.curve, "radius"):
            curve += f" (r = {self.curve.radius:.3f} m)"
        elif self.curve.length == 0.0:
            curve = "pure rotation"
        return f"{curve} with {type(self.orientation).__name__}"

    @property
    def peak_angular_rate(self) -> float:
        """Largest |omega_s| along the move, rad per m of s (sets the IK sampling step)."""
        return self.orientation.peak_rate / self.length

    def evaluate(self, s: np.ndarray) -> PathDerivatives:
        """Pose derivatives at local path parameters `s` (N,) in [0, length], m."""
        s = np.asarray(s, dtype=float).reshape(-1)
        scale = self.curve.length / self.length  # dsigma/ds
        points = self.curve.evaluate(s * scale)
        turns = self.orientation.evaluate(s / self.length)
        return PathDerivatives(
            points.position,
            points.tangent * scale,
            points.curvature * scale**2,
            turns.rotation,
            turns.rate / self.length,
            turns.rate_derivative / self.length**2,
        )
