"""What a trajectory uses of its limits, per piece and overall, as plain JSON-ready values.

``PieceReport.to_dict()`` / ``TrajectoryReport.to_dict()`` give dicts of floats, strings and
lists only, ready for ``json.dump``.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field, replace

import numpy as np

import forgepath.robots as fr
from forgepath.planning.timing.constraints import (
    ACCELERATION,
    JERK,
    TOOL_ANGULAR_SPEED,
    TOOL_LINEAR_SPEED,
    TORQUE,
    VELOCITY,
)
from forgepath.planning.timing.inverse_dynamics import InverseDynamics
from forgepath.planning.timing.trajectory import Trajectory
from forgepath.planning.timing.verify import DEFAULT_SAMPLES, LimitUsage, piece_usage

NONE_ACTIVE = "none"
# A constraint counts as active on a grid interval where the trajectory uses at least this
# fraction of its limit there (TOPP-RA rides one limit or another on every interval; the
# tolerance absorbs the safety margin and the variation inside an interval).
ACTIVE_THRESHOLD = 0.98


@dataclass(frozen=True)
class ActiveSpan:
    """Consecutive grid intervals of a path piece on which the same constraint is active.

    Attributes:
        constraint: velocity, acceleration, torque, tool_speed, jerk, or none.
        s_start, s_end: path positions (m of tool arc length on Cartesian paths).
        t_start, t_end: times from the start of the piece, s.
    """

    constraint: str
    s_start: float
    s_end: float
    t_start: float
    t_end: float


@dataclass(frozen=True)
class SolveStats:
    """How a path piece was obtained.

    Attributes:
        iterations: solves of the time parametrization (1 = the first was kept).
        gridpoints: grid points of the final solve.
        reference_duration: duration of plain TOPP-RA on the initial grid with the nominal
            limits, s (the time-optimal reference the result is compared with).
        stage_seconds: wall time per stage (e.g. constraints, solve, verify), s.
    """

    iterations: int
    gridpoints: int
    reference_duration: float
    stage_seconds: dict[str, float] = field(default_factory=dict)


@dataclass(frozen=True)
class PieceReport:
    """Peak usage of each limit by one piece (|value| / limit, per joint), and which constraint
    is active where along a path piece.

    ``peak_jerk_ratio`` is None for pieces that do not limit jerk (TOPP-RA's path acceleration
    jumps at its grid points) or when no jerk limit was given; tool speed ratios are 0 on
    pieces without a tool speed cap.
    """

    kind: str
    duration: float
    peak_velocity_ratio: tuple[float, ...]
    peak_acceleration_ratio: tuple[float, ...]
    peak_torque_ratio: tuple[float, ...]
    peak_jerk_ratio: tuple[float, ...] | None
    peak_tool_linear_speed_ratio: float
    peak_tool_angular_speed_ratio: float
    active_per_interval: tuple[str, ...] = ()
    active_spans: tuple[ActiveSpan, ...] = ()
    stats: SolveStats | None = None

    @property
    def max_ratio(self) -> float:
        return max(
            max(self.peak_velocity_ratio),
            max(self.peak_acceleration_ratio),
            max(self.peak_torque_ratio),
            max(self.peak_jerk_ratio or (0.0,)),
            self.peak_tool_linear_speed_ratio,
            self.peak_tool_angular_speed_ratio,
        )

    def active_constraints(self) -> set[str]:
        """The constraints active somewhere along the piece."""
        return {span.constraint for span in self.active_spans} - {NONE_ACTIVE}

    def to_dict(self) -> dict:
        return asdict(self)


@dataclass(frozen=True)
class TrajectoryReport:
    """Peak usage of each limit over a whole trajectory (jerk: over the pieces that limit it),
    and the report of each piece."""

    duration: float
    pieces: tuple[PieceReport, ...]
    peak_velocity_ratio: tuple[float, ...]
    peak_acceleration_ratio: tuple[float, ...]
    peak_torque_ratio: tuple[float, ...]
    peak_jerk_ratio: tuple[float, ...] | None
    peak_tool_linear_speed_ratio: float
    peak_tool_angular_speed_ratio: float

    @property
    def max_ratio(self) -> float:
        return max(p.max_ratio for p in self.pieces)

    def to_dict(self) -> dict:
        return asdict(self)


def _floats(values: np.ndarray) -> tuple[float, ...]:
    return tuple(float(v) for v in np.atleast_1d(values))


def active_spans(active: tuple[str, ...], gridpoints: np.ndarray, grid_times: np.ndarray) -> tuple[ActiveSpan, ...]:
    """Merge consecutive grid intervals with the same active constraint."""
    spans: list[ActiveSpan] = []
    start = 0
    for i in range(1, len(active) + 1):
        if i == len(active) or active[i] != active[start]:
            spans.append(
                ActiveSpan(
                    active[start],
                    float(gridpoints[start]),
                    float(gridpoints[i]),
                    float(grid_times[start]),
                    float(grid_times[i]),
                )
            )
            start = i
    return tuple(spans)


def piece_report(
    kind: str,
    duration: float,
    usage: LimitUsage,
    active_per_interval: tuple[str, ...] = (),
    gridpoints: np.ndarray | None = None,
    grid_times: np.ndarray | None = None,
    stats: SolveStats | None = None,
    jerk_checked: bool = False,
) -> PieceReport:
    """A PieceReport from the dense usage of a piece (and, for path pieces, its active map);
    `jerk_checked`: the usage includes the piece's jerk against a jerk limit."""
    spans = () if gridpoints is None else active_spans(active_per_interval, gridpoints, grid_times)
    return PieceReport(
        kind=kind,
        duration=float(duration),
        peak_velocity_ratio=_floats(usage.peak(VELOCITY)),
        peak_acceleration_ratio=_floats(usage.peak(ACCELERATION)),
        peak_torque_ratio=_floats(usage.peak(TORQUE)),
        peak_jerk_ratio=_floats(usage.peak(JERK)) if jerk_checked else None,
        peak_tool_linear_speed_ratio=float(np.max(usage.peak(TOOL_LINEAR_SPEED))),
        peak_tool_angular_speed_ratio=float(np.max(usage.peak(TOOL_ANGULAR_SPEED))),
        active_per_interval=tuple(active_per_interval),
        active_spans=spans,
        stats=stats,
    )


def trajectory_report(
    robot: fr.Robot,
    trajectory: Trajectory,
    samples: int = DEFAULT_SAMPLES,
    jerk_max: np.ndarray | None = None,
) -> TrajectoryReport:
    """Re-sample the whole trajectory densely and report per piece and overall.

    Per-piece peaks come from this sampling (so they are comparable across pieces); the active
    constraint map and solve statistics come from each piece's own report, when it has one.
    """
    dynamics = InverseDynamics(robot)
    t = np.linspace(0.0, trajectory.duration, samples)
    index = trajectory.piece_index(t)
    starts = trajectory.start_times
    reports, usages, jerk_usages = [], [], []
    for k, piece in enumerate(trajectory.pieces):
        local = np.concatenate([t[index == k] - starts[k], [0.0, piece.duration]])
        usage = piece_usage(robot, piece, local, jerk_max, dynamics, time_offset=starts[k])
        usages.append(usage)
        jerk_checked = jerk_max is not None and piece.jerk(np.zeros(1)) is not None
        if jerk_checked:
            jerk_usages.append(usage.jerk)
        fresh = piece_report(piece.kind, piece.duration, usage, jerk_checked=jerk_checked)
        own = getattr(piece, "report", None)
        if own is not None:
            fresh = replace(
                fresh, active_per_interval=own.active_per_interval, active_spans=own.active_spans, stats=own.stats
            )
        reports.append(fresh)
    total = LimitUsage.concatenate(usages)
    return TrajectoryReport(
        duration=trajectory.duration,
        pieces=tuple(reports),
        peak_velocity_ratio=_floats(total.peak(VELOCITY)),
        peak_acceleration_ratio=_floats(total.peak(ACCELERATION)),
        peak_torque_ratio=_floats(total.peak(TORQUE)),
        peak_jerk_ratio=_floats(np.max(np.concatenate(jerk_usages), axis=0)) if jerk_usages else None,
        peak_tool_linear_speed_ratio=float(np.max(total.peak(TOOL_LINEAR_SPEED))),
        peak_tool_angular_speed_ratio=float(np.max(total.peak(TOOL_ANGULAR_SPEED))),
    )
