"""An MP4 video of a simulated run: ``render_simulation_video(result, "run.mp4")``.

The face of :mod:`forgepath.control.simulation.video` for a :class:`~forgepath.simulate.SimulationResult`:
it rebuilds the cell the run was simulated in (robot, surfaces, cell options) and hands the
logged arrays to ``render_video``, which replays them (no re-simulation). What a frame shows:
the robot, the surfaces and the payload, the planned tool path of the whole plan, the tool's
actual trace so far, the contact force on the tool as an arrow at the tip (1 mm per N) and a
text overlay with the time and the force.

Rendering needs an offscreen OpenGL context: set ``MUJOCO_GL=egl`` (or ``osmesa``) in the
environment before Python starts when there is no display; otherwise
:class:`RenderingUnavailableError` says so.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from forgepath.control.cell.cell import Cell, build_cell
from forgepath.control.simulation.video import (
    DEFAULT_FPS,
    DEFAULT_HEIGHT,
    DEFAULT_WIDTH,
    FORCE_SCALE_M_PER_N,
    CameraView,
    ProgressCallback,
    RenderingUnavailableError,
    render_video,
)

from .simulate import SimulationResult

PLANNED_PATH_PERIOD_S = 0.01  # s between the plan's samples drawn as the planned tool path


def simulation_cell(result: SimulationResult) -> Cell:
    """A fresh cell like the one `result` was simulated in (robot, surfaces, cell options)."""
    return build_cell(result.robot, result.plan.scenario.surfaces, result.cell_options)


def planned_tool_path(result: SimulationResult, cell: Cell, period: float = PLANNED_PATH_PERIOD_S) -> np.ndarray:
    """The TCP positions of the whole plan every `period` s, m, world frame (M, 3): the plan's
    joint trajectory through the cell's kinematics (MuJoCo's ``tool`` site)."""
    import mujoco

    duration = float(result.plan.trajectory.duration)
    times = np.linspace(0.0, duration, max(2, int(np.ceil(duration / period)) + 1))
    q, _, _ = result.plan.trajectory.sample(times)
    data = mujoco.MjData(cell.model)
    points = np.empty((len(times), 3))
    for k, qk in enumerate(np.asarray(q)):
        data.qpos[cell.qpos_adr] = qk
        mujoco.mj_kinematics(cell.model, data)
        points[k] = data.site_xpos[cell.tool_site_id]
    return points


def contact_force_vectors(result: SimulationResult) -> np.ndarray:
    """The contact force on the tool per logged row, N, world frame (N, 3): the true normal
    force ``log["force_n"]`` along the outward normal of the surface touched (the contact is
    frictionless by default; with friction the tangential part is not logged and not shown).
    Rows with force but no surface recorded use the reference's contact normal."""
    log = result.log
    surfaces = result.plan.scenario.surfaces
    normals = np.array([surfaces[name].normal for name in log.surface_names], dtype=float).reshape(-1, 3)
    index = np.asarray(log["contact_surface"], dtype=int)
    direction = np.asarray(log["contact_normal_ref"], dtype=float).copy()
    touched = index >= 0
    if touched.any():
        direction[touched] = normals[index[touched]]
    return np.asarray(log["force_n"], dtype=float)[:, None] * direction


def render_simulation_video(
    result: SimulationResult,
    path: str | Path,
    *,
    width: int = DEFAULT_WIDTH,
    height: int = DEFAULT_HEIGHT,
    fps: float = DEFAULT_FPS,
    speed: float = 1.0,
    title: str | None = None,
    camera: CameraView | None = None,
    force_scale: float = FORCE_SCALE_M_PER_N,
    shadows: bool = True,
    progress: ProgressCallback | bool | None = None,
) -> Path:
    """Render an MP4 of the simulated run `result` (replayed from its log).

    Args:
        result: what ``forgepath.simulate`` returned.
        path: the .mp4 file (replaced if it exists; written under a temporary name and
            renamed when complete, so never half-written).
        width, height: pixels (even numbers).
        fps: frames per second.
        speed: playback speed, x real time (the overlay states it when it is not 1); the video
            has round(log.duration * fps / speed) frames.
        title: first line of the overlay; default "<scenario> / <controller class>".
        camera: the view; default a free camera framing robot, surfaces and planned path.
        force_scale: contact-force arrow length per newton, m/N (default 1 mm per N).
        shadows: draw shadows (about half the render time with software OpenGL).
        progress: ``progress(frames_done, frames_total)``; True: a tqdm bar on stderr; False:
            nothing; None: a tqdm bar when stderr is a terminal.

    Returns:
        `path` as a Path.

    Raises:
        RenderingUnavailableError: no offscreen OpenGL (set ``MUJOCO_GL=egl`` or ``osmesa``).
    """
    log = result.log
    cell = simulation_cell(result)
    t = np.asarray(log["t"], dtype=float)
    if title is None:
        controller = type(result.controller).__name__ if result.controller is not None else "controller"
        title = f"{result.plan.scenario.name} / {controller}"
    return render_video(
        cell, path, t, log["q"], log["tool_pos"], contact_force_vectors(result), planned_tool_path(result, cell),
        force_ref=log["force_n_ref"], payload=result.plan.trajectory.payload(t), duration=log.duration,
        width=width, height=height, fps=fps, speed=speed, camera=camera, title=title, force_scale=force_scale,
        shadows=shadows, progress=progress,
    )  # fmt: skip


__all__ = [
    "RenderingUnavailableError",
    "contact_force_vectors",
    "planned_tool_path",
    "render_simulation_video",
    "simulation_cell",
]
