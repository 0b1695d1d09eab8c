"""Trajectory: a whole task as pieces concatenated in time, continuous in q and qd.

Pieces:
    PathPiece    follows a joint path q(s) with a time scaling s(t) (TOPP-RA's, or the
                 jerk-limited re-timing's).
    RuckigPiece  a jerk-limited joint-space motion computed by Ruckig (moves, stops, rejoins).
                 It keeps the inputs of that calculation (RuckigInput), so that it pickles:
                 unpickling computes the same trajectory again.
    Dwell        stands still for a while (e.g. while a ladle pours).

Every piece carries the payload it holds as two 10-vectors of Pinocchio dynamic parameters
(``[m, m c, I_origin]`` in the tool frame): the payload at its start and at its end, varying
linearly in time in between (a pouring ladle loses mass at a steady rate). Times are in s,
joint quantities in rad, rad/s, rad/s^2, rad/s^3.
"""

from __future__ import annotations

from dataclasses import dataclass, field, fields
from typing import TYPE_CHECKING, Protocol, runtime_checkable

import numpy as np
from scipy.interpolate import PPoly

from forgepath.planning.timing.constraints import ToolSpeedCap
from forgepath.planning.timing.inverse_dynamics import PAYLOAD_SIZE, payload_parameters

if TYPE_CHECKING:
    import ruckig

    from forgepath.planning.timing.report import PieceReport

CONTINUITY_TOLERANCE = 1e-6  # rad and rad/s: largest jump of q or qd accepted between pieces


@runtime_checkable
class Piece(Protocol):
    """What a Trajectory needs from a piece. Times are local: 0 <= t <= duration."""

    kind: str
    payload_start: np.ndarray
    payload_end: np.ndarray
    tool_speed_cap: ToolSpeedCap | None
    contact_forces: tuple[np.ndarray, ...]  # N, world axes, on the tool at the TCP: its extremes

    @property
    def duration(self) -> float: ...

    def sample(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """q, qd, qdd, each (len(t), n)."""
        ...

    def jerk(self, t: np.ndarray) -> np.ndarray | None:
        """Joint jerk (len(t), n), or None where the piece does not limit jerk."""
        ...


def _payload_pair(start, end) -> tuple[np.ndarray, np.ndarray]:
    start = payload_parameters(start)
    return start, (start.copy() if end is None else payload_parameters(end))


def path_derivative(path, s: np.ndarray, order: int) -> np.ndarray:
    """d^order q / ds^order of a toppra-style path (callable as ``path(s, order)``).

    toppra's SplineInterpolator stops at order 2; the third derivative (for jerk) then comes
    from the spline itself when it is one, or from central differences of the second.
    """
    try:
        return path(s, order)
    except ValueError:
        if order != 3:
            raise
    spline = getattr(path, "cspldd", None)
    if spline is not None and hasattr(spline, "derivative"):
        return spline.derivative()(s)
    lo, hi = path.path_interval
    h = 1e-5 * (hi - lo)
    a = np.clip(s - h, lo, hi)
    b = np.clip(s + h, lo, hi)
    return (path(b, 2) - path(a, 2)) / (b - a)[:, None]


def path_breakpoints(path) -> np.ndarray:
    """Where the path's own pieces meet (spline knots) inside its interval; empty if unknown.

    q'' of a cubic spline has corners there (q''' jumps), so joint acceleration and torque can
    peak exactly at a breakpoint: grids and dense checks include them.
    """
    lo, hi = path.path_interval
    x = getattr(getattr(path, "cspl", None), "x", None)
    if x is None:
        waypoints = getattr(path, "waypoints", None)
        x = waypoints[0] if isinstance(waypoints, tuple) else np.zeros(0)
    x = np.unique(np.asarray(x, dtype=float))
    return x[(x > lo) & (x < hi)]


@dataclass(frozen=True, eq=False)
class PathPiece:
    """Follows the joint path q(s) with the time scaling s(t).

    Attributes:
        path: toppra-style geometric path over s in ``path.path_interval``.
        time_scaling: s(t) as a scipy piecewise polynomial over [0, duration] (C^1 and
            piecewise quadratic from TOPP-RA, C^2 piecewise quintic when jerk-limited).
        gridpoints: the path positions s_i the time scaling was solved on (its breakpoints
            are their times).
        jerk_limited: whether joint jerk is bounded (then ``jerk`` returns it).
    """

    path: object
    time_scaling: PPoly
    gridpoints: np.ndarray
    payload_start: np.ndarray = field(default_factory=lambda: np.zeros(PAYLOAD_SIZE))
    payload_end: np.ndarray | None = None
    tool_speed_cap: ToolSpeedCap | None = None
    contact_forces: tuple[np.ndarray, ...] = ()
    jerk_limited: bool = False
    report: "PieceReport | None" = None
    kind: str = "path"

    def __post_init__(self) -> None:
        start, end = _payload_pair(self.payload_start, self.payload_end)
        object.__setattr__(self, "payload_start", start)
        object.__setattr__(self, "payload_end", end)
        object.__setattr__(self, "_ds", self.time_scaling.derivative(1))
        object.__setattr__(self, "_dds", self.time_scaling.derivative(2))
        object.__setattr__(self, "_ddds", self.time_scaling.derivative(3))

    @classmethod
    def from_gridpoint_speeds(cls, path, gridpoints: np.ndarray, sdot: np.ndarray, **kwargs) -> "PathPiece":
        """TOPP-RA's output: path speeds sdot_i at grid points s_i, constant path acceleration
        u_i = (sdot_i+1^2 - sdot_i^2) / (2 (s_i+1 - s_i)) in between (toppra's
        ParametrizeConstAccel, here as a vectorised scipy PPoly)."""
        s = np.asarray(gridpoints, dtype=float)
        sd = np.asarray(sdot, dtype=float)
        ds = np.diff(s)
        mean_speed = sd[:-1] + sd[1:]
        if np.any(mean_speed <= 0):
            raise ValueError("path speed is zero on a whole grid interval: the time scaling is undefined")
        dt = 2.0 * ds / mean_speed
        u = (sd[1:] ** 2 - sd[:-1] ** 2) / (2.0 * ds)
        breaks = np.concatenate([[0.0], np.cumsum(dt)])
        coefficients = np.vstack([u / 2.0, sd[:-1], s[:-1]])
        return cls(path=path, time_scaling=PPoly(coefficients, breaks), gridpoints=s, **kwargs)

    @property
    def duration(self) -> float:
        return float(self.time_scaling.x[-1])

    @property
    def grid_times(self) -> np.ndarray:
        """Times at which the piece passes its grid points, s."""
        return np.asarray(self.time_scaling.x)

    def time_at(self, s: np.ndarray) -> np.ndarray:
        """Local times at which the piece passes path positions s (s increases with t)."""
        s = np.atleast_1d(np.asarray(s, dtype=float))
        knots_t = self.grid_times
        t = np.interp(s, self.time_scaling(knots_t), knots_t)
        for _ in range(8):  # Newton on s(t) = s from the piecewise linear guess
            speed = self._ds(t)
            step = np.where(speed > 1e-12, (self.time_scaling(t) - s) / np.maximum(speed, 1e-12), 0.0)
            t = np.clip(t - step, 0.0, self.duration)
        return t

    def path_state(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """s, sdot, sddot at local times t."""
        t = np.clip(np.atleast_1d(np.asarray(t, dtype=float)), 0.0, self.duration)
        lo, hi = self.path.path_interval
        return np.clip(self.time_scaling(t), lo, hi), self._ds(t), self._dds(t)

    def sample(self, t):
        s, sd, sdd = self.path_state(t)
        dq, ddq = self.path(s, 1), self.path(s, 2)
        return self.path(s), dq * sd[:, None], ddq * sd[:, None] ** 2 + dq * sdd[:, None]

    def jerk(self, t):
        if not self.jerk_limited:
            return None
        s, sd, sdd = self.path_state(t)
        sddd = self._ddds(np.clip(np.atleast_1d(t), 0.0, self.duration))
        dq, ddq, dddq = self.path(s, 1), self.path(s, 2), path_derivative(self.path, s, 3)
        return dddq * sd[:, None] ** 3 + 3.0 * ddq * (sd * sdd)[:, None] + dq * sddd[:, None]


_RUCKIG_VECTORS = ("current_position", "current_velocity", "current_acceleration", "target_position",
                   "target_velocity", "target_acceleration", "max_velocity", "max_acceleration", "max_jerk",
                   "min_position", "max_position")  # fmt: skip
_RUCKIG_OPTIONAL_VECTORS = ("min_velocity", "min_acceleration")
_RUCKIG_ENUMS = {"control_interface": "ControlInterface", "synchronization": "Synchronization",
                 "duration_discretization": "DurationDiscretization"}  # fmt: skip
_RUCKIG_PER_DOF_ENUMS = {"per_dof_control_interface": "ControlInterface", "per_dof_synchronization": "Synchronization"}


@dataclass(frozen=True)
class RuckigInput:
    """The inputs of one Ruckig calculation as plain values (what a ``ruckig.InputParameter``
    holds, which does not pickle): enough to compute the same trajectory again.

    Vectors are tuples of floats (one entry per joint; rad, rad/s, rad/s^2, rad/s^3), the
    enumerations are their member names (``control_interface="Velocity"``), None where
    Ruckig's value is unset. Intermediate waypoints are not kept (forgepath uses none).
    """

    current_position: tuple[float, ...]
    current_velocity: tuple[float, ...]
    current_acceleration: tuple[float, ...]
    target_position: tuple[float, ...]
    target_velocity: tuple[float, ...]
    target_acceleration: tuple[float, ...]
    max_velocity: tuple[float, ...]
    max_acceleration: tuple[float, ...]
    max_jerk: tuple[float, ...]
    min_position: tuple[float, ...]
    max_position: tuple[float, ...]
    min_velocity: tuple[float, ...] | None = None
    min_acceleration: tuple[float, ...] | None = None
    enabled: tuple[bool, ...] | None = None
    minimum_duration: float | None = None
    control_interface: str = "Position"
    synchronization: str = "Time"
    duration_discretization: str = "Continuous"
    per_dof_control_interface: tuple[str, ...] | None = None
    per_dof_synchronization: tuple[str, ...] | None = None

    @classmethod
    def of(cls, inp: "ruckig.InputParameter") -> "RuckigInput":
        """The plain values of `inp`.

        Raises:
            ValueError: `inp` has intermediate waypoints (not kept).
        """
        if len(inp.intermediate_positions):
            raise ValueError("RuckigInput does not keep intermediate waypoints")
        values: dict = {name: tuple(float(x) for x in getattr(inp, name)) for name in _RUCKIG_VECTORS}
        for name in _RUCKIG_OPTIONAL_VECTORS:
            value = getattr(inp, name)
            values[name] = None if value is None else tuple(float(x) for x in value)
        values["enabled"] = tuple(bool(x) for x in inp.enabled)
        values["minimum_duration"] = None if inp.minimum_duration is None else float(inp.minimum_duration)
        for name in _RUCKIG_ENUMS:
            values[name] = getattr(inp, name).name
        for name in _RUCKIG_PER_DOF_ENUMS:
            value = getattr(inp, name)
            values[name] = None if value is None else tuple(member.name for member in value)
        return cls(**values)

    @property
    def degrees_of_freedom(self) -> int:
        return len(self.current_position)

    def parameter(self) -> "ruckig.InputParameter":
        """A new ``ruckig.InputParameter`` with these values."""
        import ruckig

        inp = ruckig.InputParameter(self.degrees_of_freedom)
        for name in (*_RUCKIG_VECTORS, *_RUCKIG_OPTIONAL_VECTORS, "enabled"):
            value = getattr(self, name)
            if value is not None:
                setattr(inp, name, list(value))
        inp.minimum_duration = self.minimum_duration
        for name, enum in _RUCKIG_ENUMS.items():
            setattr(inp, name, getattr(ruckig, enum).__members__[getattr(self, name)])
        for name, enum in _RUCKIG_PER_DOF_ENUMS.items():
            value = getattr(self, name)
            if value is not None:
                setattr(inp, name, [getattr(ruckig, enum).__members__[member] for member in value])
        return inp

    def calculate(self) -> "ruckig.Trajectory":
        """Ruckig's trajectory for these inputs (Ruckig is deterministic: the same inputs give
        the same trajectory).

        Raises:
            RuntimeError: Ruckig finds none.
        """
        import ruckig

        trajectory = ruckig.Trajectory(self.degrees_of_freedom)
        try:
            result = ruckig.Ruckig(self.degrees_of_freedom).calculate(self.parameter(), trajectory)
        except ruckig.RuckigError as error:
            raise RuntimeError(f"Ruckig: {str(error).strip()}") from None
        if result not in (ruckig.Result.Working, ruckig.Result.Finished):
            raise RuntimeError(f"Ruckig: {result}")
        return trajectory


@dataclass(frozen=True, eq=False)
class RuckigPiece:
    """A Ruckig trajectory in joint space (jerk-limited, time-optimal for its limits).

    Attributes:
        trajectory: the ``ruckig.Trajectory``.
        limits: the kinematic limits it was computed with (after torque scaling), a
            ``MotionLimits``.
        inputs: the inputs Ruckig computed `trajectory` from (a :class:`RuckigInput`), or
            None. With them the piece pickles: the trajectory (which does not) is left out
            and computed again from them when unpickled, to the same duration (checked) and
            the same samples. Without them pickling raises TypeError.
    """

    trajectory: "ruckig.Trajectory"
    limits: object = None
    payload_start: np.ndarray = field(default_factory=lambda: np.zeros(PAYLOAD_SIZE))
    payload_end: np.ndarray | None = None
    tool_speed_cap: ToolSpeedCap | None = None
    contact_forces: tuple[np.ndarray, ...] = ()
    report: "PieceReport | None" = None
    kind: str = "ruckig"
    inputs: RuckigInput | None = None

    def __post_init__(self) -> None:
        start, end = _payload_pair(self.payload_start, self.payload_end)
        object.__setattr__(self, "payload_start", start)
        object.__setattr__(self, "payload_end", end)

    def __reduce__(self):
        if self.inputs is None:
            raise TypeError(
                f"cannot pickle this RuckigPiece ({self.kind}): it holds a ruckig.Trajectory without the inputs "
                "it was computed from (RuckigPiece(..., inputs=RuckigInput.of(input_parameter)))"
            )
        state = {f.name: getattr(self, f.name) for f in fields(self) if f.name != "trajectory"}
        return _unpickle_ruckig_piece, (state, self.duration)

    @property
    def duration(self) -> float:
        return float(self.trajectory.duration)

    def sample(self, t):
        t = np.clip(np.atleast_1d(np.asarray(t, dtype=float)), 0.0, self.duration)
        states = [self.trajectory.at_time(float(x)) for x in t]
        q, qd, qdd = (np.array([state[k] for state in states], dtype=float) for k in range(3))
        return q, qd, qdd

    def jerk(self, t, step: float = 1e-6):
        """Central differences of the acceleration. Ruckig's acceleration is piecewise linear,
        so a difference quotient never exceeds the largest jerk (mean value theorem): this
        check can only under-report a jerk spike narrower than `step`, which Ruckig has not."""
        t = np.atleast_1d(np.asarray(t, dtype=float))
        a = np.clip(t - step, 0.0, self.duration)
        b = np.clip(t + step, 0.0, self.duration)
        _, _, acc_a = self.sample(a)
        _, _, acc_b = self.sample(b)
        return (acc_b - acc_a) / (b - a)[:, None]


@dataclass(frozen=True, eq=False)
class Dwell:
    """Standing still at `position` (rad) for `duration` (s), payload possibly changing."""

    position: np.ndarray
    duration: float
    payload_start: np.ndarray = field(default_factory=lambda: np.zeros(PAYLOAD_SIZE))
    payload_end: np.ndarray | None = None
    tool_speed_cap: ToolSpeedCap | None = None
    contact_forces: tuple[np.ndarray, ...] = ()
    report: "PieceReport | None" = None
    kind: str = "dwell"

    def __post_init__(self) -> None:
        if not self.duration >= 0:
            raise ValueError(f"dwell duration must be >= 0 s, got {self.duration}")
        object.__setattr__(self, "position", np.asarray(self.position, dtype=float).reshape(-1))
        start, end = _payload_pair(self.payload_start, self.payload_end)
        object.__setattr__(self, "payload_start", start)
        object.__setattr__(self, "payload_end", end)

    def sample(self, t):
        m = len(np.atleast_1d(t))
        zeros = np.zeros((m, len(self.position)))
        return np.tile(self.position, (m, 1)), zeros, zeros.copy()

    def jerk(self, t):
        return np.zeros((len(np.atleast_1d(t)), len(self.position)))


def _unpickle_ruckig_piece(state: dict, duration: float) -> RuckigPiece:
    """A pickled RuckigPiece: its trajectory computed again from its inputs."""
    trajectory = state["inputs"].calculate()
    if trajectory.duration != duration:
        raise ValueError(
            f"Ruckig computed a {trajectory.duration!r} s trajectory from the inputs of a pickled {duration!r} s "
            f"{state['kind']} piece: another Ruckig version than the one that pickled it?"
        )
    return RuckigPiece(trajectory, **state)


def piece_payload(piece: Piece, t: np.ndarray) -> np.ndarray:
    """The 10 payload parameters (len(t), 10) a piece carries at local times t."""
    t = np.atleast_1d(np.asarray(t, dtype=float))
    fraction = np.clip(t / piece.duration, 0.0, 1.0) if piece.duration > 0 else np.zeros_like(t)
    return piece.payload_start + fraction[:, None] * (piece.payload_end - piece.payload_start)


@dataclass(frozen=True, eq=False)
class Trajectory:
    """Pieces one after the other in time; q and qd are continuous across their boundaries.

    Raises ValueError if a piece does not start where (position and velocity) the previous
    one ended, to within CONTINUITY_TOLERANCE.
    """

    pieces: tuple[Piece, ...]

    def __post_init__(self) -> None:
        pieces = tuple(self.pieces)
        if not pieces:
            raise ValueError("a trajectory needs at least one piece")
        object.__setattr__(self, "pieces", pieces)
        starts = np.concatenate([[0.0], np.cumsum([p.duration for p in pieces])])
        object.__setattr__(self, "_starts", starts)
        for k in range(1, len(pieces)):
            q0, qd0, _ = pieces[k - 1].sample(np.array([pieces[k - 1].duration]))
            q1, qd1, _ = pieces[k].sample(np.array([0.0]))
            jump_q = float(np.max(np.abs(q1 - q0)))
            jump_qd = float(np.max(np.abs(qd1 - qd0)))
            if jump_q > CONTINUITY_TOLERANCE or jump_qd > CONTINUITY_TOLERANCE:
                raise ValueError(
                    f"piece {k} ({pieces[k].kind}) does not continue piece {k - 1} ({pieces[k - 1].kind}): "
                    f"jump of {jump_q:.3g} rad in q, {jump_qd:.3g} rad/s in qd"
                )

    @property
    def duration(self) -> float:
        return float(self._starts[-1])

    @property
    def start_times(self) -> np.ndarray:
        """Time at which each piece starts, s (plus the end time last)."""
        return self._starts.copy()

    def piece_index(self, t: np.ndarray) -> np.ndarray:
        """Index of the piece that plays at each time t (a boundary belongs to the later piece)."""
        t = np.atleast_1d(np.asarray(t, dtype=float))
        return np.clip(np.searchsorted(self._starts, t, side="right") - 1, 0, len(self.pieces) - 1)

    def _by_piece(self, t, evaluate):
        t = np.clip(np.atleast_1d(np.asarray(t, dtype=float)), 0.0, self.duration)
        index = self.piece_index(t)
        outputs = None
        for k in np.unique(index):
            mask = index == k
            values = evaluate(self.pieces[k], t[mask] - self._starts[k])
            if outputs is None:
                outputs = [np.zeros((len(t), *np.shape(v)[1:])) for v in values]
            for out, v in zip(outputs, values):
                out[mask] = v
        return outputs

    def sample(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """q, qd, qdd (len(t), n) at times t (s, clipped to [0, duration])."""
        return tuple(self._by_piece(t, lambda piece, local: piece.sample(local)))

    def payload(self, t: np.ndarray) -> np.ndarray:
        """The 10 payload parameters (len(t), 10) carried at times t."""
        return self._by_piece(t, lambda piece, local: (piece_payload(piece, local),))[0]
