"""ToolKinematics: pose and Jacobian of the tool centre point (TCP) with numeric Pinocchio."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import pinocchio as pin

from forgepath.planning.timing.chain_dynamics import SerialChain

TCP_FRAME_NAME = "forgepath_tcp"


@dataclass(frozen=True)
class ToolPoint:
    """Where the TCP is: `offset` (pin.SE3) relative to the Pinocchio frame named `frame`."""

    frame: str
    offset: pin.SE3 = field(default_factory=pin.SE3.Identity)


def pose_error(current: pin.SE3, target: pin.SE3) -> np.ndarray:
    """Twist-like error (6,) from `current` to `target`, world frame: [dp (m), dtheta (rad)].

    The angular part is log3(R_target R_current^T), the world-frame rotation vector that turns
    current into target; it matches the angular rows of a LOCAL_WORLD_ALIGNED Jacobian.
    """
    return np.concatenate([target.translation - current.translation, pin.log3(target.rotation @ current.rotation.T)])


class ToolKinematics:
    """TCP forward kinematics of one robot; holds the Pinocchio model copy and data it works in.

    The TCP is added to a copy of the model as an operational frame, so Pinocchio computes its
    pose and its LOCAL_WORLD_ALIGNED Jacobian (6 x nv, linear rows first) directly.
    """

    def __init__(self, model: pin.Model, tool: ToolPoint):
        if model.nq != model.nv:
            raise ValueError("IK needs one coordinate per joint (revolute or prismatic); the model has "
                             f"nq = {model.nq} != nv = {model.nv} (continuous or free joints)")  # fmt: skip
        if not model.existFrame(tool.frame):
            raise ValueError(f"the robot has no frame named '{tool.frame}' for the TCP")
        self.model = model.copy()
        parent = self.model.frames[self.model.getFrameId(tool.frame)]
        self.frame_id = self.model.addFrame(
            pin.Frame(
                TCP_FRAME_NAME,
                parent.parentJoint,
                self.model.getFrameId(tool.frame),
                parent.placement * tool.offset,
                pin.FrameType.OP_FRAME,
            )  # fmt: skip
        )
        self.data = self.model.createData()
        self.tool = tool
        self._chain = SerialChain.from_model(self.model)

    @classmethod
    def for_robot(cls, robot, tcp: tuple[str, pin.SE3] | None = None) -> "ToolKinematics":
        """The TCP of a `forgepath.robots.Robot`: its tool frame, or `tcp = (frame name, offset)`."""
        tool = ToolPoint(robot.tool_frame) if tcp is None else ToolPoint(tcp[0], tcp[1])
        return cls(robot.model, tool)

    @property
    def nq(self) -> int:
        return self.model.nq

    def pose(self, q: np.ndarray) -> pin.SE3:
        """TCP pose in the world frame at joint positions q (rad)."""
        pin.framesForwardKinematics(self.model, self.data, q)
        return pin.SE3(self.data.oMf[self.frame_id])

    def poses(self, qs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """TCP positions (N, 3) and rotations (N, 3, 3) for joint positions (N, nq)."""
        positions = np.empty((len(qs), 3))
        rotations = np.empty((len(qs), 3, 3))
        for k, q in enumerate(qs):
            pin.framesForwardKinematics(self.model, self.data, q)
            placement = self.data.oMf[self.frame_id]
            positions[k] = placement.translation
            rotations[k] = placement.rotation
        return positions, rotations

    def speeds(self, qs: np.ndarray, qds: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """TCP linear speed (N,) and tool angular speed (N,), m/s and rad/s, at joint positions
        and velocities (N, nq): the norms of the two halves of J(q) qd (any frame: norms do not
        depend on it), all samples at once."""
        qs, qds = np.atleast_2d(qs), np.atleast_2d(qds)
        frame = self.model.frames[self.frame_id]
        if self._chain is not None:
            return self._chain.point_speeds(frame.parentJoint - 1, frame.placement.translation, qs, qds)
        linear, angular = np.empty(len(qs)), np.empty(len(qs))
        for k, (q, qd) in enumerate(zip(qs, qds)):
            pin.forwardKinematics(self.model, self.data, q, qd)
            twist = pin.getFrameVelocity(self.model, self.data, self.frame_id, pin.LOCAL)
            linear[k], angular[k] = np.linalg.norm(twist.linear), np.linalg.norm(twist.angular)
        return linear, angular

    def pose_and_jacobian(self, q: np.ndarray) -> tuple[pin.SE3, np.ndarray]:
        """TCP pose and its LOCAL_WORLD_ALIGNED Jacobian (6 x nv) at q."""
        pin.computeJointJacobians(self.model, self.data, q)  # also runs forward kinematics
        pin.updateFramePlacements(self.model, self.data)
        jacobian = pin.getFrameJacobian(self.model, self.data, self.frame_id, pin.LOCAL_WORLD_ALIGNED)
        return pin.SE3(self.data.oMf[self.frame_id]), jacobian
