"""Generate an MJCF from a robot parameter file (what MuJoCo loads).

Written independently of ``urdf.py`` from the same parameter file, so that comparing
Pinocchio on the URDF with MuJoCo on the MJCF cross-checks both generators.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET

import numpy as np
import pinocchio as pin

from .description import RobotSpec
from .urdf import FLANGE_FRAME, TOOL_FRAME

# contype of the arm's collision geoms (group 3). Their conaffinity is 0: MuJoCo reports their
# contacts only with geoms whose conaffinity has this bit (cell obstacles); the arm's own
# self-collision is checked by the planner (planning/collision), not simulated.
ROBOT_COLLISION_BIT = 4
COLLISION_GROUP = 3


def _fmt(values) -> str:
    return " ".join(repr(float(v)) for v in np.asarray(values, dtype=float).reshape(-1))


def _quat_wxyz(rotation: np.ndarray) -> np.ndarray:
    q = pin.Quaternion(rotation)
    return np.array([q.w, q.x, q.y, q.z])


def _place(element: ET.Element, placement: pin.SE3) -> None:
    element.set("pos", _fmt(placement.translation))
    element.set("quat", _fmt(_quat_wxyz(placement.rotation)))


def _collision_geoms(body: ET.Element, link: str, shapes) -> None:
    """The collision solids of `link` (robots.collision.LinkShape) as geoms of `body`."""
    for k, shape in enumerate(s for s in shapes if s.link == link):
        kind = {"capsule": "capsule", "cylinder": "cylinder", "sphere": "sphere", "box": "box"}[shape.kind]
        if shape.kind in ("capsule", "cylinder"):
            size = [shape.dims[0], 0.5 * shape.dims[1]]  # MuJoCo: radius, half length
        elif shape.kind == "sphere":
            size = [shape.dims[0]]
        else:
            size = 0.5 * np.asarray(shape.dims)  # MuJoCo: half sizes
        geom = ET.SubElement(body, "geom", name=f"{link}_collision{k}", type=kind, size=_fmt(size),
                             contype=str(ROBOT_COLLISION_BIT), conaffinity="0", group=str(COLLISION_GROUP),
                             mass="0", rgba="0.2 0.6 0.9 0.3")  # fmt: skip
        _place(geom, shape.placement())


def build_mjcf(spec: RobotSpec, timestep: float = 0.001) -> str:
    """MJCF text for `spec`.

    Each joint is a hinge with the reflected rotor inertia as ``armature``, viscous friction
    as ``damping`` and Coulomb friction as ``frictionloss``. Each actuator is a torque motor
    whose control is the motor torque (``ctrlrange`` = Table 1 maximum torque) and whose gear
    is N * eta, so the joint receives the reducer's output torque. Sites ``flange`` and ``tool``
    mark those frames; the drawn robot geoms are visual only (no contacts). The parameter
    file's collision solids are geoms of group ``COLLISION_GROUP`` named ``<link>_collision<k>``
    with ``contype = ROBOT_COLLISION_BIT`` and ``conaffinity = 0`` (no mass: the bodies'
    ``inertial`` is explicit), so a cell's obstacle geoms with that conaffinity bit touch them.
    """
    drives = spec.drive_list()
    limits = spec.limits()
    root = ET.Element("mujoco", model=spec.name)
    ET.SubElement(root, "compiler", angle="radian", autolimits="true")
    ET.SubElement(root, "option", timestep=repr(timestep), gravity=_fmt(spec.gravity), integrator="implicitfast")
    default = ET.SubElement(root, "default")
    ET.SubElement(default, "geom", contype="0", conaffinity="0", group="1", rgba="0.93 0.55 0.1 1")
    world = ET.SubElement(root, "worldbody")
    ET.SubElement(world, "light", pos="0 -2 4", dir="0 0.4 -1", directional="true")
    base = ET.SubElement(world, "body", name="base_link")
    first = spec.links[0].joint.origin.xyz
    ET.SubElement(base, "geom", type="cylinder", fromto=_fmt([0, 0, 0, *first]), size="0.22", rgba="0.3 0.3 0.3 1")
    shapes = spec.link_shapes()
    _collision_geoms(base, "base_link", shapes)

    parent = base
    for i, link in enumerate(spec.links):
        body = ET.SubElement(parent, "body", name=link.name)
        _place(body, link.joint.origin.se3())
        ixx, iyy, izz = link.inertia_diag
        ET.SubElement(
            body,
            "inertial",
            pos=_fmt(link.com),
            mass=repr(float(link.mass)),
            fullinertia=_fmt([ixx, iyy, izz, 0, 0, 0]),
        )
        axis = np.asarray(link.joint.axis, dtype=float)
        ET.SubElement(
            body,
            "joint",
            name=link.joint.name,
            type="hinge",
            axis=_fmt(axis / np.linalg.norm(axis)),
            range=_fmt([limits.position_min[i], limits.position_max[i]]),
            armature=repr(drives[i].armature),
            damping=repr(spec.friction.viscous_Nms_per_rad[i]),
            frictionloss=repr(spec.friction.coulomb_Nm[i]),
        )
        end = spec.links[i + 1].joint.origin.xyz if i + 1 < len(spec.links) else spec.flange.origin.xyz
        ET.SubElement(body, "geom", type="capsule", fromto=_fmt([0, 0, 0, *end]), size=repr(link.visual["radius"]))
        _collision_geoms(body, link.name, shapes)
        parent = body

    flange = ET.SubElement(parent, "site", name=FLANGE_FRAME, size="0.02")
    _place(flange, spec.flange.origin.se3())
    tool = ET.SubElement(parent, "site", name=TOOL_FRAME, size="0.02", rgba="1 0 0 1")
    _place(tool, spec.tool_in_last_link())
    tcp = spec.tool.origin.xyz
    if np.linalg.norm(tcp) > 0:
        # The tool body's shape is drawn on the flange so that it moves with it.
        tool_geom = ET.SubElement(parent, "geom", type="capsule", size="0.03", rgba="0.5 0.5 0.55 1")
        start = spec.flange.origin.se3().translation
        tool_geom.set("fromto", _fmt([*start, *spec.tool_in_last_link().translation]))

    actuators = ET.SubElement(root, "actuator")
    for i, link in enumerate(spec.links):
        motor = drives[i].motor
        ET.SubElement(
            actuators,
            "motor",
            name=f"{link.joint.name}_motor",
            joint=link.joint.name,
            gear=repr(drives[i].torque_gain),
            ctrlrange=_fmt([-motor.max_torque, motor.max_torque]),
        )
    ET.indent(root)
    return ET.tostring(root, encoding="unicode")


def complete_imported_mjcf(
    mjcf: str, joints, effort, damping=None, frictionloss=None, armature=None, colliding=None
) -> str:
    """An imported arm's MJCF (MuJoCo's URDF importer, or an MJCF file) made what the cell expects.

    - every geom of the arm becomes a collision geom as the parameter-file robots have them:
      group ``COLLISION_GROUP``, ``contype = ROBOT_COLLISION_BIT``, ``conaffinity = 0``, massless
      (the bodies' ``inertial`` is explicit), named ``<body>_collision<k>`` when unnamed;
      `colliding` (a callable (body name, k) -> bool or None, for MJCF files) picks which
      geoms (the others are left as they are) and leaves their mass (it may be the body's);
    - each joint of `joints` is limited where it has a range, and gets `damping`,
      `frictionloss` and `armature` (per joint; None leaves the file's value);
    - each joint of `joints` gets a torque motor ``<joint>_motor`` with gear 1 (no drive data:
      the control is the joint torque) and ``ctrlrange`` = -effort .. effort (N m; an infinite
      effort leaves the motor unlimited); other actuators the file has on these joints are
      replaced, a torque motor it already names ``<joint>_motor`` (with its gear) is kept.
    """
    root = ET.fromstring(mjcf)
    compiler = root.find("compiler")
    if compiler is None:
        compiler = ET.Element("compiler")
        root.insert(0, compiler)
    compiler.set("autolimits", "true")
    worldbody = root.find("worldbody")
    names = list(joints)
    per_joint = {name: i for i, name in enumerate(names)}
    seen: set[str] = set()
    for body in worldbody.iter("body"):
        for k, geom in enumerate(body.findall("geom")):
            if colliding is not None and not colliding(body.get("name"), k):
                continue
            if not geom.get("name"):
                geom.set("name", f"{body.get('name')}_collision{k}")
            geom.set("contype", str(ROBOT_COLLISION_BIT))
            geom.set("conaffinity", "0")
            geom.set("group", str(COLLISION_GROUP))
            if colliding is None:
                geom.set("mass", "0")
                geom.attrib.pop("density", None)
            geom.set("rgba", "0.2 0.6 0.9 0.3" if geom.get("rgba") is None else geom.get("rgba"))
        for joint in body.findall("joint"):
            name = joint.get("name")
            if name not in per_joint:
                continue
            seen.add(name)
            i = per_joint[name]
            if joint.get("range") is not None:
                joint.set("limited", "true")
            for key, values in (("damping", damping), ("frictionloss", frictionloss), ("armature", armature)):
                if values is not None:
                    joint.set(key, repr(float(values[i])))
    missing = [name for name in names if name not in seen]
    if missing:
        raise ValueError(f"MJCF has no joint {', '.join(missing)}")
    actuators = root.find("actuator")
    if actuators is None:
        actuators = ET.SubElement(root, "actuator")
    kept = {e.get("joint") for e in actuators if e.tag == "motor" and e.get("name") == f"{e.get('joint')}_motor"}
    for element in list(actuators):
        if element.get("joint") in per_joint and element.get("joint") not in kept:
            actuators.remove(element)
    for name in (n for n in names if n not in kept):
        limit = float(effort[per_joint[name]])
        motor = ET.SubElement(actuators, "motor", name=f"{name}_motor", joint=name, gear="1")
        if np.isfinite(limit) and limit > 0:
            motor.set("ctrlrange", _fmt([-limit, limit]))
            motor.set("ctrllimited", "true")
        else:
            motor.set("ctrllimited", "false")
    ET.indent(root)
    return ET.tostring(root, encoding="unicode")


def attach_payload(mjcf: str, payload, name: str = "payload", site: str = TOOL_FRAME) -> str:
    """MJCF with `payload` (a forgepath.robots.Payload) welded to the tool site.

    The payload becomes a body named `name` under the body that holds the tool site, placed
    at the site, with the payload's mass, centre of mass and rotational inertia (tool frame).
    """
    root = ET.fromstring(mjcf)
    for body in root.iter("body"):
        for element in body.findall("site"):
            if element.get("name") == site:
                child = ET.SubElement(body, "body", name=name, pos=element.get("pos", "0 0 0"))
                if element.get("quat"):
                    child.set("quat", element.get("quat"))
                I = np.asarray(payload.inertia)
                ET.SubElement(
                    child,
                    "inertial",
                    pos=_fmt(payload.com),
                    mass=repr(float(payload.mass)),
                    fullinertia=_fmt([I[0, 0], I[1, 1], I[2, 2], I[0, 1], I[0, 2], I[1, 2]]),
                )
                return ET.tostring(root, encoding="unicode")
    raise ValueError(f"MJCF has no site '{site}' to attach the payload to")


def tool_site_location(model: pin.Model, tool_frame: str) -> tuple[str, pin.SE3]:
    """The body (link of the tool's parent joint) and the tool placement within it."""
    frame = model.frames[model.getFrameId(tool_frame)]
    for candidate in model.frames:
        if candidate.parentJoint == frame.parentJoint and candidate.type == pin.FrameType.BODY:
            return candidate.name, candidate.placement.inverse() * frame.placement
    raise ValueError(f"no link frame for joint '{model.names[frame.parentJoint]}'")


def move_site(mjcf: str, site: str, placement: pin.SE3) -> str:
    """MJCF with site `site` placed at `placement` in the frame of the body that holds it."""
    root = ET.fromstring(mjcf)
    for element in root.iter("site"):
        if element.get("name") == site:
            _place(element, placement)
            return ET.tostring(root, encoding="unicode")
    raise ValueError(f"MJCF has no site '{site}'")
