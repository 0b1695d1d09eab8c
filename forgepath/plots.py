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


def plot_tool_path(path: Path, positions: np.ndarray, waypoints: np.ndarray | None = None, solids=()) -> None:
    """The tool centre point path in 3D (world frame, m), start and end marked; `solids`
    (planning.collision Obstacle values: the cell's obstacles and surface bodies) as wireframes."""
    fig = Figure(figsize=(7, 6), layout="constrained")
    ax = fig.add_subplot(projection="3d")
    draw_solids(ax, solids)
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


def plot_tool_speed(
    path: Path,
    t: np.ndarray,
    linear: np.ndarray,
    angular: np.ndarray,
    linear_cap: np.ndarray | None = None,
    angular_cap: np.ndarray | None = None,
) -> None:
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


# -- the cell's solids and the clearance -----------------------------------------------------


def solid_edges(solid, segments: int = 16) -> list[np.ndarray]:
    """Polylines (k x 3, world frame) of a solid's wireframe: a box's 12 edges, a cylinder's or
    capsule's end circles and 4 side lines, a sphere's 3 great circles, a mesh's bounding box."""
    angle = np.linspace(0.0, 2.0 * np.pi, segments + 1)
    circle = np.column_stack([np.cos(angle), np.sin(angle), np.zeros_like(angle)])
    if solid.kind == "box" or solid.kind == "mesh":
        if solid.kind == "mesh":
            g = solid.geometry()
            g.computeLocalAABB()
            lo, hi = np.asarray(g.aabb_local.min_), np.asarray(g.aabb_local.max_)
        else:
            hi = 0.5 * np.asarray(solid.dims)
            lo = -hi
        corners = np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])])
        lines = [corners[[a, b]] for a in range(8) for b in range(a + 1, 8) if bin(a ^ b).count("1") == 1]
    elif solid.kind in ("cylinder", "capsule"):
        r, half = solid.dims[0], 0.5 * solid.dims[1]
        lines = [circle * [r, r, 0] + [0, 0, z] for z in (-half, half)]
        lines += [np.array([[r * np.cos(a), r * np.sin(a), -half], [r * np.cos(a), r * np.sin(a), half]])
                  for a in np.linspace(0, 2 * np.pi, 4, endpoint=False)]  # fmt: skip
    else:
        r = solid.dims[0]
        lines = [circle[:, order] * r for order in ([0, 1, 2], [0, 2, 1], [2, 0, 1])]
    transform = solid.transform()
    return [line @ transform[:3, :3].T + transform[:3, 3] for line in lines]


def draw_solids(ax, solids) -> None:
    """Wireframes of `solids` on a 3D axis: obstacles grey, surface bodies brown."""
    for solid in solids:
        colour = "saddlebrown" if getattr(solid, "surface", None) else "0.45"
        for line in solid_edges(solid):
            ax.plot(*line.T, color=colour, lw=0.6, alpha=0.7)


def plot_clearance(path: Path, t: np.ndarray, clearance: np.ndarray, required: float, segments=(),
                   stops: tuple[np.ndarray, np.ndarray] | None = None) -> None:  # fmt: skip
    """The smallest distance between checked bodies against time (mm), with the required
    clearance; `segments` (name, t_start, t_end) shade every other segment and are labelled;
    `stops` (start times s, clearances m): the least clearance of a protective stop braking from
    there (those checked densely; the others keep more room)."""
    fig = Figure(figsize=(9, 3.6), layout="constrained")
    ax = fig.add_subplot()
    finite = np.isfinite(clearance)
    ax.plot(t[finite], 1e3 * clearance[finite], color="C0", lw=1.0, marker=".", ms=2, label="clearance (dense check)")
    if stops is not None and len(stops[0]):
        ax.plot(stops[0], 1e3 * stops[1], ls="none", color="C1", marker="x", ms=3,
                label="a protective stop from t, braking")  # fmt: skip
    ax.axhline(1e3 * required, color="C3", ls="--", lw=0.9, label=f"required {1e3 * required:g} mm")
    ax.axhline(0.0, color="k", lw=0.6)
    for k, (name, t0, t1) in enumerate(segments):
        if k % 2:
            ax.axvspan(t0, t1, color="0.92", lw=0)
        ax.text(0.5 * (t0 + t1), 1.0, name, transform=ax.get_xaxis_transform(), rotation=90, fontsize=6,
                ha="center", va="top")  # fmt: skip
    ax.set_xlabel("time [s]")
    ax.set_ylabel("clearance [mm]")
    ax.set_yscale("symlog", linthresh=10.0)
    ax.grid(alpha=0.3)
    ax.legend(loc="lower right", fontsize=8)
    ax.set_title("smallest distance between the arm, tool, payload, obstacles and surfaces")
    fig.savefig(path, dpi=110)
