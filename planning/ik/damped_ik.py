"""One inverse-kinematics sample: damped Gauss-Newton on a TCP pose inside a joint box.

The sample minimises

    |W e(q)|^2 + lambda^2 |q - q_prior|^2,     box_lower <= q <= box_upper,

with e the pose error (`pose_error`, world frame) and W = diag(1, 1, 1, rho, rho, rho).
lambda = 0 while the weighted Jacobian's smallest singular value sigma is above the damping
threshold, so away from singularities the solution is exact; near one, lambda grows and the
prior (the previous sample of a path) picks the least joint motion in the direction the tool
can hardly move. Without a prior (single goals) lambda only damps each step and the fixed
point stays exact.

The box is the joint range, intersected by the path tracker with a bound on the joint motion
per sample (the rate bound that keeps the wrist from spinning near a singularity). Each
Gauss-Newton step is the bounded linear least-squares problem; when the plain step leaves
the box it is solved with scipy's BVLS.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin
from scipy.optimize import lsq_linear

from forgepath.planning.ik.settings import IKSettings
from forgepath.planning.ik.tool_kinematics import ToolKinematics, pose_error


@dataclass(frozen=True)
class SampleSolution:
    """Result of one IK sample.

    Attributes:
        q: joint positions, rad.
        position_error: |p_target - p(q)|, m.
        orientation_error: |log3(R_target R(q)^T)|, rad.
        jacobian: LOCAL_WORLD_ALIGNED TCP Jacobian at q (6 x nv).
        min_singular_value: smallest singular value of the weighted Jacobian, m.
        iterations: Gauss-Newton iterations used.
    """

    q: np.ndarray
    position_error: float
    orientation_error: float
    jacobian: np.ndarray
    min_singular_value: float
    iterations: int

    def within(self, settings: IKSettings, fraction: float = 1.0) -> bool:
        """Whether both errors are inside `fraction` of the tolerances."""
        return (
            self.position_error <= fraction * settings.position_tolerance
            and self.orientation_error <= fraction * settings.orientation_tolerance
        )


def damping_squared(min_singular_value: float, settings: IKSettings) -> float:
    """lambda^2 (m^2) for a weighted Jacobian with smallest singular value sigma (m).

    Zero above the threshold; max_damping^2 * (1 - (sigma / threshold)^2) below it
    (the singularity-robust inverse of Nakamura and Hanafusa).
    """
    ratio = min_singular_value / settings.damping_threshold
    if ratio >= 1.0:
        return 0.0
    return settings.max_damping**2 * (1.0 - ratio**2)


def bounded_step(jacobian: np.ndarray, error: np.ndarray, damping: float, pull: np.ndarray,
                 lower: np.ndarray, upper: np.ndarray) -> np.ndarray:  # fmt: skip
    """argmin |J d - e|^2 + damping |d + pull|^2 over lower <= d <= upper.

    `pull` is q - q_prior (zero without a prior). The normal equations are solved first; BVLS
    only when their solution leaves the box.
    """
    n = jacobian.shape[1]
    if damping == 0.0 and jacobian.shape[0] == n:
        step = np.linalg.solve(jacobian, error)  # square and well conditioned: the Newton step
    else:
        normal = jacobian.T @ jacobian + (damping + 1e-12) * np.eye(n)
        step = np.linalg.solve(normal, jacobian.T @ error - damping * pull)
    if np.all(step >= lower - 1e-15) and np.all(step <= upper + 1e-15):
        return step
    root = np.sqrt(damping + 1e-12)
    stacked = np.vstack([jacobian, root * np.eye(n)])
    wanted = np.concatenate([error, -root * pull])
    return lsq_linear(stacked, wanted, bounds=(lower, upper), method="bvls").x


def solve_sample(
    kinematics: ToolKinematics,
    target: pin.SE3,
    q_initial: np.ndarray,
    box_lower: np.ndarray,
    box_upper: np.ndarray,
    settings: IKSettings,
    prior: np.ndarray | None = None,
) -> SampleSolution:
    """Solve one TCP pose from `q_initial` inside the box (rad); `prior` as in the module docstring.

    Iterates until the pose error is 1000 times below the tolerances, the step stalls (the
    regularised optimum, or the box), or max_iterations is reached. With a prior (path
    samples, which start next to their solution) it also stops once an iteration lowers the
    cost by less than 0.1%: the target is then out of the box's reach (limits, rate bound,
    workspace), and further iterations would only refine the size of the reported miss. Each
    iteration moves every joint by at most `settings.max_iteration_step` (a trust region).
    """
    weights = settings.error_weights
    converged_position = 1e-3 * settings.position_tolerance
    converged_orientation = 1e-3 * settings.orientation_tolerance
    q = np.clip(np.asarray(q_initial, dtype=float), box_lower, box_upper)
    no_pull = np.zeros(q.size)
    previous_cost = np.inf
    for iteration in range(settings.max_iterations + 1):
        pose, jacobian = kinematics.pose_and_jacobian(q)
        error = pose_error(pose, target)
        weighted_jacobian = jacobian * weights[:, None]
        sigma_min = float(np.linalg.svd(weighted_jacobian, compute_uv=False)[-1])
        position_error = float(np.linalg.norm(error[:3]))
        orientation_error = float(np.linalg.norm(error[3:]))
        if position_error < converged_position and orientation_error < converged_orientation:
            break
        if iteration == settings.max_iterations:
            break
        damping = damping_squared(sigma_min, settings)
        if prior is not None:
            cost = float(np.sum((weights * error) ** 2) + damping * np.sum((q - prior) ** 2))
            if cost > (1.0 - 1e-3) * previous_cost:
                break
            previous_cost = cost
        step = bounded_step(
            weighted_jacobian, weights * error, damping,
            no_pull if prior is None else q - prior,
            np.maximum(box_lower - q, -settings.max_iteration_step),
            np.minimum(box_upper - q, settings.max_iteration_step),
        )  # fmt: skip
        q_next = np.clip(q + step, box_lower, box_upper)
        if np.max(np.abs(q_next - q)) < 1e-10:
            break
        q = q_next
    return SampleSolution(q, position_error, orientation_error, jacobian, sigma_min, iteration)
