"""forgepath.planning: Cartesian paths, inverse kinematics to joint paths, time parametrization.

Paths and IK (one concept per module):

    path = (PathBuilder(start_pose)                       # path_builder: moves from a pose
            .line_to([1.2, 0.3, 1.0])                     # line, arc, orientation, move
            .polyline([[1.2, 0.5, 0.9], [1.0, 0.5, 0.8]], blend_radius=0.05)   # polyline
            .line_to([1.0, 0.5, 0.6], tilt_axis=[0, 1, 0], tilt_angle=1.0)
            .build())                                     # cartesian_path: CartesianPath
    joint_path = solve_path_ik(robot, path, q_start)      # ik -> joint_path: JointPath
    toppra_path = joint_path.as_toppra_path()
"""

from .arc import Arc
from .cartesian_path import CartesianPath
from .configuration import ArmConfiguration
from .deviation import Deviation
from .ik import IKError, solve_path_ik, solve_pose_ik
from .ik_settings import IKSettings
from .joint_path import JointPath
from .line import Line
from .move import ORIENTATION_RADIUS, Move, PathDerivatives
from .orientation import FixedOrientation, RotationSweep, slerp_orientation, tilt_orientation
from .path_builder import PathBuilder
from .polyline import blended_polyline, blended_polyline_moves
from .tool_kinematics import ToolKinematics, ToolPoint

__all__ = [
    "ORIENTATION_RADIUS",
    "Arc",
    "ArmConfiguration",
    "CartesianPath",
    "Deviation",
    "FixedOrientation",
    "IKError",
    "IKSettings",
    "JointPath",
    "Line",
    "Move",
    "PathBuilder",
    "PathDerivatives",
    "RotationSweep",
    "ToolKinematics",
    "ToolPoint",
    "blended_polyline",
    "blended_polyline_moves",
    "slerp_orientation",
    "solve_path_ik",
    "solve_pose_ik",
    "tilt_orientation",
]
