"""SegmentTiming: where one task segment sits in the joint trajectory."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class SegmentTiming:
    """Where one task segment sits in the trajectory.

    Attributes:
        index, name, kind: the segment (index in the task, e.g. the scenario's segment list;
            kind: move, line, arc, via, dwell).
        t_start, t_end: s from the start of the trajectory.
        pieces: indices of its pieces in ``trajectory.pieces``.
        toppra_duration: time-optimal duration without jerk limits (path segments), s.
        path_length: Cartesian path length (path segments), m.
    """

    index: int
    name: str
    kind: str
    t_start: float
    t_end: float
    pieces: tuple[int, ...]
    toppra_duration: float | None = None
    path_length: float | None = None


__all__ = ["SegmentTiming"]
