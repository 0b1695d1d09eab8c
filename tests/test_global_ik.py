"""Global pose IK: smec6's analytic solutions against Pinocchio FK on every branch, the UR5's
numeric multi-start, the nearest-solution choice, 2 pi equivalents, is_valid, unreachable
poses, and a move with the tool tilted 90 deg from the start planned by `fp.plan`."""

from __future__ import annotations

import textwrap

import numpy as np
import pinocchio as pin
import pytest

import forgepath as fp
from forgepath.planning.ik.global_ik import (
    SphericalWristArm,
    UnreachablePoseError,
    pose_ik_solutions,
    solve_pose_ik_global,
)
from forgepath.planning.ik.path_ik import IKError, solve_pose_ik
from forgepath.planning.ik.tool_kinematics import ToolKinematics

HOME = np.array([0.0, 0.0, 0.0, 0.0, np.pi / 2, 0.0])  # smec6: arm up, tool pointing down
# The tool tilted 90 deg from home: pointing horizontally (+x) at a wall in front.
WALL_POSE = pin.SE3(pin.rpy.rpyToMatrix(0.0, np.pi / 2, 0.0), np.array([1.2, 0.0, 1.0]))
BRANCHES = {
    f"{s}/{e}/{w}" for s in ("front", "back") for e in ("elbow up", "elbow down") for w in ("wrist +", "wrist -")
}


def fk_errors(kinematics: ToolKinematics, q: np.ndarray, target: pin.SE3) -> tuple[float, float]:
    pose = kinematics.pose(q)
    return (float(np.linalg.norm(pose.translation - target.translation)),
            float(np.linalg.norm(pin.log3(target.rotation @ pose.rotation.T))))  # fmt: skip


def wrapped(q: np.ndarray) -> np.ndarray:
    return np.angle(np.exp(1j * q))


@pytest.mark.parametrize("tool", [None, pin.SE3(pin.rpy.rpyToMatrix(0.3, -0.2, 0.5), np.array([0.05, -0.03, 0.25]))])
def test_analytic_ik_matches_fk_on_every_branch(smec6, tool):
    robot = smec6 if tool is None else smec6.with_tool(tool)
    kinematics = ToolKinematics.for_robot(robot)
    arm = SphericalWristArm.from_kinematics(kinematics)
    assert arm is not None, SphericalWristArm.why_not(kinematics)
    rng = np.random.default_rng(7)
    seen = set()
    for _ in range(100):
        q = wrapped(rng.uniform(robot.limits.position_min, robot.limits.position_max))
        target = kinematics.pose(q)
        solutions, _ = arm.solve(target)
        names = [s.branch for s in solutions]
        assert len(set(names)) == len(names) and len(names) in (4, 8)
        seen.update(names)
        for s in solutions:
            position, orientation = fk_errors(kinematics, s.q, target)
            assert position < 1e-9 and orientation < 1e-9, s.branch
        # the configuration the pose came from is one of them
        assert min(np.max(np.abs(wrapped(s.q - q))) for s in solutions) < 1e-9
    assert seen == BRANCHES


def test_smec6_has_a_spherical_wrist_and_the_ur5_does_not(smec6, ur5):
    assert SphericalWristArm.why_not(ToolKinematics.for_robot(smec6)) is None
    arm = SphericalWristArm.from_kinematics(ToolKinematics.for_robot(smec6))
    # the geometry read off the model: shoulder offset 0.15 m at 0.75 m, upper arm 0.70 m,
    # forearm 0.80 m with a 0.12 m elbow offset, wrist centre 0.18 m + tool 0.20 m behind the TCP
    np.testing.assert_allclose(arm.shoulder, [0.15, 0.30], atol=1e-12)
    np.testing.assert_allclose(arm.upper_arm, [0.0, 0.70], atol=1e-12)
    np.testing.assert_allclose(arm.forearm, [0.80, 0.12], atol=1e-12)
    np.testing.assert_allclose(arm.wrist_in_tcp, [0.0, 0.0, -0.38], atol=1e-12)
    assert "do not meet" in SphericalWristArm.why_not(ToolKinematics.for_robot(ur5))
    with pytest.raises(ValueError, match="no analytic IK"):
        pose_ik_solutions(ur5, WALL_POSE, np.zeros(6), method="analytic")


def test_tool_tilted_90_deg_is_solved_where_the_local_ik_fails(smec6):
    with pytest.raises(IKError):
        solve_pose_ik(smec6, WALL_POSE, HOME)
    q = solve_pose_ik(smec6, WALL_POSE, HOME, search="global")
    position, orientation = fk_errors(ToolKinematics.for_robot(smec6), q, WALL_POSE)
    assert position < 1e-9 and orientation < 1e-9
    assert np.all(q >= smec6.limits.position_min) and np.all(q <= smec6.limits.position_max)
    # the numeric multi-start finds the same nearest solution
    numeric = solve_pose_ik_global(smec6, WALL_POSE, HOME, method="numeric")
    np.testing.assert_allclose(numeric, q, atol=1e-5)


def test_nearest_solution_first_with_2pi_equivalents_and_is_valid(smec6):
    solutions = pose_ik_solutions(smec6, WALL_POSE, HOME)
    keys = [(s.time_at_top_speed, s.weighted_distance) for s in solutions]
    assert keys == sorted(keys) and len(solutions) > 1
    speed = smec6.limits.velocity_max
    for s in solutions:
        assert s.time_at_top_speed == pytest.approx(np.max(np.abs(s.q - HOME) / speed))
        assert np.all(s.q >= smec6.limits.position_min) and np.all(s.q <= smec6.limits.position_max)
    # J4 and J6 span 700 deg: some solutions differ from another only by 2 pi there
    assert any(np.allclose(wrapped(a.q - b.q), 0, atol=1e-9) and not np.allclose(a.q, b.q)
               for a in solutions for b in solutions)  # fmt: skip
    # is_valid (e.g. collision-free) removes solutions: the next nearest is taken
    first = solutions[0].q
    chosen = solve_pose_ik_global(smec6, WALL_POSE, HOME, is_valid=lambda q: not np.allclose(q, first))
    np.testing.assert_allclose(chosen, solutions[1].q)


def test_numeric_multistart_finds_every_ur5_branch(ur5):
    kinematics = ToolKinematics.for_robot(ur5)
    truth = np.array([-1.0, -2.0, -1.0, 1.0, 1.0, 2.0])
    target = kinematics.pose(truth)
    start = np.array([0.3, -1.2, 1.5, -1.8, -1.4, 0.4])  # another branch, far from the truth
    solutions = pose_ik_solutions(ur5, target, start)
    for s in solutions:
        position, orientation = fk_errors(kinematics, s.q, target)
        assert position < 1e-6 and orientation < 1e-6
    assert min(np.max(np.abs(s.q - truth)) for s in solutions) < 1e-6
    distinct = {tuple(np.round(wrapped(s.q), 4)) for s in solutions}
    assert len(distinct) == 8  # shoulder x elbow x wrist
    # the nearest one is chosen
    chosen = solve_pose_ik_global(ur5, target, start)
    np.testing.assert_allclose(chosen, solutions[0].q)


def test_unreachable_pose_reports_the_closest_distance(smec6):
    far = pin.SE3(pin.rpy.rpyToMatrix(0.0, np.pi / 2, 0.0), np.array([2.5, 0.0, 1.0]))
    with pytest.raises(UnreachablePoseError) as info:
        solve_pose_ik_global(smec6, far, HOME)
    error = info.value
    assert isinstance(error, IKError)
    # the wrist centre is 2.12 m from the base axis at the tool's 0.38 m: about 0.5 m short
    assert 0.3 < error.position_error < 1.0
    message = str(error)
    assert "out of reach" in message and "mm" in message and "deg" in message
    assert f"{error.position_error * 1e3:.1f} mm" in message
    # reachable, but only by configurations is_valid rejects
    with pytest.raises(UnreachablePoseError, match="is_valid rejects"):
        solve_pose_ik_global(smec6, WALL_POSE, HOME, is_valid=lambda q: False)


def test_plan_moves_to_a_pose_with_the_tool_tilted_90_deg(tmp_path):
    scenario = tmp_path / "wall.yaml"
    scenario.write_text(
        textwrap.dedent("""\
        version: 1
        name: tilt_to_wall
        robot: smec6
        start:
          joints: [0 deg, 0 deg, 0 deg, 0 deg, 90 deg, 0 deg]   # tool pointing down
        segments:
          - type: move
            name: face_the_wall
            to: {pose: {position: [1.2 m, 0 m, 1.0 m], rpy: [0 deg, 90 deg, 0 deg]}}
          - type: move
            name: too_far
            to: {pose: {position: [2.5 m, 0 m, 1.0 m], rpy: [0 deg, 90 deg, 0 deg]}}
        """)
    )
    with pytest.raises(fp.ScenarioError, match="segments\\[1\\].*unreachable.*closest pose reached"):
        fp.plan(scenario)
    scenario.write_text(scenario.read_text().split("  - type: move\n    name: too_far")[0])
    plan = fp.plan(scenario)
    assert plan.summary()["within_limits"]
    q_end = plan.trajectory.sample(np.array([plan.trajectory.duration]))[0][0]
    position, orientation = fk_errors(ToolKinematics.for_robot(plan.robot), q_end, WALL_POSE)
    assert position < 1e-6 and orientation < 1e-6
