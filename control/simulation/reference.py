"""What the plan wants at time t: joint reference, tool pose/twist/acceleration, desired contact.

    reference = ReferenceGenerator(plan)
    ref = reference(t)          # a control.signals.Reference

Joint values come from ``plan.trajectory``; the tool's pose, twist and classical acceleration
(LOCAL_WORLD_ALIGNED, at the TCP) from the robot's generated kinematics of those
(control/cell/tool_motion.py), the function the exported C controller evaluates on its joint table,
so that both controllers get the same reference to the last bit (tests compare it with
numeric Pinocchio). The
desired contact is the scenario's: the segment active at t says which surface is pressed and
with which force profile (time since the segment start); free-motion segments give None.
"""

from __future__ import annotations

import bisect
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from forgepath.control.cell.signals import CONTACT_SIZE, ContactReference, Reference, pack_contact, pack_joint_and_tool
from forgepath.control.cell.tool_motion import ToolMotion
from forgepath.planning.task.force_profile import ForceHold, ForceRamp

# The trajectory and its tool motion are sampled in chunks of this many control periods at
# once: one vectorized sample per chunk costs about what one scalar sample does (~50-150 us),
# and a control step then only picks its rows.
CHUNK_PERIODS = 500
# A time is "on the grid" when it is this close to a multiple of the period (relative).
GRID_TOLERANCE = 1e-9


@dataclass(frozen=True)
class ForceSample:
    """Desired normal force and its time derivatives, N, N/s, N/s^2."""

    force: float
    rate: float
    accel: float


def force_sample(profile, elapsed) -> ForceSample:
    """The force profile of a scenario contact `elapsed` seconds after the segment start
    (a float, or an array of times: then each field is an array).

    A ramp is piecewise linear: its rate is the slope inside the ramp and 0 outside; the
    second derivative is 0 except for the impulses at the corners, which are left out (a
    force loop cannot follow an impulse, and eq. 19 only needs it bounded).
    """
    scalar = np.ndim(elapsed) == 0
    elapsed = np.asarray(elapsed, dtype=float)
    if isinstance(profile, ForceRamp):
        inside = (0.0 <= elapsed) & (elapsed < profile.duration)
        rate = np.where(inside, (profile.final - profile.initial) / profile.duration, 0.0)
        force = profile.at(elapsed)
    elif isinstance(profile, ForceHold):
        force, rate = np.full(elapsed.shape, profile.value), np.zeros(elapsed.shape)
    else:
        raise TypeError(f"unknown force profile {profile!r}")
    if scalar:
        return ForceSample(float(force), float(rate), 0.0)
    return ForceSample(force, rate, np.zeros(elapsed.shape))


@dataclass(frozen=True)
class GridRows:
    """One chunk of the control grid's references as arrays, row i at t = times[i]
    (``ReferenceGenerator.rows``, what a loop that runs without Python reads).

    Attributes:
        start: the grid index of row 0 (times[i] = (start + i) * period, s).
        times: s (rows,).
        packed: ``Reference.joint_and_tool`` of each row (rows, 3 n + 24).
        segment: the scenario segment's index (``Reference.segment``) (rows,).
        pressing: the row has a desired contact (rows,) bool.
        contact: its desired contact, ``pack_contact`` of each row (rows, 10), zeros in free
            motion.
        position, rotation: desired TCP position (rows, 3) m and rotation (rows, 3, 3), world.
        same_as_previous: the row's segment and payload are those of the row before (row 0:
            False, its predecessor being in another chunk).
    """

    start: int
    times: np.ndarray
    packed: np.ndarray
    segment: np.ndarray
    pressing: np.ndarray
    contact: np.ndarray
    position: np.ndarray
    rotation: np.ndarray
    same_as_previous: np.ndarray


def _frozen(values) -> np.ndarray:
    array = np.array(values, dtype=float)
    array.setflags(write=False)
    return array


class ReferenceGenerator:
    """``reference(t) -> Reference`` for a ``forgepath.Plan``.

    Args:
        plan: the planned scenario (``forgepath.plan``).
        period: control period (s) on whose multiples the trajectory is pre-sampled in chunks
            (what a simulation at a fixed rate asks for); other times are sampled one by one.
            None samples every time on its own.

    Times outside [0, duration] are clamped: before the start the robot should hold the start,
    after the end the final state.
    """

    def __init__(self, plan, period: float | None = 0.001):
        self.plan = plan
        self.trajectory = plan.trajectory
        self.robot = plan.robot
        self.period = period
        self._tool_motion = ToolMotion(plan.robot)
        self._segment_starts = [s.t_start for s in plan.segments]
        self._contacts = [self._contact_of(i) for i in range(len(plan.segments))]
        # per segment: the surface normal and point as read-only arrays, built once (not per call)
        self._surface_arrays = [None if c is None else (_frozen(c[0].normal), _frozen(c[0].position))
                                for c in self._contacts]  # fmt: skip
        self._chunk_index: int | None = None
        self._chunk: tuple[np.ndarray, ...] = ()
        self._chunk_times: list[float] = []
        self._chunk_references: list[Reference | None] = []
        self._payload_rows: list[np.ndarray] = []
        self.rows: GridRows | None = None  # the chunk last loaded, as arrays

    @property
    def duration(self) -> float:
        return self.trajectory.duration

    def _contact_of(self, index: int):
        """(surface, force profile, segment start) of segment `index`, or None in free motion."""
        contact = self.plan.contacts[index]
        if contact is None:
            return None
        return self.plan.surfaces[contact.surface], contact.force, self.plan.segments[index].t_start

    def segment_at(self, t: float) -> int:
        """Position in ``plan.segments`` of the segment playing at t (a boundary belongs to the
        later segment)."""
        k = bisect.bisect_right(self._segment_starts, t) - 1
        return min(max(k, 0), len(self._segment_starts) - 1)

    def contact_at(self, t: float) -> ContactReference | None:
        """The desired contact at time t, or None in free motion."""
        index = self.segment_at(t)
        contact = self._contacts[index]
        if contact is None:
            return None
        surface, profile, t_start = contact
        normal, point = self._surface_arrays[index]
        f = force_sample(profile, t - t_start)
        return ContactReference(normal=normal, point=point, stiffness=float(surface.stiffness), force=f.force,
                                force_rate=f.rate, force_accel=f.accel)  # fmt: skip

    def _chunk_rows(self, t: float) -> tuple[np.ndarray, ...] | None:
        """(q, qd, qdd, payload, position, rotation, twist, accel) at t, read-only rows of the
        pre-sampled chunk, when t (clamped) is on the control grid; else None."""
        if not self.period:
            return None
        k = round(t / self.period)
        if abs(t - k * self.period) > GRID_TOLERANCE * max(1.0, t):
            return None
        chunk, offset = divmod(k, CHUNK_PERIODS)
        self._load_chunk(chunk)
        return tuple(x[offset] for x in self._chunk)

    def _load_chunk(self, chunk: int) -> None:
        """Sample chunk `chunk` of the grid: its joint and tool rows, and the references at its
        grid times, all built at once (a control step then only looks one up, and the work of
        building them does not come between the controller's steps)."""
        if chunk == self._chunk_index:
            return
        times = (chunk * CHUNK_PERIODS + np.arange(CHUNK_PERIODS)) * self.period
        grid = np.minimum(times, self.duration)
        q, qd, qdd = (np.ascontiguousarray(x, dtype=float) for x in self.trajectory.sample(grid))
        payload = np.ascontiguousarray(self.trajectory.payload(grid), dtype=float)
        joint = (q, qd, qdd, payload)
        for array in joint:
            array.setflags(write=False)
        self._chunk = joint + self._tool_motion.samples(q, qd, qdd)
        self._chunk_index = chunk
        self._chunk_times = times.tolist()
        # a payload that does not change is one object from row to row, so that a controller
        # can tell a change by identity (not by comparing 10 numbers a step)
        payload_rows = list(payload)
        same_payload = np.zeros(CHUNK_PERIODS, dtype=bool)
        same_payload[1:] = np.all(payload[1:] == payload[:-1], axis=1)
        for i in np.flatnonzero(same_payload):
            payload_rows[i] = payload_rows[i - 1]
        self._payload_rows = payload_rows
        # the joint and tool values of each row as one vector (Reference.joint_and_tool), at once
        packed = pack_joint_and_tool(q, qd, qdd, *self._chunk[4:])
        packed.setflags(write=False)
        self.rows = self._grid_rows(chunk, times, packed, same_payload)
        self._chunk_references = [None] * CHUNK_PERIODS  # each built when asked for

    def _grid_rows(self, chunk: int, times: np.ndarray, packed: np.ndarray, same_payload: np.ndarray) -> GridRows:
        """The chunk's references as arrays (what contact_at and segment_at give row by row)."""
        segment = np.clip(np.searchsorted(self._segment_starts, times, side="right") - 1, 0,
                          len(self._segment_starts) - 1)  # fmt: skip
        contact = np.zeros((len(times), CONTACT_SIZE))
        pressing = np.zeros(len(times), dtype=bool)
        for index in np.unique(segment):
            if self._contacts[index] is None:
                continue
            rows = segment == index
            surface, profile, t_start = self._contacts[index]
            f = force_sample(profile, times[rows] - t_start)
            normal, point = self._surface_arrays[index]
            contact[rows] = pack_contact(normal, point, float(surface.stiffness), f.force, f.rate, f.accel)
            pressing[rows] = True
        contact.setflags(write=False)  # its rows are the references' ContactReference.packed
        scenario_index = np.array([s.index for s in self.plan.segments], dtype=np.int64)[segment]
        same = same_payload.copy()
        same[1:] &= segment[1:] == segment[:-1]
        return GridRows(start=chunk * CHUNK_PERIODS, times=times, packed=packed, segment=scenario_index,
                        pressing=pressing, contact=contact, position=self._chunk[4], rotation=self._chunk[5],
                        same_as_previous=same)  # fmt: skip

    def grid_rows(self, k: int) -> GridRows:
        """The chunk of the control grid that holds grid index `k` (t = k * period), as arrays."""
        if not self.period:
            raise ValueError("a reference generator without a period has no grid")
        self._load_chunk(int(k) // CHUNK_PERIODS)
        return self.rows

    def _sample_one(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """q, qd, qdd and payload at t (in [0, duration]), sampled on their own."""
        q, qd, qdd = (x[0] for x in self.trajectory.sample(np.array([t])))
        return q, qd, qdd, self.trajectory.payload(np.array([t]))[0]

    def tool_motion(self, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray) -> tuple[pin.SE3, np.ndarray, np.ndarray]:
        """TCP pose (world), twist and classical acceleration (LOCAL_WORLD_ALIGNED) of a joint state."""
        position, rotation, twist, accel = self._tool_motion(q, qd, qdd)
        return pin.SE3(rotation, position), twist, accel

    def __call__(self, t: float) -> Reference:
        t = float(t)
        if self.period and 0.0 <= t <= self.duration:
            chunk, offset = divmod(round(t / self.period), CHUNK_PERIODS)
            self._load_chunk(chunk)
            if t == self._chunk_times[offset]:  # a grid time: its rows were built with its chunk
                reference = self._chunk_references[offset]
                if reference is None:
                    rows = (*(x[offset] for x in self._chunk[:3]), self._payload_rows[offset],
                            *(x[offset] for x in self._chunk[4:]))  # fmt: skip
                    reference = self._chunk_references[offset] = self._build(t, rows, offset)
                return reference
        clamped = min(max(t, 0.0), self.duration)
        rows = self._chunk_rows(clamped)
        if rows is None:  # off the grid
            q, qd, qdd, payload = self._sample_one(clamped)
            rows = (q, qd, qdd, payload, *self._tool_motion(q, qd, qdd))
        return self._build(t, rows)

    def _build(self, t: float, rows: tuple[np.ndarray, ...], grid_row: int | None = None) -> Reference:
        """The reference at time t (s, unclamped) from its joint and tool rows; at row
        `grid_row` of the loaded chunk, with that row's packed vectors."""
        q, qd, qdd, payload, position, rotation, twist, accel = rows
        segment = self.segment_at(t)
        contact = self.contact_at(t)
        if contact is not None and grid_row is not None:
            contact.with_packed(self.rows.contact[grid_row])
        reference = Reference(
            t=t,
            q=q,
            qd=qd,
            qdd=qdd,
            position=position,
            rotation=rotation,
            twist=twist,
            accel=accel,
            contact=contact,
            payload=payload,
            segment=self.plan.segments[segment].index,
        )
        return reference if grid_row is None else reference.with_packed(self.rows.packed[grid_row])


def upcoming_contacts(plan, reference: ReferenceGenerator | None = None) -> dict[int, ContactReference]:
    """For each free-motion segment followed by a contact segment: scenario segment index ->
    the contact that follows, at its start. A controller uses it to recognise an early touch
    of that surface (the surface higher than planned) while still in free motion."""
    reference = ReferenceGenerator(plan, period=None) if reference is None else reference
    segments = plan.segments
    out = {}
    for current, following in zip(segments[:-1], segments[1:]):
        if reference.contact_at(current.t_start) is not None:
            continue
        contact = reference.contact_at(following.t_start)
        if contact is not None:
            out[current.index] = contact
    return out
