"""PathBuilder: write a Cartesian path move by move, the way a robot program reads."""

from __future__ import annotations

from typing import Sequence

import numpy as np
import pinocchio as pin

from forgepath.planning.paths.arc import Arc
from forgepath.planning.paths.cartesian_path import CartesianPath
from forgepath.planning.paths.curve import PositionCurve, as_point, as_unit_vector
from forgepath.planning.paths.line import Line
from forgepath.planning.paths.moves import ORIENTATION_RADIUS, Move
from forgepath.planning.paths.orientation import (
    Easing,
    FixedOrientation,
    OrientationProfile,
    slerp_orientation,
    tilt_orientation,
)
from forgepath.planning.paths.polyline import BlendKind, blended_polyline_moves


class PathBuilder:
    """Builds a `CartesianPath` from a start pose; each call appends moves from the current pose.

    Every move keeps the tool rotation unless it is given `rotate_to` (a 3x3 world rotation,
    reached by slerp) or `tilt_axis` and `tilt_angle` (rad, about a world axis through the TCP).

        path = (PathBuilder(start_pose)
                .line_to([1.2, 0.0, 1.0])
                .polyline([[1.2, 0.3, 1.0], [1.0, 0.3, 0.8]], blend_radius=0.05)
                .line_to([1.0, 0.3, 0.6], tilt_axis=[0, 1, 0], tilt_angle=np.radians(60))
                .build())
    """

    def __init__(self, start: pin.SE3, orientation_radius: float = ORIENTATION_RADIUS):
        self._position = np.array(start.translation, dtype=float)
        self._rotation = np.array(start.rotation, dtype=float)
        self._orientation_radius = orientation_radius
        self._moves: list[Move] = []

    @property
    def pose(self) -> pin.SE3:
        """The pose at the end of the moves so far."""
        return pin.SE3(self._rotation.copy(), self._position.copy())

    def line_to(self, end, *, rotate_to=None, tilt_axis=None, tilt_angle: float = 0.0, easing: Easing = "linear"):
        """Straight to `end` (m)."""
        return self._append(Line(self._position, end), rotate_to, tilt_axis, tilt_angle, easing)

    def arc_through(self, via, end, *, rotate_to=None, tilt_axis=None, tilt_angle: float = 0.0,
                    easing: Easing = "linear"):  # fmt: skip
        """On the circle through the current point, `via` and `end` (m), to `end`."""
        return self._append(Arc.through(self._position, via, end), rotate_to, tilt_axis, tilt_angle, easing)

    def arc_about(self, centre, axis, angle: float, *, rotate_to=None, tilt_axis=None, tilt_angle: float = 0.0,
                  easing: Easing = "linear"):  # fmt: skip
        """Around the axis through `centre` (m) along `axis` by `angle` (rad, right-handed)."""
        arc = Arc(centre=centre, axis=axis, start=self._position, angle=angle)
        return self._append(arc, rotate_to, tilt_axis, tilt_angle, easing)

    def polyline(self, points: Sequence, blend_radius: float, *, blend_kind: BlendKind = "zone", rotate_to=None,
                 tilt_axis=None, tilt_angle: float = 0.0, easing: Easing = "linear"):  # fmt: skip
        """Through `points` (m; the last is the end), corners blended by arcs.

        `blend_radius` (m) is the zone radius about each corner (or, with blend_kind="arc", the
        arc radius; see `blended_polyline`). The orientation change is spread over the whole
        polyline (see `blended_polyline_moves`).
        """
        profile = self._profile(rotate_to, tilt_axis, tilt_angle, easing)
        moves = blended_polyline_moves([self._position, *points], blend_radius, profile, self._orientation_radius,
                                       blend_kind)  # fmt: skip
        for move in moves:
            self._moves.append(move)
        self._advance(moves[-1])
        return self

    def rotate(self, *, rotate_to=None, tilt_axis=None, tilt_angle: float = 0.0, easing: Easing = "linear"):
        """Turn the tool in place (a pure-orientation move of length orientation_radius * angle)."""
        return self._append(Line(self._position, self._position), rotate_to, tilt_axis, tilt_angle, easing)

    def build(self) -> CartesianPath:
        return CartesianPath(self._moves)

    def _profile(self, rotate_to, tilt_axis, tilt_angle: float, easing: Easing) -> OrientationProfile:
        if rotate_to is not None and tilt_axis is not None:
            raise ValueError("give either rotate_to or tilt_axis/tilt_angle, not both")
        if rotate_to is not None:
            return slerp_orientation(self._rotation, rotate_to, easing)
        if tilt_axis is not None:
            return tilt_orientation(self._rotation, as_unit_vector(tilt_axis, "tilt axis"), tilt_angle, easing)
        return FixedOrientation(self._rotation)

    def _append(self, curve: PositionCurve, rotate_to, tilt_axis, tilt_angle: float, easing: Easing):
        move = Move(curve, self._profile(rotate_to, tilt_axis, tilt_angle, easing), None, self._orientation_radius)
        self._moves.append(move)
        self._advance(move)
        return self

    def _advance(self, move: Move) -> None:
        end = move.evaluate(np.array([move.length]))
        self._position = as_point(end.position[0], "end").copy()
        self._rotation = end.rotation[0].copy()
