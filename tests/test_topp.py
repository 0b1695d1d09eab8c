"""TOPP-RA with forgepath's dense check: every limit kept at 20 000+ re-sampled instants, the
duration within 2 % of plain TOPP-RA's, and the jerk-limited re-timing of the same paths."""

from __future__ import annotations

import numpy as np
import pytest
import toppra
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from joint_paths import (
    PAYLOAD_20KG,
    SMEC6_SWEEP,
    SMEC6_WAVY,
    UR5_WAVY,
    finite_difference_tool_tangent,
    independent_usage,
    spline_path,
    tool_position,
)

import forgepath.robots as fr
from forgepath.planning.timing import constraints as C
from forgepath.planning.timing import jerk as J
from forgepath.planning.timing import motion_limits as ML
from forgepath.planning.timing import topp as T
from forgepath.planning.timing import verify as V
from forgepath.planning.timing.inverse_dynamics import payload_parameters
from forgepath.planning.timing.trajectory import PathPiece

DENSE = 20_001
TOLERANCE = 1e-9  # numerical slack on "<= limit"


def resample(piece, n=DENSE):
    t = np.linspace(0.0, piece.duration, n)
    q, qd, qdd = piece.sample(t)
    return t, q, qd, qdd


def assert_keeps_limits(robot, piece, payloads=None, n=DENSE):
    t, q, qd, qdd = resample(piece, n)
    if payloads is None:
        payloads = np.tile(piece.payload_start, (len(t), 1))
    usage = independent_usage(robot, t, q, qd, qdd, payloads)
    assert usage["velocity"] <= 1 + TOLERANCE, usage
    assert usage["acceleration"] <= 1 + TOLERANCE, usage
    assert usage["torque"] <= 1 + TOLERANCE, usage
    assert usage["position_low"] <= 0 and usage["position_high"] <= 0, usage
    return usage


def plain_toppra_duration(robot, path, gridpoints, payload=None, breakpoints=False, **kwargs) -> float:
    """Plain TOPP-RA on `gridpoints` evenly spaced points (plus the path's breakpoints)."""
    constraints = C.plain_toppra_constraints(robot, payload, **kwargs)
    grid = T.initial_gridpoints(path, gridpoints, 1000) if breakpoints else T.uniform_gridpoints(path, gridpoints)
    return T.toppra_piece(path, constraints, grid).duration


@pytest.fixture(scope="module")
def ur5_acceleration(ur5):
    """The UR5 file has no acceleration limits; plan with the torque-based estimate."""
    return ML.default_motion_limits(ur5).acceleration_max


def test_plain_toppra_breaks_its_limits_between_grid_points(ur5, ur5_acceleration):
    """The problem this module solves, as measured: plain TOPP-RA on 50 grid points."""
    path = spline_path(UR5_WAVY)
    constraints = C.plain_toppra_constraints(ur5, acceleration_max=ur5_acceleration)
    raw = T.toppra_piece(path, constraints, T.uniform_gridpoints(path, 50))
    t, q, qd, qdd = resample(raw)
    assert np.max(np.abs(qd) / ur5.limits.velocity_max) > 1.02


def test_a_path_outside_the_joint_range_is_refused(smec6):
    waypoints = np.array(SMEC6_WAVY)
    waypoints[2, 1] = 2.5  # joint 2 ends at 120 deg
    with pytest.raises(T.TimeParametrizationError, match="joint range"):
        T.parametrize_path(spline_path(waypoints), smec6, PAYLOAD_20KG)


def test_piece_samples_like_toppras_own_parametrizer(smec6):
    """PathPiece.from_gridpoint_speeds is toppra's ParametrizeConstAccel, vectorised."""
    path = spline_path(SMEC6_WAVY)
    grid = T.uniform_gridpoints(path, 60)
    sd = T.solve_toppra(path, C.plain_toppra_constraints(smec6, PAYLOAD_20KG), grid)
    ours = PathPiece.from_gridpoint_speeds(path, grid, sd)
    theirs = toppra.parametrizer.ParametrizeConstAccel(path, grid, sd)
    assert ours.duration == pytest.approx(theirs.duration, rel=1e-12)
    t = np.linspace(0, ours.duration, 997)
    for order, ours_k in enumerate(ours.sample(t)):
        np.testing.assert_allclose(ours_k, theirs(t, order), atol=1e-9)


@pytest.mark.parametrize("gridpoints", [50, 400])
@pytest.mark.parametrize(
    "case",
    ["smec6-sweep-20kg", "smec6-wavy-20kg", "ur5-wavy"],
)
def test_dense_resampling_keeps_every_limit_and_duration_is_within_2_percent(
    case, gridpoints, smec6, ur5, ur5_acceleration
):
    if case.startswith("smec6"):
        robot, payload, accel = smec6, PAYLOAD_20KG, None
        path = spline_path(SMEC6_SWEEP if "sweep" in case else SMEC6_WAVY)
    else:
        robot, payload, accel = ur5, None, ur5_acceleration
        path = spline_path(UR5_WAVY)
    piece = T.parametrize_path(path, robot, payload, gridpoints=gridpoints, acceleration_max=accel)
    if accel is not None:
        robot = ML.with_acceleration_max(robot, accel)
    assert_keeps_limits(robot, piece, n=50_001)
    reference = plain_toppra_duration(robot, path, gridpoints, payload, breakpoints=True, acceleration_max=accel)
    assert piece.report.stats.reference_duration == pytest.approx(reference)
    assert piece.duration <= 1.02 * reference
    assert piece.duration <= 1.02 * plain_toppra_duration(robot, path, gridpoints, payload, acceleration_max=accel)
    # and the report agrees with the independent check
    assert piece.report.max_ratio <= 1.0


def test_fast_smec6_motion_is_torque_limited_somewhere_and_velocity_limited_elsewhere(smec6):
    piece = T.parametrize_path(spline_path(SMEC6_SWEEP), smec6, PAYLOAD_20KG)
    active = piece.report.active_constraints()
    assert {"torque", "velocity"} <= active, piece.report.active_spans
    assert len(piece.report.active_per_interval) == len(piece.gridpoints) - 1
    # The spans tile the path.
    spans = piece.report.active_spans
    assert spans[0].s_start == piece.gridpoints[0] and spans[-1].s_end == piece.gridpoints[-1]
    assert all(a.s_end == b.s_start for a, b in zip(spans[:-1], spans[1:]))


def test_tool_speed_cap_holds_when_measured_by_finite_differences_of_the_tool_position(smec6):
    path = spline_path(SMEC6_WAVY)
    cap = C.ToolSpeedCap(linear=1.5, angular=4.0)
    tangent = finite_difference_tool_tangent(smec6, path)
    piece = T.parametrize_path(path, smec6, PAYLOAD_20KG, tool_speed_cap=cap, tool_tangent=tangent, gridpoints=100)
    assert "tool_speed" in piece.report.active_constraints()
    t = np.linspace(0.0, piece.duration, DENSE)
    q, _, _ = piece.sample(t)
    p = tool_position(smec6, q)
    speed = np.linalg.norm(np.diff(p, axis=0), axis=1) / np.diff(t)
    assert speed.max() <= cap.linear * (1 + 1e-6)
    assert speed.max() >= 0.98 * cap.linear  # the cap is what limits it
    assert_keeps_limits(smec6, piece)
    uncapped = T.parametrize_path(path, smec6, PAYLOAD_20KG, gridpoints=100)
    assert piece.duration > uncapped.duration


def test_pouring_payload_is_bounded_at_both_ends_and_checked_along_the_way(smec6):
    full = PAYLOAD_20KG
    empty = fr.Payload(mass=4.0, com=(0.0, 0.0, 0.1))
    path = spline_path(SMEC6_SWEEP)
    piece = T.parametrize_path(path, smec6, full, empty, gridpoints=100)
    t = np.linspace(0.0, piece.duration, 801)
    q, qd, qdd = piece.sample(t)
    fraction = (t / piece.duration)[:, None]
    payloads = full.dynamic_parameters() + fraction * (empty.dynamic_parameters() - full.dynamic_parameters())
    usage = independent_usage(smec6, t, q, qd, qdd, payloads)
    assert usage["torque"] <= 1 + TOLERANCE
    np.testing.assert_allclose(piece.payload_end, empty.dynamic_parameters())


@settings(max_examples=4, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(st.integers(min_value=0, max_value=2**32 - 1))
def test_random_ur5_paths_keep_every_limit(ur5, ur5_acceleration, seed):
    rng = np.random.default_rng(seed)
    bound = np.array([2.5, 2.5, 2.0, 2.5, 2.5, 2.5])  # the elbow's range is +-pi: stay clear
    waypoints = [rng.uniform(-2.0, 2.0, 6)]
    for _ in range(4):
        waypoints.append(np.clip(waypoints[-1] + rng.uniform(-1.2, 1.2, 6), -bound, bound))
    path = spline_path(waypoints)
    piece = T.parametrize_path(path, ur5, gridpoints=80, acceleration_max=ur5_acceleration)
    robot = ML.with_acceleration_max(ur5, ur5_acceleration)
    assert_keeps_limits(robot, piece)
    assert piece.duration <= 1.02 * plain_toppra_duration(robot, path, 80, acceleration_max=ur5_acceleration)


@pytest.fixture(scope="module")
def jerk_case(smec6):
    path = spline_path(SMEC6_SWEEP)
    topp_piece = T.parametrize_path(path, smec6, PAYLOAD_20KG)
    jerk_max = ML.default_motion_limits(smec6, PAYLOAD_20KG).jerk_max
    piece = J.jerk_limited_piece(
        path, smec6, jerk_max, PAYLOAD_20KG, warm_start=topp_piece, settings=J.JerkSettings(intervals=60)
    )
    return path, topp_piece, piece, jerk_max


def test_jerk_limited_retiming_keeps_its_jerk_limits_densely(jerk_case):
    _, _, piece, jerk_max = jerk_case
    t = np.linspace(0.0, piece.duration, DENSE)
    jerk = piece.jerk(t)
    assert np.max(np.abs(jerk) / jerk_max) <= 1 + TOLERANCE
    # The analytic jerk is the derivative of the sampled acceleration (away from the knots,
    # where the quintic pieces meet and the jerk may jump).
    _, _, qdd = piece.sample(t)
    fd = np.gradient(qdd, t, axis=0)
    knots = piece.grid_times
    away = np.min(np.abs(t[:, None] - knots[None, :]), axis=1) > 3 * (t[1] - t[0])
    np.testing.assert_allclose(fd[away], jerk[away], atol=1e-3 * np.max(jerk_max))


def test_jerk_limited_retiming_keeps_every_other_limit_and_reports_its_cost(jerk_case, smec6):
    _, topp_piece, piece, _ = jerk_case
    assert_keeps_limits(smec6, piece)
    q0, qd0, qdd0 = (x[0] for x in piece.sample(np.array([0.0])))
    q1, qd1, qdd1 = (x[0] for x in piece.sample(np.array([piece.duration])))
    np.testing.assert_allclose(np.concatenate([qd0, qdd0, qd1, qdd1]), 0.0, atol=1e-9)
    np.testing.assert_allclose(q0, topp_piece.sample(np.array([0.0]))[0][0], atol=1e-12)
    ratio = piece.duration / topp_piece.duration
    assert 1.0 < ratio < 1.5, ratio
    assert piece.report.stats.reference_duration == pytest.approx(topp_piece.duration)
    assert "jerk" in piece.report.active_constraints()


def test_verify_agrees_with_the_independent_check(smec6):
    path = spline_path(SMEC6_WAVY)
    constraints = C.plain_toppra_constraints(smec6, PAYLOAD_20KG)
    grid = T.uniform_gridpoints(path, 50)
    raw = T.toppra_piece(path, constraints, grid, payload_start=payload_parameters(PAYLOAD_20KG))
    usage = V.verify_piece(smec6, raw, 5001)
    t, q, qd, qdd = resample(raw, 5001)
    independent = independent_usage(smec6, t, q, qd, qdd, np.tile(raw.payload_start, (len(t), 1)))
    for family in ("velocity", "acceleration", "torque"):
        assert usage.peak(family).max() == pytest.approx(independent[family], rel=1e-9)


def test_tool_speed_cap_applies_to_the_given_tool_point(smec6):
    """A cap on a point 0.3 m beyond the tool frame (a long tong) holds for that point."""
    import pinocchio as pin

    offset = pin.SE3(np.eye(3), np.array([0.0, 0.0, 0.3]))
    cap = C.ToolSpeedCap(linear=1.2, tcp=(smec6.tool_frame, offset))
    path = spline_path(SMEC6_WAVY)
    piece = T.parametrize_path(path, smec6, PAYLOAD_20KG, tool_speed_cap=cap, gridpoints=100)
    t = np.linspace(0.0, piece.duration, DENSE)
    q, _, _ = piece.sample(t)
    model = smec6.model
    data = model.createData()
    points = []
    for x in q:
        pin.framesForwardKinematics(model, data, x)
        points.append((data.oMf[smec6.tool_frame_id] * offset).translation.copy())
    speed = np.linalg.norm(np.diff(np.array(points), axis=0), axis=1) / np.diff(t)
    assert 0.98 * cap.linear <= speed.max() <= cap.linear * (1 + 1e-6)
