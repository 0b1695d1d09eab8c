"""Where a protective stop from any moment of a plan takes the arm, checked before it runs.

    envelope = check_stop_envelope(task, checker)      # planning's CellTask and CollisionChecker
    envelope.min_clearance, envelope.joint_overrun, envelope.problems()

A stop (a supervision event, the cell's safety input) brakes every joint from the state it
meets to rest along its own jerk-limited profile: the C step's ``fp_stop_plan``, sampled by
``fp_stop_sample_times`` of the controller's library, so the path checked is the one the
controller commands. The joints stop one by one, so the arm leaves the planned path: at 0.1 s
into the deburring plan's first move, a stop takes the tool 0.25 m on. Stops start every
`spacing` s of each segment that moves in free motion; each one's braking is checked against
the joint ranges and, unless the distances at its start leave more room than its joints' travel
can close (``CollisionModel.pair_reach`` times each joint's travel: the dense check's own
bound; the distances at the last start computed, less what the motion since can have closed,
where that suffices), densely against the cell with the plan's clearance and the payload
carried there.

Not covered: stops in a contact segment, whose retraction (along the normal, off the surface,
a few mm) comes first and whose braking from the pressing speed is short; the tracking error
of the stop (millimetres). The stop's limits are those of `settings` (the controller's
``HybridSettings.fallback``; ``forgepath.simulate`` checks again with a controller's own when they
differ from the plan's).
"""

from __future__ import annotations

import ctypes
import time
from dataclasses import dataclass, field

import numpy as np

from forgepath.control.hybrid.fallback import FallbackSettings, stop_limits
from forgepath.control.hybrid.step_status import STOP_PROFILE_FIELDS
from forgepath.planning.collision.trajectory_check import CheckWindow, check_trajectory

DEFAULT_SPACING = 0.01  # s between the stops checked (the plan's speeds move the tool <= 10 mm in it)
MOVING = 1e-3  # rad/s: a state slower than this on every joint stops where it is
PROFILE_SAMPLES = 16  # samples of a braking for its joints' travel and the joint ranges


class _Profile(ctypes.Structure):
    _fields_ = [(name, ctypes.c_double) for name in STOP_PROFILE_FIELDS]  # fp_stop_profile, from the header


class Braking:
    """Every joint's braking from one state to rest (``duration`` s): a trajectory whose
    ``sample(t)`` gives (q, qd, qdd), each (len(t), n), as the collision check asks.

    Args:
        library: the controller's ctypes library, bound (``ControllerBinding.lib``).
        q, qd, qdd: the state the stop meets (rad, rad/s, rad/s^2).
        limits: the stop's velocity, acceleration and jerk limits (``fallback.stop_limits``).
    """

    def __init__(self, library, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray, limits) -> None:
        self._sample = library.fp_stop_sample_times
        self.profiles = [_Profile() for _ in range(len(q))]
        for j, profile in enumerate(self.profiles):
            values = (q[j], qd[j], qdd[j], limits[0][j], limits[1][j], limits[2][j])
            status = library.fp_stop_plan(*(float(v) for v in values), ctypes.byref(profile))
            if status != 0:
                raise ValueError(f"fp_stop_plan refused joint {j + 1}'s state or limits (status {status})")
        self.duration = max(p.duration for p in self.profiles)
        self._addresses = [ctypes.addressof(p) for p in self.profiles]

    def sample(self, t) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        t = np.ascontiguousarray(np.atleast_1d(t), dtype=float)
        n = len(self.profiles)
        out = np.zeros((len(t), n, 3))  # [q, v, a] of joint j at t[k]: out[k, j]
        for j, address in enumerate(self._addresses):
            self._sample(address, t.ctypes.data, len(t), 3 * n, out.ctypes.data + 8 * 3 * j)
        return out[..., 0], out[..., 1], out[..., 2]


@dataclass(frozen=True)
class StopEnvelope:
    """What the stops from a plan's free motion do.

    Attributes:
        stops: stops checked.
        start_times, clearances: per stop checked densely (the others kept more room than they
            could close), its start (s) and the least distance between checked bodies while it
            brakes (m).
        segment, body_a, body_b: where the stop that came closest started, and the pair.
        required: m, the clearance asked for (the plan's).
        joint_overrun: rad, the farthest any braking goes past a joint's range (<= 0: within
            it by that much), at the stop starting at ``overrun_time`` (s), on ``overrun_joint``
            (0-based).
        braking_distance: rad per joint, the longest braking; braking_time: s, the longest.
        stop_acceleration: rad/s^2 per joint, the stop's acceleration limit braked with
            (``fallback.stop_limits`` of the settings checked).
        seconds: wall time of the check.
    """

    stops: int
    start_times: np.ndarray = field(repr=False)
    clearances: np.ndarray = field(repr=False)
    segment: str | None
    body_a: str | None
    body_b: str | None
    required: float
    joint_overrun: float
    overrun_time: float
    overrun_joint: int
    braking_distance: np.ndarray
    braking_time: float
    stop_acceleration: np.ndarray = field(repr=False)
    seconds: float

    @property
    def dense(self) -> int:
        """How many stops needed the dense collision check."""
        return len(self.clearances)

    @property
    def min_clearance(self) -> float:
        """m, the least clearance over every braking checked densely (inf: none was)."""
        return float(self.clearances.min()) if self.dense else np.inf

    @property
    def time(self) -> float:
        """s, the start of the stop that came closest (nan: none checked densely)."""
        return float(self.start_times[np.argmin(self.clearances)]) if self.dense else np.nan

    def problems(self) -> list[str]:
        """In words, where a stop would break the clearance or a joint range (empty: nowhere)."""
        out = []
        if self.min_clearance < self.required:
            close = (f"collide ({-self.min_clearance * 1e3:.1f} mm deep)" if self.min_clearance < 0.0 else
                     f"come {self.min_clearance * 1e3:.1f} mm apart, within the clearance {self.required * 1e3:g} mm")  # fmt: skip
            out.append(f"a protective stop at t = {self.time:.3f} s (segment '{self.segment}') would make "
                       f"{self.body_a} and {self.body_b} {close} while the arm brakes")  # fmt: skip
        if self.joint_overrun > 0.0:
            out.append(f"a protective stop at t = {self.overrun_time:.3f} s would brake joint {self.overrun_joint + 1} "
                       f"{np.degrees(self.joint_overrun):.2f} deg past its range")  # fmt: skip
        return out

    def summary(self) -> dict:
        finite = np.isfinite(self.min_clearance)
        return {"stops_checked": self.stops, "checked_densely": self.dense,
                "min_clearance_m": float(self.min_clearance) if finite else None,
                "t_s": self.time if finite else None, "segment": self.segment,
                "closest_pair": [self.body_a, self.body_b] if self.body_a else None,
                "joint_range_margin_deg": float(np.degrees(-self.joint_overrun)) if self.stops else None,
                "braking_distance_deg": np.degrees(self.braking_distance).round(3).tolist(),
                "braking_time_s": self.braking_time,
                "stop_acceleration_deg_s2": np.degrees(self.stop_acceleration).round(3).tolist(),
                "problems": self.problems(), "seconds": self.seconds}  # fmt: skip


def check_stop_envelope(task, checker, library=None, settings: FallbackSettings | None = None,
                        spacing: float = DEFAULT_SPACING) -> StopEnvelope:  # fmt: skip
    """Brake from every `spacing` s of the task's free motion and check each braking.

    Args:
        task: the plan's ``planning.task.CellTask`` (robot, trajectory, segments, contacts).
        checker: its ``planning.collision.CollisionChecker`` (the cell, the clearance).
        library: the controller's ctypes library; default: the hybrid controller's for the
            task's robot (built and cached as simulate builds it).
        settings: the stop's settings (its limits); default ``FallbackSettings()``.
        spacing: s between the stops' starts.
    """
    tic = time.perf_counter()
    robot = task.robot
    if library is None:
        from forgepath.control.hybrid.controller import HybridController

        library = HybridController(robot).binding.lib
    limits = stop_limits(robot, settings or FallbackSettings())
    lower = np.asarray(robot.limits.position_min, dtype=float)
    upper = np.asarray(robot.limits.position_max, dtype=float)
    model = checker.model
    closest = (np.inf, None, None, None)  # least clearance, and the segment and pair there
    overrun, overrun_time, overrun_joint = -np.inf, np.nan, -1
    distance, longest, stops = np.zeros(robot.nq), 0.0, 0
    checked: list[tuple[float, float]] = []  # (start, least clearance) of the stops checked densely
    for segment, contact, carried in zip(task.segments, task.contacts, task.carried or [None] * len(task.segments)):
        if contact is not None:
            continue
        starts = np.arange(segment.t_start, segment.t_end, spacing)
        q, qd, qdd = task.trajectory.sample(starts)
        checker.carry(carried)
        checker.exempt()
        known_q, known_room = None, None  # the last start whose distances were computed, and its room
        for t0, q0, v0, a0 in zip(starts, q, qd, qdd):
            if np.abs(v0).max() < MOVING:
                continue
            braking = Braking(library, q0, v0, a0, limits)
            stops += 1
            path, _, _ = braking.sample(np.linspace(0.0, braking.duration, PROFILE_SAMPLES))
            travel = np.abs(path - q0).max(axis=0)
            distance = np.maximum(distance, travel)
            longest = max(longest, braking.duration)
            beyond = np.maximum(path - upper, lower - path).max(axis=0)
            if beyond.max() > overrun:
                overrun, overrun_time, overrun_joint = float(beyond.max()), float(t0), int(np.argmax(beyond))
            # the room each pair has at the start, from the last start computed less what the
            # joints' motion since can have closed (a coal query only where that is not enough:
            # the UR10's meshes take 23 ms a query)
            closable = model.pair_reach @ travel
            room = None if known_q is None else known_room - model.pair_reach @ np.abs(q0 - known_q)
            if room is None or not np.all(room > closable):
                known_q, known_room = q0, checker.pair_distances(q0) - checker.pair_margins
                room = known_room
            if np.all(room > closable):  # it cannot close the room it has
                continue
            window = CheckWindow(segment.index, segment.name, 0.0, braking.duration, carried, None)
            found = check_trajectory(checker, braking, [window]).segments[0]  # (restores carry and exemptions)
            checked.append((float(t0), found.min_clearance))
            if found.min_clearance < closest[0]:
                closest = (found.min_clearance, segment.name, found.body_a, found.body_b)
    times, clearances = (np.array(column, dtype=float) for column in zip(*checked)) if checked else (np.zeros(0),) * 2
    return StopEnvelope(stops, times, clearances, *closest[1:], checker.required_clearance, overrun, overrun_time,
                        overrun_joint, distance, longest, limits[1], time.perf_counter() - tic)  # fmt: skip
