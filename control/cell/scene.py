"""The MuJoCo scene of a cell: the robot's MJCF, a wrist F/T sensor and tool, and the surfaces.

Built with MuJoCo's model editing API (``mujoco.MjSpec``) from the robot's generated MJCF:

    link6 (or the body that holds the tool site)
    └── tool_body            welded at the flange; everything the wrist sensor carries
        ├── site ft_sensor   at the flange, with MuJoCo force and torque sensors on it
        ├── site tool        the TCP (moved here from the last link)
        ├── geom tool_shaft  visual only, massless
        ├── geom tool_tip    a small sphere whose far point is the TCP: the only colliding geom
        └── body payload     at the TCP, tool-frame axes; mass, com and inertia set at run time

    world
    └── surface_<name>       one per surface (SurfacePatch): a plate on a slide joint along its normal

Why a spring-mounted plate: MuJoCo's soft contact is not a force-per-penetration spring. Its
force per penetration depends on the impedance d, the reference time constant and the effective
mass at the contact (mass matrix, changing with the configuration and the payload), so it cannot
be set to the scenario's k_e. A plate on a slide joint whose ``stiffness`` is k_e is the spring of
the paper's eq. 16 (f = k_e (x - x_e)) exactly; the tip presses it through a contact made as hard
as MuJoCo allows (impedance close to 1), whose own compliance is then a small series term
(measured by tests/test_cell.py). The plate's mass sets the environment's natural frequency; it
is chosen from k_e so that this frequency is the same for every surface and well resolved by
a 1 ms physics step. Gravity on the plates is compensated (``gravcomp``) so that the unloaded
surface sits exactly at the scenario's position.

    world
    ├── obstacle_<name>      one per planned obstacle (plan.task.obstacles): a static solid
    └── unplanned_<name>     one per unplanned obstacle (fault injection)

Collisions (contype / conaffinity bits). Moving geoms have a contype and no affinity: the arm's
collision geoms ``robots.mjcf.ROBOT_COLLISION_BIT`` (4), the tool tip ``TOOL_COLLISION_BIT`` (2),
the tool's and the carried payload's solids (``plan.task.tool_shapes`` / ``payload_shapes``, on
``tool_body`` / ``payload``) ``TOOL_SHAPE_BIT`` (8). Fixed geoms have contype 0 and affinity:
a surface plate (the solid behind the patch, its ``thickness`` deep) for the tip and the arm;
a planned obstacle (``obstacle_<name>``, the planner's ``Obstacle``: box, cylinder, capsule,
sphere, mesh) for the tip, the arm and the tool/payload solids; an unplanned obstacle (fault
injection, ``forgepath.control.faults.UnplannedObstacle``, ``unplanned_<name>``) every bit. So
fixed geoms never touch each other, and the arm's links not each other (the planner checks
self-collision). The tool and payload solids do not touch the surface plates: the tip is the
tool at a surface (the default tool solid ends flat at the TCP and would share the pressed
force with the tip), as the planner exempts tool/payload-surface pairs at intended contacts.
A payload's solids collide only while it is carried (``Cell.set_segment``).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import mujoco
import numpy as np
import pinocchio as pin

from forgepath.planning.task.surface_patch import SurfacePatch
from forgepath.robots import Robot
from forgepath.robots.mjcf import ROBOT_COLLISION_BIT, tool_site_location

TOOL_BODY = "tool_body"
PAYLOAD_BODY = "payload"
FT_SITE = "ft_sensor"
TOOL_SITE = "tool"
TIP_GEOM = "tool_tip"
DEFAULT_PHYSICS_DT = 0.001  # s: the scene's time step until a run sets its own
CONTACT_STEPS = 2  # the smallest contact time constant MuJoCo allows, in physics steps
FT_FORCE_SENSOR = "ft_force"
FT_TORQUE_SENSOR = "ft_torque"
SURFACE_PREFIX = "surface_"
OBSTACLE_PREFIX = "unplanned_"
SOLID_PREFIX = "obstacle_"  # planned obstacles (plan.task.obstacles)
TOOL_SHAPE_PREFIX = "tool_shape"
PAYLOAD_SHAPE_PREFIX = "payload_shape_"

# Collision bits: the tip is of type TOOL and collides with what has affinity for TOOL;
# surfaces have that affinity and no type, so surfaces never collide with each other.
TOOL_COLLISION_BIT = 2
# The tool's and the payloads' solids (plan.task.tool_shapes, payload_shapes).
TOOL_SHAPE_BIT = 8
# Surface plates: the tip presses them; an arm link hitting one is an unplanned contact.
SURFACE_AFFINITY = TOOL_COLLISION_BIT | ROBOT_COLLISION_BIT
# Planned obstacles: whatever moves with the arm.
SOLID_AFFINITY = TOOL_COLLISION_BIT | ROBOT_COLLISION_BIT | TOOL_SHAPE_BIT
# Unplanned obstacles have affinity for every type: whatever collides (tip, arm geoms) hits them.
OBSTACLE_AFFINITY = 0x7FFFFFFF

UNBOUNDED_HALF_SIZE = 5.0  # m: half-size of the plate for surfaces without a size


@dataclass(frozen=True)
class CellOptions:
    """How the cell is modelled in MuJoCo.

    Attributes:
        tip_radius: radius of the colliding tool-tip sphere, m. Its far point along the tool z
            axis is the TCP, so contact begins when the TCP reaches the surface.
        surface_frequency_hz: natural frequency of each surface plate on its spring, Hz; the
            plate mass is k_e / (2 pi f)^2. Well below 1 / (pi physics_dt) for stability, well
            above the force-control bandwidth so that the tool sees a spring.
        surface_damping_ratio: damping ratio of the plate on its spring (energy lost in the
            material and the fixture at impact).
        surface_thickness: m, thickness of the plate geometry below the surface; None (the
            default): each surface's own ``thickness`` (the solid behind the patch the planner
            checks, ``SurfacePatch.thickness``).
        friction: Coulomb friction coefficient between tip and surfaces; 0 (the default) is the
            frictionless contact of the paper's environment model.
        contact_timeconst: s, reference time constant of the tip contact (MuJoCo ``solref``);
            MuJoCo raises it to at least 2 physics steps. None (the default): 2 physics steps
            of the run (``Cell.set_physics_step``), the hardest contact MuJoCo allows; 2 ms at
            the default 1 ms step. The contact's penetration settles at 1 / timeconst whatever
            presses it, so a stiff surface simulated at a smaller step needs the smaller
            constant: at 2 ms, the tip on a 10 kg plate adds a series spring of about 2e6 N/m.
        contact_impedance: MuJoCo ``solimp`` d of the tip contact (0 < d < 1); the closer to 1,
            the harder the contact and the smaller its series compliance.
        joint_friction_timeconst: s, reference time constant of the joints' Coulomb friction
            (MuJoCo ``solreffriction``). None (the default): 2 physics steps, like the contact,
            so that a joint at rest sticks as a geared joint does. MuJoCo's own 20 ms lets a
            slowed joint creep on against its friction for tens of ms: at a stiff die that
            creep is the impact (46 % force overshoot at 1e8 N/m instead of 13 %).
    """

    tip_radius: float = 0.01
    surface_frequency_hz: float = 80.0
    surface_damping_ratio: float = 0.3
    surface_thickness: float | None = None
    friction: float = 0.0
    contact_timeconst: float | None = None
    contact_impedance: float = 0.9999
    joint_friction_timeconst: float | None = None

    def __post_init__(self) -> None:
        if not 0.0 < self.contact_impedance < 1.0:
            raise ValueError(f"contact_impedance must be in (0, 1), got {self.contact_impedance}")
        optional = ("surface_thickness", "contact_timeconst", "joint_friction_timeconst")
        for name in ("tip_radius", "surface_frequency_hz", *optional):
            if name in optional and getattr(self, name) is None:
                continue
            if not getattr(self, name) > 0.0:
                raise ValueError(f"{name} must be > 0, got {getattr(self, name)}")
        if self.surface_damping_ratio < 0.0 or self.friction < 0.0:
            raise ValueError("surface_damping_ratio and friction must be >= 0")

    def plate_mass(self, stiffness: float) -> float:
        """Mass (kg) of a plate on a spring of `stiffness` (N/m) with the chosen frequency."""
        return stiffness / (2.0 * np.pi * self.surface_frequency_hz) ** 2

    def plate_damping(self, stiffness: float) -> float:
        """Damping (N s/m) of the plate's slide joint for the chosen damping ratio."""
        return 2.0 * self.surface_damping_ratio * np.sqrt(stiffness * self.plate_mass(stiffness))


def _quat_wxyz(rotation: np.ndarray) -> np.ndarray:
    q = pin.Quaternion(np.asarray(rotation, dtype=float))
    return np.array([q.w, q.x, q.y, q.z])


def flange_in_tool_parent(robot: Robot) -> tuple[str, pin.SE3]:
    """The body holding the tool site and the flange's placement in it.

    The flange is the robot's frame ``flange``; robots without one get the body's origin.
    """
    body, _ = tool_site_location(robot.model, robot.tool_frame)
    if robot.model.existFrame("flange"):
        flange_body, placement = tool_site_location(robot.model, "flange")
        if flange_body == body:
            return body, placement
    return body, pin.SE3.Identity()


PLATE_MASS_MAX = 10.0  # kg: a surface plate this light stands for the massless spring of eq. 16 next to an arm


def stiff_surface_step(stiffness: float, control_dt: float) -> tuple[float, float] | None:
    """The physics step (s) and plate frequency (Hz) that simulate a surface of `stiffness`
    (N/m) as a plate of at most PLATE_MASS_MAX: the largest control_dt / n with
    k_e / (2 pi f)^2 <= PLATE_MASS_MAX at f = 1 / (4 pi dt) (well resolved by the step, and
    the default 80 Hz at 1 ms). None when the 1 ms step's default plate is light enough
    already (up to 2.5e6 N/m)."""
    if CellOptions().plate_mass(stiffness) <= PLATE_MASS_MAX:
        return None
    n = 1
    while 4.0 * stiffness * (control_dt / n) ** 2 > PLATE_MASS_MAX:
        n += 1
    dt = control_dt / n
    return dt, 1.0 / (4.0 * np.pi * dt)


def contact_timeconst(options: CellOptions, physics_dt: float) -> float:
    """The tip contacts' reference time constant (s) at the physics step `physics_dt` (s)."""
    return options.contact_timeconst if options.contact_timeconst is not None else CONTACT_STEPS * physics_dt


def joint_friction_timeconst(options: CellOptions, physics_dt: float) -> float:
    """The joints' friction reference time constant (s) at the physics step `physics_dt` (s)."""
    given = options.joint_friction_timeconst
    return given if given is not None else CONTACT_STEPS * physics_dt


def _contact_parameters(geom, options: CellOptions) -> None:
    d = options.contact_impedance
    geom.solref = [contact_timeconst(options, DEFAULT_PHYSICS_DT), 1.0]
    # Constant impedance d over any penetration (d0 = dwidth), reached within 1 mm.
    geom.solimp = [d, d, 0.001, 0.5, 2.0]
    geom.condim = 3 if options.friction > 0.0 else 1
    geom.friction = [options.friction, 0.005, 0.0001]


def _add_tool(spec: mujoco.MjSpec, robot: Robot, options: CellOptions) -> None:
    parent_name, flange = flange_in_tool_parent(robot)
    parent = spec.body(parent_name)
    tool_site = spec.site(TOOL_SITE)
    tool_in_parent = pin.SE3(pin.Quaternion(*tool_site.quat).toRotationMatrix(), np.array(tool_site.pos))
    tool_in_flange = flange.inverse() * tool_in_parent
    # The robot MJCF draws the tool as a capsule from the flange on the last link; the tool body
    # draws it now (the old one may not even reach a TCP moved by Robot.with_tool).
    for geom in list(parent.geoms):
        if geom.type == mujoco.mjtGeom.mjGEOM_CAPSULE and np.allclose(geom.fromto[:3], flange.translation, atol=1e-9):
            spec.delete(geom)
    spec.delete(tool_site)

    tool_body = parent.add_body(name=TOOL_BODY, pos=flange.translation, quat=_quat_wxyz(flange.rotation))
    tool_body.add_site(name=FT_SITE, size=[0.015, 0, 0], rgba=[0.1, 0.6, 0.9, 1])
    tcp = tool_in_flange.translation
    tool_body.add_site(name=TOOL_SITE, pos=tcp, quat=_quat_wxyz(tool_in_flange.rotation), size=[0.02, 0, 0],
                       rgba=[1, 0, 0, 1])  # fmt: skip
    # The tip sphere's far point along the tool z axis is the TCP.
    approach = tool_in_flange.rotation[:, 2]
    tip_center = tcp - options.tip_radius * approach
    if np.linalg.norm(tip_center) > 1e-6:
        tool_body.add_geom(name="tool_shaft", type=mujoco.mjtGeom.mjGEOM_CAPSULE, size=[0.02, 0, 0],
                           fromto=[0, 0, 0, *tip_center], mass=0.0, contype=0, conaffinity=0,
                           rgba=[0.5, 0.5, 0.55, 1])  # fmt: skip
    tip = tool_body.add_geom(name=TIP_GEOM, type=mujoco.mjtGeom.mjGEOM_SPHERE, size=[options.tip_radius, 0, 0],
                             pos=tip_center, mass=0.0, contype=TOOL_COLLISION_BIT, conaffinity=0,
                             rgba=[0.9, 0.2, 0.1, 1])  # fmt: skip
    _contact_parameters(tip, options)
    # The payload frame is the tool frame, so Payload parameters (tool frame) apply unchanged.
    # Massless until the simulation sets it; a welded massless body is valid in MuJoCo.
    payload = tool_body.add_body(name=PAYLOAD_BODY, pos=tcp, quat=_quat_wxyz(tool_in_flange.rotation))
    payload.explicitinertial = True
    payload.mass = 0.0
    payload.inertia = [0.0, 0.0, 0.0]

    spec.add_sensor(name=FT_FORCE_SENSOR, type=mujoco.mjtSensor.mjSENS_FORCE, objtype=mujoco.mjtObj.mjOBJ_SITE,
                    objname=FT_SITE)  # fmt: skip
    spec.add_sensor(name=FT_TORQUE_SENSOR, type=mujoco.mjtSensor.mjSENS_TORQUE, objtype=mujoco.mjtObj.mjOBJ_SITE,
                    objname=FT_SITE)  # fmt: skip


def _add_encoders(spec: mujoco.MjSpec, robot: Robot) -> None:
    for name in robot.joint_names:
        spec.add_sensor(name=f"{name}_pos", type=mujoco.mjtSensor.mjSENS_JOINTPOS, objtype=mujoco.mjtObj.mjOBJ_JOINT,
                        objname=name)  # fmt: skip
    for name in robot.joint_names:
        spec.add_sensor(name=f"{name}_vel", type=mujoco.mjtSensor.mjSENS_JOINTVEL, objtype=mujoco.mjtObj.mjOBJ_JOINT,
                        objname=name)  # fmt: skip


def _add_surface(spec: mujoco.MjSpec, name: str, surface: SurfacePatch, options: CellOptions) -> None:
    k = float(surface.stiffness)
    body = spec.worldbody.add_body(name=SURFACE_PREFIX + name, pos=surface.position,
                                   quat=_quat_wxyz(surface.rotation()), gravcomp=1.0)  # fmt: skip
    # The plate moves along its normal only: the spring of eq. 16, at rest at the surface.
    body.add_joint(name=f"{SURFACE_PREFIX}{name}_slide", type=mujoco.mjtJoint.mjJNT_SLIDE, axis=[0, 0, 1],
                   stiffness=[k, 0, 0], springref=0.0, damping=[options.plate_damping(k), 0, 0])  # fmt: skip
    size = (2 * UNBOUNDED_HALF_SIZE, 2 * UNBOUNDED_HALF_SIZE) if surface.size is None else surface.size
    half = (size[0] / 2, size[1] / 2)
    h = (surface.thickness if options.surface_thickness is None else options.surface_thickness) / 2
    # Point mass at the surface centre (inertia of a thin plate would not matter along a slide).
    body.explicitinertial = True
    body.mass = options.plate_mass(k)
    body.ipos = [0.0, 0.0, -h]
    body.inertia = [body.mass * (half[1] ** 2 + h**2) / 3, body.mass * (half[0] ** 2 + h**2) / 3,
                    body.mass * (half[0] ** 2 + half[1] ** 2) / 3]  # fmt: skip
    geom = body.add_geom(name=f"{SURFACE_PREFIX}{name}_geom", type=mujoco.mjtGeom.mjGEOM_BOX, size=[*half, h],
                         pos=[0, 0, -h], mass=0.0, contype=0, conaffinity=SURFACE_AFFINITY,
                         rgba=[0.45, 0.4, 0.35, 1])  # fmt: skip
    _contact_parameters(geom, options)


def _add_obstacle(spec: mujoco.MjSpec, obstacle, options: CellOptions) -> None:
    """A static body with one geom: an ``UnplannedObstacle`` (box: full edge lengths; sphere: radius)."""
    rotation = pin.rpy.rpyToMatrix(*obstacle.rpy)
    body = spec.worldbody.add_body(name=OBSTACLE_PREFIX + obstacle.name, pos=obstacle.position,
                                   quat=_quat_wxyz(rotation))  # fmt: skip
    if obstacle.shape == "box":
        kind, size = mujoco.mjtGeom.mjGEOM_BOX, [v / 2 for v in obstacle.size]
    else:
        kind, size = mujoco.mjtGeom.mjGEOM_SPHERE, [obstacle.size[0], 0.0, 0.0]
    geom = body.add_geom(name=f"{OBSTACLE_PREFIX}{obstacle.name}_geom", type=kind, size=size, mass=0.0, contype=0,
                         conaffinity=OBSTACLE_AFFINITY, rgba=[0.8, 0.1, 0.6, 0.6])  # fmt: skip
    _contact_parameters(geom, options)


def _solid_geom(
    spec: mujoco.MjSpec, body, name: str, solid, placement: pin.SE3, contype: int, conaffinity: int, rgba
) -> None:
    """A geom of `body` for a planner solid (``planning.collision.Solid``) at `placement`
    (the solid's frame in the body) times the solid's own pose. Meshes become mesh assets
    (MuJoCo collides their convex hull; the planner, coal, the mesh itself)."""
    pose = placement * pin.SE3(np.array(solid.rotation, dtype=float), np.array(solid.position, dtype=float))
    kwargs = {}
    if solid.kind == "box":
        kind, size = mujoco.mjtGeom.mjGEOM_BOX, [v / 2 for v in solid.dims]
    elif solid.kind in ("cylinder", "capsule"):
        kind = mujoco.mjtGeom.mjGEOM_CYLINDER if solid.kind == "cylinder" else mujoco.mjtGeom.mjGEOM_CAPSULE
        size = [solid.dims[0], solid.dims[1] / 2, 0.0]  # MuJoCo: radius, half length
    elif solid.kind == "sphere":
        kind, size = mujoco.mjtGeom.mjGEOM_SPHERE, [solid.dims[0], 0.0, 0.0]
    else:
        mesh = spec.add_mesh(name=f"{name}_mesh", file=str(solid.mesh), scale=list(solid.scale))
        kind, size = mujoco.mjtGeom.mjGEOM_MESH, [0.0, 0.0, 0.0]
        kwargs["meshname"] = mesh.name
    body.add_geom(name=name, type=kind, size=size, pos=pose.translation, quat=_quat_wxyz(pose.rotation), mass=0.0,
                  contype=contype, conaffinity=conaffinity, group=3, rgba=rgba, **kwargs)  # fmt: skip


def _add_solids(spec: mujoco.MjSpec, task, options: CellOptions) -> None:
    """The task's planned obstacles (static bodies) and the tool's and payloads' solids."""
    for name, obstacle in task.obstacles.items():
        body = spec.worldbody.add_body(name=SOLID_PREFIX + name)
        _solid_geom(spec, body, f"{SOLID_PREFIX}{name}_geom", obstacle, pin.SE3.Identity(), 0, SOLID_AFFINITY,
                    [0.55, 0.55, 0.6, 0.5])  # fmt: skip
        _contact_parameters(spec.geom(f"{SOLID_PREFIX}{name}_geom"), options)
    tool_site = spec.site(TOOL_SITE)
    tcp = pin.SE3(pin.Quaternion(*tool_site.quat).toRotationMatrix(), np.array(tool_site.pos))  # in tool_body
    tool_body, payload = spec.body(TOOL_BODY), spec.body(PAYLOAD_BODY)
    for k, solid in enumerate(task.tool_shapes):
        _solid_geom(spec, tool_body, f"{TOOL_SHAPE_PREFIX}{k}", solid, tcp, TOOL_SHAPE_BIT, 0, [0.5, 0.5, 0.55, 0.3])
    for name, solids in task.payload_shapes.items():
        for k, solid in enumerate(solids):
            # contype 0 until the payload is carried (Cell.set_segment)
            _solid_geom(spec, payload, f"{PAYLOAD_SHAPE_PREFIX}{name}_{k}", solid, pin.SE3.Identity(), 0, 0,
                        [0.8, 0.5, 0.2, 0.3])  # fmt: skip


def scene_spec(
    robot: Robot,
    surfaces: Mapping[str, SurfacePatch],
    options: CellOptions = CellOptions(),
    obstacles: Sequence = (),
    task=None,
) -> mujoco.MjSpec:
    """The cell as an editable ``mujoco.MjSpec`` (compile with ``.compile()``, save with ``.to_xml()``).

    Args:
        robot: the robot, its tool frame at the scenario's TCP (``plan.robot``).
        surfaces: the cell's surfaces by name (``plan.surfaces``, planning-layer ``SurfacePatch``).
        options: modelling choices (tip, plates, contact).
        obstacles: unplanned obstacles (``forgepath.control.faults.UnplannedObstacle``: name,
            shape, size, position, rpy), fixed in the world.
        task: the planned task (``plan.task``, a ``CellTask``) whose obstacles, tool shapes and
            payload shapes become geoms; None: none.
    """
    spec = mujoco.MjSpec.from_string(robot.mjcf)
    spec.compiler.fusestatic = False  # tool_body and payload must stay bodies of their own
    # Semi-implicit Euler with explicit joint damping. The implicit integrators (and Euler's
    # default implicit damping) integrate the plates' damping differently from how the
    # constraint solver assumed when it computed the contact force; the tip and a pressed plate
    # then drift apart by more than the contact's tiny penetration and the contact drops for a
    # step (the plate springs back and strikes: a 230 N spike at a 150 N setpoint). Explicit
    # damping is stable here: damping * dt / inertia is 0.3 on the plates, 1e-3 on the joints.
    spec.option.integrator = mujoco.mjtIntegrator.mjINT_EULER
    spec.option.disableflags |= mujoco.mjtDisableBit.mjDSBL_EULERDAMP
    _add_tool(spec, robot, options)
    _add_encoders(spec, robot)
    for name, surface in surfaces.items():
        _add_surface(spec, name, surface, options)
    for obstacle in obstacles:
        _add_obstacle(spec, obstacle, options)
    if task is not None:
        _add_solids(spec, task, options)
    return spec


def scene_xml(
    robot: Robot,
    surfaces: Mapping[str, SurfacePatch],
    options: CellOptions = CellOptions(),
    obstacles: Sequence = (),
    task=None,
) -> str:
    """MJCF text of the cell (what :func:`scene_spec` builds), e.g. to open in MuJoCo's viewer."""
    return scene_spec(robot, surfaces, options, obstacles, task).to_xml()
