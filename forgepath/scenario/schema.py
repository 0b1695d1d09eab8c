"""The scenario format as typed, frozen pydantic models.

After validation every value is SI (m, rad, s, N, N/m, kg, kg m^2) as plain floats and tuples;
poses are in the world frame (z up) and orientations are roll-pitch-yaw with
R = Rz(yaw) Ry(pitch) Rx(roll) (pinocchio.rpy). The YAML spelling of each quantity (with its
unit) is described in :mod:`.fields` and ``docs/scenario-format.md``.

These models check what one value or one segment can check alone. What needs the whole task
(the tool position where a segment starts, which payload is carried, forward kinematics) is
checked by :mod:`.checks` when a scenario is loaded with :func:`~forgepath.scenario.load_scenario`.
"""

from __future__ import annotations

import difflib
import math
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any, Literal, Union

import numpy as np
from pydantic import (
    BaseModel,
    ConfigDict,
    Discriminator,
    Field,
    PrivateAttr,
    StringConstraints,
    Tag,
    ValidationInfo,
    WithJsonSchema,
    field_validator,
    model_validator,
)
from pydantic_core import PydanticCustomError

from . import units
from .errors import ScenarioError, format_key_path
from .fields import (
    Angle,
    AngularSpeed,
    Direction,
    Duration,
    Force,
    Inertia,
    JointAngles,
    LinearSpeed,
    Mass,
    NonNegativeLength,
    PointList,
    Position,
    PositiveLength,
    PositiveLength3,
    Rpy,
    Scale,
    Size2,
    Stiffness,
    Vec3,
    quantity,
    vector,
)
from .geometry import ArcGeometry, Frame, arc_around_center, arc_through_points, axis_angle_matrix, rpy_matrix

if TYPE_CHECKING:
    from ..robots import Robot
    from .carried import CarriedPayload

# Payload and surface names: referenced from segments, and used as names of simulation bodies.
Name = Annotated[str, StringConstraints(pattern=r"^[A-Za-z_][A-Za-z0-9_]*$")]


def _custom_error(kind: str, reason: str) -> PydanticCustomError:
    return PydanticCustomError(kind, "{reason}", {"reason": reason})


class ScenarioModel(BaseModel):
    """Base of all scenario models: immutable, and unknown keys are errors (typos must not be
    silently ignored: a misspelt ``blend_radius`` would otherwise give sharp corners)."""

    model_config = ConfigDict(extra="forbid", frozen=True, populate_by_name=True)

    @model_validator(mode="before")
    @classmethod
    def _reject_unknown_keys(cls, data: Any) -> Any:
        # extra="forbid" alone says "Extra inputs are not permitted"; this names the key, the
        # keys allowed here and the likely intended one.
        if isinstance(data, dict):
            allowed = [field.alias or name for name, field in cls.model_fields.items()]
            accepted = set(allowed) | set(cls.model_fields)
            for key in data:
                if key not in accepted:
                    guess = difflib.get_close_matches(str(key), allowed, n=1)
                    hint = f"; did you mean '{guess[0]}'?" if guess else ""
                    raise PydanticCustomError(
                        "unknown_key",
                        "unknown key '{key}' (allowed here: {allowed}){hint}",
                        {"key": str(key), "allowed": ", ".join(allowed), "hint": hint},
                    )
        return data


class _Context(dict):
    """An error context that can be hashed, so that a tagged union can be Optional
    (``typing.Union`` hashes its members, and a Discriminator holds its context)."""

    def __hash__(self) -> int:  # type: ignore[override]
        return hash(tuple(sorted(self.items())))


def _tagged_union(key: str, choices: dict[str, type], what: str) -> Any:
    """A union chosen by the value of `key` (``type: line`` -> Line).

    Tags are ``'key:value'`` so that a tag in an error location can never be mistaken for a key
    of the document when errors are mapped back to YAML lines.
    """

    def tag_of(value: Any) -> str | None:
        found = value.get(key) if isinstance(value, dict) else getattr(value, key, None)
        return f"{key}:{found}" if found is not None else None

    members = tuple(Annotated[model, Tag(f"{key}:{name}")] for name, model in choices.items())
    return Annotated[
        Union[members],  # type: ignore[valid-type]
        Discriminator(
            tag_of,
            custom_error_type="unknown_choice",
            custom_error_message=f"{what}: '{key}' must be one of {', '.join(choices)}",
            custom_error_context=_Context(key=key, choices=", ".join(choices)),
        ),
    ]


# ---------------------------------------------------------------------------------------------
# Frames, robot, tool


class Pose(ScenarioModel):
    """A frame: position (m) and orientation (roll, pitch, yaw; rad) with R = Rz Ry Rx."""

    position: Position
    rpy: Rpy

    def rotation(self) -> np.ndarray:
        """3x3 rotation matrix (columns: the frame's axes in the parent frame)."""
        return rpy_matrix(self.rpy)

    def frame(self) -> Frame:
        return Frame.from_rpy(self.position, self.rpy)

    def se3(self):
        """The pose as a ``pinocchio.SE3``."""
        return self.frame().se3()


class RobotSource(ScenarioModel):
    """Which robot: a built-in name (``robot: smec6``) or a file (``robot: {file: arm.urdf}``).

    Attributes:
        name: built-in robot name (see ``forgepath.robots.builtin_names()``).
        file: URDF (.urdf), MJCF (.xml/.mjcf) or forgepath parameter file (.yaml); a relative
            path is resolved against the scenario file's folder.
        tool_frame: for files, the frame used as the robot's tool (default: the last frame).
    """

    name: str | None = None
    file: Path | None = None
    tool_frame: str | None = None

    @model_validator(mode="before")
    @classmethod
    def _name_alone(cls, data: Any) -> Any:
        return {"name": data} if isinstance(data, str) else data

    @field_validator("file")
    @classmethod
    def _resolve_file(cls, file: Path | None, info: ValidationInfo) -> Path | None:
        base = (info.context or {}).get("base_dir")
        if file is not None and not file.is_absolute() and base is not None:
            file = Path(base) / file
        return file

    @model_validator(mode="after")
    def _one_source(self) -> "RobotSource":
        from ..robots import builtin_names

        if (self.name is None) == (self.file is None):
            raise _custom_error("robot", "give either a built-in robot name or {file: path/to/arm.urdf}")
        if self.name is not None:
            if self.name not in builtin_names():
                raise _custom_error(
                    "robot",
                    f"unknown robot '{self.name}' (built-in: {', '.join(builtin_names())}); "
                    "for a URDF or MJCF arm write robot: {file: path/to/arm.urdf}",
                )
            if self.tool_frame is not None:
                raise _custom_error("robot", "tool_frame applies to robot files only")
        return self

    def load(self) -> "Robot":
        """The robot (``forgepath.robots.load``); raises RobotError if the file is unusable."""
        from .. import robots

        if self.name is not None:
            return robots.load(self.name)
        return robots.load(self.file, tool_frame=self.tool_frame)


def _robot_json_schema() -> dict[str, Any]:
    """``robot`` is a built-in name or a mapping; the model alone would describe only the latter."""
    from ..robots import builtin_names

    return {
        "description": "the robot: a built-in name, or {file: path/to/arm.urdf} (relative to the scenario file)",
        "default": "smec6",
        "anyOf": [
            {"type": "string", "enum": builtin_names()},
            {
                "type": "object",
                "additionalProperties": False,
                "properties": {
                    "name": {"type": "string", "enum": builtin_names()},
                    "file": {
                        "type": "string",
                        "description": "URDF (.urdf), MJCF (.xml/.mjcf) or parameter file (.yaml)",
                    },
                    "tool_frame": {"type": "string", "description": "frame used as the robot's tool (files only)"},
                },
            },
        ],
    }


# ---------------------------------------------------------------------------------------------
# Solids: obstacles of the cell, the tool's and the payloads' shapes


class _Solid(ScenarioModel):
    """A solid: `type` and its dimensions, placed by `pose` in its frame (the world for an
    obstacle, the TCP frame for the tool's and a payload's shape; default: at the frame)."""

    type: str
    pose: Pose | None = None

    def dims(self) -> tuple[float, ...]:
        raise NotImplementedError


class BoxSolid(_Solid):
    """A box of full edge lengths `size` (m) along its x, y, z, centred on its pose."""

    type: Literal["box"]
    size: PositiveLength3

    @field_validator("size")
    @classmethod
    def _positive(cls, size: tuple) -> tuple:
        if not min(size) > 0.0:
            raise _custom_error("size", f"a box's size must be > 0 m on each axis, got {[f'{v:g} m' for v in size]}")
        return size

    def dims(self) -> tuple[float, ...]:
        return tuple(self.size)


class CylinderSolid(_Solid):
    """A cylinder of `radius` and `length` (m) along the z axis of its pose, centred on it."""

    type: Literal["cylinder"]
    radius: PositiveLength
    length: PositiveLength

    def dims(self) -> tuple[float, ...]:
        return (self.radius, self.length)


class CapsuleSolid(CylinderSolid):
    """A capsule: the cylinder of `radius` and `length` (m, along z) with a half sphere on each end."""

    type: Literal["capsule"]  # type: ignore[assignment]


class SphereSolid(_Solid):
    """A sphere of `radius` (m) centred on its pose."""

    type: Literal["sphere"]
    radius: PositiveLength

    def dims(self) -> tuple[float, ...]:
        return (self.radius,)


class MeshSolid(_Solid):
    """A mesh (STL or OBJ) from `file` (relative to the scenario file), vertices times `scale`
    (plain numbers: 0.001 for a mesh drawn in mm), in the frame of its pose."""

    type: Literal["mesh"]
    file: Path
    scale: Scale = (1.0, 1.0, 1.0)

    @field_validator("file")
    @classmethod
    def _exists(cls, file: Path, info: ValidationInfo) -> Path:
        base = (info.context or {}).get("base_dir")
        if not file.is_absolute() and base is not None:
            file = Path(base) / file
        if file.suffix.lower() not in (".stl", ".obj"):
            raise _custom_error("mesh", f"a mesh is an .stl or .obj file, got '{file.name}'")
        if not file.is_file():
            raise _custom_error("mesh", f"no such mesh file: {file}")
        return file

    def dims(self) -> tuple[float, ...]:
        return ()


SOLID_TYPES = ("box", "cylinder", "capsule", "sphere", "mesh")
SolidShape = _tagged_union(
    "type",
    {"box": BoxSolid, "cylinder": CylinderSolid, "capsule": CapsuleSolid, "sphere": SphereSolid, "mesh": MeshSolid},
    "shape",
)

DEFAULT_TOOL_RADIUS = 0.04  # m: the default tool shape, a cylinder from the flange to the TCP
DEFAULT_CLEARANCE = 0.01  # m
DEFAULT_SURFACE_THICKNESS = 0.05  # m


class Tool(ScenarioModel):
    """The tool mounted on the flange.

    Attributes:
        offset: the tool centre point (TCP) in the flange frame. None (the default) keeps the
            robot's own tool frame (for smec6, 0.20 m along the flange z axis). The flange frame
            is the robot's frame named ``flange`` or, for robots without one, its tool frame.
        shape: the tool's solid in the TCP frame, for collision checking; None (the default):
            a cylinder of radius 40 mm from the flange to the TCP (flat at the TCP).
    """

    offset: Pose | None = None
    shape: SolidShape | None = None


class StartState(ScenarioModel):
    """The robot at t = 0, at rest.

    Attributes:
        joints: joint positions, rad, one per joint.
        payload: name of the payload already held at t = 0 (e.g. a ladle mounted on the
            flange), or None.
    """

    joints: JointAngles
    payload: Name | None = None


class PayloadSpec(ScenarioModel):
    """A payload the robot can carry, in the TCP frame.

    Attributes:
        mass: kg when first carried (a pouring segment can change it later).
        com: centre of mass in the TCP frame, m.
        inertia: 3x3 rotational inertia about the centre of mass in TCP axes, kg m^2, at `mass`;
            None gives forgepath.robots.Payload's default (a compact 0.05 m sphere). When the
            mass changes the inertia scales with it (same shape, less material).
        shape: its solid in the TCP frame while carried, for collision checking; None: the
            payload is not checked (it is taken to be inside the tool's shape).
    """

    mass: Mass
    com: Position = (0.0, 0.0, 0.0)
    inertia: Inertia | None = None
    shape: SolidShape | None = None

    @field_validator("mass")
    @classmethod
    def _has_mass(cls, mass: float) -> float:
        if mass <= 0.0:
            raise _custom_error("mass", "a payload's mass must be greater than 0 kg")
        return mass

    @field_validator("inertia")
    @classmethod
    def _physical(cls, inertia: tuple | None) -> tuple | None:
        from ..robots import RobotError
        from ..robots.payload import check_rotational_inertia

        if inertia is not None:
            try:
                check_rotational_inertia(np.array(inertia), what="inertia")
            except RobotError as exc:
                raise _custom_error("inertia", str(exc)) from None
        return inertia


class Surface(ScenarioModel):
    """A cell surface the tool or the part can touch (die, workpiece, mould), a plane patch.

    Attributes:
        position: a point on the surface (the patch centre), m, world frame.
        normal: unit outward normal (from the material towards the tool), world frame.
        stiffness: environment stiffness k_e, N/m: contact force f = k_e * penetration.
        size: extent (m) along the surface frame's x and y axes; None = unbounded. The surface
            frame has z = normal and x = world x projected onto the plane (world y if the normal
            is along world x).
        thickness: m, depth of the solid behind the surface (along -normal) for collision
            checking: a box of `size` (10 m square if unbounded) and this thickness.
    """

    position: Position
    normal: Direction
    stiffness: Stiffness
    size: Size2 | None = None
    thickness: PositiveLength = DEFAULT_SURFACE_THICKNESS

    def rotation(self) -> np.ndarray:
        """3x3 rotation of the surface frame (z = normal) in the world frame."""
        z = np.array(self.normal)
        reference = np.array([1.0, 0.0, 0.0]) if abs(z[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
        x = reference - (reference @ z) * z
        x /= np.linalg.norm(x)
        return np.column_stack([x, np.cross(z, x), z])

    def signed_distance(self, point: Vec3) -> float:
        """Distance (m) of `point` from the plane, positive on the normal's side."""
        return float(np.subtract(point, self.position) @ np.array(self.normal))


# ---------------------------------------------------------------------------------------------
# Segment parts: speed, orientation, force, payload changes


DEFAULT_LINEAR_SPEED = 0.25  # m/s: a careful default for tool paths near hot parts
DEFAULT_ANGULAR_SPEED = math.radians(90.0)  # rad/s


class SpeedLimits(ScenarioModel):
    """Caps on the tool speed, world frame.

    Attributes:
        linear: m/s of the TCP. angular: rad/s of the tool orientation.
    """

    linear: LinearSpeed = DEFAULT_LINEAR_SPEED
    angular: AngularSpeed = DEFAULT_ANGULAR_SPEED


class FixedOrientation(ScenarioModel):
    """Keep the orientation the tool has at the segment start."""

    mode: Literal["fixed"] = "fixed"

    def end_rotation(self, start: np.ndarray) -> np.ndarray:
        return np.asarray(start)


class SlerpOrientation(ScenarioModel):
    """Turn from the start orientation to `rpy` (rad) along the segment (geodesic slerp)."""

    mode: Literal["slerp"]
    rpy: Rpy

    def end_rotation(self, start: np.ndarray) -> np.ndarray:
        return rpy_matrix(self.rpy)

    def rotation(self) -> np.ndarray:
        return rpy_matrix(self.rpy)


class TiltOrientation(ScenarioModel):
    """Rotate the tool about a world `axis` through the TCP by `angle` (rad) along the segment,
    as when tipping a ladle over its lip: R(s) = R(axis, s * angle) R_start."""

    mode: Literal["tilt"]
    axis: Direction
    angle: Angle

    @field_validator("angle")
    @classmethod
    def _turns(cls, angle: float) -> float:
        if abs(angle) < 1e-9:
            raise _custom_error("angle", "a tilt angle of 0 does not tilt; use mode: fixed")
        return angle

    def end_rotation(self, start: np.ndarray) -> np.ndarray:
        return axis_angle_matrix(self.axis, self.angle) @ np.asarray(start)


Orientation = _tagged_union(
    "mode", {"fixed": FixedOrientation, "slerp": SlerpOrientation, "tilt": TiltOrientation}, "orientation"
)


class ForceRamp(ScenarioModel):
    """Normal force going linearly from `initial` to `final` over `duration`, then held.

    Attributes (YAML keys in brackets): initial [from], final [to]: N, pressing along -normal;
    duration: s from the segment start.
    """

    profile: Literal["ramp"]
    initial: Force = Field(alias="from")
    final: Force = Field(alias="to")
    duration: Duration

    def at(self, t: float) -> float:
        """Desired normal force (N) at time t (s) after the segment start."""
        s = min(max(t / self.duration, 0.0), 1.0)
        return self.initial + s * (self.final - self.initial)


class ForceHold(ScenarioModel):
    """Constant normal force `value` (N, pressing along -normal)."""

    profile: Literal["hold"]
    value: Force

    def at(self, t: float) -> float:
        return self.value


ForceProfile = _tagged_union("profile", {"ramp": ForceRamp, "hold": ForceHold}, "force")


# The same defaults as the plain value's (planning/task/segment_contact.py; a test keeps them equal).
DEFAULT_APPROACH_DISTANCE = 0.002  # m: the last 2 mm of the approach path are slowed
MAX_FORCE_FACTOR = 1.5  # default max_force: 1.5 x the largest force of the profile ...
MAX_FORCE_MARGIN = 20.0  # N ... and at least that plus 20 N


class Contact(ScenarioModel):
    """The tool presses on `surface` with the desired normal `force` profile during the segment.

    The force is along -normal of the surface; motion tangent to the surface is position
    controlled (the hybrid controller's split).

    Attributes:
        max_force: N, the largest contact force allowed, at impact too; default
            max(1.5 F, F + 20 N), F the largest force of the profile (``force_limit``). When the
            segment is entered from free motion, the approach path arrives slowly enough that an
            undamped impact stays below it: (max_force - F_0) / sqrt(k_e m_eff).
        approach_distance: m, the last stretch of the approach path that is slowed (default
            2 mm): a surface found that much early is still touched at the impact speed.
        impact_force: N, the impact the approach is planned for: the arrival speed is
            impact_force / sqrt(k_e m_eff), the undamped impact peak above the force asked
            for at first touch (default: max_force minus that force, the whole margin). A
            smaller value trades approach time for a smaller impact overshoot (20 % of a
            150 N setpoint: 30 N).
    """

    surface: Name
    force: ForceProfile
    max_force: Force | None = None
    approach_distance: PositiveLength = DEFAULT_APPROACH_DISTANCE
    impact_force: Force | None = None

    @field_validator("impact_force")
    @classmethod
    def _positive_impact(cls, impact_force: float | None) -> float | None:
        if impact_force is not None and not impact_force > 0.0:
            raise _custom_error("impact_force", f"impact_force must be > 0 N, got {impact_force:g} N")
        return impact_force

    @field_validator("max_force")
    @classmethod
    def _above_the_profile(cls, max_force: float | None, info: ValidationInfo) -> float | None:
        force = info.data.get("force")
        if max_force is None or force is None:
            return max_force
        largest = _largest_force(force)
        if max_force < largest:
            raise _custom_error(
                "max_force",
                f"max_force {max_force:g} N is below the force the profile asks for ({largest:g} N); "
                f"it bounds the contact force, impact included",
            )
        return max_force

    @property
    def force_limit(self) -> float:
        """max_force, N, or its default max(1.5 F, F + 20 N), F the profile's largest force."""
        if self.max_force is not None:
            return self.max_force
        largest = _largest_force(self.force)
        return max(MAX_FORCE_FACTOR * largest, largest + MAX_FORCE_MARGIN)


def _largest_force(force: "ForceRamp | ForceHold") -> float:
    return max(force.initial, force.final) if isinstance(force, ForceRamp) else force.value


class PayloadChange(ScenarioModel):
    """The carried `payload`'s mass goes linearly to `mass_to` (kg) along the segment (in the
    path parameter; in time for a dwell), as a ladle empties while pouring."""

    payload: Name
    mass_to: Mass

    @field_validator("mass_to")
    @classmethod
    def _keeps_mass(cls, mass: float) -> float:
        if mass <= 0.0:
            raise _custom_error("mass", "a carried payload keeps some mass (> 0 kg); detach it instead")
        return mass


# ---------------------------------------------------------------------------------------------
# Segments


class SegmentBase(ScenarioModel):
    """What every segment can say.

    Attributes:
        type: the segment kind.
        name: optional label for reports (unique within the scenario).
        attach: payload picked at the segment start (carried from then on).
        detach: payload placed at the segment start (applied before `attach`).
        payload_change: the carried payload's mass changes along the segment.
    """

    type: str
    name: str | None = None
    attach: Name | None = None
    detach: Name | None = None
    payload_change: PayloadChange | None = None


class ToolPathSegment(SegmentBase):
    """A segment along which the TCP follows a Cartesian path (line, arc, via).

    Attributes:
        speed: caps on the tool speed (defaults 0.25 m/s and 90 deg/s).
        orientation: how the tool orientation changes along the path (default fixed).
        contact: surface pressed on and desired normal force, for contact segments.
    """

    speed: SpeedLimits = SpeedLimits()
    orientation: Orientation = FixedOrientation()
    contact: Contact | None = None

    def end_rotation(self, start_rotation: np.ndarray) -> np.ndarray:
        """Tool orientation at the end given the one at the start (3x3, world frame)."""
        return self.orientation.end_rotation(start_rotation)


class JointGoal(ScenarioModel):
    """A joint-space goal: joint positions, rad."""

    joints: JointAngles


class PoseGoal(ScenarioModel):
    """A Cartesian goal: the TCP pose in the world frame (IK turns it into joints)."""

    pose: Pose


def _goal_tag(value: Any) -> str | None:
    keys = set(value) if isinstance(value, dict) else {k for k in ("joints", "pose") if hasattr(value, k)}
    if keys & {"joints", "pose"} == {"joints"}:
        return "goal:joints"
    if keys & {"joints", "pose"} == {"pose"}:
        return "goal:pose"
    return None


MoveGoal = Annotated[
    Union[Annotated[JointGoal, Tag("goal:joints")], Annotated[PoseGoal, Tag("goal:pose")]],
    Discriminator(
        _goal_tag,
        custom_error_type="move_goal",
        custom_error_message="a move goal is either {joints: [0 deg, 10 deg, ...]} or {pose: {position: ..., rpy: ...}}",
    ),
]


class Move(SegmentBase):
    """Point to point in joint space to a joint or a Cartesian goal (the path between is not a
    straight line; a pose goal is turned into joints by IK).

    Attributes:
        to: the goal. speed: optional tool speed caps; by default only the robot's joint
            limits bound the motion (the fastest cycle).
    """

    type: Literal["move"]
    to: MoveGoal
    speed: SpeedLimits | None = None


class Line(ToolPathSegment):
    """Straight line from the previous segment's end to `to` (m, world frame)."""

    type: Literal["line"]
    to: Position


class Arc(ToolPathSegment):
    """Circular arc from the previous segment's end, given either by three points
    (`via`, `to`; m) or by `center` (m), `axis` (right-handed turn) and `angle` (rad)."""

    type: Literal["arc"]
    via: Position | None = None
    to: Position | None = None
    center: Position | None = None
    axis: Direction | None = None
    angle: Angle | None = None

    @model_validator(mode="after")
    def _one_form(self) -> "Arc":
        three_points = (self.via, self.to)
        around_center = (self.center, self.axis, self.angle)
        has_points = any(v is not None for v in three_points)
        has_center = any(v is not None for v in around_center)
        if has_points == has_center or not all(v is not None for v in (three_points if has_points else around_center)):
            raise _custom_error(
                "arc_form", "an arc needs either 'via' and 'to' (three points) or 'center', 'axis' and 'angle'"
            )
        return self

    def geometry(self, start: Vec3) -> ArcGeometry:
        """The circle of this arc starting at `start` (m). Raises ArcError if degenerate."""
        if self.via is not None:
            return arc_through_points(start, self.via, self.to)  # type: ignore[arg-type]
        return arc_around_center(start, self.center, self.axis, self.angle)  # type: ignore[arg-type]


class Via(ToolPathSegment):
    """Straight legs through `points` (m), corners rounded within `blend_radius` (m) of each
    interior point: the path leaves a leg where it enters the sphere of that radius about the
    corner. 0 means sharp corners (the tool stops at each)."""

    type: Literal["via"]
    points: PointList = Field(min_length=2)
    blend_radius: NonNegativeLength


class Dwell(SegmentBase):
    """Stand still for `duration` (s); with `contact`, keep pressing (hold a part on a die)."""

    type: Literal["dwell"]
    duration: Duration
    contact: Contact | None = None


Segment = _tagged_union("type", {"move": Move, "line": Line, "arc": Arc, "via": Via, "dwell": Dwell}, "segment")
SEGMENT_TYPES = ("move", "line", "arc", "via", "dwell")


# ---------------------------------------------------------------------------------------------
# Faults injected into a simulation (issue 14): what the plan did not expect


_FaultTime = quantity(units.TIME, minimum=0.0)
_FaultLength = quantity(units.LENGTH, minimum=0.0, exclusive=True)
_PositiveAngle = quantity(units.ANGLE, minimum=0.0, exclusive=True)
_FORCE_RATE = units.Dimension("force rate", "N/s", {"N/s": 1.0, "kN/s": 1e3}, "2 N/s")
_TORQUE_RATE = units.Dimension("torque rate", "N*m/s", {"N*m/s": 1.0}, "0.1 N m/s")
_ForceRate3 = vector(_FORCE_RATE, 3, " (x, y, z) in the F/T sensor frame", ["0 N/s", "0 N/s", "2 N/s"])
_TorqueRate3 = vector(_TORQUE_RATE, 3, " (x, y, z) in the F/T sensor frame", ["0 N m/s", "0 N m/s", "0 N m/s"])
_Offset3 = vector(units.LENGTH, 3, " (x, y, z)", ["0 mm", "0 mm", "3 mm"])
_EdgeLengths = vector(units.LENGTH, 3, " (full edge lengths along x, y, z)", ["0.2 m", "0.2 m", "0.1 m"])


class _FaultSpec(ScenarioModel):
    """A fault: `kind`, and `at` (s, default 0: from the start)."""

    kind: str
    at: _FaultTime = 0.0


class _WindowedFaultSpec(_FaultSpec):
    """A fault over a window: from `at` for `duration` (s; default: until the end of the run)."""

    duration: Duration | None = None


class SurfaceRemovedSpec(_FaultSpec):
    """The surface is gone from `at` on (the workpiece breaks away)."""

    kind: Literal["surface_removed"]
    surface: Name


class SurfaceMovedSpec(_FaultSpec):
    """The surface is displaced by `offset` (m, world frame) from `at` on (a misplaced casting)."""

    kind: Literal["surface_moved"]
    surface: Name
    offset: _Offset3


class StiffnessChangeSpec(_WindowedFaultSpec):
    """The surface's stiffness is `factor` times its k_e over the window and, with `center` and
    `radius` (m), only while the tool tip is over that disc of the surface (a burr)."""

    kind: Literal["stiffness_change"]
    surface: Name
    factor: float = Field(gt=0.0, allow_inf_nan=False, description="k_e multiplier, a plain number > 0")
    center: Position | None = None
    radius: _FaultLength | None = None

    @model_validator(mode="after")
    def _region(self) -> "StiffnessChangeSpec":
        if (self.center is None) != (self.radius is None):
            raise _custom_error("region", "a stiffness region needs both 'center' and 'radius' (or neither)")
        return self


class FTDropoutSpec(_WindowedFaultSpec):
    """The F/T sensor delivers no data: the controller reads NaN (`value: nan`, a driver marking
    the sample invalid) or zeros (`value: zero`, a zero-filled fieldbus frame)."""

    kind: Literal["ft_dropout"]
    value: Literal["nan", "zero"] = "nan"


class FTFreezeSpec(_WindowedFaultSpec):
    """The F/T sensor repeats its last reading from before the window."""

    kind: Literal["ft_freeze"]


class FTBiasDriftSpec(_WindowedFaultSpec):
    """The F/T reading drifts at `force_rate` (N/s) and `torque_rate` (N m/s) per axis of the
    sensor frame over the window; the bias reached stays afterwards."""

    kind: Literal["ft_bias_drift"]
    force_rate: _ForceRate3 = (0.0, 0.0, 0.0)
    torque_rate: _TorqueRate3 = (0.0, 0.0, 0.0)


class EncoderNoiseBurstSpec(_WindowedFaultSpec):
    """Extra Gaussian noise of `std` (an angle) on the encoders over the window; `joints`:
    which (numbered from 1), default all."""

    kind: Literal["encoder_noise_burst"]
    std: _PositiveAngle
    joints: tuple[Annotated[int, Field(ge=1)], ...] | None = None


class EncoderJumpSpec(_WindowedFaultSpec):
    """Joint `joint`'s (numbered from 1) encoder reads `offset` (an angle) more over the window."""

    kind: Literal["encoder_jump"]
    joint: Annotated[int, Field(ge=1)]
    offset: Angle


class ExtraDelaySpec(_WindowedFaultSpec):
    """`samples` more control periods of measurement delay over the window."""

    kind: Literal["extra_delay"]
    samples: Annotated[int, Field(ge=1)]


class PayloadDropSpec(_FaultSpec):
    """From `at` on only `fraction_kept` (a plain number in [0, 1), default 0) of the planned
    payload is carried; the controller is not told."""

    kind: Literal["payload_drop"]
    fraction_kept: float = Field(default=0.0, ge=0.0, lt=1.0)


class PayloadSlipSpec(_FaultSpec):
    """From `at` on the payload's centre of mass is moved by `shift` (m, TCP frame)."""

    kind: Literal["payload_slip"]
    shift: _Offset3


class UnplannedObstacleSpec(_FaultSpec):
    """A box (`size`: full edge lengths) or sphere (`radius`) at `position` (world, box turned
    by `rpy`) that the plan does not know, present from `at` on; the arm and tool can hit it."""

    kind: Literal["unplanned_obstacle"]
    name: Name
    shape: Literal["box", "sphere"]
    position: Position
    size: _EdgeLengths | None = None
    radius: _FaultLength | None = None
    rpy: Rpy = (0.0, 0.0, 0.0)

    @model_validator(mode="after")
    def _dimensions(self) -> "UnplannedObstacleSpec":
        if self.shape == "box" and (self.size is None or self.radius is not None or min(self.size) <= 0.0):
            raise _custom_error("obstacle", "a box obstacle needs 'size' (3 edge lengths > 0) and no 'radius'")
        if self.shape == "sphere" and (self.radius is None or self.size is not None):
            raise _custom_error("obstacle", "a sphere obstacle needs 'radius' and no 'size'")
        return self


class StopRequestSpec(_FaultSpec):
    """At `at` the cell's safety controller (a light curtain, a door, a stop button) asks the
    controller for a protective stop."""

    kind: Literal["stop_request"]


FAULT_KINDS = {
    "surface_removed": SurfaceRemovedSpec, "surface_moved": SurfaceMovedSpec, "stiffness_change": StiffnessChangeSpec,
    "ft_dropout": FTDropoutSpec, "ft_freeze": FTFreezeSpec, "ft_bias_drift": FTBiasDriftSpec,
    "encoder_noise_burst": EncoderNoiseBurstSpec, "encoder_jump": EncoderJumpSpec, "extra_delay": ExtraDelaySpec,
    "payload_drop": PayloadDropSpec, "payload_slip": PayloadSlipSpec, "unplanned_obstacle": UnplannedObstacleSpec,
    "stop_request": StopRequestSpec,
}  # fmt: skip
FaultSpec = _tagged_union("kind", FAULT_KINDS, "fault")


# ---------------------------------------------------------------------------------------------
# The scenario


class Scenario(ScenarioModel):
    """A robot cell task: robot, tool, payloads, surfaces and the ordered segments to run.

    Load it with :func:`~forgepath.scenario.load_scenario`, which also runs the checks that need
    the whole task and remembers the YAML line of every segment (:meth:`location_of`).

    ``faults`` are for simulation only (``forgepath.simulate``): the plan does not see them.
    """

    model_config = ConfigDict(json_schema_extra={"$schema": "https://json-schema.org/draft/2020-12/schema"})

    version: Literal[1] = 1
    name: str
    description: str = ""
    robot: Annotated[RobotSource, WithJsonSchema(_robot_json_schema())] = RobotSource(name="smec6")
    tool: Tool = Tool()
    start: StartState
    payloads: dict[Name, PayloadSpec] = {}
    surfaces: dict[Name, Surface] = {}
    obstacles: dict[Name, SolidShape] = {}
    clearance: NonNegativeLength = DEFAULT_CLEARANCE
    segments: tuple[Segment, ...] = Field(min_length=1)
    faults: tuple[FaultSpec, ...] = ()

    _source: Path | None = PrivateAttr(default=None)
    _lines: dict = PrivateAttr(default_factory=dict)
    _carried: tuple | None = PrivateAttr(default=None)
    _boundaries: tuple | None = PrivateAttr(default=None)

    def __eq__(self, other: object) -> bool:
        # A value: equal content is equal, whichever file (and line numbers) it came from and
        # whatever has been cached on it.
        return type(other) is type(self) and self.__dict__ == other.__dict__

    __hash__ = None  # type: ignore[assignment]  # payloads and surfaces are dicts

    # -- where things are in the file -------------------------------------------------------

    @property
    def source(self) -> Path | None:
        """The file this scenario was read from (None if built in code)."""
        return self._source

    def line_of(self, key_path: tuple) -> int | None:
        """1-based line of `key_path` (e.g. ``('segments', 3, 'to')``) or of its nearest parent."""
        path = tuple(key_path)
        while path:
            if path in self._lines:
                return self._lines[path]
            path = path[:-1]
        return self._lines.get(())

    def location_of(self, segment_index: int, key: str | None = None) -> tuple[str, int | None]:
        """(key path, line) of segment `segment_index` (or of its `key`), for error messages."""
        if not 0 <= segment_index < len(self.segments):
            raise IndexError(f"segment {segment_index} out of range (0..{len(self.segments) - 1})")
        path: tuple = ("segments", segment_index) + ((key,) if key else ())
        return format_key_path(path), self.line_of(path)

    def error_at(self, segment_index: int, reason: str, key: str | None = None) -> ScenarioError:
        """A ScenarioError pointing at segment `segment_index`, e.g. for IK::

        raise scenario.error_at(i, "pose unreachable: 1.8 m from the shoulder")
        """
        key_path, line = self.location_of(segment_index, key)
        return ScenarioError(self._source, key_path, line, reason)

    def error_at_key(self, key_path: tuple, reason: str) -> ScenarioError:
        """A ScenarioError pointing at any `key_path` of the document."""
        return ScenarioError(self._source, key_path, self.line_of(key_path), reason)

    # -- what planning looks up -------------------------------------------------------------

    def load_robot(self) -> "Robot":
        """The robot this scenario names (``forgepath.robots.load``), without payload."""
        return self.robot.load()

    def payloads_per_segment(self) -> "tuple[CarriedPayload | None, ...]":
        """The payload carried on each segment (None: nothing), see :class:`CarriedPayload`."""
        if self._carried is None:
            from .carried import carried_payloads

            self._carried = carried_payloads(self)
        return self._carried

    def payload_on(self, segment_index: int) -> "CarriedPayload | None":
        """The payload carried on segment `segment_index`: (name, mass at start (kg), mass at
        end (kg), com (m, TCP frame), inertia (kg m^2 at the start mass)), or None."""
        return self.payloads_per_segment()[segment_index]

    def boundary_frames(self, robot: "Robot | None" = None) -> tuple[Frame, ...]:
        """TCP pose (world frame) at the start of each segment, and at the end of the last one
        (``len(segments) + 1`` frames). Joint goals go through forward kinematics of `robot`
        (default: :meth:`load_robot`); Cartesian goals are taken as written."""
        from .kinematics import boundary_frames

        if robot is not None:
            return boundary_frames(self, robot)
        if self._boundaries is None:
            self._boundaries = boundary_frames(self, self.load_robot())
        return self._boundaries


def _without_nulls(value: Any) -> Any:
    """A default as a user would write it: unset optional keys (None) left out."""
    if isinstance(value, dict):
        return {k: _without_nulls(v) for k, v in value.items() if v is not None}
    return value


def _written_defaults(schema: Any, serialized: Any) -> None:
    """Copy every 'default' of `serialized` into `schema` where both have one (in place)."""
    if isinstance(schema, dict) and isinstance(serialized, dict):
        if "default" in schema and "default" in serialized:
            schema["default"] = _without_nulls(serialized["default"])
        for key, value in schema.items():
            if key != "default" and key in serialized:
                _written_defaults(value, serialized[key])
    elif isinstance(schema, list) and isinstance(serialized, list) and len(schema) == len(serialized):
        for a, b in zip(schema, serialized):
            _written_defaults(a, b)


def scenario_json_schema() -> dict[str, Any]:
    """The JSON Schema (draft 2020-12) of scenario files, as they are written (with units)."""
    schema = Scenario.model_json_schema(by_alias=True)
    # Defaults as they are written ('0.25 m/s', not the SI float 0.25, which editors would
    # offer as a completion that the schema itself rejects): the serialization schema has them
    # through the fields' serializers, at the same places.
    _written_defaults(schema, Scenario.model_json_schema(by_alias=True, mode="serialization"))
    schema = {"$schema": schema.pop("$schema"), **schema}
    schema["title"] = "forgepath scenario"
    return schema
