"""Deviation: a stretch of a path where the joint path does not follow within tolerance, and why."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Deviation:
    """Where and why the IK could not follow the Cartesian path.

    Attributes:
        s_start, s_end: the stretch of path parameter, m.
        segment_index: the path segment (move) where it starts.
        segment: that move in words (e.g. 'Line with FixedOrientation').
        position_error: largest TCP position error in the stretch, m.
        orientation_error: largest orientation error in the stretch, rad.
        reason: what limits the robot there ('out of reach', 'joint limit: ...',
            'wrist singularity ...', 'configuration flip ...').
    """

    s_start: float
    s_end: float
    segment_index: int
    segment: str
    position_error: float
    orientation_error: float
    reason: str

    def __str__(self) -> str:
        where = f"s = {self.s_start:.4f}" + ("" if self.s_end == self.s_start else f"..{self.s_end:.4f}") + " m"
        return (
            f"{where} (segment {self.segment_index}, {self.segment}): {self.reason}; error up to "
            f"{self.position_error * 1e3:.3f} mm / {np.degrees(self.orientation_error):.3f} deg"
        )
