"""The Robot: a Pinocchio model, its tool frame, limits, drives and simulation model."""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from functools import cached_property
from pathlib import Path

import numpy as np
import pinocchio as pin

from .dynamics import Dynamics
from .limits import Drive, JointLimits
from .payload import Payload


@dataclass(frozen=True)
class Robot:
    """A serial arm as forgepath uses it.

    Attributes:
        name: robot name (``smec6``, or the file's robot name).
        model: ``pinocchio.Model`` of the arm without payload; the armature (reflected rotor
            inertia N^2 J_rotor) is in ``model.armature``.
        tool_frame: name of the Pinocchio frame of the tool centre point; payloads are
            expressed in it.
        limits: joint-side limits (rad, rad/s, rad/s^2, N m).
        mjcf: MJCF text of the same arm for MuJoCo; its site ``tool`` is the tool frame.
        drives: motor and reducer per joint, when known (built-in robots), else None.
        friction_coulomb, friction_viscous: joint-side friction (N m, N m s/rad).
        payload: the payload carried by default.
        source: the file the robot came from.
        urdf: URDF text of the arm, when it has one.
        link_shapes: the arm's collision solids (``robots.collision.LinkShape``), for robots
            from a parameter file; None: the URDF's ``<collision>`` elements (or the MJCF's
            colliding geoms) are used, see :meth:`collision_model`.
    """

    name: str
    model: pin.Model
    tool_frame: str
    limits: JointLimits
    mjcf: str
    drives: tuple[Drive, ...] | None = None
    friction_coulomb: np.ndarray = field(default_factory=lambda: np.zeros(0))
    friction_viscous: np.ndarray = field(default_factory=lambda: np.zeros(0))
    payload: Payload = field(default_factory=Payload.none)
    source: Path | None = None
    urdf: str | None = None
    link_shapes: tuple | None = None

    @property
    def nq(self) -> int:
        return self.model.nq

    @property
    def joint_names(self) -> list[str]:
        return [self.model.names[j] for j in range(1, self.model.njoints)]

    @property
    def tool_frame_id(self) -> int:
        return self.model.getFrameId(self.tool_frame)

    @property
    def neutral(self) -> np.ndarray:
        """A configuration inside the joint range: the zero pose, clipped to the range."""
        return np.clip(np.zeros(self.nq), self.limits.position_min, self.limits.position_max)

    def with_tool(self, offset: pin.SE3, flange: str = "flange") -> "Robot":
        """The same robot with its tool frame at `offset` from the `flange` frame.

        For arms without a frame named `flange`, the offset is from the current tool frame.
        Pinocchio's tool frame and the MJCF site ``tool`` move together; payloads of the new
        robot are expressed in the new tool frame.
        """
        from .mjcf import move_site, tool_site_location

        model = self.model.copy()
        base = model.frames[model.getFrameId(flange if model.existFrame(flange) else self.tool_frame)]
        frame = model.frames[self.tool_frame_id]
        frame.parentJoint = base.parentJoint
        frame.placement = base.placement * offset
        model.frames[self.tool_frame_id] = frame
        body, in_body = tool_site_location(model, self.tool_frame)
        return replace(self, model=model, mjcf=move_site(self.mjcf, "tool", in_body))

    def with_payload(self, payload: Payload) -> "Robot":
        """The same robot carrying `payload` by default."""
        return replace(self, payload=payload)

    def model_with_payload(self, payload: Payload | None = None) -> pin.Model:
        """A numeric Pinocchio model with `payload` (default: the robot's) added at the tool."""
        payload = self.payload if payload is None else payload
        model = self.model.copy()
        if payload.mass > 0:
            frame = model.frames[self.tool_frame_id]
            model.inertias[frame.parentJoint] += frame.placement.act(payload.to_pinocchio())
        return model

    def dynamics(self) -> Dynamics:
        """The casadi.Functions of this arm: shipped with forgepath for the built-in robots (any
        tool offset), else generated on first use and cached on disk."""
        return self._dynamics

    @cached_property
    def _dynamics(self) -> Dynamics:
        from .codegen import load_generated  # the generator is only needed when dynamics are

        return load_generated(self.model, self.tool_frame, self.friction_coulomb, self.friction_viscous)

    def mujoco_model(self, payload: Payload | None = None):
        """A compiled ``mujoco.MjModel`` of the arm, with `payload` (default: the robot's)."""
        import mujoco

        from .mjcf import attach_payload

        payload = self.payload if payload is None else payload
        xml = self.mjcf if payload.mass == 0 else attach_payload(self.mjcf, payload)
        return mujoco.MjModel.from_xml_string(xml)

    def collision_model(self) -> pin.GeometryModel:
        """The arm's collision geometry on :attr:`model` (a new ``pinocchio.GeometryModel``,
        coal shapes, one object per solid; no collision pairs): the parameter file's solids for
        built-in robots, else the URDF's ``<collision>`` elements or the MJCF's geoms. Empty if
        the file has none.

        Raises:
            ValueError: when the file's collision geometry cannot be read (e.g. a missing mesh).
        """
        from . import collision

        if self.link_shapes is not None:
            return collision.geometry_from_shapes(self.model, self.link_shapes)
        try:
            if self.urdf is not None:
                return collision.geometry_from_urdf(self.model, self.urdf, self.source)
            if self.source is not None and self.source.suffix.lower() in (".xml", ".mjcf"):
                return collision.geometry_from_mjcf(self.model, self.source)
        except (RuntimeError, ValueError) as exc:
            raise ValueError(f"{self.source or self.name}: cannot read its collision geometry ({exc})") from None
        return pin.GeometryModel()

    def motor_speed(self, joint_speed: np.ndarray) -> np.ndarray:
        """Motor speeds (rad/s) for joint speeds (rad/s), per joint (last axis)."""
        self._require_drives()
        return np.asarray(joint_speed) * np.array([d.gear_ratio for d in self.drives])

    def motor_current(self, joint_torque: np.ndarray) -> np.ndarray:
        """Motor currents (A rms) for joint torques (N m), through gear, efficiency and k_t."""
        self._require_drives()
        gain = np.array([d.torque_gain * d.motor.torque_constant for d in self.drives])
        return np.asarray(joint_torque) / gain

    def _require_drives(self) -> None:
        if self.drives is None:
            raise ValueError(f"robot '{self.name}' has no motor data (only built-in robots have)")

    # cached_property needs a __dict__; frozen dataclasses forbid only __setattr__.
    def __hash__(self) -> int:
        return id(self)
