"""The cell's collision model: one ``pinocchio.GeometryModel`` of arm, tool, payloads and obstacles.

    model = CollisionModel.build(robot, obstacles, attached=(tool, billet))

Bodies (what errors and summaries name): each arm link (``link3``), ``tool``, each payload
(``payload billet``), each obstacle (``obstacle press_column``) and the body behind each surface
(``surface die``). Pairs checked (``model.pairs``): every moving body (arm link, tool, payload)
against every fixed one (obstacle, surface, and the arm's fixed base), arm links against each
other, and the tool and payloads against the arm, except:

- adjacent links: two links whose joints are parent and child (or the same joint) are never
  checked (the MoveIt rule for links that touch at their joint by construction);
- the tool and the payloads against the link they are fixed to (the link of the TCP's joint),
  and against each other (they move together);
- fixed against fixed.

A payload's pairs are active only while it is carried (the checker switches them).
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from forgepath.planning.collision.shapes import AttachedSolid, Obstacle

ARM, TOOL, PAYLOAD, OBSTACLE, SURFACE = "arm", "tool", "payload", "obstacle", "surface"
ROBOT_ROLES = (ARM, TOOL, PAYLOAD)  # bodies of the robot: pairs of two of them are self-collision pairs


@dataclass(frozen=True)
class Body:
    """A body of the collision model: `name` as reported, `role` (arm, tool, payload, obstacle,
    surface), the Pinocchio `joint` it moves with (0 = fixed) and its geometry objects' indices."""

    name: str
    role: str
    joint: int
    geometries: tuple[int, ...]

    @property
    def moving(self) -> bool:
        return self.joint != 0


def body_name(role: str, name: str) -> str:
    return name if role in (ARM, TOOL) else f"{role} {name}"


def adjacent(model: pin.Model, joint_a: int, joint_b: int) -> bool:
    """Links whose joints are the same or parent and child: never checked against each other."""
    return joint_a == joint_b or model.parents[joint_a] == joint_b or model.parents[joint_b] == joint_a


class CollisionModel:
    """The GeometryModel of arm + attached solids + obstacles, its bodies and collision pairs.

    Attributes:
        robot: the robot (its model and tool frame).
        geometry: the ``pinocchio.GeometryModel``; ``geometry.collisionPairs`` are all pairs.
        bodies: Body per name. pair_bodies: (body a, body b) of each collision pair.
        reach: r_j per joint (m): an upper bound of the distance from joint j's axis of any point
            of any geometry that joint j moves (the global bound, for the OMPL re-planner).
        pair_reach: (pairs x nv) array, the per-pair motion bound of the dense check: for pair k,
            ``pair_reach[k] @ v`` (m/s) bounds how fast the two geometries of the pair can approach
            each other when |qd_j| <= v_j, see :func:`pair_reach`.
        robot_pair: boolean mask over the pairs: both bodies belong to the robot (arm links,
            its fixed base, the tool, the payloads), the self-collision pairs.
    """

    def __init__(self, robot, geometry: pin.GeometryModel, bodies: dict[str, Body], pair_bodies: list[tuple[str, str]]):
        self.robot = robot
        self.geometry = geometry
        self.bodies = bodies
        self.pair_bodies = pair_bodies
        self.reach = _reach(robot.model, geometry)
        self.pair_reach = pair_reach(robot.model, geometry)
        self.robot_pair = np.array([bodies[a].role in ROBOT_ROLES and bodies[b].role in ROBOT_ROLES
                                    for a, b in pair_bodies], dtype=bool)  # fmt: skip

    @classmethod
    def build(
        cls, robot, obstacles: Iterable[Obstacle] = (), attached: Sequence[AttachedSolid] = ()
    ) -> "CollisionModel":
        """Arm (``robot.collision_model()``), `attached` solids (tool and payload shapes, TCP
        frame; those named ``tool`` are the tool, the others payloads by name) and `obstacles`
        (world frame; those with ``surface`` set are surface bodies)."""
        model = robot.model
        geometry = robot.collision_model()
        groups: dict[str, list[int]] = {}
        roles: dict[str, tuple[str, int]] = {}
        for k, obj in enumerate(geometry.geometryObjects):
            frame = model.frames[obj.parentFrame] if obj.parentFrame < len(model.frames) else None
            link = frame.name if frame is not None and frame.type == pin.FrameType.BODY else obj.name.split("/")[0]
            link = _link_of(model, obj.parentJoint, link)
            groups.setdefault(link, []).append(k)
            roles[link] = (ARM, obj.parentJoint)

        tool_id = robot.tool_frame_id
        tool_frame = model.frames[tool_id]
        for solid in attached:
            role = TOOL if solid.name == "tool" else PAYLOAD
            name = body_name(role, solid.name)
            placement = tool_frame.placement * pin.SE3(np.array(solid.rotation), np.array(solid.position))
            k = geometry.addGeometryObject(
                pin.GeometryObject(
                    f"{name}/{len(groups.get(name, []))}", tool_frame.parentJoint, tool_id, placement, solid.geometry()
                )
            )
            groups.setdefault(name, []).append(k)
            roles[name] = (role, tool_frame.parentJoint)
        for obstacle in obstacles:
            role = SURFACE if obstacle.surface is not None else OBSTACLE
            name = body_name(role, obstacle.name)
            placement = pin.SE3(np.array(obstacle.rotation), np.array(obstacle.position))
            k = geometry.addGeometryObject(
                pin.GeometryObject(f"{name}/{len(groups.get(name, []))}", 0, 0, placement, obstacle.geometry())
            )
            groups.setdefault(name, []).append(k)
            roles[name] = (role, 0)

        bodies = {name: Body(name, roles[name][0], roles[name][1], tuple(ids)) for name, ids in groups.items()}
        pair_bodies: list[tuple[str, str]] = []
        names = list(bodies)
        for i, a in enumerate(names):
            for b in names[i + 1 :]:
                if checked(model, bodies[a], bodies[b]):
                    for ga in bodies[a].geometries:
                        for gb in bodies[b].geometries:
                            geometry.addCollisionPair(pin.CollisionPair(ga, gb))
                            pair_bodies.append((a, b))
        return cls(robot, geometry, bodies, pair_bodies)

    def pair_indices(self, body: str) -> list[int]:
        """Indices of the collision pairs that involve `body`."""
        return [k for k, pair in enumerate(self.pair_bodies) if body in pair]

    def self_pair(self, k: int) -> bool:
        """Whether both bodies of pair `k` move (their relative motion is bounded by twice one's)."""
        a, b = self.pair_bodies[k]
        return self.bodies[a].moving and self.bodies[b].moving


def checked(model: pin.Model, a: Body, b: Body) -> bool:
    """The pair rule of the module docstring."""
    if not a.moving and not b.moving:
        return False
    if a.role == ARM and b.role == ARM:
        return not adjacent(model, a.joint, b.joint)
    attached = (TOOL, PAYLOAD)
    if a.role in attached and b.role in attached:
        return False
    if (a.role in attached and b.role == ARM) or (b.role in attached and a.role == ARM):
        return a.joint != b.joint
    return True


def _link_of(model: pin.Model, joint: int, fallback: str) -> str:
    """The name of the link a joint moves: the body frame of that joint (the first one)."""
    for frame in model.frames:
        if frame.parentJoint == joint and frame.type == pin.FrameType.BODY:
            return frame.name
    return fallback


def _bounding_radius(obj: pin.GeometryObject) -> float:
    geometry = obj.geometry
    geometry.computeLocalAABB()
    centre = np.asarray(geometry.aabb_center, dtype=float)
    return float(np.linalg.norm(obj.placement.act(centre))) + float(geometry.aabb_radius)


def _reach(model: pin.Model, geometry: pin.GeometryModel) -> np.ndarray:
    """r_j (m, per velocity index): the farthest any geometry point moved by joint j can be from
    joint j's origin, in any configuration: chain lengths from joint j down to the geometry's
    joint plus the geometry's extent about that joint (an upper bound of the distance from the
    axis)."""
    extent = np.zeros(model.njoints)
    for obj in geometry.geometryObjects:
        extent[obj.parentJoint] = max(extent[obj.parentJoint], _bounding_radius(obj))
    reach = np.zeros(model.njoints)
    for j in range(1, model.njoints):
        best = 0.0
        for k in range(j, model.njoints):
            chain, i = 0.0, k
            while i != j and i > 0:
                chain += float(np.linalg.norm(model.jointPlacements[i].translation))
                i = model.parents[i]
            if i == j:
                best = max(best, chain + extent[k])
        reach[j] = best
    out = np.zeros(model.nv)
    for j in range(1, model.njoints):
        out[model.joints[j].idx_v : model.joints[j].idx_v + model.joints[j].nv] = reach[j]
    return out


def _ancestors(model: pin.Model, joint: int) -> list[int]:
    """joint, its parent, ..., 0 (the universe)."""
    out = [joint]
    while out[-1] != 0:
        out.append(model.parents[out[-1]])
    return out


def _prismatic(joint) -> bool:
    return "P" in joint.shortname().replace("JointModel", "")[:2]


def _chain(model: pin.Model, top: int, joint: int) -> float:
    """An upper bound of the distance from joint `top`'s origin to joint `joint`'s origin (`top`
    an ancestor of `joint`) in any configuration: the placement lengths of the joints below `top`
    down to `joint`, plus the stroke of any prismatic joint among them."""
    chain, i = 0.0, joint
    while i != top:
        chain += float(np.linalg.norm(model.jointPlacements[i].translation))
        if i != joint and _prismatic(model.joints[i]):
            j = model.joints[i]
            chain += float(np.max(np.abs([model.lowerPositionLimit[j.idx_q], model.upperPositionLimit[j.idx_q]])))
        i = model.parents[i]
    if _prismatic(model.joints[joint]) and joint != top:
        j = model.joints[joint]
        chain += float(np.max(np.abs([model.lowerPositionLimit[j.idx_q], model.upperPositionLimit[j.idx_q]])))
    return chain


def pair_reach(model: pin.Model, geometry: pin.GeometryModel) -> np.ndarray:
    """Per collision pair k and velocity index j, c[k, j] (m per rad, or 1 for a prismatic joint)
    such that the distance d_k between the pair's two geometries changes at most at
    ``sum_j c[k, j] |qd_j|``.

    Proof. Let A and B be the pair's geometries, on joints a and b, and c their deepest common
    ancestor (for a serial arm the nearer of a and b to the base; 0 for a fixed obstacle).
    Distances are invariant under rigid motions, so measure them in the frame of joint c's body
    (the world when c = 0). In that frame the pose of A depends only on the joints on the chain
    (c, a] (the joints from c, excluded, down to a) and the pose of B only on (c, b]: the joints
    at and above c move both bodies as one rigid body, they do not change d. A point p of B has
    the velocity sum_{j in (c, b]} qd_j w_j x (p - o_j) (revolute j, axis w_j through o_j; qd_j
    u_j for a prismatic j), so |p'| <= sum_{j in (c, b]} |qd_j| r_j(B) with r_j(B) >= |p - o_j|
    for every configuration: the chain lengths from joint j down to b (``_chain``: by the
    triangle inequality, as revolute joints do not translate their child) plus the bounding
    radius of B about b's origin (``_bounding_radius``). The same for A on (c, a]. If every
    point of A moves at most delta_A and every point of B at most delta_B between two times,
    the (unsigned) distance of the two sets changes at most delta_A + delta_B (the distance is
    1-Lipschitz in each point). So |d(t) - d(s)| <= integral_s^t sum_j c[k, j] |qd_j| <=
    (t - s) sum_j c[k, j] v_j when |qd_j| <= v_j on [s, t], with c[k, j] = r_j(A) [j in (c, a]]
    + r_j(B) [j in (c, b]]. For a self pair with a an ancestor of b (the forearm and wrist 2:
    c = a) only the joints between the two links count, with the reach to B, the farther body;
    for a body on joint b against a fixed obstacle (c = 0) the joints 1 .. b with the reach to
    the body.
    """
    extent = [_bounding_radius(obj) for obj in geometry.geometryObjects]
    out = np.zeros((len(geometry.collisionPairs), model.nv))
    for k, pair in enumerate(geometry.collisionPairs):
        ga, gb = pair.first, pair.second
        a, b = geometry.geometryObjects[ga].parentJoint, geometry.geometryObjects[gb].parentJoint
        up_a, up_b = _ancestors(model, a), _ancestors(model, b)
        common = next(j for j in up_a if j in up_b)
        for g, joint, up in ((ga, a, up_a), (gb, b, up_b)):
            for j in up[: up.index(common)]:
                jm = model.joints[j]
                coefficient = 1.0 if _prismatic(jm) else _chain(model, j, joint) + extent[g]
                out[k, jm.idx_v : jm.idx_v + jm.nv] += coefficient
    return out


__all__ = [
    "ARM",
    "OBSTACLE",
    "PAYLOAD",
    "SURFACE",
    "ROBOT_ROLES",
    "TOOL",
    "Body",
    "CollisionModel",
    "adjacent",
    "checked",
    "pair_reach",
]
