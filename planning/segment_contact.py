"""SegmentContact: during a segment, the tool presses on a surface with a force profile."""

from __future__ import annotations

from dataclasses import dataclass

from .force_profile import ForceHold, ForceProfile, ForceRamp


@dataclass(frozen=True)
class SegmentContact:
    """The contact a segment asks for.

    The force is along -normal of the surface (world frame); motion tangent to the surface is
    position controlled (the hybrid controller's split).

    Attributes:
        surface: name of the ``SurfacePatch`` pressed on.
        force: the desired normal force, N, over time since the segment start, s.
    """

    surface: str
    force: ForceProfile

    def __post_init__(self) -> None:
        if not isinstance(self.force, (ForceRamp, ForceHold)):
            raise TypeError(f"force must be a ForceRamp or ForceHold, got {self.force!r}")


__all__ = ["SegmentContact"]
