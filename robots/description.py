"""The robot parameter file: schema, loading and derived values.

A parameter file (such as ``robots/data/smec6.yaml``) describes a serial arm completely:
kinematics, inertial data, joint ranges, drives (Table 1 motor data, gear ratio, efficiency),
friction, flange and tool frames. URDF and MJCF are generated from it (``urdf.py``, ``mjcf.py``).
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Literal

import numpy as np
import pinocchio as pin
import yaml
from pydantic import BaseModel, ConfigDict, Field, ValidationError, model_validator

from .collision import LinkShape, segment_placement
from .errors import RobotError
from .limits import RPM, Drive, JointLimits, Motor
from .payload import check_rotational_inertia

Vec3 = Annotated[list[float], Field(min_length=3, max_length=3)]


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


class Origin(_Strict):
    """A placement: translation (m) and roll-pitch-yaw (rad, R = Rz(y) Ry(p) Rx(r))."""

    xyz: Vec3 = [0.0, 0.0, 0.0]
    rpy: Vec3 = [0.0, 0.0, 0.0]

    def se3(self) -> pin.SE3:
        return pin.SE3(pin.rpy.rpyToMatrix(np.array(self.rpy)), np.array(self.xyz))


class JointSpec(_Strict):
    name: str
    axis: Vec3
    origin: Origin
    range_deg: Annotated[list[float], Field(min_length=2, max_length=2)]

    @model_validator(mode="after")
    def _range_ordered(self) -> "JointSpec":
        if not self.range_deg[0] < self.range_deg[1]:
            raise ValueError(f"range_deg must be [min, max] with min < max, got {self.range_deg}")
        if np.linalg.norm(self.axis) == 0.0:
            raise ValueError("axis must be non-zero")
        return self


class SegmentSolid(_Strict):
    """A capsule or cylinder between two points of the link frame (m), of `radius` (m)."""

    start: Vec3 = Field(alias="from")
    to: Vec3
    radius: float = Field(gt=0.0)


class SphereSolid(_Strict):
    center: Vec3
    radius: float = Field(gt=0.0)


class BoxSolid(_Strict):
    """A box of full edge lengths `size` (m) centred at `origin` in the link frame."""

    size: Vec3
    origin: Origin = Origin()


class CollisionSpec(_Strict):
    """One collision solid of a link: exactly one of capsule, cylinder, sphere, box.

    Used for collision checking only (planning/collision), not for the inertia (``shape``)."""

    capsule: SegmentSolid | None = None
    cylinder: SegmentSolid | None = None
    sphere: SphereSolid | None = None
    box: BoxSolid | None = None

    @model_validator(mode="after")
    def _one(self) -> "CollisionSpec":
        given = [k for k in ("capsule", "cylinder", "sphere", "box") if getattr(self, k) is not None]
        if len(given) != 1:
            raise ValueError(f"a collision solid is one of capsule, cylinder, sphere, box; got {given or 'none'}")
        if self.capsule or self.cylinder:
            seg = self.capsule or self.cylinder
            if np.linalg.norm(np.subtract(seg.to, seg.start)) <= 0.0:
                raise ValueError("a capsule or cylinder needs 'from' and 'to' apart")
        return self

    def link_shape(self, link: str) -> LinkShape:
        def rows(r: np.ndarray) -> tuple:
            return tuple(tuple(float(v) for v in row) for row in r)

        if self.capsule is not None or self.cylinder is not None:
            seg = self.capsule or self.cylinder
            centre, rotation, length = segment_placement(seg.start, seg.to)
            kind = "capsule" if self.capsule is not None else "cylinder"
            return LinkShape(link, kind, (seg.radius, length), tuple(float(v) for v in centre), rows(rotation))
        if self.sphere is not None:
            return LinkShape(link, "sphere", (self.sphere.radius,), tuple(float(v) for v in self.sphere.center))
        placement = self.box.origin.se3()
        return LinkShape(link, "box", tuple(float(v) for v in self.box.size),
                         tuple(float(v) for v in placement.translation), rows(placement.rotation))  # fmt: skip


class LinkSpec(_Strict):
    name: str
    joint: JointSpec
    mass: float = Field(gt=0.0)
    com: Vec3
    inertia_diag: Vec3
    shape: dict
    visual: dict
    collision: list[CollisionSpec] = []

    def inertia(self) -> pin.Inertia:
        """Inertia of the link about its centre of mass, expressed in the joint frame."""
        return pin.Inertia(self.mass, np.array(self.com), np.diag(self.inertia_diag))


class MotorTable(_Strict):
    """Table 1 of the paper, in its units."""

    rated_power_kW: list[float]
    rated_torque_Nm: list[float]
    max_torque_Nm: list[float]
    rated_speed_rpm: list[float]
    max_speed_rpm: list[float]
    torque_constant_Nm_per_A: list[float]
    rotor_inertia_1e_4kgm2: list[float] = Field(alias="rotor_inertia_1e-4kgm2")
    rotor_inertia_brake_1e_4kgm2: list[float] = Field(alias="rotor_inertia_brake_1e-4kgm2")
    allowable_load_inertia_1e_4kgm2: list[float] = Field(alias="allowable_load_inertia_1e-4kgm2")
    allowable_load_inertia_brake_1e_4kgm2: list[float] = Field(alias="allowable_load_inertia_brake_1e-4kgm2")

    def motor(self, i: int, brake: bool) -> Motor:
        allowable = self.allowable_load_inertia_brake_1e_4kgm2 if brake else self.allowable_load_inertia_1e_4kgm2
        return Motor(
            rated_power=self.rated_power_kW[i] * 1e3,
            rated_torque=self.rated_torque_Nm[i],
            max_torque=self.max_torque_Nm[i],
            rated_speed=self.rated_speed_rpm[i] * RPM,
            max_speed=self.max_speed_rpm[i] * RPM,
            torque_constant=self.torque_constant_Nm_per_A[i],
            rotor_inertia=self.rotor_inertia_1e_4kgm2[i] * 1e-4,
            rotor_inertia_with_brake=self.rotor_inertia_brake_1e_4kgm2[i] * 1e-4,
            allowable_load_inertia=allowable[i] * 1e-4,
        )


class DriveTable(_Strict):
    gear_ratio: list[float]
    efficiency: list[float]
    brake: list[bool]


class FrictionTable(_Strict):
    coulomb_Nm: list[float]
    viscous_Nms_per_rad: list[float]


class FrameSpec(_Strict):
    parent: str
    origin: Origin


class ToolSpec(_Strict):
    origin: Origin


class RobotSpec(_Strict):
    """A whole parameter file."""

    name: str
    summary: str
    motors_table1: MotorTable
    drives: DriveTable
    friction: FrictionTable
    links: list[LinkSpec] = Field(min_length=1)
    flange: FrameSpec
    tool: ToolSpec
    gravity: Vec3 = [0.0, 0.0, -9.81]
    kind: Literal["serial"] = "serial"
    base_collision: list[CollisionSpec] = []

    @model_validator(mode="after")
    def _consistent(self) -> "RobotSpec":
        n = len(self.links)
        tables = {
            **{f"motors_table1.{k}": v for k, v in self.motors_table1.model_dump().items()},
            **{f"drives.{k}": v for k, v in self.drives.model_dump().items()},
            **{f"friction.{k}": v for k, v in self.friction.model_dump().items()},
        }
        for key, values in tables.items():
            if len(values) != n:
                raise ValueError(f"{key} has {len(values)} entries, expected one per link ({n})")
        if any(r <= 0 for r in self.drives.gear_ratio):
            raise ValueError("drives.gear_ratio must be > 0")
        if any(not 0 < e <= 1 for e in self.drives.efficiency):
            raise ValueError("drives.efficiency must be in (0, 1]")
        if self.flange.parent != self.links[-1].name:
            raise ValueError(f"flange.parent must be the last link '{self.links[-1].name}'")
        return self

    @property
    def joint_names(self) -> list[str]:
        return [link.joint.name for link in self.links]

    def drive_list(self) -> list[Drive]:
        return [
            Drive(
                motor=self.motors_table1.motor(i, self.drives.brake[i]),
                gear_ratio=self.drives.gear_ratio[i],
                efficiency=self.drives.efficiency[i],
                brake=self.drives.brake[i],
            )
            for i in range(len(self.links))
        ]

    def limits(self) -> JointLimits:
        ranges = np.deg2rad([link.joint.range_deg for link in self.links])
        return JointLimits.from_drives(ranges[:, 0], ranges[:, 1], self.drive_list())

    def link_shapes(self) -> tuple[LinkShape, ...]:
        """The collision solids of the arm (``base_collision`` on ``base_link``, then each link's)."""
        shapes = [c.link_shape("base_link") for c in self.base_collision]
        for link in self.links:
            shapes += [c.link_shape(link.name) for c in link.collision]
        return tuple(shapes)

    def tool_in_last_link(self) -> pin.SE3:
        """Tool centre point in the last link's frame."""
        return self.flange.origin.se3() * self.tool.origin.se3()


def load_spec(path: Path) -> RobotSpec:
    """Read and validate a parameter file; errors name the file and the key path."""
    path = Path(path)
    try:
        raw = yaml.safe_load(path.read_text())
    except OSError as exc:
        raise RobotError(f"{path}: cannot read robot parameter file ({exc.strerror})") from None
    except yaml.YAMLError as exc:
        raise RobotError(f"{path}: not valid YAML: {exc}") from None
    try:
        spec = RobotSpec.model_validate(raw)
    except ValidationError as exc:
        first = exc.errors()[0]
        where = ".".join(str(p) for p in first["loc"]) or "<top level>"
        raise RobotError(f"{path}: {where}: {first['msg']}") from None
    for link in spec.links:
        try:
            check_rotational_inertia(np.diag(link.inertia_diag), what=f"links.{link.name}.inertia_diag")
        except RobotError as exc:
            raise RobotError(f"{path}: {exc}") from None
    return spec
