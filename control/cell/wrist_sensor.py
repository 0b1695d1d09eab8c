"""Where the wrist force/torque sensor sits, and how its reading moves to the TCP.

The sensor frame is the flange (the MJCF site ``ft_sensor``, the Pinocchio frame ``flange``);
robots without a flange frame have it at the origin of the link that carries the tool. Its
reading is the wrench [force (N), torque (N m)] the tool side exerts on the arm side,
expressed in the sensor frame, torque about the sensor origin (control.signals.Measurement).
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from forgepath.robots import Robot

SENSOR_FRAME = "flange"


def sensor_in_tool(robot: Robot) -> pin.SE3:
    """Placement of the sensor frame in the tool frame (constant: both are fixed to the last
    link), following the cell's convention (control/cell/scene.py: the flange, else the link)."""
    model = robot.model
    tool = model.frames[robot.tool_frame_id]
    if model.existFrame(SENSOR_FRAME):
        sensor = model.frames[model.getFrameId(SENSOR_FRAME)]
        if sensor.parentJoint == tool.parentJoint:
            return tool.placement.inverse() * sensor.placement
    for frame in model.frames:  # the link (body frame) the tool is fixed to
        if frame.parentJoint == tool.parentJoint and frame.type == pin.FrameType.BODY:
            return tool.placement.inverse() * frame.placement
    return tool.placement.inverse()


def sensor_to_tool_matrix(robot: Robot) -> np.ndarray:
    """(6, 6) matrix that moves a sensor reading to the same wrench in the tool frame, torque
    about the TCP: the placement's action on forces, f_tool = R f, n_tool = R n + p x (R f)."""
    return sensor_in_tool(robot).toDualActionMatrix().copy()
