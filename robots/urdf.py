"""Generate a URDF from a robot parameter file (what Pinocchio loads)."""

from __future__ import annotations

import xml.etree.ElementTree as ET

import numpy as np
import pinocchio as pin

from .description import RobotSpec

TOOL_FRAME = "tool"
FLANGE_FRAME = "flange"


def _fmt(values) -> str:
    return " ".join(repr(float(v)) for v in values)


def _origin(parent: ET.Element, placement: pin.SE3) -> None:
    rpy = pin.rpy.matrixToRpy(placement.rotation)
    ET.SubElement(parent, "origin", xyz=_fmt(placement.translation), rpy=_fmt(rpy))


def _fixed(robot: ET.Element, name: str, parent: str, placement: pin.SE3) -> None:
    ET.SubElement(robot, "link", name=name)
    joint = ET.SubElement(robot, "joint", name=f"{name}_joint", type="fixed")
    _origin(joint, placement)
    ET.SubElement(joint, "parent", link=parent)
    ET.SubElement(joint, "child", link=name)


def _geometry(parent: ET.Element, placement: pin.SE3, tag: str, **attributes: str) -> None:
    collision = ET.SubElement(parent, "collision")
    _origin(collision, placement)
    ET.SubElement(ET.SubElement(collision, "geometry"), tag, **attributes)


def _collisions(element: ET.Element, shapes) -> None:
    """``<collision>`` elements of a link's solids (robots.collision.LinkShape). URDF has no
    capsule: one is written as its cylinder and the two spheres of its caps (the same solid)."""
    for shape in shapes:
        placement = shape.placement()
        if shape.kind == "capsule":
            radius, length = shape.dims
            _geometry(element, placement, "cylinder", radius=repr(radius), length=repr(length))
            for end in (-0.5 * length, 0.5 * length):
                cap = placement * pin.SE3(np.eye(3), np.array([0.0, 0.0, end]))
                _geometry(element, cap, "sphere", radius=repr(radius))
        elif shape.kind == "cylinder":
            _geometry(element, placement, "cylinder", radius=repr(shape.dims[0]), length=repr(shape.dims[1]))
        elif shape.kind == "sphere":
            _geometry(element, placement, "sphere", radius=repr(shape.dims[0]))
        else:
            _geometry(element, placement, "box", size=_fmt(shape.dims))


def build_urdf(spec: RobotSpec) -> str:
    """URDF text for `spec`. Inertias are about the centre of mass, as URDF requires.

    Each link's collision solids (parameter file ``collision``) are its ``<collision>`` elements.
    URDF has no element for reducers, so the armature (reflected rotor inertia) and friction
    are set on the Pinocchio model after parsing (see ``robot.py``); limits carry the derived
    joint-side velocity and maximum torque for other tools reading this file.
    """
    limits = spec.limits()
    shapes = spec.link_shapes()
    robot = ET.Element("robot", name=spec.name)
    _collisions(ET.SubElement(robot, "link", name="base_link"), [s for s in shapes if s.link == "base_link"])
    parent = "base_link"
    for i, link in enumerate(spec.links):
        element = ET.SubElement(robot, "link", name=link.name)
        inertial = ET.SubElement(element, "inertial")
        ET.SubElement(inertial, "origin", xyz=_fmt(link.com), rpy="0 0 0")
        ET.SubElement(inertial, "mass", value=repr(float(link.mass)))
        ixx, iyy, izz = link.inertia_diag
        ET.SubElement(inertial, "inertia", ixx=repr(ixx), ixy="0", ixz="0", iyy=repr(iyy), iyz="0", izz=repr(izz))
        _collisions(element, [s for s in shapes if s.link == link.name])

        joint = ET.SubElement(robot, "joint", name=link.joint.name, type="revolute")
        _origin(joint, link.joint.origin.se3())
        ET.SubElement(joint, "parent", link=parent)
        ET.SubElement(joint, "child", link=link.name)
        axis = np.asarray(link.joint.axis, dtype=float)
        ET.SubElement(joint, "axis", xyz=_fmt(axis / np.linalg.norm(axis)))
        ET.SubElement(
            joint,
            "limit",
            lower=repr(float(limits.position_min[i])),
            upper=repr(float(limits.position_max[i])),
            velocity=repr(float(limits.velocity_max[i])),
            effort=repr(float(limits.torque_max[i])),
        )
        ET.SubElement(
            joint,
            "dynamics",
            damping=repr(spec.friction.viscous_Nms_per_rad[i]),
            friction=repr(spec.friction.coulomb_Nm[i]),
        )
        parent = link.name
    _fixed(robot, FLANGE_FRAME, parent, spec.flange.origin.se3())
    _fixed(robot, TOOL_FRAME, FLANGE_FRAME, spec.tool.origin.se3())
    ET.indent(robot)
    return ET.tostring(robot, encoding="unicode")
