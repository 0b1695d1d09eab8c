"""CellTask: a planned task of the cell as plain values, what control needs of a plan.

    task = CellTask(robot, trajectory, segments, contacts, surfaces)
    task.contacts[i]        # the contact segment i asks for (None in free motion)
    task.surfaces["die"]    # a SurfacePatch

The face (``forgepath.plan``) builds one from a scenario; the controllers, the reference
generator, the simulated cell and the C export read only these attributes (a
``forgepath.Plan`` has the same ones and carries its ``CellTask`` as ``plan.task``).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field

from forgepath.planning.collision.checker import DEFAULT_CLEARANCE
from forgepath.planning.collision.shapes import AttachedSolid, Obstacle
from forgepath.planning.task.segment_contact import SegmentContact
from forgepath.planning.task.surface_patch import SurfacePatch
from forgepath.planning.timing.segment_timing import SegmentTiming
from forgepath.planning.timing.trajectory import Trajectory
from forgepath.robots import Robot


@dataclass(frozen=True)
class CellTask:
    """A joint trajectory through timed segments, with the contacts they ask for.

    Attributes:
        robot: the robot, its tool frame at the task's TCP.
        trajectory: the joint trajectory (s, rad; ``duration``, ``sample(t)``, ``payload(t)``).
        segments: the timing of each segment, in time order (s from the trajectory start).
        contacts: one entry per entry of `segments`: the contact that segment asks for, or
            None in free motion.
        surfaces: the cell's surfaces by name (world frame); every contact's surface is one.
            Each has a solid behind it (``thickness``; ``planning.collision.surface_solid``).
        obstacles: the cell's other solids by name (``planning.collision.Obstacle``, world frame).
        tool_shapes: the tool's solids (``planning.collision.AttachedSolid``, TCP frame).
        payload_shapes: per payload name, its solids while carried (AttachedSolid, TCP frame).
        carried: one entry per entry of `segments`: the payload carried (name) or None.
        clearance: m, the distance the plan keeps between bodies outside intended contacts.
    """

    robot: Robot
    trajectory: Trajectory
    segments: tuple[SegmentTiming, ...]
    contacts: tuple[SegmentContact | None, ...]
    surfaces: Mapping[str, SurfacePatch] = field(default_factory=dict)
    obstacles: Mapping[str, Obstacle] = field(default_factory=dict)
    tool_shapes: tuple[AttachedSolid, ...] = ()
    payload_shapes: Mapping[str, tuple[AttachedSolid, ...]] = field(default_factory=dict)
    carried: tuple[str | None, ...] | None = None
    clearance: float = DEFAULT_CLEARANCE

    def __post_init__(self) -> None:
        object.__setattr__(self, "segments", tuple(self.segments))
        object.__setattr__(self, "contacts", tuple(self.contacts))
        object.__setattr__(self, "surfaces", dict(self.surfaces))
        object.__setattr__(self, "obstacles", dict(self.obstacles))
        object.__setattr__(self, "tool_shapes", tuple(self.tool_shapes))
        object.__setattr__(self, "payload_shapes", {k: tuple(v) for k, v in self.payload_shapes.items()})
        carried = (None,) * len(self.segments) if self.carried is None else tuple(self.carried)
        object.__setattr__(self, "carried", carried)
        if len(carried) != len(self.segments):
            raise ValueError(f"{len(carried)} carried entries for {len(self.segments)} segments (one per segment)")
        if len(self.contacts) != len(self.segments):
            raise ValueError(f"{len(self.contacts)} contacts for {len(self.segments)} segments (one per segment)")
        for name, patch in self.surfaces.items():
            if patch.name != name:
                raise ValueError(f"surface '{patch.name}' is listed under the name '{name}'")
        for timing, contact in zip(self.segments, self.contacts):
            if contact is not None and contact.surface not in self.surfaces:
                known = ", ".join(self.surfaces) or "none"
                raise ValueError(f"segment '{timing.name}' presses on '{contact.surface}', not a surface ({known})")

    __hash__ = None  # type: ignore[assignment]  # surfaces is a dict


__all__ = ["CellTask"]
