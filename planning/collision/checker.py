"""CollisionChecker: distance and validity queries on the cell's collision model (coal, through
Pinocchio's GeometryModel/GeometryData).

    checker = CollisionChecker(CollisionModel.build(robot, obstacles, (tool,)), clearance=0.01)
    checker.is_valid(q)          # True when every checked pair is at least `clearance` apart
    checker.clearance(q)         # the smallest distance (m) between checked bodies; < 0: penetration
    checker.distance_pairs(q)    # PairDistance per pair of bodies, closest first
    checker.carry("billet")      # the payload's solids are checked from now on (None: nothing)
    report = checker.check_trajectory(trajectory)   # dense check, see trajectory_check

``is_valid(q) -> bool`` and ``clearance(q) -> float`` are the validity callables a sampling
planner (OMPL) or a global IK takes; they check the current carried payload and exemptions.
"""

from __future__ import annotations

import functools
from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from forgepath.planning.collision.model import PAYLOAD, CollisionModel

DEFAULT_CLEARANCE = 0.01  # m
# Self-collision pairs (two bodies of the robot: arm links, its fixed base, tool, payloads):
# the margin they keep. None: the same clearance as against the cell (obstacles, surfaces).
# See docs/cell-geometry.md ("Clearance of self pairs") for why the default is None.
SELF_CLEARANCE: float | None = None


@dataclass(frozen=True)
class PairDistance:
    """The distance between two bodies (m; negative: penetration depth) and their closest points
    (world frame, m)."""

    body_a: str
    body_b: str
    distance: float
    point_a: tuple[float, float, float]
    point_b: tuple[float, float, float]


class CollisionChecker:
    """Distance queries on a :class:`CollisionModel` at joint positions q.

    Attributes:
        model: the collision model. required_clearance: m, what ``is_valid`` asks for of a
            robot body against the cell. self_clearance: m, what it asks for of two robot bodies
            (``min(SELF_CLEARANCE or clearance, clearance)``: never more than the clearance).
        pair_margins: per collision pair, the margin it must keep (m).
    """

    def __init__(self, model: CollisionModel, clearance: float = DEFAULT_CLEARANCE, carried: str | None = None,
                 self_clearance: float | None = SELF_CLEARANCE):  # fmt: skip
        self.model = model
        self.required_clearance = float(clearance)
        wanted = self.required_clearance if self_clearance is None else float(self_clearance)
        self.self_clearance = min(wanted, self.required_clearance)
        self.pair_margins = np.where(model.robot_pair, self.self_clearance, self.required_clearance)
        self._data = model.robot.model.createData()
        self._geometry_data = pin.GeometryData(model.geometry)
        n = len(model.pair_bodies)
        self._payload_pairs = np.array(
            [any(model.bodies[b].role == PAYLOAD for b in pair) for pair in model.pair_bodies], dtype=bool
        )
        self._pair_of_payload = {
            name: np.array([name in pair for pair in model.pair_bodies], dtype=bool)
            for name, body in model.bodies.items() if body.role == PAYLOAD
        }  # fmt: skip
        self._exempt = np.zeros(n, dtype=bool)
        self._active = np.ones(n, dtype=bool)  # GeometryData starts with every pair active
        self.carried: str | None = None
        self.carry(carried)

    @functools.cached_property
    def acceleration_max(self) -> np.ndarray:
        """rad/s^2 per joint, the planner's acceleration bound for the robot (the dense check's
        speed bound between grid points): computed once per checker, as it samples poses."""
        from forgepath.planning.timing.motion_limits import default_motion_limits

        return default_motion_limits(self.model.robot).acceleration_max

    # -- what is checked ---------------------------------------------------------------------

    def carry(self, payload: str | None) -> None:
        """Check the solids of `payload` (its name as in the scenario) from now on; None: no payload."""
        name = None if payload is None else f"payload {payload}"
        active = ~self._payload_pairs
        if name is not None and name in self._pair_of_payload:
            active = active | self._pair_of_payload[name]
        self.carried = payload
        self._set_base(active)

    def exempt(self, pairs: Iterable[tuple[str, str]] = ()) -> None:
        """Do not check these pairs of bodies (until the next call); () checks all again."""
        wanted = {frozenset(p) for p in pairs}
        self._exempt = np.array([frozenset(p) in wanted for p in self.model.pair_bodies], dtype=bool)
        self._apply()

    def _set_base(self, active: np.ndarray) -> None:
        self._base = active
        self._apply()

    def _apply(self) -> None:
        self._set_active(self._base & ~self._exempt)

    def _set_active(self, mask: np.ndarray) -> None:
        """Check exactly the pairs of `mask` (GeometryData's active pairs)."""
        gd = self._geometry_data
        previous = self._active
        for k in np.flatnonzero(mask != previous) if len(previous) == len(mask) else range(len(mask)):
            if mask[k]:
                gd.activateCollisionPair(int(k))
            else:
                gd.deactivateCollisionPair(int(k))
        self._active = mask.copy()

    @property
    def active_pairs(self) -> np.ndarray:
        """Boolean mask over ``model.pair_bodies`` of the pairs checked now."""
        return self._active.copy()

    # -- queries -----------------------------------------------------------------------------

    def _update(self, q) -> None:
        pin.updateGeometryPlacements(self.model.robot.model, self._data, self.model.geometry, self._geometry_data,
                                     np.asarray(q, dtype=float))  # fmt: skip

    def nearest(self, q) -> tuple[float, int]:
        """(distance, pair index) of the closest checked pair at q; (inf, -1) if none is checked.
        The fast query: one ``pin.computeDistances`` and one result read."""
        if not self._active.any():
            return float("inf"), -1
        self._update(q)
        k = int(pin.computeDistances(self.model.geometry, self._geometry_data))
        return float(self._geometry_data.distanceResults[k].min_distance), k

    def update(self, q) -> None:
        """Place the geometries at q (for :meth:`pair_distance`)."""
        self._update(q)

    def pair_distance(self, k: int) -> float:
        """The distance (m) of collision pair k at the q of the last :meth:`update` (one coal
        query, whether the pair is active or not)."""
        return float(pin.computeDistance(self.model.geometry, self._geometry_data, int(k)).min_distance)

    def pair_distances(self, q, pairs=None) -> np.ndarray:
        """Distance (m) of every collision pair at q (inf for pairs not checked now), or of the
        pair indices `pairs` only."""
        self._update(q)
        pin.computeDistances(self.model.geometry, self._geometry_data)
        results = self._geometry_data.distanceResults
        if pairs is not None:
            return np.array([results[int(k)].min_distance if self._active[k] else np.inf for k in pairs])
        out = np.full(len(self._active), np.inf)
        for k in np.flatnonzero(self._active):
            out[k] = results[int(k)].min_distance
        return out

    def clearance(self, q) -> float:
        """The smallest distance (m) between any two checked bodies at q; negative: the deepest
        penetration. inf if nothing is checked."""
        return self.nearest(q)[0]

    def is_valid(self, q) -> bool:
        """True when every checked pair keeps its margin at q: ``required_clearance`` for a robot
        body against the cell, ``self_clearance`` for two robot bodies."""
        if self.self_clearance == self.required_clearance:
            return self.clearance(q) >= self.required_clearance
        return bool(np.all(self.pair_distances(q) >= self.pair_margins))

    def in_collision(self, q) -> bool:
        """True when two checked bodies touch or penetrate at q (``pin.computeCollisions``)."""
        self._update(q)
        return bool(pin.computeCollisions(self.model.geometry, self._geometry_data, False))

    def distance_pairs(self, q) -> list[PairDistance]:
        """Per pair of bodies checked now, their distance and closest points, closest first."""
        d = self.pair_distances(q)
        best: dict[tuple[str, str], int] = {}
        for k in np.flatnonzero(np.isfinite(d)):
            pair = self.model.pair_bodies[k]
            if pair not in best or d[k] < d[best[pair]]:
                best[pair] = k
        results = self._geometry_data.distanceResults
        out = [
            PairDistance(
                a,
                b,
                float(d[k]),
                tuple(float(v) for v in results[int(k)].getNearestPoint1()),
                tuple(float(v) for v in results[int(k)].getNearestPoint2()),
            )  # fmt: skip
            for (a, b), k in best.items()
        ]
        return sorted(out, key=lambda p: p.distance)

    def closest(self, q) -> PairDistance | None:
        """The closest pair of bodies at q (None if nothing is checked)."""
        pairs = self.distance_pairs(q)
        return pairs[0] if pairs else None

    def check_trajectory(self, trajectory, windows=None, **kwargs):
        """Dense check of a trajectory: see :func:`.trajectory_check.check_trajectory`."""
        from forgepath.planning.collision.trajectory_check import check_trajectory

        return check_trajectory(self, trajectory, windows, **kwargs)


__all__ = ["DEFAULT_CLEARANCE", "SELF_CLEARANCE", "CollisionChecker", "PairDistance"]
