"""Arm configuration (which inverse-kinematics branch a 6-axis arm is on) and singularity names.

A non-redundant 6R arm changes branch (elbow up/down, shoulder front/back, wrist flip) only by
passing a singularity, where det J = 0; so the sign of det J labels the branch. For wrists
with three axes (spherical like smec6's, or offset like the UR5's) det J factors into a wrist
part, the triple product of the last three joint axes (= +-sin q5), and an arm part; their
signs tell a wrist flip from a shoulder or elbow change. det J does not depend on the
reference point of the Jacobian, so any TCP offset gives the same labels.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class ArmConfiguration:
    """Branch labels of a 6-axis arm at one configuration (+1 or -1 each; 0 when singular)."""

    arm: int
    """Sign of the shoulder/elbow part of det J (changes when the elbow stretches or folds
    through, or the wrist passes the base axis)."""
    wrist: int
    """Sign of the triple product of the last three joint axes (changes when q5 passes 0)."""

    @classmethod
    def from_jacobian(cls, jacobian: np.ndarray) -> "ArmConfiguration":
        """Labels from a 6 x 6 Jacobian (any reference point, world-aligned)."""
        if jacobian.shape != (6, 6):
            raise ValueError(f"arm configurations are defined for 6-axis arms, got a {jacobian.shape} Jacobian")
        wrist = wrist_measure(jacobian)
        full = np.linalg.det(jacobian)
        return cls(arm=int(np.sign(full) * np.sign(wrist)), wrist=int(np.sign(wrist)))

    def differences(self, other: "ArmConfiguration") -> list[str]:
        """Which labels differ from `other`: 'wrist' and/or 'arm'."""
        return [name for name in ("wrist", "arm") if getattr(self, name) != getattr(other, name)]


def wrist_measure(jacobian: np.ndarray) -> float:
    """Triple product of the last three joint axes (world frame): +-sin q5, 0 at the wrist singularity."""
    return float(np.linalg.det(jacobian[3:, -3:]))


def name_singularity(jacobian: np.ndarray, weighted_jacobian: np.ndarray) -> str:
    """Which singularity a (near-)singular 6-axis Jacobian is close to, in words.

    The wrist is named when its axes are nearly coplanar (|sin q5| < 0.1); otherwise the
    joint motion that does not move the tool (the last right singular vector) tells the
    shoulder (mostly joint 1: the wrist is over the base axis) from the elbow (joints 2 and 3:
    the arm is stretched or folded).
    """
    if jacobian.shape[1] != 6:
        return "singularity"
    if abs(wrist_measure(jacobian)) < 0.1:
        return f"wrist singularity (wrist axes nearly aligned, |sin q5| = {abs(wrist_measure(jacobian)):.3f})"
    null_motion = np.linalg.svd(weighted_jacobian)[2][-1]
    if abs(null_motion[0]) > np.max(np.abs(null_motion[1:3])):
        return "shoulder singularity (the wrist is near the base axis)"
    return "elbow singularity (the arm is stretched or folded)"
