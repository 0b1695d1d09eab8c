"""When a fault acts: from a start time, for a duration or for the rest of the run."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

TIME_TOLERANCE = 1e-9  # s


def _check_time(name: str, value: float) -> None:
    if not (math.isfinite(value) and value >= 0.0):
        raise ValueError(f"{name} must be a finite time >= 0 s, got {value}")


@dataclass(frozen=True, kw_only=True)
class Fault:
    """Base of every fault: it starts at `at`.

    Attributes:
        at: s, simulated time at which the fault starts (0: from the start of the run).
    """

    kind: str = field(init=False, default="fault", repr=False)
    at: float = 0.0

    def __post_init__(self) -> None:
        _check_time("at", self.at)

    @property
    def end(self) -> float:
        """s, when the fault stops acting (inf: it lasts until the end of the run)."""
        return math.inf

    def active(self, t: float) -> bool:
        """Whether the fault's window holds time `t` (s): at <= t < end, to TIME_TOLERANCE (a
        control step at k dt = 0.15 s is at 0.1 + 0.05 s, whatever the rounding)."""
        return self.at - TIME_TOLERANCE <= t < self.end - TIME_TOLERANCE

    def parameters(self) -> dict[str, Any]:
        """The fault's own parameters (SI), for reports (metrics.json)."""
        skip = {"kind", "at", "duration"}
        out: dict[str, Any] = {}
        for name in self.__dataclass_fields__:
            if name in skip:
                continue
            value = getattr(self, name)
            out[name] = list(value) if isinstance(value, tuple) else value
        return out


@dataclass(frozen=True, kw_only=True)
class WindowedFault(Fault):
    """A fault acting over a time window.

    Attributes:
        at: s, start of the window.
        duration: s, length of the window; None: until the end of the run.
    """

    duration: float | None = None

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.duration is not None and not (math.isfinite(self.duration) and self.duration > 0.0):
            raise ValueError(f"duration must be a finite time > 0 s or None, got {self.duration}")

    @property
    def end(self) -> float:
        return math.inf if self.duration is None else self.at + self.duration
