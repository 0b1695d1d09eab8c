"""PNG plots of a planned trajectory: joints against their limits, tool path, tool speed.

Drawn on ``matplotlib.figure.Figure`` objects saved straight to files: no pyplot state, no
figure left open and the user's backend untouched (files need no display).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from matplotlib.figure import Figure


def _joint_grid(n: int):
    fig = Figure(figsize=(9, 1.7 * n + 0.8), layout="constrained")
    axes = fig.subplots(n, 1, sharex=True, squeeze=False)[:, 0]
    return fig, axes


def plot_joint_quantity(
    path: Path,
    t: np.ndarray,
    values: np.ndarray,
    lower: np.ndarray | None,
    upper: np.ndarray | None,
    title: str,
    unit: str,
    joint_names: list[str],
    scale: float = 1.0,
) -> None:
    """One panel per joint: `values` (T, n) against time with its limits as dashed lines."""
    fig, axes = _joint_grid(values.shape[1])
    for i, ax in enumerate(axes):
        ax.plot(t, values[:, i] * scale, lw=1.2, color="C0")
        for bound in (lower, upper):
            if bound is not None and np.isfinite(bound[i]):
                ax.axhline(bound[i] * scale, color="C3", ls="--", lw=0.9)
        ax.set_ylabel(f"{joint_names[i]}\n[{unit}]", fontsize=8)
        ax.grid(alpha=0.3)
    axes[-1].set_xlabel("time [s]")
    fig.suptitle(title)
    fig.savefig(path, dpi=110)


def plot_tool_path(path: Path, positions: np.ndarray, waypoints: np.ndarray | None = None) -> None:
    """The tool centre point path in 3D (world frame, m), start and end marked."""
    fig = Figure(figsize=(7, 6), layout="constrained")
    ax = fig.add_subplot(projection="3d")
    ax.plot(*positions.T, lw=1.5, color="C0", label="tool path")
    ax.scatter(*positions[0], color="C2", s=30, label="start")
    ax.scatter(*positions[-1], color="C3", s=30, label="end")
    if waypoints is not None and len(waypoints):
        ax.scatter(*np.asarray(waypoints).T, color="k", s=12, marker="x", label="waypoints")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_zlabel("z [m]")
    span = np.ptp(positions, axis=0).max() / 2 or 0.1
    centre = positions.min(axis=0) + np.ptp(positions, axis=0) / 2
    for setter, c in zip((ax.set_xlim, ax.set_ylim, ax.set_zlim), centre):
        setter(c - span, c + span)
    ax.legend(loc="upper left", fontsize=8)
    ax.set_title("tool centre point path (world frame)")
    fig.savefig(path, dpi=110)


def plot_tool_speed(path: Path, t: np.ndarray, linear: np.ndarray, angular: np.ndarray,
                    linear_cap: np.ndarray | None = None, angular_cap: np.ndarray | None = None) -> None:
    """Tool linear (m/s) and angular (deg/s) speed against time, with the segments' caps."""
    fig = Figure(figsize=(9, 5), layout="constrained")
    ax1, ax2 = fig.subplots(2, 1, sharex=True)
    ax1.plot(t, linear, color="C0")
    if linear_cap is not None:
        ax1.plot(t, linear_cap, color="C3", ls="--", lw=0.9, label="cap")
        ax1.legend(fontsize=8)
    ax1.set_ylabel("linear [m/s]")
    ax2.plot(t, np.rad2deg(angular), color="C1")
    if angular_cap is not None:
        ax2.plot(t, np.rad2deg(angular_cap), color="C3", ls="--", lw=0.9)
    ax2.set_ylabel("angular [deg/s]")
    ax2.set_xlabel("time [s]")
    for ax in (ax1, ax2):
        ax.grid(alpha=0.3)
    fig.suptitle("tool speed")
    fig.savefig(path, dpi=110)
