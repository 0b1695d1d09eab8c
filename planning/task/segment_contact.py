"""SegmentContact: during a segment, the tool presses on a surface with a force profile."""

from __future__ import annotations

import math
from dataclasses import dataclass

from forgepath.planning.task.force_profile import ForceHold, ForceProfile, ForceRamp

DEFAULT_APPROACH_DISTANCE = 0.002  # m (the scenario's default, forgepath.scenario.schema)
MAX_FORCE_FACTOR = 1.5  # default max_force = max(1.5 F, F + 20 N), F the profile's largest force
MAX_FORCE_MARGIN = 20.0  # N


def largest_force(force: ForceProfile) -> float:
    """The largest force a profile asks for, N."""
    return max(force.initial, force.final) if isinstance(force, ForceRamp) else force.value


def force_extremes(force: ForceProfile) -> tuple[float, ...]:
    """The forces a profile passes between, N: a ramp's initial and final (the same once), a
    hold's value. What depends on the force affinely (the joint torque) is largest at them."""
    if isinstance(force, ForceRamp) and force.initial != force.final:
        return (force.initial, force.final)
    return (largest_force(force),)


def default_max_force(force: ForceProfile) -> float:
    """max(1.5 F, F + 20 N), F = largest_force(force): the default bound on the contact force."""
    largest = largest_force(force)
    return max(MAX_FORCE_FACTOR * largest, largest + MAX_FORCE_MARGIN)


@dataclass(frozen=True)
class SegmentContact:
    """The contact a segment asks for.

    The force is along -normal of the surface (world frame); motion tangent to the surface is
    position controlled (the hybrid controller's split).

    Attributes:
        surface: name of the ``SurfacePatch`` pressed on.
        force: the desired normal force, N, over time since the segment start, s.
        max_force: N, the largest contact force allowed, impact included (default
            ``default_max_force(force)``); the planned approach to a contact entered from free
            motion arrives at most at (max_force - force.at(0)) / sqrt(k_e m_eff)
            (``forgepath.planning.timing.impact_speed``).
        approach_distance: m, the last stretch of the approach path planned at that speed.
    """

    surface: str
    force: ForceProfile
    max_force: float | None = None
    approach_distance: float = DEFAULT_APPROACH_DISTANCE

    def __post_init__(self) -> None:
        if not isinstance(self.force, (ForceRamp, ForceHold)):
            raise TypeError(f"force must be a ForceRamp or ForceHold, got {self.force!r}")
        max_force = default_max_force(self.force) if self.max_force is None else float(self.max_force)
        if not (math.isfinite(max_force) and max_force >= largest_force(self.force)):
            raise ValueError(f"max_force must be finite and >= the profile's largest force "
                             f"{largest_force(self.force)} N, got {max_force}")  # fmt: skip
        object.__setattr__(self, "max_force", max_force)
        distance = float(self.approach_distance)
        if not (math.isfinite(distance) and distance > 0.0):
            raise ValueError(f"approach_distance must be > 0 m, got {distance}")
        object.__setattr__(self, "approach_distance", distance)


__all__ = ["SegmentContact", "default_max_force", "largest_force"]
