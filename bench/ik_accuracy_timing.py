"""Measure the path IK: time per sample and accuracy at samples and between them.

    python bench/ik_accuracy_timing.py [--max-step-length M] [--max-step-angle DEG]

For a line, an arc, a blended polyline and a pouring tilt on smec6 and the UR5: number of IK
samples, wall time per sample (march + spline refinement), Gauss-Newton iterations per
sample, and the largest TCP errors of the JointPath at 10x the sample density.
"""

from __future__ import annotations

import argparse
import importlib.metadata
import time
from dataclasses import replace

import numpy as np
from scipy.spatial.transform import Rotation

import forgepath.planning.ik.path_ik as ik_module
import forgepath.robots as fr
from forgepath.planning.ik.path_ik import IKSettings, solve_path_ik
from forgepath.planning.ik.tool_kinematics import ToolKinematics
from forgepath.planning.paths.path_builder import PathBuilder


def ur5():
    urdf = importlib.metadata.distribution("example-robot-data").locate_file(
        "cmeel.prefix/share/example-robot-data/robots/ur_description/urdf/ur5_robot.urdf"
    )
    return fr.load(urdf)


def paths(start, scale):
    """(label, path) pairs around `start`, sized by `scale`."""
    p = start.translation
    d = lambda *v: p + scale * np.array(v)  # noqa: E731
    yield "line", PathBuilder(start).line_to(d(0.0, 0.3, -0.2)).build()
    yield "arc", PathBuilder(start).arc_through(d(0.1, 0.15, -0.05), d(0.0, 0.3, -0.1)).build()
    yield (
        "polyline",
        (
            PathBuilder(start)
            .polyline([d(0.0, 0.2, 0.0), d(-0.1, 0.2, -0.2), d(-0.2, 0.0, -0.2), d(-0.2, -0.1, 0.0)], 0.04 * scale)
            .build()
        ),
    )
    yield "pour", PathBuilder(start).line_to(d(0.0, 0.2, 0.0), tilt_axis=[0, 1, 0], tilt_angle=np.radians(70)).build()
    yield "turn", PathBuilder(start).rotate(tilt_axis=[0, 0, 1], tilt_angle=0.6).line_to(d(0.0, 0.0, -0.1)).build()


class IterationCounter:
    """Wraps the per-sample solver to count solves and Gauss-Newton iterations."""

    def __init__(self):
        self.solves = 0
        self.iterations = 0
        self._solve = ik_module.solve_sample

    def __call__(self, *args, **kwargs):
        solution = self._solve(*args, **kwargs)
        self.solves += 1
        self.iterations += solution.iterations
        return solution


def smec6_wrist_line(robot, yaw_deg: float):
    """Vertical line, tool horizontal and yawed by yaw_deg: q5 dips to about yaw_deg."""
    import pinocchio as pin
    from scipy.spatial.transform import Rotation as R

    from forgepath.planning.ik.path_ik import solve_pose_ik

    tool_forward = ToolKinematics.for_robot(robot).pose(np.zeros(6)).rotation
    start = pin.SE3(R.from_euler("z", np.radians(yaw_deg)).as_matrix() @ tool_forward, np.array([1.2, 0.0, 1.75]))
    q_start = solve_pose_ik(robot, start, np.array([0.0, 0.0, 0.0, 0.0, 0.3, 0.0]))
    return PathBuilder(start).line_to([1.2, 0.0, 1.0]).build(), q_start


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--max-step-length", type=float, help="IK sample spacing, m (default IKSettings')")
    parser.add_argument("--max-step-angle", type=float, help="IK sample rotation, deg (default IKSettings')")
    args = parser.parse_args()
    settings = IKSettings()
    if args.max_step_length is not None:
        settings = replace(settings, max_step_length=args.max_step_length)
    if args.max_step_angle is not None:
        settings = replace(settings, max_step_angle=np.radians(args.max_step_angle))
    step_mm, step_deg = 1e3 * settings.max_step_length, np.degrees(settings.max_step_angle)
    print(f"IK samples at most {step_mm:g} mm and {step_deg:g} deg apart")
    cases = [("smec6", fr.load("smec6"), np.array([0.2, 0.3, 0.4, 0.3, 0.6, 0.2]), 1.0),
             ("ur5", ur5(), np.array([0.3, -1.2, 1.5, -1.8, -1.4, 0.4]), 0.6)]  # fmt: skip
    print(f"{'robot':6} {'path':9} {'samples':>7} {'solves':>6} {'iter/solve':>10} {'ms/sample':>9} {'total s':>8} "
          f"{'max err mm':>10} {'max err deg':>11}")  # fmt: skip
    for name, robot, q0, scale in cases:
        kinematics = ToolKinematics.for_robot(robot)
        cases_here = list(paths(kinematics.pose(q0), scale))
        if name == "smec6":
            cases_here += [(f"wrist{yaw}", *smec6_wrist_line(robot, yaw)) for yaw in (3.0, 1.0)]
        for label, path, *start in cases_here:
            q0_here = start[0] if start else q0
            counter = IterationCounter()
            ik_module.solve_sample = counter
            solve_path_ik(robot, path, q0_here, settings=settings)  # counts, and warms up caches
            ik_module.solve_sample = counter._solve
            t0 = time.perf_counter()
            joint_path = solve_path_ik(robot, path, q0_here, settings=settings)
            elapsed = time.perf_counter() - t0
            s = np.linspace(0.0, path.length, 10 * joint_path.s_grid.size)
            positions, rotations = kinematics.poses(joint_path.q(s))
            wanted = path.derivatives(s)
            position_error = np.linalg.norm(positions - wanted.position, axis=1).max()
            relative = Rotation.from_matrix(rotations @ np.swapaxes(wanted.rotation, 1, 2))
            orientation_error = np.degrees(np.linalg.norm(relative.as_rotvec(), axis=1).max())
            n = joint_path.s_grid.size
            print(f"{name:6} {label:9} {n:7d} {counter.solves:6d} {counter.iterations / counter.solves:10.2f} "
                  f"{1e3 * elapsed / n:9.3f} {elapsed:8.3f} "
                  f"{1e3 * position_error:10.2e} {orientation_error:11.2e}")  # fmt: skip


if __name__ == "__main__":
    main()
