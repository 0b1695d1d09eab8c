"""Collision-free moves with OMPL: a smec6 move whose straight joint path hits a box obstacle
(coal through Pinocchio on the URDF's collision shapes) is re-planned around it, checked at
dense samples of the timed trajectory and against every limit; determinism with a seed; the
straight case; invalid ends and an enclosed goal are clear errors."""

from __future__ import annotations

import coal
import numpy as np
import pinocchio as pin
import pytest

from forgepath.planning import Trajectory, default_motion_limits, verify_trajectory
from forgepath.planning.collision.free_move import (
    CollisionFreeMoveError,
    checking_resolution,
    collision_free_move,
    link_reach,
    plan_collision_free_move,
)
from forgepath.planning.timing.ruckig_moves import MotionError

MARGIN = 0.01  # m, kept by is_valid
Q_A = np.array([-1.2, 0.5, 0.3, 0.0, 0.8, 0.0])
Q_B = np.array([1.2, 0.5, 0.3, 0.0, 0.8, 0.0])  # J1 swings the arm through the pillar in front


class PillarCell:
    """smec6's collision shapes (from its URDF) and a 0.3 x 0.3 x 0.9 m pillar in front of it."""

    def __init__(self, robot):
        self.model = robot.model
        self.geometry = pin.buildGeomFromUrdfString(self.model, robot.urdf, pin.COLLISION)
        pillar = pin.GeometryObject(
            "pillar", 0, pin.SE3(np.eye(3), np.array([1.1, 0.0, 0.45])), coal.Box(0.3, 0.3, 0.9)
        )
        obstacle = self.geometry.addGeometryObject(pillar)
        for k, shape in enumerate(self.geometry.geometryObjects):
            if shape.parentJoint >= 2:  # the arm beyond the turret
                self.geometry.addCollisionPair(pin.CollisionPair(k, obstacle))
        self.data = self.model.createData()
        self.geometry_data = self.geometry.createData()

    def clearance(self, q: np.ndarray) -> float:
        pin.updateGeometryPlacements(self.model, self.data, self.geometry, self.geometry_data, q)
        pin.computeDistances(self.geometry, self.geometry_data)
        return min(result.min_distance for result in self.geometry_data.distanceResults)

    def is_valid(self, q: np.ndarray) -> bool:
        return self.clearance(q) >= MARGIN


@pytest.fixture(scope="module")
def cell(smec6):
    return PillarCell(smec6)


@pytest.fixture(scope="module")
def planned(smec6, cell):
    return collision_free_move(smec6, Q_A, Q_B, cell.is_valid, seed=0)


def test_straight_joint_path_hits_the_pillar(cell):
    assert cell.is_valid(Q_A) and cell.is_valid(Q_B)
    assert min(cell.clearance(Q_A + t * (Q_B - Q_A)) for t in np.linspace(0, 1, 21)) < 0


def test_move_around_the_pillar_is_valid_at_dense_samples_and_within_limits(smec6, cell, planned):
    path, pieces = planned
    assert not path.direct and len(path.waypoints) >= 3
    np.testing.assert_array_equal(path.waypoints[0], Q_A)
    np.testing.assert_array_equal(path.waypoints[-1], Q_B)
    trajectory = Trajectory(tuple(pieces))
    t = np.linspace(0.0, trajectory.duration, 5001)
    q, qd, _ = trajectory.sample(t)
    np.testing.assert_allclose(q[0], Q_A, atol=1e-9)
    np.testing.assert_allclose(q[-1], Q_B, atol=1e-9)
    np.testing.assert_allclose(qd[[0, -1]], 0.0, atol=1e-9)
    # The joint step between these samples is far below the checking resolution, so this is
    # the guarantee of the resolution: every point keeps at least half the margin.
    assert np.max(np.linalg.norm(np.diff(q, axis=0), axis=1)) < path.resolution
    assert min(cell.clearance(x) for x in q) >= MARGIN / 2
    usage = verify_trajectory(smec6, trajectory, 20_000, jerk_max=default_motion_limits(smec6).jerk_max)
    assert usage.kept, usage.worst


def test_checking_resolution_from_the_margin_and_the_reach(smec6, planned):
    reach = link_reach(smec6)
    assert np.all(np.diff(reach) <= 0)  # joints nearer the base move more of the arm
    # smec6: J2, J3, J4, J5, J6 offsets, flange + tool 0.28 m, geometry 0.25 m
    assert reach[0] == pytest.approx(np.hypot(0.15, 0.30) + 0.70 + np.hypot(0.25, 0.12) + 0.55 + 0.10 + 0.28 + 0.25)
    assert planned[0].resolution == pytest.approx(checking_resolution(reach, MARGIN))
    assert planned[0].resolution == pytest.approx(MARGIN / np.linalg.norm(reach))


def test_same_seed_same_path(smec6, cell, planned):
    again = plan_collision_free_move(smec6, Q_A, Q_B, cell.is_valid, seed=0)
    np.testing.assert_array_equal(again.raw_waypoints, planned[0].raw_waypoints)
    np.testing.assert_array_equal(again.waypoints, planned[0].waypoints)


def test_joint_space_forbidden_region_and_the_straight_case(ur5):
    def is_valid(q):  # a forbidden slab of J1 x J2 the straight path would cross
        return not (abs(q[0]) < 0.3 and q[1] > -2.0)

    start = np.array([-1.0, -1.5, 1.0, -1.0, -1.5, 0.0])
    goal = np.array([1.0, -1.5, 1.0, -1.0, -1.5, 0.0])
    path = plan_collision_free_move(ur5, start, goal, is_valid, seed=3)
    s = np.linspace(path.joint_path.s_grid[0], path.joint_path.s_grid[-1], 20_001)
    q = path.joint_path.q(s)
    assert all(is_valid(x) for x in q) and np.min(q[:, 1]) <= -2.0
    free = plan_collision_free_move(ur5, start, goal, lambda q: True)
    assert free.direct and len(free.waypoints) == 2


def test_invalid_ends_and_an_enclosed_goal_are_clear_errors(ur5):
    start = np.zeros(6)
    goal = np.full(6, 0.5)
    with pytest.raises(CollisionFreeMoveError, match="goal of the move is in collision"):
        plan_collision_free_move(ur5, start, goal, lambda q: not np.allclose(q, goal))

    def shell(q):  # the goal sits inside a closed shell of joint space
        return not 0.1 < np.max(np.abs(q - goal)) < 0.2

    with pytest.raises(MotionError, match="no collision-free joint path found in 0.5 s") as info:
        plan_collision_free_move(ur5, start, goal, shell, time_limit=0.5)
    assert info.value.reason == "no path in the time limit"
