"""Where the tool is: forward kinematics with the scenario's TCP, and the tool pose at every
segment boundary (numeric Pinocchio only; no symbolic dynamics are built)."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
import pinocchio as pin

from .geometry import Frame

if TYPE_CHECKING:
    from ..robots import Robot
    from .schema import Scenario, Tool

FLANGE_FRAME = "flange"


def tcp_placement(robot: "Robot", tool: "Tool") -> tuple[str, pin.SE3]:
    """(frame name, TCP in that frame): the TCP is ``oMf[frame] * placement``.

    Without a tool offset the TCP is the robot's tool frame. With one, the offset is from the
    flange: the frame named ``flange`` (smec6), or the robot's tool frame for arms without one.
    """
    if tool.offset is None:
        return robot.tool_frame, pin.SE3.Identity()
    flange = FLANGE_FRAME if robot.model.existFrame(FLANGE_FRAME) else robot.tool_frame
    return flange, tool.offset.se3()


def tcp_frame(robot: "Robot", tool: "Tool", q) -> Frame:
    """The TCP pose in the world frame at joint positions `q` (rad)."""
    frame, placement = tcp_placement(robot, tool)
    data = robot.model.createData()
    pin.framesForwardKinematics(robot.model, data, np.asarray(q, dtype=float))
    return Frame.from_se3(data.oMf[robot.model.getFrameId(frame)] * placement)


def segment_end_frame(segment, start: Frame, robot: "Robot", tool: "Tool") -> Frame:
    """The TCP pose at the end of `segment` that starts at `start`."""
    from .schema import Arc, Dwell, Line, Move, Via

    if isinstance(segment, Move):
        if hasattr(segment.to, "joints"):
            return tcp_frame(robot, tool, segment.to.joints)
        return segment.to.pose.frame()
    if isinstance(segment, Dwell):
        return start
    rotation = segment.end_rotation(start.rotation_matrix())
    if isinstance(segment, Line):
        end = segment.to
    elif isinstance(segment, Arc):
        end = segment.to if segment.via is not None else segment.geometry(start.position).end
    elif isinstance(segment, Via):
        end = segment.points[-1]
    else:  # pragma: no cover - the schema has no other segment types
        raise TypeError(f"unknown segment {segment!r}")
    return Frame(start.position, start.rotation).with_position(end).with_rotation(rotation)


def boundary_frames(scenario: "Scenario", robot: "Robot") -> tuple[Frame, ...]:
    """TCP pose at the start of each segment and at the end of the last (n + 1 frames)."""
    frames = [tcp_frame(robot, scenario.tool, scenario.start.joints)]
    for segment in scenario.segments:
        frames.append(segment_end_frame(segment, frames[-1], robot, scenario.tool))
    return tuple(frames)
