"""Path and pose IK on smec6 and the UR5: accuracy between samples, limits, branches, failures.

Accuracy is checked with numeric Pinocchio forward kinematics of the JointPath at ten times
the IK sample density; arm branches with each robot's own geometry (not with the det J labels
the solver uses).
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from forgepath.planning.ik.joint_path import JointPath
from forgepath.planning.ik.path_ik import IKError, IKSettings, solve_path_ik, solve_pose_ik
from forgepath.planning.ik.tool_kinematics import ToolKinematics
from forgepath.planning.paths.cartesian_path import CartesianPath
from forgepath.planning.paths.path_builder import PathBuilder

POSITION_TOLERANCE = 1e-4  # m
ORIENTATION_TOLERANCE = np.radians(0.1)

# smec6: J3 -> wrist centre is (0.80, 0, 0.12) in the forearm at q3 = 0; the arm is stretched
# when it lines up with the vertical upper arm, at q3 = -atan2(0.80, 0.12), and folded half a
# turn later: the elbow branch is the sign of sin(q3 - that).
SMEC6_STRETCHED_Q3 = -np.arctan2(0.80, 0.12)
SMEC6_START = np.array([0.2, 0.3, 0.4, 0.3, 0.6, 0.2])
UR5_START = np.array([0.3, -1.2, 1.5, -1.8, -1.4, 0.4])


def branches(robot_name: str, q: np.ndarray, model: pin.Model | None = None) -> np.ndarray:
    """(elbow sign, wrist sign[, shoulder sign]) per configuration, from the robot's geometry.

    With smec6's `model`, also the shoulder: whether the wrist centre (joint 5) is in front of
    or behind the base axis, seen along the direction joint 1 points the arm.
    """
    if robot_name != "smec6":
        return np.stack([np.sign(np.sin(q[:, 2])), np.sign(np.sin(q[:, 4]))], axis=1)  # UR5: q3 = 0 stretched
    labels = [np.sign(np.sin(q[:, 2] - SMEC6_STRETCHED_Q3)), np.sign(q[:, 4])]
    if model is not None:
        data = model.createData()
        front = []
        for configuration in q:
            pin.forwardKinematics(model, data, configuration)
            centre = data.oMi[5].translation
            front.append(np.sign(centre[0] * np.cos(configuration[0]) + centre[1] * np.sin(configuration[0])))
        labels.append(np.array(front))
    return np.stack(labels, axis=1)


def tcp_errors(kinematics: ToolKinematics, path: CartesianPath, joint_path: JointPath, s: np.ndarray):
    """Largest TCP position (m) and orientation (rad) error of the joint path at s."""
    positions, rotations = kinematics.poses(joint_path.q(s))
    wanted = path.derivatives(s)
    relative = Rotation.from_matrix(rotations @ np.swapaxes(wanted.rotation, 1, 2))
    return (np.linalg.norm(positions - wanted.position, axis=1).max(),
            np.linalg.norm(relative.as_rotvec(), axis=1).max())  # fmt: skip


def dense(joint_path: JointPath) -> np.ndarray:
    return np.linspace(0.0, joint_path.length, 10 * joint_path.s_grid.size)


def sample_paths(start: pin.SE3, scale: float) -> dict[str, CartesianPath]:
    p = start.translation
    d = lambda *v: p + scale * np.array(v)  # noqa: E731
    return {
        "line": PathBuilder(start).line_to(d(0.0, 0.3, -0.2)).build(),
        "arc": PathBuilder(start).arc_through(d(0.1, 0.15, -0.05), d(0.0, 0.3, -0.1)).build(),
        "via": PathBuilder(start)
        .polyline([d(0.0, 0.2, 0.0), d(-0.1, 0.2, -0.2), d(-0.2, 0.0, -0.2), d(-0.2, -0.1, 0.0)], 0.04 * scale)
        .build(),
        # Pouring: the ladle moves along and tips by 70 deg about a horizontal world axis.
        "pour": PathBuilder(start).line_to(d(0.0, 0.2, 0.0), tilt_axis=[0, 1, 0], tilt_angle=np.radians(70)).build(),
        # The tool turns in place, then moves on: a pure-orientation segment.
        "turn": PathBuilder(start).rotate(tilt_axis=[0, 0, 1], tilt_angle=0.6).line_to(d(0.0, 0.0, -0.1)).build(),
    }


@pytest.fixture(scope="module", params=["smec6", "ur5"])
def arm(request):
    robot = request.getfixturevalue(request.param)
    q_start = SMEC6_START if request.param == "smec6" else UR5_START
    scale = 1.0 if request.param == "smec6" else 0.6
    return request.param, robot, q_start, scale


@pytest.mark.parametrize("kind", ["line", "arc", "via", "pour", "turn"])
def test_joint_path_follows_cartesian_path(arm, kind):
    name, robot, q_start, scale = arm
    kinematics = ToolKinematics.for_robot(robot)
    path = sample_paths(kinematics.pose(q_start), scale)[kind]
    joint_path = solve_path_ik(robot, path, q_start)

    position_error, orientation_error = tcp_errors(kinematics, path, joint_path, dense(joint_path))
    assert position_error < POSITION_TOLERANCE and orientation_error < ORIENTATION_TOLERANCE
    q = joint_path.q(dense(joint_path))
    assert np.all(q >= robot.limits.position_min) and np.all(q <= robot.limits.position_max)
    labels = branches(name, np.vstack([q_start, q]))
    assert np.all(labels == labels[0]), "the arm changed configuration along the path"
    # Sampling: at most max_step_length and max_step_angle apart.
    sampling = IKSettings()
    steps = np.diff(joint_path.s_grid)
    assert steps.max() <= sampling.max_step_length + 1e-12
    rotation_steps = (
        Rotation.from_matrix(path.rotations(joint_path.s_grid[1:]))
        * Rotation.from_matrix(path.rotations(joint_path.s_grid[:-1])).inv()
    )
    assert rotation_steps.magnitude().max() <= sampling.max_step_angle + 1e-9
    assert joint_path.deviations == ()


def test_joint_path_api_and_derivatives(smec6):
    kinematics = ToolKinematics.for_robot(smec6)
    path = sample_paths(kinematics.pose(SMEC6_START), 1.0)["via"]
    joint_path = solve_path_ik(smec6, path, SMEC6_START)
    s = np.linspace(0.01, joint_path.length - 0.01, 50)
    assert joint_path.q(s).shape == joint_path.dq(s).shape == joint_path.ddq(s).shape == (50, 6)
    assert joint_path.q(0.1).shape == (6,)
    np.testing.assert_allclose(joint_path.q(joint_path.s_grid), joint_path.q_grid, atol=1e-12)
    np.testing.assert_array_equal(joint_path.segment_index(s), path.segment_index(s))
    assert joint_path.length == pytest.approx(path.length)
    h = 1e-6
    np.testing.assert_allclose(joint_path.dq(s), (joint_path.q(s + h) - joint_path.q(s - h)) / (2 * h), atol=1e-5)
    np.testing.assert_allclose(joint_path.ddq(s), (joint_path.dq(s + h) - joint_path.dq(s - h)) / (2 * h), atol=1e-3)
    # dq/ds is the joint velocity that moves the TCP along the path: J dq/ds = [dp/ds, omega_s].
    for value in s[::7]:
        _, jacobian = kinematics.pose_and_jacobian(joint_path.q(value))
        d = path.derivatives(value)
        np.testing.assert_allclose(jacobian @ joint_path.dq(value), np.concatenate([d.tangent, d.angular_rate]),
                                   atol=2e-3)  # fmt: skip


def test_toppra_path_is_the_joint_path(smec6):
    kinematics = ToolKinematics.for_robot(smec6)
    path = sample_paths(kinematics.pose(SMEC6_START), 1.0)["arc"]
    joint_path = solve_path_ik(smec6, path, SMEC6_START)
    toppra_path = joint_path.as_toppra_path()
    s = np.linspace(0.0, path.length, 33)
    np.testing.assert_allclose(toppra_path.path_interval, [0.0, path.length])
    assert toppra_path.dof == 6
    for order, reference in enumerate([joint_path.q, joint_path.dq, joint_path.ddq]):
        np.testing.assert_allclose(toppra_path(s, order), reference(s))


def test_corners_split_the_joint_path_into_smooth_runs(smec6):
    kinematics = ToolKinematics.for_robot(smec6)
    start = kinematics.pose(SMEC6_START)
    p = start.translation
    path = PathBuilder(start).line_to(p + [0, 0.2, 0]).line_to(p + [0, 0.2, -0.2]).build()
    joint_path = solve_path_ik(smec6, path, SMEC6_START)
    np.testing.assert_allclose(joint_path.corners, [0.2])
    assert joint_path.corners[0] in joint_path.s_grid
    # The joint tangent jumps at the corner, as the Cartesian tangent does; each side is exact.
    assert np.linalg.norm(joint_path.dq(0.2 - 1e-9) - joint_path.dq(0.2)) > 0.1
    runs = joint_path.runs()
    assert [r.s_grid[0] for r in runs] == [0.0, 0.2] and runs[1].s_grid[-1] == pytest.approx(0.4)
    position_error, _ = tcp_errors(kinematics, path, joint_path, dense(joint_path))
    assert position_error < POSITION_TOLERANCE


def test_tcp_offset_from_the_flange(smec6):
    """smec6's tool frame is 0.20 m along the flange z: the same TCP given as an offset."""
    kinematics = ToolKinematics.for_robot(smec6)
    path = sample_paths(kinematics.pose(SMEC6_START), 1.0)["pour"]
    offset = pin.SE3(np.eye(3), np.array([0.0, 0.0, 0.20]))
    with_offset = solve_path_ik(smec6, path, SMEC6_START, tcp=("flange", offset))
    default = solve_path_ik(smec6, path, SMEC6_START)
    np.testing.assert_allclose(with_offset.q(dense(default)), default.q(dense(default)), atol=1e-7)


def test_q_start_only_seeds_the_first_sample(smec6):
    kinematics = ToolKinematics.for_robot(smec6)
    path = sample_paths(kinematics.pose(SMEC6_START), 1.0)["line"]
    joint_path = solve_path_ik(smec6, path, SMEC6_START + 0.05)
    np.testing.assert_allclose(joint_path.q(0.0), SMEC6_START, atol=1e-6)


def test_given_sample_count_is_refined_to_tolerance(smec6):
    kinematics = ToolKinematics.for_robot(smec6)
    path = sample_paths(kinematics.pose(SMEC6_START), 1.0)["arc"]
    joint_path = solve_path_ik(smec6, path, SMEC6_START, samples=8)
    assert joint_path.s_grid.size >= 8
    position_error, orientation_error = tcp_errors(kinematics, path, joint_path, dense(joint_path))
    assert position_error < POSITION_TOLERANCE and orientation_error < ORIENTATION_TOLERANCE


def test_unreachable_target_names_the_segment(smec6):
    kinematics = ToolKinematics.for_robot(smec6)
    start = kinematics.pose(SMEC6_START)
    path = PathBuilder(start).line_to(start.translation + [0, 0.1, 0]).line_to([2.6, 0.4, 0.8]).build()
    with pytest.raises(IKError, match=r"segment 1.*out of reach") as failure:
        solve_path_ik(smec6, path, SMEC6_START)
    assert failure.value.segment_index == 1
    assert path.breakpoints[1] < failure.value.s < path.length
    assert isinstance(failure.value, ValueError)


def test_unreachable_target_can_be_reported_instead(smec6):
    kinematics = ToolKinematics.for_robot(smec6)
    start = kinematics.pose(SMEC6_START)
    path = PathBuilder(start).line_to([1.9, 0.38, 0.72]).build()  # the last 0.2 m are out of reach
    joint_path = solve_path_ik(smec6, path, SMEC6_START, on_deviation="report")
    assert len(joint_path.deviations) == 1
    deviation = joint_path.deviations[0]
    assert "out of reach" in deviation.reason and deviation.s_end == pytest.approx(path.length)
    assert 0.5 < deviation.s_start < 0.7 and deviation.position_error > 0.05


def test_joint_limit_is_named(smec6):
    """Turning 220 deg about the base axis runs joint 1 into its 185 deg limit."""
    kinematics = ToolKinematics.for_robot(smec6)
    start = kinematics.pose(SMEC6_START)
    path = PathBuilder(start).arc_about([0, 0, 0], [0, 0, 1], np.radians(220)).build()
    with pytest.raises(IKError, match=r"segment 0.*joint limit: joint1 at its upper limit 185.0 deg"):
        solve_path_ik(smec6, path, SMEC6_START)


def wrist_line(smec6, yaw_deg: float):
    """A vertical line with the tool horizontal, yawed by `yaw_deg` from the arm's plane.

    Going down, the forearm pitches through the tool axis: q5 passes close to 0 (as close as
    the yaw), and q4 and q6 must turn by nearly 180 deg to stay on the q5 > 0 branch.
    """
    tool_forward = ToolKinematics.for_robot(smec6).pose(np.zeros(6)).rotation
    rotation = Rotation.from_euler("z", np.radians(yaw_deg)).as_matrix() @ tool_forward
    start = pin.SE3(rotation, np.array([1.2, 0.0, 1.75]))
    q_start = solve_pose_ik(smec6, start, np.array([0.0, 0.0, 0.0, 0.0, 0.3, 0.0]))
    return PathBuilder(start).line_to([1.2, 0.0, 1.0]).build(), q_start


def test_near_wrist_singularity_is_followed_exactly_while_possible(smec6):
    path, q_start = wrist_line(smec6, 3.0)
    joint_path = solve_path_ik(smec6, path, q_start)
    q = joint_path.q(dense(joint_path))
    assert 0.0 < np.degrees(q[:, 4].min()) < 5.0  # close to the singularity, on the q5 > 0 branch
    assert np.ptp(q[:, 3]) > np.radians(150)  # q4 turns over
    position_error, orientation_error = tcp_errors(smec6_kinematics(smec6), path, joint_path, dense(joint_path))
    assert position_error < POSITION_TOLERANCE and orientation_error < ORIENTATION_TOLERANCE


def smec6_kinematics(smec6) -> ToolKinematics:
    return ToolKinematics.for_robot(smec6)


def test_through_wrist_singularity_is_damped_and_reported(smec6):
    path, q_start = wrist_line(smec6, 0.5)
    with pytest.raises(IKError, match=r"segment 0.*wrist singularity"):
        solve_path_ik(smec6, path, q_start)

    joint_path = solve_path_ik(smec6, path, q_start, on_deviation="report")
    assert len(joint_path.deviations) == 1 and "wrist singularity" in joint_path.deviations[0].reason
    deviation = joint_path.deviations[0]
    assert 0.1 < deviation.s_start < deviation.s_end < 0.3
    s = dense(joint_path)
    q = joint_path.q(s)
    # Damped: bounded joint rates (the bound is 50 rad/m; the spline may overshoot a little),
    # continuous joints, the q5 > 0 branch kept, and the error stays at the millimetre level.
    assert np.abs(joint_path.dq(s)).max() < 60.0
    fine = np.linspace(0.0, joint_path.length, int(joint_path.length / 2e-4) + 1)  # 0.2 mm apart
    assert np.abs(np.diff(joint_path.q(fine), axis=0)).max() < np.radians(1.0)
    assert np.all(q[:, 4] > 0)
    position_error, _ = tcp_errors(smec6_kinematics(smec6), path, joint_path, s)
    assert POSITION_TOLERANCE < position_error < 2e-3
    # Outside the reported stretch the path is followed within tolerance.
    outside = (s < deviation.s_start - 0.01) | (s > deviation.s_end + 0.05)
    position_error, orientation_error = tcp_errors(smec6_kinematics(smec6), path, joint_path, s[outside])
    assert position_error < POSITION_TOLERANCE and orientation_error < ORIENTATION_TOLERANCE


def test_exactly_through_wrist_singularity_is_a_configuration_flip(smec6):
    path, q_start = wrist_line(smec6, 0.0)
    with pytest.raises(IKError, match=r"configuration flip: the wrist flips"):
        solve_path_ik(smec6, path, q_start)
    joint_path = solve_path_ik(smec6, path, q_start, allow_configuration_change=True)
    q = joint_path.q(dense(joint_path))
    assert q[:, 4].min() < 0 < q[:, 4].max()  # q5 passes 0 smoothly, q4 and q6 need not move
    position_error, orientation_error = tcp_errors(smec6_kinematics(smec6), path, joint_path, dense(joint_path))
    assert position_error < POSITION_TOLERANCE and orientation_error < ORIENTATION_TOLERANCE


# -- single poses ------------------------------------------------------------------------------


@settings(max_examples=15, deadline=None)
@given(seed=st.integers(0, 2**32 - 1))
def test_pose_ik_recovers_random_reachable_poses(smec6, seed):
    rng = np.random.default_rng(seed)
    kinematics = ToolKinematics.for_robot(smec6)
    q_goal = np.array([rng.uniform(-2, 2), rng.uniform(-0.8, 1.2), rng.uniform(-0.5, 1.5),
                       rng.uniform(-2, 2), rng.uniform(0.3, 1.8), rng.uniform(-2, 2)])  # fmt: skip
    q_seed = q_goal + rng.normal(scale=0.15, size=6)
    goal_branch = branches("smec6", q_goal[None], smec6.model)
    assume(np.all(branches("smec6", q_seed[None], smec6.model) == goal_branch))
    q = solve_pose_ik(smec6, kinematics.pose(q_goal), q_seed)
    error = pin.log6(kinematics.pose(q).actInv(kinematics.pose(q_goal))).vector
    assert np.linalg.norm(error[:3]) < 1e-6 and np.linalg.norm(error[3:]) < 1e-6
    np.testing.assert_array_equal(branches("smec6", q[None], smec6.model), goal_branch)


def test_pose_ik_out_of_reach(smec6):
    kinematics = ToolKinematics.for_robot(smec6)
    target = pin.SE3(kinematics.pose(SMEC6_START).rotation, np.array([2.5, 0.0, 1.0]))
    with pytest.raises(IKError, match="cannot reach the target pose.*out of reach"):
        solve_pose_ik(smec6, target, SMEC6_START)


def test_pose_ik_on_ur5(ur5):
    kinematics = ToolKinematics.for_robot(ur5)
    q_goal = UR5_START + np.array([0.4, 0.3, -0.4, 0.5, 0.3, -0.6])
    q = solve_pose_ik(ur5, kinematics.pose(q_goal), UR5_START)
    np.testing.assert_allclose(kinematics.pose(q).homogeneous, kinematics.pose(q_goal).homogeneous, atol=1e-7)
    np.testing.assert_array_equal(branches("ur5", q[None]), branches("ur5", UR5_START[None]))


# -- random lines and arcs in the workspace ----------------------------------------------------

offsets = st.tuples(*[st.floats(-0.15, 0.15)] * 3).map(np.array)


@settings(max_examples=8, deadline=None)
@given(offset=offsets, via=offsets, tilt=st.floats(-0.6, 0.6), use_arc=st.booleans())
def test_random_moves_in_the_workspace(smec6, offset, via, tilt, use_arc):
    kinematics = ToolKinematics.for_robot(smec6)
    start = kinematics.pose(SMEC6_START)
    p = start.translation
    if np.linalg.norm(offset) < 0.02:
        offset = np.array([0.05, 0.05, 0.0])
    builder = PathBuilder(start)
    normal = np.cross(via, offset - via)
    if use_arc and np.linalg.norm(normal) > 1e-3 and min(np.linalg.norm(via), np.linalg.norm(offset - via)) > 0.02:
        builder.arc_through(p + via, p + offset, tilt_axis=[1, 0, 0], tilt_angle=tilt)
    else:
        builder.line_to(p + offset, tilt_axis=[1, 0, 0], tilt_angle=tilt)
    path = builder.build()
    # Nearly collinear points make a circle the size of the arm, whose arc leaves the
    # workspace the long way round: stay within the neighbourhood the points were drawn from.
    assume(path.length < 0.6)
    joint_path = solve_path_ik(smec6, path, SMEC6_START)
    position_error, orientation_error = tcp_errors(kinematics, path, joint_path, dense(joint_path))
    assert position_error < POSITION_TOLERANCE and orientation_error < ORIENTATION_TOLERANCE
    labels = branches("smec6", np.vstack([SMEC6_START, joint_path.q(dense(joint_path))]))
    assert np.all(labels == labels[0])
