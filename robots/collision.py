"""The arm's collision geometry: link shapes as plain values, and Pinocchio's GeometryModel.

    shapes = robot.link_shapes                 # LinkShape per solid (built-in robots)
    geometry = robot.collision_model()         # pinocchio.GeometryModel (coal shapes), a copy

Built-in robots take their shapes from the parameter file (``links[*].collision``,
``base_collision``): the same solids are written into the URDF (``<collision>``; a capsule as a
cylinder and two spheres, URDF has no capsule) and the MJCF (geoms in group 3 with
``contype = ROBOT_COLLISION_BIT``), and built here as ``coal.Capsule`` & co. URDF arms use their
own ``<collision>`` elements (``pin.buildGeomFromUrdfString``, meshes found next to the file or in
the folders above it, as ``package://`` URIs need); MJCF arms their colliding geoms.

Shapes are in the frame of the link (the joint frame, as Pinocchio's body frame of that link).
Capsules and cylinders run along their local z axis, centred on their placement.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pinocchio as pin

SHAPE_KINDS = ("capsule", "cylinder", "sphere", "box")


@dataclass(frozen=True)
class LinkShape:
    """One solid fixed to a link of the arm.

    Attributes:
        link: the link (Pinocchio body frame) it moves with, e.g. ``"link3"`` or ``"base_link"``.
        kind: ``capsule``, ``cylinder`` (both along local z, centred), ``sphere`` or ``box``.
        dims: capsule/cylinder ``(radius, length)`` (length of the axis, without the capsule's
            caps), sphere ``(radius,)``, box ``(x, y, z)`` full edge lengths; m.
        position: centre in the link frame, m.
        rotation: 3x3 rotation (rows) of the shape's frame in the link frame.
    """

    link: str
    kind: str
    dims: tuple[float, ...]
    position: tuple[float, float, float] = (0.0, 0.0, 0.0)
    rotation: tuple[tuple[float, float, float], ...] = ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0))

    def placement(self) -> pin.SE3:
        return pin.SE3(np.array(self.rotation, dtype=float), np.array(self.position, dtype=float))

    def geometry(self):
        """The coal collision geometry."""
        import coal

        if self.kind == "capsule":
            return coal.Capsule(self.dims[0], self.dims[1])
        if self.kind == "cylinder":
            return coal.Cylinder(self.dims[0], self.dims[1])
        if self.kind == "sphere":
            return coal.Sphere(self.dims[0])
        if self.kind == "box":
            return coal.Box(*self.dims)
        raise ValueError(f"unknown shape kind '{self.kind}' (one of {', '.join(SHAPE_KINDS)})")


def segment_placement(start, end) -> tuple[np.ndarray, np.ndarray, float]:
    """(centre, rotation whose z is along start->end, length) of a segment."""
    a, b = np.asarray(start, dtype=float), np.asarray(end, dtype=float)
    axis = b - a
    length = float(np.linalg.norm(axis))
    z = axis / length if length > 0 else np.array([0.0, 0.0, 1.0])
    helper = np.array([1.0, 0.0, 0.0]) if abs(z[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    x = np.cross(helper, z)
    x /= np.linalg.norm(x)
    return 0.5 * (a + b), np.column_stack([x, np.cross(z, x), z]), length


def geometry_from_shapes(model: pin.Model, shapes) -> pin.GeometryModel:
    """A GeometryModel of `shapes` (LinkShape) on `model`; objects named ``<link>/<k>``."""
    geometry = pin.GeometryModel()
    count: dict[str, int] = {}
    for shape in shapes:
        if not model.existFrame(shape.link):
            raise ValueError(f"collision shape on '{shape.link}', which is not a frame of the model")
        frame_id = model.getFrameId(shape.link)
        frame = model.frames[frame_id]
        k = count.get(shape.link, 0)
        count[shape.link] = k + 1
        obj = pin.GeometryObject(f"{shape.link}/{k}", frame.parentJoint, frame_id,
                                 frame.placement * shape.placement(), shape.geometry())  # fmt: skip
        geometry.addGeometryObject(obj)
    return geometry


def package_dirs(path: Path | None) -> list[str]:
    """Folders where ``package://`` URIs of a URDF at `path` may resolve: its folder and those above."""
    if path is None:
        return []
    return [str(p) for p in Path(path).resolve().parents][:6]


def geometry_from_urdf(model: pin.Model, urdf: str, source: Path | None) -> pin.GeometryModel:
    """The ``<collision>`` elements of a URDF (text) on `model`, meshes included."""
    return pin.buildGeomFromUrdfString(model, urdf, pin.GeometryType.COLLISION, package_dirs=package_dirs(source))


def geometry_from_mjcf(model: pin.Model, path: Path) -> pin.GeometryModel:
    """The colliding geoms of an MJCF file on `model`."""
    return pin.buildGeomFromMJCF(model, str(path), pin.GeometryType.COLLISION)


__all__ = [
    "LinkShape",
    "SHAPE_KINDS",
    "geometry_from_shapes",
    "geometry_from_urdf",
    "geometry_from_mjcf",
    "segment_placement",
]
