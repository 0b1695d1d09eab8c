"""Solids of the cell as plain values: obstacles in the world, shapes carried at the TCP.

    die = Obstacle("die", "box", (0.6, 0.6, 0.4), position=(1.1, 0.0, 0.3))
    column = Obstacle("column", "cylinder", (0.15, 2.5), position=(1.1, 0.6, 1.25))   # along its z
    casting = Obstacle("casting", "mesh", (), position=(1.1, 0, 0.5), mesh=Path("casting.stl"))
    tongs = AttachedSolid("tool", "cylinder", (0.04, 0.2), position=(0, 0, -0.1))     # TCP frame
    patch_body = surface_solid(patch)            # the body behind a SurfacePatch (its thickness)

What the planner checks (``planning/collision``) and what the simulated cell can build its
geoms from: the kind, the dimensions, the pose and, for meshes, the file and its scale. Lengths
in m; rotations are 3x3 (rows), frames world z up.

Kinds and ``dims``:

- ``box``: (x, y, z) full edge lengths, centred on the pose;
- ``cylinder``: (radius, length) along the local z axis, centred on the pose;
- ``capsule``: (radius, length) of the axis along local z (the caps add radius at each end);
- ``sphere``: (radius,);
- ``mesh``: () — the STL/OBJ file `mesh`, vertices times `scale`, in the solid's frame.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from forgepath.planning.task.surface_patch import SurfacePatch

KINDS = ("box", "cylinder", "capsule", "sphere", "mesh")
_DIMS = {"box": 3, "cylinder": 2, "capsule": 2, "sphere": 1, "mesh": 0}
IDENTITY = ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0))
UNBOUNDED_EXTENT = 10.0  # m: the side of the body behind a surface patch without a size

Rotation = tuple[tuple[float, float, float], tuple[float, float, float], tuple[float, float, float]]


def _rotation(value) -> Rotation:
    r = np.asarray(value, dtype=float).reshape(3, 3)
    if not np.allclose(r @ r.T, np.eye(3), atol=1e-8) or np.linalg.det(r) < 0:
        raise ValueError(f"rotation must be a proper rotation matrix, got {r.tolist()}")
    return tuple(tuple(float(v) for v in row) for row in r)  # type: ignore[return-value]


@dataclass(frozen=True)
class Solid:
    """A solid: its kind, dimensions and pose in its frame (see the module docstring).

    Attributes:
        name: the solid's name (obstacle name, ``tool``, or the payload's name).
        kind: ``box``, ``cylinder``, ``capsule``, ``sphere`` or ``mesh``.
        dims: dimensions of the kind, m.
        position: centre of the solid (origin of the mesh) in its frame, m.
        rotation: 3x3 rotation of the solid's axes in its frame (rows).
        mesh: the mesh file (``mesh`` only), absolute.
        scale: per-axis scale of the mesh vertices (to m).
    """

    name: str
    kind: str
    dims: tuple[float, ...]
    position: tuple[float, float, float] = (0.0, 0.0, 0.0)
    rotation: Rotation = IDENTITY
    mesh: Path | None = None
    scale: tuple[float, float, float] = (1.0, 1.0, 1.0)

    def __post_init__(self) -> None:
        set_ = object.__setattr__
        if self.kind not in KINDS:
            raise ValueError(f"solid '{self.name}': unknown kind '{self.kind}' (one of {', '.join(KINDS)})")
        dims = tuple(float(v) for v in self.dims)
        if len(dims) != _DIMS[self.kind] or not all(math.isfinite(v) and v > 0 for v in dims):
            raise ValueError(
                f"solid '{self.name}': a {self.kind} has {_DIMS[self.kind]} dimensions > 0, got {self.dims}"
            )
        set_(self, "dims", dims)
        set_(self, "position", tuple(float(v) for v in self.position))
        set_(self, "rotation", _rotation(self.rotation))
        set_(self, "scale", tuple(float(v) for v in self.scale))
        if (self.kind == "mesh") != (self.mesh is not None):
            raise ValueError(f"solid '{self.name}': a mesh file is given for kind 'mesh' only, and needed there")
        if self.mesh is not None:
            set_(self, "mesh", Path(self.mesh))

    def transform(self) -> np.ndarray:
        """4x4 homogeneous pose of the solid in its frame."""
        out = np.eye(4)
        out[:3, :3] = self.rotation
        out[:3, 3] = self.position
        return out

    def quaternion_wxyz(self) -> tuple[float, float, float, float]:
        """The rotation as a unit quaternion (w, x, y, z), as MuJoCo's ``quat``."""
        import pinocchio as pin

        q = pin.Quaternion(np.array(self.rotation))
        return (float(q.w), float(q.x), float(q.y), float(q.z))

    def geometry(self):
        """The coal collision geometry (meshes loaded with ``coal.MeshLoader``)."""
        import coal

        if self.kind == "box":
            return coal.Box(*self.dims)
        if self.kind == "cylinder":
            return coal.Cylinder(*self.dims)
        if self.kind == "capsule":
            return coal.Capsule(*self.dims)
        if self.kind == "sphere":
            return coal.Sphere(self.dims[0])
        return coal.MeshLoader().load(str(self.mesh), np.array(self.scale))


@dataclass(frozen=True)
class Obstacle(Solid):
    """A fixed solid of the cell, posed in the world frame (press column, die block, furnace).

    Attributes (besides Solid's): surface: the SurfacePatch name when this is the body behind
    that surface (``surface_solid``), else None.
    """

    surface: str | None = None


@dataclass(frozen=True)
class AttachedSolid(Solid):
    """A solid carried at the tool centre point, posed in the TCP frame: the tool itself
    (``name = "tool"``) or a payload while it is carried (``name`` = the payload's name)."""


def surface_solid(patch: SurfacePatch) -> Obstacle:
    """The body behind a surface patch: a box of the patch's size (10 m square if unbounded)
    and its ``thickness``, whose top face is the patch (normal = the box's +z)."""
    size = patch.size or (UNBOUNDED_EXTENT, UNBOUNDED_EXTENT)
    thickness = patch.thickness
    centre = np.array(patch.position) - 0.5 * thickness * np.array(patch.normal)
    return Obstacle(patch.name, "box", (size[0], size[1], thickness), tuple(centre), patch.rotation(),
                    surface=patch.name)  # fmt: skip


def flange_to_tcp_solid(flange_in_tcp, radius: float, name: str = "tool") -> AttachedSolid:
    """A cylinder of `radius` from the flange (its origin, given in the TCP frame) to the TCP:
    the default tool shape (flat at the TCP, so a tip on a surface touches it, not more)."""
    from forgepath.robots.collision import segment_placement

    centre, rotation, length = segment_placement(np.asarray(flange_in_tcp, dtype=float), np.zeros(3))
    return AttachedSolid(name, "cylinder", (radius, max(length, 1e-3)), tuple(centre), rotation)


__all__ = ["KINDS", "AttachedSolid", "Obstacle", "Solid", "flange_to_tcp_solid", "surface_solid"]
