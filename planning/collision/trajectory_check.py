"""Dense collision check of a joint trajectory by conservative advancement.

    report = check_trajectory(checker, trajectory, windows)   # or checker.check_trajectory(...)
    report.segments[i].min_clearance, report.segments[i].body_a, report.violations()

Between two checks no contact is missed, pair by pair. For collision pair k (two geometries),
``CollisionModel.pair_reach`` gives c_k with |d_k(t) - d_k(s)| <= |t - s| B_k, B_k = c_k . v
(v_j: a bound of |qd_j| on the window): only the joints on the kinematic chain between the two
bodies move one relative to the other (for a robot body against a fixed one: the joints from the
base up to the body), each weighted by its reach to that pair's geometry (proof in
:func:`.model.pair_reach`). A pair computed at t_k, d_k apart, keeps its margin m_k
(``CollisionChecker.pair_margins``: the clearance, or the self clearance for two robot bodies)
until ``t_k + (d_k - m_k) / B_k``; it is computed again by then, and the next check is the
earliest of these times over the pairs (a pair not due is not recomputed: its last distance
still bounds it). So no pair falls below its margin between checks unseen (and none below 0).
A pair whose margin is already broken is recomputed every ``max(d / 4B_k, grid step)`` to report
the deepest point; the closest pair at least every MAX_STEP. Checks fall on a 0.2 ms grid (the
step is rounded down to it; where the bound allows less than one grid step, the trajectory is
sampled off the grid, at least 20 us on, which is the only approximation: a body could cross
less than its motion in 20 us). v_j is the peak |qd_j| on that grid plus
``acceleration_max * 0.1 ms`` (the speed cannot rise more between grid points), capped at the
joint speed limit; a dwell does not move and is checked at each end.

Intended contacts (``CheckWindow``):

- in a window that presses on surface S (``contact``), the tool and the carried payload are not
  checked against the body behind S;
- in every window, a pair (tool or payload, a surface's body) closer than `clearance` at the
  window's start or end (a tool set down on a die, a billet placed on it or picked off a hearth,
  the approach to a contact) is not checked over the stretch from that end until the pair is
  `clearance` apart again: the last part of an approach and the first part of a departure.

Arm links are always checked against surfaces, obstacles and each other.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from forgepath.planning.collision.model import PAYLOAD, SURFACE, TOOL

GRID_STEP = 2e-4  # s: checks fall on grid times where the bound allows a grid step or more
MIN_STEP = 2e-5  # s: the smallest step off the grid (a pair about to touch); 0.1 mm at 5 m/s
MAX_STEP = 0.05  # s: checks at least this often on a moving window


@dataclass(frozen=True)
class CheckWindow:
    """A part of the trajectory checked with one set of bodies: a task segment.

    Attributes:
        index, name: the segment (for reports). t_start, t_end: s.
        carried: the payload carried (its name), or None. contact: the surface pressed on, or None.
    """

    index: int
    name: str
    t_start: float
    t_end: float
    carried: str | None = None
    contact: str | None = None


@dataclass(frozen=True)
class SegmentClearance:
    """The smallest distance between checked bodies on one window.

    Attributes:
        index, name, t_start, t_end: the window.
        min_clearance: m (negative: penetration depth); inf if nothing was checked.
        time: s, where it is smallest. body_a, body_b: the closest pair there.
        checks: number of configurations checked (each computes the pairs due there).
    """

    index: int
    name: str
    t_start: float
    t_end: float
    min_clearance: float
    time: float
    body_a: str | None
    body_b: str | None
    checks: int

    def summary(self) -> dict:
        return {"min_clearance_m": self.min_clearance if np.isfinite(self.min_clearance) else None,
                "t_s": self.time, "closest_pair": [self.body_a, self.body_b] if self.body_a else None,
                "checks": self.checks}  # fmt: skip


@dataclass(frozen=True)
class ClearanceReport:
    """The dense check of a trajectory.

    Attributes:
        segments: SegmentClearance per window. required: the clearance asked for, m.
        times, clearances: every check (s, m), in time order (for plots).
        seconds: time the check took, s.
    """

    segments: tuple[SegmentClearance, ...]
    required: float
    times: np.ndarray = field(repr=False)
    clearances: np.ndarray = field(repr=False)
    seconds: float = 0.0

    def violations(self) -> list[SegmentClearance]:
        """Windows whose clearance falls below the required one, in time order."""
        return [s for s in self.segments if s.min_clearance < self.required]

    @property
    def collision_free(self) -> bool:
        return not self.violations()

    @property
    def closest(self) -> SegmentClearance | None:
        """The window with the smallest clearance."""
        return min(self.segments, key=lambda s: s.min_clearance) if self.segments else None


class _Grid:
    """The window's joint positions on a grid of GRID_STEP (one vectorized sample), and a bound
    v_j of |qd_j| between grid points."""

    def __init__(self, checker, trajectory, t0: float, t1: float):
        robot = checker.model.robot
        n = max(2, int(np.ceil((t1 - t0) / GRID_STEP - 1e-9)) + 1)
        self.t = np.minimum(t0 + GRID_STEP * np.arange(n), t1)
        self.t[-1] = t1
        self.q, qd, _ = trajectory.sample(self.t)
        peak = np.abs(qd).max(axis=0)
        if not np.any(peak > 0.0):
            self.speed = np.zeros_like(peak)
            return
        bound = peak + checker.acceleration_max * 0.5 * GRID_STEP
        vmax = np.asarray(robot.limits.velocity_max, dtype=float)
        self.speed = np.where(np.isfinite(vmax), np.minimum(bound, vmax), bound)

    def __len__(self) -> int:
        return len(self.t)


def _q(trajectory, t: float) -> np.ndarray:
    return trajectory.sample(np.array([t]))[0][0]


def _zone_end(
    checker, grid: _Grid, pairs: np.ndarray, start: int, stop: int, rates: np.ndarray, required: float
) -> np.ndarray:
    """Walking the grid from index `start` towards `stop`, the index at which each of `pairs`
    (whose distances change at most at `rates`, m/s) first is `required` apart again (`stop` if
    never)."""
    out = np.full(len(pairs), stop)
    moving = rates > 0.0
    if not moving.any():
        return out
    direction = 1 if stop >= start else -1
    i, open_ = start, moving.copy()  # a pair that does not move stays as close as it is
    while True:
        d = checker.pair_distances(grid.q[i], pairs)
        done = open_ & (d >= required)
        out[done] = i
        open_ &= ~done
        if not open_.any() or (i - stop) * direction >= 0:
            return out
        step = float(np.min((required - d[open_]) / rates[open_]))
        i += direction * max(1, int(step / GRID_STEP))
        i = min(i, stop) if direction > 0 else max(i, stop)


def _pair_step(d: float, margin: float, rate: float) -> float:
    """How long (s) a pair `d` apart, whose distance changes at most at `rate`, cannot fall below
    `margin`; where it already has, the step that samples the breach on the grid."""
    if rate <= 0.0:
        return np.inf
    if d > margin:
        return (d - margin) / rate
    return max(0.25 * max(d, 0.0) / rate, GRID_STEP)


def _touching(model, a: str, b: str, surface: str | None = None) -> bool:
    """A pair of the tool or a payload with a surface body (`surface` if given)."""
    roles = {model.bodies[a].role, model.bodies[b].role}
    if not roles & {TOOL, PAYLOAD} or SURFACE not in roles:
        return False
    return surface is None or f"{SURFACE} {surface}" in (a, b)


def _check_window(checker, trajectory, window: CheckWindow, times: list, clearances: list) -> SegmentClearance:
    model = checker.model
    required = checker.required_clearance
    margins = checker.pair_margins
    checker.carry(window.carried)
    if window.contact is not None:
        checker.exempt([(a, b) for a, b in model.pair_bodies if _touching(model, a, b, window.contact)])
    active = checker.active_pairs
    grid = _Grid(checker, trajectory, window.t_start, window.t_end)
    rates = model.pair_reach @ grid.speed  # m/s per pair: bound on the rate of change of its distance
    still = not np.any(rates > 0.0)
    last = len(grid) - 1

    # Work zones at both ends: (tool | payload, surface body) closer than the clearance there.
    work = np.flatnonzero(active & np.array([_touching(model, a, b) for a, b in model.pair_bodies], dtype=bool))
    zone_until = np.full(len(active), -1)
    zone_from = np.full(len(active), last + 1)
    if len(work):
        for end, other, target in ((0, last, zone_until), (last, 0, zone_from)):
            d = checker.pair_distances(grid.q[end], work)
            near = work[d < required]
            if len(near):
                target[near] = _zone_end(checker, grid, near, end, other, rates[near], required)

    n = len(active)
    known = np.full(n, np.inf)  # each pair's distance where it was last computed
    due = np.full(n, -np.inf)  # the time by which each pair must be computed again
    checking = np.zeros(n, dtype=bool)
    best = (np.inf, window.t_start, None, None)
    i, t, checks = 0, window.t_start, 0  # t is grid.t[i] when on the grid, i = -1 off it
    while True:
        index = i if i >= 0 else int(np.searchsorted(grid.t, t))  # zones are kept in grid indices
        on = active & ~((index <= zone_until) | (index >= zone_from))
        due[on & ~checking] = -np.inf  # checked (again) from here: now
        checking = on
        checker._set_active(on)
        checker.update(grid.q[i] if i >= 0 else _q(trajectory, t))
        # Every pair that could break its margin before the next grid time is computed now.
        for k in np.flatnonzero(on & (due < t + GRID_STEP)):
            d = checker.pair_distance(k)
            known[k] = d
            due[k] = t + _pair_step(d, margins[k], rates[k])
            if d < best[0]:
                best = (d, t, *model.pair_bodies[k])
        checks += 1
        current = np.where(on, known, np.inf)
        closest = int(np.argmin(current)) if on.any() else -1
        times.append(t)
        clearances.append(float(current[closest]) if closest >= 0 else np.inf)
        if t >= window.t_end:
            break
        if still or closest < 0:
            i, t = last, window.t_end
            continue
        if rates[closest] > 0.0:  # the closest pair is sampled at least every MAX_STEP (for the report)
            due[closest] = min(due[closest], t + MAX_STEP)
        target = min(float(np.min(due[on])), window.t_end)
        j = int(np.floor((target - window.t_start) / GRID_STEP + 1e-9))
        if target >= window.t_end:
            i, t = last, window.t_end
        elif j >= 0 and grid.t[j] > t:
            i, t = j, float(grid.t[j])
        else:  # a pair closer than its motion in one grid step: exact, off the grid
            i, t = -1, min(t + max(target - t, MIN_STEP), window.t_end)
            if t >= window.t_end:
                i = last
    checker.exempt(())
    return SegmentClearance(
        window.index, window.name, window.t_start, window.t_end, best[0], best[1], best[2], best[3], checks
    )


def check_trajectory(checker, trajectory, windows: Sequence[CheckWindow] | None = None) -> ClearanceReport:
    """Check `trajectory` densely (module docstring), window by window.

    Args:
        checker: the CollisionChecker (its ``required_clearance`` is the clearance asked for).
        trajectory: ``sample(t)`` and ``duration``.
        windows: the segments with what each carries and presses on; default: one window over
            the whole trajectory with the checker's current payload.
    """
    import time

    tic = time.perf_counter()
    if windows is None:
        windows = [CheckWindow(0, "trajectory", 0.0, float(trajectory.duration), checker.carried)]
    carried = checker.carried
    times: list[float] = []
    clearances: list[float] = []
    segments = tuple(_check_window(checker, trajectory, w, times, clearances) for w in windows)
    checker.carry(carried)
    return ClearanceReport(segments, checker.required_clearance, np.array(times), np.array(clearances),
                           time.perf_counter() - tic)  # fmt: skip


__all__ = ["CheckWindow", "ClearanceReport", "SegmentClearance", "check_trajectory"]
