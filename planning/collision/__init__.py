"""Collision checking of the cell (coal through Pinocchio's GeometryModel), see docs/cell-geometry.md.

obstacles = [Obstacle("die", "box", (0.6, 0.6, 0.4), position=(1.1, 0, 0.3)), surface_solid(patch)]
model = CollisionModel.build(robot, obstacles, attached=(tool_solid, billet_solid))   # model
checker = CollisionChecker(model, clearance=0.01)                                     # checker
checker.is_valid(q), checker.clearance(q), checker.distance_pairs(q)
report = checker.check_trajectory(trajectory, windows)                                # trajectory_check
"""

from forgepath.planning.collision.checker import DEFAULT_CLEARANCE, CollisionChecker, PairDistance
from forgepath.planning.collision.model import CollisionModel
from forgepath.planning.collision.shapes import AttachedSolid, Obstacle, Solid, flange_to_tcp_solid, surface_solid
from forgepath.planning.collision.trajectory_check import (
    CheckWindow,
    ClearanceReport,
    SegmentClearance,
    check_trajectory,
)

__all__ = [
    "DEFAULT_CLEARANCE",
    "AttachedSolid",
    "CheckWindow",
    "ClearanceReport",
    "CollisionChecker",
    "CollisionModel",
    "Obstacle",
    "PairDistance",
    "SegmentClearance",
    "Solid",
    "check_trajectory",
    "flange_to_tcp_solid",
    "surface_solid",
]
