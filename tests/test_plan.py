"""Planning whole scenarios: limits kept under dense re-sampling, waypoints and paths followed."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
from joint_paths import numeric_tool_speeds
from sim_helpers import swing_text

import forgepath as fp
from forgepath.planner import cartesian_path
from forgepath.planning.timing.trajectory import PathPiece, RuckigPiece
from forgepath.scenario import schema as sc

SCENARIOS = sorted((Path(__file__).parent.parent / "scenarios").glob("*.yaml"))
FLOAT_SLACK = 1e-9  # ratios of exactly-at-limit Ruckig phases may round to 1 + 1e-11


@pytest.fixture(scope="module", params=[p.stem for p in SCENARIOS])
def planned(request) -> fp.Plan:
    return fp.plan(Path(__file__).parent.parent / "scenarios" / f"{request.param}.yaml")


def test_dense_resampling_keeps_every_limit(planned):
    """The plan's report re-samples the whole trajectory at 20 000 points plus each piece's ends."""
    r = planned.report
    ratios = {
        "velocity": max(r.peak_velocity_ratio),
        "acceleration": max(r.peak_acceleration_ratio),
        "torque": max(r.peak_torque_ratio),
        "jerk": max(r.peak_jerk_ratio),
        "tool_linear_speed": r.peak_tool_linear_speed_ratio,
        "tool_angular_speed": r.peak_tool_angular_speed_ratio,
    }
    beyond = {k: v for k, v in ratios.items() if v > 1.0 + FLOAT_SLACK}
    assert not beyond, beyond
    assert planned.summary()["within_limits"]


def _tcp_pose(robot, q):
    data = robot.model.createData()
    pin.framesForwardKinematics(robot.model, data, q)
    return data.oMf[robot.tool_frame_id]


def test_every_waypoint_is_reached(planned):
    frames = planned.scenario.boundary_frames()
    robot = planned.robot
    for seg in planned.segments:
        q_end = planned.trajectory.sample(np.array([seg.t_end]))[0][0]
        pose = _tcp_pose(robot, q_end)
        wanted = frames[seg.index + 1]
        assert np.linalg.norm(pose.translation - np.array(wanted.position)) < 1e-4, seg.name
        angle = np.linalg.norm(pin.log3(pose.rotation.T @ np.array(wanted.rotation)))
        assert np.rad2deg(angle) < 0.1, seg.name


def test_fk_of_the_joint_trajectory_follows_the_cartesian_path(planned):
    robot = planned.robot
    for seg in planned.segments:
        segment = planned.scenario.segments[seg.index]
        if not isinstance(segment, sc.ToolPathSegment):
            continue
        q0 = planned.trajectory.sample(np.array([seg.t_start]))[0][0]
        path = cartesian_path(segment, _tcp_pose(robot, q0))
        for k in seg.pieces:
            piece = planned.trajectory.pieces[k]
            assert isinstance(piece, PathPiece)
            t = np.linspace(0.0, piece.duration, 400)
            s, _, _ = piece.path_state(t)
            q, _, _ = piece.sample(t)
            wanted = path.derivatives(s)
            for qi, p, R in zip(q, wanted.position, wanted.rotation):
                pose = _tcp_pose(robot, qi)
                assert np.linalg.norm(pose.translation - p) < 1e-4
                assert np.rad2deg(np.linalg.norm(pin.log3(pose.rotation.T @ R))) < 0.1


def test_jerk_limited_durations_are_reported_against_the_toppra_optimum(planned):
    for seg in planned.segments:
        if seg.toppra_duration is not None:
            assert seg.t_end - seg.t_start >= seg.toppra_duration * (1 - 1e-6)


def test_payload_follows_the_scenario(planned):
    sc_ = planned.scenario
    for seg in planned.segments:
        carried = sc_.payload_on(seg.index)
        t_mid = 0.5 * (seg.t_start + seg.t_end)
        mass = planned.trajectory.payload(np.array([t_mid]))[0, 0]
        expected = 0.0 if carried is None else carried.mass_at(0.5)
        assert mass == pytest.approx(expected, abs=1e-6), seg.name


def test_a_pickled_plan_samples_bit_identically(planned):
    """A plan travels between processes (a sweep plans once and ships the plan to its Dask
    workers): pickled with plain pickle (what Dask tries first), its Ruckig pieces compute their
    trajectories again from their inputs, and the copy samples to the same bits everywhere:
    q, qd, qdd densely, at every piece boundary and every Ruckig phase switch."""
    import pickle

    from forgepath.planning.timing.ruckig_moves import phase_switch_times

    copy = pickle.loads(pickle.dumps(planned))
    pieces = planned.trajectory.pieces
    assert [type(p) for p in copy.trajectory.pieces] == [type(p) for p in pieces]
    starts = planned.trajectory.start_times
    times = [np.linspace(0.0, planned.trajectory.duration, 20_001), starts]
    for k, piece in enumerate(pieces):
        if isinstance(piece, RuckigPiece):
            assert piece.inputs is not None and copy.trajectory.pieces[k].trajectory is not piece.trajectory
            times.append(starts[k] + phase_switch_times(piece.trajectory))
    t = np.unique(np.concatenate(times))
    for original, copied in zip(planned.trajectory.sample(t), copy.trajectory.sample(t)):
        assert np.array_equal(original, copied)
    assert copy.trajectory.duration == planned.trajectory.duration
    assert copy.summary() == planned.summary()


def test_time_optimal_plan_is_within_two_percent_of_toppra():
    plan = fp.plan(SCENARIOS[0], jerk_limited=False)
    for seg in plan.segments:
        for k in seg.pieces:
            stats = plan.report.pieces[k].stats
            if stats is not None:
                assert plan.trajectory.pieces[k].duration <= 1.02 * stats.reference_duration


PILLAR = "  pillar: {type: box, size: [0.2 m, 0.2 m, 2.0 m], pose: {position: [0.75 m, 0.75 m, 1.0 m], rpy: [0 deg, 0 deg, 0 deg]}}"


def _tcp_speeds(plan) -> tuple[np.ndarray, np.ndarray]:
    """The TCP's linear and angular speeds (m/s, rad/s) at 2 ms, by numeric Pinocchio."""
    t = np.arange(0.0, plan.trajectory.duration, 2e-3)
    q, qd, _ = plan.trajectory.sample(t)
    return numeric_tool_speeds(plan.robot, q, qd)


@pytest.mark.parametrize("obstacle", [False, True])
def test_a_moves_tool_speed_caps_are_kept(obstacle):
    """A move's `speed` caps its tool speeds, as a path segment's do; a move re-planned around
    an obstacle (OMPL) too. Before, a move's caps were read and ignored (3.7 m/s for 0.5 m/s)."""
    from forgepath.scenario import parse_scenario

    cell = PILLAR if obstacle else ""
    free = fp.plan(parse_scenario(swing_text(obstacles=cell, name="capped_move"), "move.yaml"),
                   allow_collisions=True)  # its stops may hit the pillar  # fmt: skip
    capped = fp.plan(parse_scenario(swing_text(speed="{linear: 0.5 m/s, angular: 30 deg/s}", obstacles=cell,
                                               name="capped_move"), "move.yaml"))  # fmt: skip
    assert ("replan" in capped.stage_seconds) == ("replan" in free.stage_seconds) == obstacle
    linear, angular = _tcp_speeds(capped)
    assert linear.max() <= 0.5 * (1 + 1e-6) and angular.max() <= np.radians(30.0) * (1 + 1e-6)
    assert max(linear.max() / 0.5, angular.max() / np.radians(30.0)) > 0.98  # at the caps, not far below
    assert _tcp_speeds(free)[0].max() > 1.5  # uncapped, the swing is much faster
    assert capped.summary()["within_limits"]


def test_unreachable_pose_is_a_scenario_error_naming_file_and_line(tmp_path):
    text = (Path(__file__).parent.parent / "scenarios" / "deburr_casting.yaml").read_text()
    text = text.replace("to: [1.25 m, -0.20 m, 0.60 m]", "to: [2.95 m, -0.20 m, 0.60 m]")
    bad = tmp_path / "far.yaml"
    bad.write_text(text)
    with pytest.raises(fp.ScenarioError) as info:
        fp.plan(bad)
    message = str(info.value)
    assert "far.yaml" in message and "segments[3]" in message


def test_cli_plan_writes_outputs_and_fails_cleanly(tmp_path):
    out = tmp_path / "press"
    scenario = Path(__file__).parent.parent / "scenarios" / "press_tending.yaml"
    done = subprocess.run([sys.executable, "-m", "forgepath", "plan", str(scenario), "-o", str(out)],
                          capture_output=True, text=True, timeout=600)  # fmt: skip
    assert done.returncode == 0, done.stderr
    names = {p.name for p in out.iterdir()}
    assert {"trajectory.csv", "trajectory.npz", "summary.json", "joint_torque.png", "tool_path.png"} <= names
    summary = json.loads((out / "summary.json").read_text())
    assert summary["within_limits"] and summary["duration_s"] > 0
    data = np.load(out / "trajectory.npz")
    assert data["q"].shape[1] == 6 and np.all(np.diff(data["t"]) > 0)

    text = scenario.read_text().replace("segments:", "segments:\n  - {type: line, to: [9 m, 9 m, 9 m]}", 1)
    bad = tmp_path / "bad.yaml"
    bad.write_text(text)
    failed = subprocess.run([sys.executable, "-m", "forgepath", "plan", str(bad), "-o", str(tmp_path / "never")],
                            capture_output=True, text=True, timeout=600)  # fmt: skip
    assert failed.returncode == 3  # ExitCode.BAD_INPUT
    assert "Traceback" not in failed.stderr and "bad.yaml" in failed.stderr
    assert not (tmp_path / "never").exists()
    assert [p for p in tmp_path.iterdir() if p.name.startswith(".never")] == []


def test_a_pressed_edge_is_timed_within_the_torque_the_contact_force_takes():
    """Pressing with 4500 N, the surface's push back (-J^T f) is most of joint 3's Table 1
    torque: the plan keeps the limit with it. Checked here with numeric Pinocchio (RNEA with
    the spindle, the TCP Jacobian, the friction law) at 4000 samples of the pressed edge;
    planned without the force, the edge used 179 % of joint 3's torque and 145 % of joint 2's."""
    from forgepath.overrides import with_values
    from forgepath.robots.dynamics import FRICTION_SMOOTHING

    scenario = Path(__file__).parent.parent / "scenarios" / "deburr_casting.yaml"
    changed = with_values(scenario, {"segments.edge_front.contact.force.value": "4500 N"}).scenario
    plan = fp.plan(changed, jerk_limited=False)
    edge = next(segment for segment in plan.segments if segment.name == "edge_front")
    (k,) = edge.pieces
    piece, robot = plan.trajectory.pieces[k], plan.robot
    model = robot.model_with_payload(changed.payload_on(edge.index).at(0.0))
    data = model.createData()
    q, qd, qdd = piece.sample(np.linspace(0.0, piece.duration, 4000))
    force = np.array([0.0, 0.0, 4500.0])  # the workpiece's normal is +z: it pushes the tool up
    tau = np.array([
        pin.rnea(model, data, a, b, c)
        - pin.computeFrameJacobian(model, data, a, robot.tool_frame_id, pin.LOCAL_WORLD_ALIGNED)[:3].T @ force
        for a, b, c in zip(q, qd, qdd)
    ])  # fmt: skip
    tau += robot.friction_viscous * qd + robot.friction_coulomb * np.tanh(qd / FRICTION_SMOOTHING)
    usage = np.abs(tau) / robot.limits.torque_max
    assert usage[:, 2].max() > 0.9, usage.max(axis=0)  # the force is what limits joint 3 here
    assert usage.max() <= 1.0 + 1e-3, usage.max(axis=0)


def test_a_contact_force_the_arm_cannot_hold_is_a_scenario_error_naming_the_joint():
    from forgepath.overrides import with_values

    scenario = Path(__file__).parent.parent / "scenarios" / "deburr_casting.yaml"
    for key, segment in (("segments.edge_front.contact.force.value", "segments[3]"),
                         ("segments.load_force.contact.force.to", "segments[2]")):  # fmt: skip
        changed = with_values(scenario, {key: "20000 N"}).scenario
        with pytest.raises(fp.ScenarioError) as info:
            fp.plan(changed, jerk_limited=False)
        message = str(info.value)
        assert segment in message and "holding 20000 N of contact force takes" in message, message
        assert "on joint 3, beyond its 3672 N m" in message, message
