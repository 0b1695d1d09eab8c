"""IKSettings: tolerances, sampling and damping of the inverse kinematics, in one value."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class IKSettings:
    """How closely and how finely the IK follows a Cartesian path.

    Attributes:
        position_tolerance: largest TCP position error accepted, m.
        orientation_tolerance: largest tool orientation error accepted (SO(3) log), rad.
        max_step_length: largest path-parameter step between IK samples, m. 20 mm: the C2
            joint spline through the samples then stays within 1e-3 of the position tolerance
            on lines and arcs, and where it would not (blend junctions, near singularities)
            the midpoint check inserts samples (bench/ik_accuracy_timing.py); every sample
            costs about 0.2 ms, the IK's whole cost.
        max_step_angle: largest tool rotation between IK samples, rad.
        max_joint_step: largest change of any joint between samples, rad; larger changes make
            the sampler halve the step (fast joint motion), down to `min_step_length`, m.
        max_joint_rate: bound on |dq/ds| of every joint, rad per m of s. Near a singularity
            following the path exactly needs ever faster joints (the wrist spins as q5 -> 0);
            the bound keeps the joint path continuous and usable, and the tool lags behind
            the path instead, which is reported. 50 rad/m is 5 rad/s at 0.1 m/s.
        orientation_weight: rho, m per rad: the orientation rows of the Jacobian and error are
            scaled by it, so singular values and damping are in metres.
        damping_threshold: smallest weighted singular value of the Jacobian (m) for exact
            tracking; below it the solver trades accuracy for bounded joint motion.
        max_damping: damping lambda (m) at an exact singularity; lambda^2 grows as
            1 - (sigma / threshold)^2 inside the threshold. It picks the least joint motion in
            the direction the tool cannot move (the rate bound limits the rest).
        max_iterations: Gauss-Newton iterations per sample.
        max_iteration_step: largest joint change per iteration, rad (a trust region that keeps
            Gauss-Newton from jumping to another branch from a poor seed).
        max_refinements: rounds of inserting samples where the joint spline leaves the tolerance.
        verify_fraction: the joint spline between samples must stay within this fraction of
            the tolerances (the rest is margin for what midpoint checks can miss).
        tangent_tolerance: largest error of the spline's TCP velocity per unit s, J dq/ds,
            against the path's [dp/ds, rho omega_s] (dimensionless, 1e-3 = 0.1 % of the tool
            speed) midway between samples; samples are inserted where it is larger.
    """

    position_tolerance: float = 1e-4
    orientation_tolerance: float = float(np.radians(0.1))
    max_step_length: float = 2e-2
    max_step_angle: float = float(np.radians(3.0))
    max_joint_step: float = float(np.radians(2.0))
    min_step_length: float = 1e-5
    max_joint_rate: float = 50.0
    orientation_weight: float = 0.25
    damping_threshold: float = 0.01
    max_damping: float = 0.003
    max_iterations: int = 50
    max_iteration_step: float = 0.3
    max_refinements: int = 8
    verify_fraction: float = 0.5
    tangent_tolerance: float = 1e-3

    @property
    def error_weights(self) -> np.ndarray:
        """W = diag(1, 1, 1, rho, rho, rho) as a (6,) array: pose errors and Jacobian rows in metres."""
        return np.array([1.0, 1.0, 1.0, *([self.orientation_weight] * 3)])
