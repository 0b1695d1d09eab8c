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

from forgepath.robots import Robot

from .segment_contact import SegmentContact
from .segment_timing import SegmentTiming
from .surface_patch import SurfacePatch
from .trajectory import Trajectory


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
    """

    robot: Robot
    trajectory: Trajectory
    segments: tuple[SegmentTiming, ...]
    contacts: tuple[SegmentContact | None, ...]
    surfaces: Mapping[str, SurfacePatch] = field(default_factory=dict)

    def __post_init__(self) -> None:
        object.__setattr__(self, "segments", tuple(self.segments))
        object.__setattr__(self, "contacts", tuple(self.contacts))
        object.__setattr__(self, "surfaces", dict(self.surfaces))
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
