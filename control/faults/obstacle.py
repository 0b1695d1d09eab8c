"""An obstacle the plan does not know: a box or a sphere in the cell that the arm or the tool
can hit (MuJoCo contact with every colliding geom of the robot and tool)."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from forgepath.control.faults.window import Fault

OBSTACLE_SHAPES = ("box", "sphere")


@dataclass(frozen=True, kw_only=True)
class UnplannedObstacle(Fault):
    """A rigid solid fixed in the world, present from `at` on (it collides from then; the cell
    must be built with it: ``build_cell(..., obstacles=[...])``).

    Attributes:
        name: a name for the obstacle (the MuJoCo body ``unplanned_<name>``).
        shape: "box" or "sphere".
        size: m; a box's full edge lengths (x, y, z), a sphere's radius (one value).
        position: m, (3,) centre in the world frame.
        rpy: rad, (roll, pitch, yaw) of a box, R = Rz(yaw) Ry(pitch) Rx(roll).
        at: s, when it appears.
    """

    kind: str = field(init=False, default="unplanned_obstacle", repr=False)
    name: str
    shape: str
    size: tuple[float, ...]
    position: tuple[float, float, float]
    rpy: tuple[float, float, float] = (0.0, 0.0, 0.0)

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.shape not in OBSTACLE_SHAPES:
            raise ValueError(f"shape must be one of {', '.join(OBSTACLE_SHAPES)}, got {self.shape!r}")
        size = (float(self.size),) if isinstance(self.size, (int, float)) else tuple(float(v) for v in self.size)
        if len(size) != (3 if self.shape == "box" else 1) or not all(math.isfinite(v) and v > 0 for v in size):
            what = "3 edge lengths" if self.shape == "box" else "one radius"
            raise ValueError(f"a {self.shape}'s size is {what} > 0 m, got {self.size}")
        object.__setattr__(self, "size", size)
        for name in ("position", "rpy"):
            value = tuple(float(v) for v in getattr(self, name))
            if len(value) != 3 or not all(math.isfinite(v) for v in value):
                raise ValueError(f"{name} must be 3 finite values, got {getattr(self, name)}")
            object.__setattr__(self, name, value)
