"""forgepath.planning: Cartesian paths, inverse kinematics to joint paths, time parametrization.

    paths/       Cartesian working paths: line, arc, polyline, curve, orientation, path_builder
    ik/          TCP kinematics, pose IK (damped, global), path IK to joint paths
    timing/      TOPP-RA, jerk-limited re-timing, Ruckig moves, impact speed, trajectory, verify
    task/        the planned task as plain values: surfaces, contacts, force profiles, CellTask
    collision/   collision models and checks (coal via Pinocchio), collision-free moves (OMPL)

planning uses robots, never control or the face. The names below are re-exported here.

Paths and IK (one concept per module):

    path = (PathBuilder(start_pose)                       # path_builder: moves from a pose
            .line_to([1.2, 0.3, 1.0])                     # line, arc, orientation, moves
            .polyline([[1.2, 0.5, 0.9], [1.0, 0.5, 0.8]], blend_radius=0.05)   # polyline
            .line_to([1.0, 0.5, 0.6], tilt_axis=[0, 1, 0], tilt_angle=1.0)
            .build())                                     # cartesian_path: CartesianPath
    joint_path = solve_path_ik(robot, path, q_start)      # ik/path_ik -> ik/joint_path
    toppra_path = joint_path.as_toppra_path()

Time parametrization, moves and checks:

    cap = ToolSpeedCap(linear=0.5, angular=1.0)           # constraints: the segment's caps
    piece = parametrize_path(toppra_path, robot, payload, tool_speed_cap=cap)   # topp: TOPP-RA
    piece = jerk_limited_piece(toppra_path, robot, payload_start=payload,       # jerk: Ipopt
                               tool_speed_cap=cap, warm_start=piece)
    approach = move(robot, q_home, q_start, payload)      # ruckig_moves: move, stop, rejoin
    trajectory = Trajectory((approach, piece, Dwell(q_end, 1.0, payload)))     # trajectory
    usage = verify_trajectory(robot, trajectory, 20_000,  # verify: every limit, densely
                              jerk_max=default_motion_limits(robot, payload).jerk_max)
    report = trajectory_report(robot, trajectory)         # report: JSON-ready peaks per piece

The planned task as plain values (what control reads; the face builds them from a scenario):

    die = SurfacePatch("die", position, normal, x_axis, stiffness=2e6, size=(0.4, 0.4))  # surface_patch
    press = SegmentContact("die", ForceRamp(initial=0.0, final=150.0, duration=0.5))    # segment_contact
    task = CellTask(robot, trajectory, timings, (None, press), {"die": die})             # cell_task
"""

from forgepath.planning.collision.free_move import (
    CollisionFreeMoveError,
    CollisionFreePath,
    collision_free_move,
    plan_collision_free_move,
)
from forgepath.planning.ik.configuration import ArmConfiguration
from forgepath.planning.ik.global_ik import PoseSolution, UnreachablePoseError, pose_ik_solutions, solve_pose_ik_global
from forgepath.planning.ik.joint_path import JointPath
from forgepath.planning.ik.path_ik import IKError, solve_path_ik, solve_pose_ik
from forgepath.planning.ik.settings import IKSettings
from forgepath.planning.ik.tool_kinematics import ToolKinematics, ToolPoint
from forgepath.planning.paths.arc import Arc
from forgepath.planning.paths.cartesian_path import CartesianPath
from forgepath.planning.paths.deviation import Deviation
from forgepath.planning.paths.line import Line
from forgepath.planning.paths.moves import ORIENTATION_RADIUS, Move, PathDerivatives
from forgepath.planning.paths.orientation import FixedOrientation, RotationSweep, slerp_orientation, tilt_orientation
from forgepath.planning.paths.path_builder import PathBuilder
from forgepath.planning.paths.polyline import blended_polyline, blended_polyline_moves
from forgepath.planning.task.cell_task import CellTask
from forgepath.planning.task.force_profile import ForceHold, ForceProfile, ForceRamp
from forgepath.planning.task.segment_contact import SegmentContact
from forgepath.planning.task.surface_patch import SurfacePatch
from forgepath.planning.timing.constraints import ToolSpeedCap, ToolTangent
from forgepath.planning.timing.jerk import jerk_limited_piece
from forgepath.planning.timing.motion_limits import default_motion_limits
from forgepath.planning.timing.report import trajectory_report

# `move` here is the Ruckig move; the module of the Cartesian `Move` stays importable as
# `from forgepath.planning.paths.moves import Move` (only `import forgepath.planning.paths.moves as m` now
# finds the function).
from forgepath.planning.timing.ruckig_moves import JointState, MotionError, move, rejoin, stop
from forgepath.planning.timing.segment_timing import SegmentTiming
from forgepath.planning.timing.topp import TimeParametrizationError, parametrize_path
from forgepath.planning.timing.trajectory import Dwell, PathPiece, RuckigPiece, Trajectory
from forgepath.planning.timing.verify import verify_trajectory

__all__ = [
    "ORIENTATION_RADIUS",
    "Arc",
    "ArmConfiguration",
    "CartesianPath",
    "CellTask",
    "CollisionFreeMoveError",
    "CollisionFreePath",
    "Deviation",
    "Dwell",
    "FixedOrientation",
    "ForceHold",
    "ForceProfile",
    "ForceRamp",
    "IKError",
    "IKSettings",
    "JointPath",
    "JointState",
    "Line",
    "MotionError",
    "Move",
    "PathBuilder",
    "PathDerivatives",
    "PathPiece",
    "PoseSolution",
    "RotationSweep",
    "RuckigPiece",
    "SegmentContact",
    "SegmentTiming",
    "SurfacePatch",
    "TimeParametrizationError",
    "ToolKinematics",
    "ToolPoint",
    "ToolSpeedCap",
    "ToolTangent",
    "Trajectory",
    "UnreachablePoseError",
    "blended_polyline",
    "blended_polyline_moves",
    "collision_free_move",
    "default_motion_limits",
    "jerk_limited_piece",
    "move",
    "parametrize_path",
    "plan_collision_free_move",
    "pose_ik_solutions",
    "rejoin",
    "slerp_orientation",
    "solve_path_ik",
    "solve_pose_ik",
    "solve_pose_ik_global",
    "stop",
    "tilt_orientation",
    "trajectory_report",
    "verify_trajectory",
]
