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


def build_urdf(spec: RobotSpec) -> str:
    """URDF text for `spec`. Inertias are about the centre of mass, as URDF requires.

    URDF has no element for reducers, so the armature (reflected rotor inertia) and friction
    are set on the Pinocchio model after parsing (see ``robot.py``); limits carry the derived
    joint-side velocity and maximum torque for other tools reading this file.
    """
    limits = spec.limits()
    robot = ET.Element("robot", name=spec.name)
    ET.SubElement(robot, "link", name="base_link")
    parent = "base_link"
    for i, link in enumerate(spec.links):
        element = ET.SubElement(robot, "link", name=link.name)
        inertial = ET.SubElement(element, "inertial")
        ET.SubElement(inertial, "origin", xyz=_fmt(link.com), rpy="0 0 0")
        ET.SubElement(inertial, "mass", value=repr(float(link.mass)))
        ixx, iyy, izz = link.inertia_diag
        ET.SubElement(inertial, "inertia", ixx=repr(ixx), ixy="0", ixz="0", iyy=repr(iyy), iyz="0", izz=repr(izz))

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
