"""JointPath: joint positions as a C2 function of the Cartesian path parameter s (m)."""

from __future__ import annotations

from typing import Sequence

import numpy as np
from scipy.interpolate import CubicSpline, PPoly

from forgepath.planning.paths.deviation import Deviation


class JointPath:
    """Joint positions q(s) (rad) over the path parameter s (m) of a `CartesianPath`.

    Cubic splines through the IK samples: one C2 spline per smooth run of the Cartesian path,
    with the exact joint-space tangents dq/ds of the IK as end conditions, joined with C0
    continuity at `corners` (where the Cartesian path itself has a kink and the motion must
    stop). Built by `solve_path_ik`, which checks that its forward kinematics stays within
    tolerance between samples and refines the samples where it does not.

    Attributes:
        s_grid: IK sample positions (N,), m.
        q_grid: IK samples (N, nq), rad.
        breakpoints: s at the start of each segment of the Cartesian path (m).
        corners: s of the C0 joins (m).
        deviations: stretches where the path is not followed within tolerance (empty unless
            the IK was asked to report instead of raise).
    """

    def __init__(
        self,
        s_grid: np.ndarray,
        q_grid: np.ndarray,
        run_slopes: Sequence[tuple[np.ndarray, np.ndarray]],
        breakpoints: np.ndarray,
        corners: Sequence[float] = (),
        deviations: Sequence[Deviation] = (),
    ):
        """`run_slopes` holds (dq/ds at start, dq/ds at end) of each run between corners."""
        self.s_grid = np.array(s_grid, dtype=float)
        self.q_grid = np.array(q_grid, dtype=float)
        self.breakpoints = np.array(breakpoints, dtype=float)
        self.corners = np.array(corners, dtype=float)
        self.deviations: tuple[Deviation, ...] = tuple(deviations)
        self._run_slopes = tuple((np.array(a, dtype=float), np.array(b, dtype=float)) for a, b in run_slopes)
        for array in (self.s_grid, self.q_grid, self.breakpoints, self.corners):
            array.setflags(write=False)
        if self.s_grid.ndim != 1 or self.q_grid.shape[0] != self.s_grid.size or self.s_grid.size < 2:
            raise ValueError("JointPath needs at least two samples, s_grid (N,) and q_grid (N, nq)")
        if np.any(np.diff(self.s_grid) <= 0):
            raise ValueError("JointPath s_grid must increase strictly")
        self._spline = _piecewise_spline(self.s_grid, self.q_grid, self.corners, run_slopes)
        self._first = self._spline.derivative(1)
        self._second = self._spline.derivative(2)

    @property
    def length(self) -> float:
        """Path parameter length, m."""
        return float(self.s_grid[-1] - self.s_grid[0])

    @property
    def nq(self) -> int:
        return self.q_grid.shape[1]

    def segment_index(self, s):
        """Index of the Cartesian path segment that contains s (int, or int array)."""
        index = np.clip(np.searchsorted(self.breakpoints, np.asarray(s, dtype=float), side="right") - 1,
                        0, len(self.breakpoints) - 1)  # fmt: skip
        return int(index) if np.ndim(index) == 0 else index

    def q(self, s) -> np.ndarray:
        """Joint positions, rad: (nq,) for scalar s, (N, nq) for an array (s clamped to the path)."""
        return self._spline(self._clamp(s))

    def dq(self, s) -> np.ndarray:
        """dq/ds, rad/m (right-hand derivative at corners)."""
        return self._first(self._clamp(s))

    def ddq(self, s) -> np.ndarray:
        """d2q/ds2, rad/m^2."""
        return self._second(self._clamp(s))

    def _clamp(self, s):
        return np.clip(np.asarray(s, dtype=float), self.s_grid[0], self.s_grid[-1])

    def runs(self) -> list["JointPath"]:
        """The smooth runs between corners, each a C2 JointPath over its own stretch of s
        (s keeps its values on the whole path; `length` is the run's).

        Time parametrization can treat each as one piece that starts and ends at rest.
        """
        if self.corners.size == 0:
            return [self]
        cuts = _corner_indices(self.s_grid, self.corners)
        pieces = []
        for (first, last), slopes in zip(zip(cuts[:-1], cuts[1:]), self._run_slopes):
            s = self.s_grid[first : last + 1]
            deviations = [d for d in self.deviations if d.s_end >= s[0] and d.s_start <= s[-1]]
            # All breakpoints, so that segment_index keeps naming the segments of the whole path.
            pieces.append(JointPath(s, self.q_grid[first : last + 1], [slopes], self.breakpoints, np.zeros(0),
                                    deviations))  # fmt: skip
        return pieces

    def as_toppra_path(self):
        """The same q(s) as a `toppra.interpolator.SplineInterpolator`, for TOPP-RA.

        Its waypoints are the IK samples; evaluation (orders 0..2) uses this JointPath's
        piecewise spline, so TOPP-RA sees exactly the joint path checked against the
        Cartesian path. Put `corners` into TOPP-RA's grid and stop there.
        """
        return _interpolator_class()(self)

    def __repr__(self) -> str:
        return (
            f"JointPath({self.s_grid.size} samples, length {self.length:.4f} m, {len(self.corners)} corners, "
            f"{len(self.deviations)} deviations)"
        )


_INTERPOLATOR = None


def _interpolator_class() -> type:
    """``_JointPathInterpolator``, made on first use (toppra is imported only then). It is a
    module attribute (see ``__getattr__``), so that plain pickle finds it and a plan pickles."""
    global _INTERPOLATOR
    if _INTERPOLATOR is None:
        from toppra.interpolator import SplineInterpolator

        class _JointPathInterpolator(SplineInterpolator):
            def __init__(inner, joint_path: JointPath):
                super().__init__(joint_path.s_grid, joint_path.q_grid)
                inner.cspl, inner.cspld, inner.cspldd = joint_path._spline, joint_path._first, joint_path._second

        _JointPathInterpolator.__qualname__ = "_JointPathInterpolator"
        _INTERPOLATOR = _JointPathInterpolator
    return _INTERPOLATOR


def __getattr__(name: str):
    if name == "_JointPathInterpolator":  # what pickle looks up to load one
        return _interpolator_class()
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def _piecewise_spline(
    s_grid: np.ndarray, q_grid: np.ndarray, corners: np.ndarray, run_slopes: Sequence[tuple[np.ndarray, np.ndarray]]
) -> PPoly:
    """Clamped cubic splines over each run between corners, as one scipy PPoly."""
    cuts = _corner_indices(s_grid, corners)
    if len(run_slopes) != len(cuts) - 1:
        raise ValueError(f"JointPath needs {len(cuts) - 1} pairs of run end slopes, got {len(run_slopes)}")
    pieces = []
    for (first, last), (slope_start, slope_end) in zip(zip(cuts[:-1], cuts[1:]), run_slopes):
        if last - first < 1:
            raise ValueError("each run between corners needs at least two samples")
        pieces.append(
            CubicSpline(s_grid[first : last + 1], q_grid[first : last + 1], bc_type=((1, slope_start), (1, slope_end)))
        )
    coefficients = np.concatenate([p.c for p in pieces], axis=1)
    knots = np.concatenate([pieces[0].x, *[p.x[1:] for p in pieces[1:]]])
    return PPoly(coefficients, knots, extrapolate=False)


def _corner_indices(s_grid: np.ndarray, corners: np.ndarray) -> list[int]:
    """Sample indices of the path ends and of the corners (which are samples)."""
    return [0, *[int(np.argmin(np.abs(s_grid - c))) for c in corners], s_grid.size - 1]
