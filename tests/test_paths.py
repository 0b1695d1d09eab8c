"""Cartesian paths: derivatives against finite differences, continuity, blends, errors.

Rotation differences use the SO(3) log (pin.log3); slerp is checked against scipy's Slerp.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation, Slerp

from forgepath.planning.paths.arc import Arc
from forgepath.planning.paths.cartesian_path import CartesianPath
from forgepath.planning.paths.line import Line
from forgepath.planning.paths.moves import ORIENTATION_RADIUS, Move
from forgepath.planning.paths.orientation import FixedOrientation, RotationSweep, slerp_orientation, tilt_orientation
from forgepath.planning.paths.path_builder import PathBuilder
from forgepath.planning.paths.polyline import blended_polyline

TOOL_FORWARD = np.array([[0.0, 0.0, 1.0], [0.0, 1.0, 0.0], [-1.0, 0.0, 0.0]])  # tool z along world +x
START = pin.SE3(TOOL_FORWARD, np.array([1.2, 0.0, 1.2]))


def mixed_path() -> CartesianPath:
    """Line, blended polyline with a tilt, arc, pure rotation with smooth easing."""
    return (
        PathBuilder(START)
        .line_to([1.2, 0.2, 1.2], rotate_to=Rotation.from_euler("z", 0.3).as_matrix() @ TOOL_FORWARD)
        .polyline([[1.2, 0.35, 1.0], [1.0, 0.35, 0.9], [0.9, 0.0, 0.9]], 0.06, tilt_axis=[0, 1, 0], tilt_angle=0.5)
        .arc_through([0.8, -0.1, 0.9], [0.9, -0.2, 0.95])
        .rotate(tilt_axis=[1, 0, 0], tilt_angle=0.4, easing="smooth")
        .build()
    )


def finite_difference_check(path: CartesianPath, s: np.ndarray) -> None:
    """Analytic derivatives against central differences of positions and rotations.

    First derivatives with h = 1e-6 m, second with h = 1e-5 m (truncation against round-off).
    """
    d = path.derivatives(s)
    h = 1e-6
    plus, minus = path.derivatives(s + h), path.derivatives(s - h)
    np.testing.assert_allclose(d.tangent, (plus.position - minus.position) / (2 * h), atol=1e-8)
    for k in range(s.size):
        forward = pin.log3(plus.rotation[k] @ d.rotation[k].T)
        backward = pin.log3(d.rotation[k] @ minus.rotation[k].T)
        np.testing.assert_allclose(d.angular_rate[k], (forward + backward) / (2 * h), atol=1e-8)
    h = 1e-5
    plus, minus = path.derivatives(s + h), path.derivatives(s - h)
    np.testing.assert_allclose(d.curvature, (plus.position - 2 * d.position + minus.position) / h**2, atol=2e-3)
    for k in range(s.size):
        forward = pin.log3(plus.rotation[k] @ d.rotation[k].T)  # omega h + alpha h^2 / 2 + O(h^3)
        backward = pin.log3(d.rotation[k] @ minus.rotation[k].T)  # omega h - alpha h^2 / 2 + O(h^3)
        np.testing.assert_allclose(d.angular_acceleration[k], (forward - backward) / h**2, atol=2e-3)


def interior_samples(path: CartesianPath, per_move: int = 7, margin: float = 1e-4) -> np.ndarray:
    """s values strictly inside each move (finite differences must not straddle a join)."""
    return np.concatenate([
        start + np.linspace(margin, move.length - margin, per_move) for start, move in zip(path.breakpoints, path.moves)
    ])  # fmt: skip


def test_line_points_and_length():
    line = Line([0.0, 0.0, 1.0], [0.3, 0.4, 1.0])
    assert line.length == pytest.approx(0.5)
    points = line.evaluate(np.array([0.0, 0.25, 0.5]))
    np.testing.assert_allclose(points.position[-1], [0.3, 0.4, 1.0])
    np.testing.assert_allclose(points.tangent, np.tile([0.6, 0.8, 0.0], (3, 1)))


def test_arc_through_three_points_passes_them_in_order():
    start, via, end = np.array([1.0, 0.0, 1.0]), np.array([1.2, 0.2, 1.1]), np.array([1.0, 0.4, 1.0])
    arc = Arc.through(start, via, end)
    np.testing.assert_allclose(arc.end, end, atol=1e-12)
    sigma = np.linspace(0.0, arc.length, 2001)
    points = arc.evaluate(sigma).position
    assert np.min(np.linalg.norm(points - via, axis=1)) < 1e-3  # the via point lies on the arc
    np.testing.assert_allclose(np.linalg.norm(points - arc.centre, axis=1), arc.radius, atol=1e-12)


def test_arc_from_centre_axis_angle_turns_right_handed():
    arc = Arc(centre=[0.0, 0.0, 1.0], axis=[0.0, 0.0, 1.0], start=[1.0, 0.0, 1.0], angle=np.pi / 2)
    np.testing.assert_allclose(arc.end, [0.0, 1.0, 1.0], atol=1e-12)
    assert arc.length == pytest.approx(np.pi / 2)
    np.testing.assert_allclose(arc.evaluate(np.array([0.0])).tangent[0], [0.0, 1.0, 0.0], atol=1e-12)


def test_slerp_matches_scipy_slerp():
    a = Rotation.from_euler("xyz", [0.2, -0.4, 1.0])
    b = Rotation.from_euler("xyz", [-0.5, 0.3, 2.0])
    sweep = slerp_orientation(a.as_matrix(), b.as_matrix())
    progress = np.linspace(0.0, 1.0, 11)
    reference = Slerp([0.0, 1.0], Rotation.concatenate([a, b]))(progress).as_matrix()
    np.testing.assert_allclose(sweep.evaluate(progress).rotation, reference, atol=1e-12)
    assert sweep.angle == pytest.approx((b * a.inv()).magnitude())


def test_tilt_turns_about_the_world_axis_beyond_a_half_turn():
    tilt = tilt_orientation(TOOL_FORWARD, axis=[0, 1, 0], angle=np.radians(250))
    rotations = tilt.evaluate(np.linspace(0.0, 1.0, 6)).rotation
    for k, rotation in enumerate(rotations):
        turn = pin.log3(rotation @ TOOL_FORWARD.T)
        expected = Rotation.from_rotvec([0.0, np.radians(250) * k / 5, 0.0]).as_matrix()
        np.testing.assert_allclose(rotation, expected @ TOOL_FORWARD, atol=1e-12)
        assert abs(turn[0]) < 1e-12 and abs(turn[2]) < 1e-12  # only about world y
    assert tilt.angle == pytest.approx(np.radians(250))


def test_smooth_easing_starts_and_ends_at_rest():
    sweep = tilt_orientation(np.eye(3), [1, 0, 0], 1.0, easing="smooth")
    ends = sweep.evaluate(np.array([0.0, 1.0]))
    np.testing.assert_allclose(ends.rate, 0.0, atol=1e-15)
    np.testing.assert_allclose(ends.rate_derivative, 0.0, atol=1e-12)
    assert sweep.peak_rate == pytest.approx(1.875)


def test_mixed_path_derivatives_match_finite_differences():
    path = mixed_path()
    finite_difference_check(path, interior_samples(path))


def test_pose_positions_rotations_and_derivatives_agree():
    path = mixed_path()
    s = np.linspace(0.0, path.length, 37)
    positions, rotations = path.positions(s), path.rotations(s)
    for k, value in enumerate(s):
        pose = path.pose(value)
        np.testing.assert_allclose(pose.translation, positions[k], atol=1e-15)
        np.testing.assert_allclose(pose.rotation, rotations[k], atol=1e-15)
        scalar = path.derivatives(value)
        assert scalar.position.shape == (3,) and scalar.rotation.shape == (3, 3)
    assert positions.shape == (37, 3) and rotations.shape == (37, 3, 3)


def test_breakpoints_and_segment_index():
    path = mixed_path()
    assert path.breakpoints[0] == 0.0
    np.testing.assert_allclose(np.diff([*path.breakpoints, path.length]), [m.length for m in path.moves])
    for i, start in enumerate(path.breakpoints):
        assert path.segment_index(start) == i  # a join belongs to the later move
        assert path.segment_index(start + 1e-9) == i
    assert path.segment_index(path.length) == len(path.moves) - 1
    np.testing.assert_array_equal(path.segment_index(path.breakpoints + 1e-9), np.arange(len(path.moves)))


def one_sided(path: CartesianPath, i: int):
    """Derivatives at the join before move i, from the earlier and from the later move."""
    return path.derivatives(path.breakpoints[i], segment=i - 1), path.derivatives(path.breakpoints[i], segment=i)


def test_pose_is_continuous_at_every_join():
    path = mixed_path()
    for i in range(1, len(path.moves)):
        before, after = one_sided(path, i)
        np.testing.assert_allclose(before.position, after.position, atol=1e-12)
        assert np.linalg.norm(pin.log3(after.rotation @ before.rotation.T)) < 1e-12


def test_blends_are_c1_and_corners_are_reported():
    path = mixed_path()
    # Corners: line -> polyline, polyline -> arc, arc -> rotation; the polyline's own joins are smooth.
    np.testing.assert_allclose(path.corners, path.breakpoints[[1, 6, 7]])
    for i in range(2, 6):
        before, after = one_sided(path, i)
        np.testing.assert_allclose(before.tangent, after.tangent, atol=1e-12)  # tangent continuous
        np.testing.assert_allclose(before.angular_rate, after.angular_rate, atol=1e-12)
        assert np.linalg.norm(after.tangent) > 0.5


def test_zone_blend_radius_respected():
    """Zone blends leave each leg blend_radius before the corner and stay inside that sphere."""
    points = np.array([[1.0, -0.3, 1.0], [1.0, 0.0, 1.0], [1.2, 0.2, 0.9], [1.2, 0.5, 0.9]])
    radius = 0.05
    curves = blended_polyline(points, radius)
    arcs = [c for c in curves if isinstance(c, Arc)]
    assert [type(c).__name__ for c in curves] == ["Line", "Arc", "Line", "Arc", "Line"]
    for corner, arc, (incoming, outgoing) in zip(points[1:-1], arcs, [(0, 1), (1, 2)]):
        a = points[incoming + 1] - points[incoming]
        b = points[outgoing + 1] - points[outgoing]
        turn = np.arccos(np.dot(a, b) / np.linalg.norm(a) / np.linalg.norm(b))
        assert np.linalg.norm(arc.start - corner) == pytest.approx(radius)
        assert np.linalg.norm(arc.end - corner) == pytest.approx(radius)
        assert arc.radius == pytest.approx(radius / np.tan(turn / 2))
        samples = arc.evaluate(np.linspace(0.0, arc.length, 101)).position
        assert np.all(np.linalg.norm(samples - corner, axis=1) <= radius + 1e-12)
        # Closest approach to the corner, r (1 / cos(turn / 2) - 1), at the arc's middle.
        expected = arc.radius * (1 / np.cos(turn / 2) - 1)
        assert np.min(np.linalg.norm(samples - corner, axis=1)) == pytest.approx(expected, rel=1e-6)


def test_arc_blend_radius_is_the_arc_radius():
    points = [[1.0, -0.3, 1.0], [1.0, 0.0, 1.0], [1.3, 0.0, 1.0]]
    curves = blended_polyline(points, 0.04, blend_kind="arc")
    assert curves[1].radius == pytest.approx(0.04)
    assert np.linalg.norm(curves[1].start - np.array(points[1])) == pytest.approx(0.04)  # tan(45 deg) = 1


def test_zero_blend_radius_gives_corners():
    path = PathBuilder(START).polyline([[1.2, 0.2, 1.2], [1.0, 0.2, 1.0]], 0.0).build()
    assert len(path.moves) == 2 and path.corners.size == 1


def test_pure_rotation_has_length_rho_times_angle():
    path = PathBuilder(START).rotate(tilt_axis=[0, 1, 0], tilt_angle=0.8).build()
    assert path.length == pytest.approx(ORIENTATION_RADIUS * 0.8)
    d = path.derivatives(np.linspace(0.0, path.length, 5))
    np.testing.assert_allclose(d.position, np.tile(START.translation, (5, 1)))
    np.testing.assert_allclose(d.tangent, 0.0)
    np.testing.assert_allclose(np.linalg.norm(d.angular_rate, axis=1), 1 / ORIENTATION_RADIUS)


def test_rotation_dominated_move_is_measured_by_rotation():
    move = Move(Line([1, 0, 1], [1.01, 0, 1]), tilt_orientation(np.eye(3), [0, 0, 1], 1.0))
    assert move.length == pytest.approx(ORIENTATION_RADIUS)
    d = move.evaluate(np.array([0.1]))
    assert np.linalg.norm(d.tangent) == pytest.approx(0.01 / ORIENTATION_RADIUS)


def test_errors_name_the_problem():
    with pytest.raises(ValueError, match="do not join"):
        CartesianPath([Move(Line([0, 0, 1], [0.1, 0, 1]), FixedOrientation(np.eye(3))),
                       Move(Line([0.2, 0, 1], [0.3, 0, 1]), FixedOrientation(np.eye(3)))])  # fmt: skip
    with pytest.raises(ValueError, match="too short"):
        blended_polyline([[0, 0, 0], [0.1, 0, 0], [0.1, 0.02, 0], [0.2, 0.02, 0]], 0.05)
    with pytest.raises(ValueError, match="collinear"):
        Arc.through([0, 0, 0], [0.1, 0, 0], [0.2, 0, 0])
    with pytest.raises(ValueError, match="length is zero"):
        Move(Line([0, 0, 0], [0, 0, 0]), FixedOrientation(np.eye(3)))
    with pytest.raises(ValueError, match="half turn"):
        slerp_orientation(np.eye(3), Rotation.from_euler("z", np.pi).as_matrix())
    with pytest.raises(ValueError, match="not a rotation"):
        FixedOrientation(np.diag([1.0, 1.0, -1.0]))


# -- random geometry -------------------------------------------------------------------------

coordinates = st.floats(-1.0, 1.0, allow_nan=False)
points = st.tuples(coordinates, coordinates, coordinates).map(np.array)
rotation_vectors = st.tuples(*[st.floats(-2.0, 2.0)] * 3).map(np.array)


@settings(max_examples=40, deadline=None)
@given(start=points, end=points, rotation=rotation_vectors, turn=rotation_vectors)
def test_random_lines_with_rotation_match_finite_differences(start, end, rotation, turn):
    if np.linalg.norm(end - start) < 1e-2:
        end = start + np.array([0.05, 0.0, 0.0])
    origin = Rotation.from_rotvec(rotation).as_matrix()
    path = CartesianPath([Move(Line(start, end), RotationSweep(origin, turn))])
    finite_difference_check(path, interior_samples(path, 5))
    np.testing.assert_allclose(path.end_pose.translation, end, atol=1e-12)


@settings(max_examples=40, deadline=None)
@given(start=points, via=points, end=points, rotation=rotation_vectors)
def test_random_arcs_match_finite_differences(start, via, end, rotation):
    normal = np.cross(via - start, end - via)
    if np.linalg.norm(normal) < 1e-2 or min(np.linalg.norm(via - start), np.linalg.norm(end - via)) < 1e-2:
        return  # (nearly) collinear or coincident points have no well-conditioned circle
    arc = Arc.through(start, via, end)
    if arc.radius > 20.0:
        return
    path = CartesianPath([Move(arc, tilt_orientation(Rotation.from_rotvec(rotation).as_matrix(), normal, 0.7))])
    finite_difference_check(path, interior_samples(path, 5))
    np.testing.assert_allclose(path.end_pose.translation, end, atol=1e-9)
    np.testing.assert_allclose(np.linalg.norm(path.derivatives(interior_samples(path, 5)).tangent, axis=1), 1.0)
