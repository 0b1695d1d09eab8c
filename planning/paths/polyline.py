"""Blended polyline: straight legs through via points, corners rounded by tangent circular arcs."""

from __future__ import annotations

from typing import Literal, Sequence

import numpy as np

from forgepath.planning.paths.arc import Arc
from forgepath.planning.paths.curve import PositionCurve, as_point
from forgepath.planning.paths.line import Line
from forgepath.planning.paths.moves import ORIENTATION_RADIUS, Move
from forgepath.planning.paths.orientation import OrientationProfile

# Turning less than this at a via point is treated as going straight on (no blend arc).
_STRAIGHT_TURN = 1e-9  # rad

BlendKind = Literal["zone", "arc"]


def blended_polyline(points: Sequence, blend_radius: float, blend_kind: BlendKind = "zone") -> list[PositionCurve]:
    """Curves through `points` (world frame, m) with each interior corner rounded by an arc.

    Each interior point is replaced by a circular arc tangent to both legs, so the path is C1:
    position and tangent direction are continuous (curvature jumps from 0 to 1 / arc radius).
    `blend_kind` says what `blend_radius` (m) is:

    - "zone" (as robot controllers' zones and the scenario files): the path leaves each leg
      where it enters the sphere of radius blend_radius about the corner; the arc radius is
      blend_radius / tan(turn / 2), turn being the angle between the legs' directions.
    - "arc": the arc radius; the arc touches the legs blend_radius * tan(turn / 2) from the corner.

    blend_radius = 0 gives sharp corners (the path is only C0 there and motion must stop).

    Raises ValueError when two consecutive points coincide, a leg reverses, or a leg is too short
    for the blends at its two ends (they would overlap).
    """
    if blend_kind not in ("zone", "arc"):
        raise ValueError(f"blend_kind must be 'zone' or 'arc', got {blend_kind!r}")
    vias = [as_point(p, f"polyline point {i}") for i, p in enumerate(points)]
    if len(vias) < 2:
        raise ValueError("a polyline needs at least two points")
    if blend_radius < 0:
        raise ValueError(f"blend radius must be >= 0, got {blend_radius}")
    legs = [b - a for a, b in zip(vias, vias[1:])]
    for i, leg in enumerate(legs):
        if np.linalg.norm(leg) < 1e-9:
            raise ValueError(f"polyline points {i} and {i + 1} coincide")
    directions = [leg / np.linalg.norm(leg) for leg in legs]

    # Distance from each interior point at which its blend arc leaves the legs.
    cut = [0.0]
    arc_radii = [0.0]
    for i in range(1, len(vias) - 1):
        turn = float(np.arccos(np.clip(np.dot(directions[i - 1], directions[i]), -1.0, 1.0)))
        if turn > np.pi - 1e-6 and blend_radius > 0:
            raise ValueError(f"the polyline reverses at point {i}: a blend cannot turn by 180 deg")
        if turn <= _STRAIGHT_TURN or blend_radius == 0:
            cut.append(0.0)
            arc_radii.append(0.0)
        elif blend_kind == "zone":
            cut.append(blend_radius)
            arc_radii.append(blend_radius / np.tan(turn / 2.0))
        else:
            cut.append(blend_radius * np.tan(turn / 2.0))
            arc_radii.append(blend_radius)
    cut.append(0.0)
    for i, leg in enumerate(legs):
        if cut[i] + cut[i + 1] > np.linalg.norm(leg) * (1.0 + 1e-12):
            raise ValueError(
                f"polyline leg {i} ({np.linalg.norm(leg):.4f} m) is too short for blend radius "
                f"{blend_radius} m: the blends need {cut[i] + cut[i + 1]:.4f} m"
            )

    curves: list[PositionCurve] = []
    for i, leg in enumerate(legs):
        leg_start = vias[i] + cut[i] * directions[i]
        leg_end = vias[i + 1] - cut[i + 1] * directions[i]
        if np.linalg.norm(leg_end - leg_start) > 1e-12:
            curves.append(Line(leg_start, leg_end))
        if i + 1 < len(vias) - 1 and cut[i + 1] > 0.0:
            curves.append(_corner_arc(vias[i + 1], directions[i], directions[i + 1], arc_radii[i + 1], cut[i + 1]))
    return curves


def _corner_arc(corner: np.ndarray, incoming: np.ndarray, outgoing: np.ndarray, radius: float, cut: float) -> Arc:
    """The arc of `radius` tangent to the incoming and outgoing legs, `cut` (m) from `corner`."""
    axis = np.cross(incoming, outgoing)
    axis /= np.linalg.norm(axis)
    turn = float(np.arccos(np.clip(np.dot(incoming, outgoing), -1.0, 1.0)))
    start = corner - cut * incoming
    centre = start + radius * np.cross(axis, incoming)  # towards the inside of the corner
    return Arc(centre=centre, axis=axis, start=start, angle=turn)


def blended_polyline_moves(
    points: Sequence,
    blend_radius: float,
    orientation: OrientationProfile,
    orientation_radius: float = ORIENTATION_RADIUS,
    blend_kind: BlendKind = "zone",
) -> list[Move]:
    """Moves along a blended polyline with one orientation profile spread over all of it.

    The orientation progresses in proportion to the TCP arc length over the whole polyline, and
    all moves share one scale ds/dsigma, so dp/ds and omega_s are continuous at every blended
    join (the polyline is C1 in position and orientation there).
    """
    curves = blended_polyline(points, blend_radius, blend_kind)
    total = sum(c.length for c in curves)
    length = max(total, orientation_radius * orientation.angle)
    bounds = np.concatenate([[0.0], np.cumsum([c.length for c in curves])]) / total
    bounds[-1] = 1.0  # exactly, whatever the rounding of the sum
    return [
        Move(curve, orientation.window(lower, upper), curve.length * length / total, orientation_radius)
        for curve, lower, upper in zip(curves, bounds[:-1], bounds[1:])
    ]
