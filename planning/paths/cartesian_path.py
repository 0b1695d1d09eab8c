"""CartesianPath: the tool pose as a function of one path parameter s over a chain of moves."""

from __future__ import annotations

from typing import Sequence

import numpy as np
import pinocchio as pin

from forgepath.planning.paths.moves import Move, PathDerivatives

# Joins closer than this are continuous (m, and rad of rotation).
JOIN_TOLERANCE = 1e-7
# Joins whose dp/ds and omega_s * rho differ by more than this are corners (not C1).
SMOOTH_JOIN_TOLERANCE = 1e-6


class CartesianPath:
    """Tool pose (world frame) along a chain of moves, parametrised by s in [0, length] (m).

    s is the sum of the moves' lengths: TCP arc length where translation dominates, and
    orientation_radius * angle where rotation does (see `forgepath.planning.paths.moves`). The pose is
    continuous; it is C1 inside each move and at smooth joins (blends), and only C0 at
    `corners`, where the tangent or angular rate jumps and a trajectory must come to rest.

    A point s exactly at a join belongs to the later move.
    """

    def __init__(self, moves: Sequence[Move]):
        self.moves: tuple[Move, ...] = tuple(moves)
        if not self.moves:
            raise ValueError("a CartesianPath needs at least one move")
        lengths = np.array([m.length for m in self.moves])
        self.breakpoints: np.ndarray = np.concatenate([[0.0], np.cumsum(lengths[:-1])])
        """s at the start of each move (n_moves,), m."""
        self.length: float = float(np.sum(lengths))
        """Total path parameter length, m."""
        self.breakpoints.setflags(write=False)
        self.corners: np.ndarray = self._check_joins()
        """s of interior joins where the first derivative jumps, m."""
        self.corners.setflags(write=False)

    @property
    def segments(self) -> tuple[Move, ...]:
        """The moves, by segment index."""
        return self.moves

    def _check_joins(self) -> np.ndarray:
        corners = []
        for i in range(1, len(self.moves)):
            before = self.moves[i - 1].evaluate(np.array([self.moves[i - 1].length]))
            after = self.moves[i].evaluate(np.array([0.0]))
            gap = np.linalg.norm(before.position[0] - after.position[0])
            turn = np.linalg.norm(pin.log3(after.rotation[0] @ before.rotation[0].T))
            if gap > JOIN_TOLERANCE or turn > JOIN_TOLERANCE:
                raise ValueError(
                    f"moves {i - 1} and {i} do not join: the pose jumps by {gap * 1e3:.4f} mm and "
                    f"{np.degrees(turn):.4f} deg at s = {self.breakpoints[i]:.6f} m"
                )
            radius = self.moves[i].orientation_radius
            kink = max(
                np.linalg.norm(before.tangent[0] - after.tangent[0]),
                radius * np.linalg.norm(before.angular_rate[0] - after.angular_rate[0]),
            )
            if kink > SMOOTH_JOIN_TOLERANCE:
                corners.append(self.breakpoints[i])
        return np.array(corners, dtype=float)

    def segment_index(self, s):
        """Index of the move that contains s (int for scalar s, int array for arrays)."""
        index = np.searchsorted(self.breakpoints, np.asarray(s, dtype=float), side="right") - 1
        index = np.clip(index, 0, len(self.moves) - 1)
        return int(index) if np.ndim(index) == 0 else index

    def derivatives(self, s, segment: int | None = None) -> PathDerivatives:
        """Pose and its s-derivatives at s (scalar or (N,) array, m).

        `segment` evaluates one move (e.g. the earlier one at a join, for its one-sided
        derivatives) instead of the move that contains s. Outside [0, length], s is clamped.
        """
        scalar = np.ndim(s) == 0
        s = np.clip(np.atleast_1d(np.asarray(s, dtype=float)), 0.0, self.length)
        index = np.full(s.shape, segment) if segment is not None else np.atleast_1d(self.segment_index(s))
        out = [np.empty((s.size, 3)), np.empty((s.size, 3)), np.empty((s.size, 3)),
               np.empty((s.size, 3, 3)), np.empty((s.size, 3)), np.empty((s.size, 3))]  # fmt: skip
        for i in np.unique(index):
            where = index == i
            move = self.moves[i]
            local = np.clip(s[where] - self.breakpoints[i], 0.0, move.length)
            for target, values in zip(out, move.evaluate(local)):
                target[where] = values
        result = PathDerivatives(*out)
        return PathDerivatives(*(v[0] for v in result)) if scalar else result

    def positions(self, s) -> np.ndarray:
        """TCP positions (N, 3) at s (N,), m."""
        return self.derivatives(np.atleast_1d(s)).position

    def rotations(self, s) -> np.ndarray:
        """Tool rotations (N, 3, 3) at s (N,)."""
        return self.derivatives(np.atleast_1d(s)).rotation

    def pose(self, s: float) -> pin.SE3:
        """Tool pose at s (m) as a pinocchio.SE3 (world frame)."""
        d = self.derivatives(float(s))
        return pin.SE3(d.rotation, d.position)

    @property
    def start_pose(self) -> pin.SE3:
        return self.pose(0.0)

    @property
    def end_pose(self) -> pin.SE3:
        return self.pose(self.length)

    def __repr__(self) -> str:
        return f"CartesianPath({len(self.moves)} moves, length {self.length:.4f} m, {len(self.corners)} corners)"
