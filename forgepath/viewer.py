"""Replay a simulated run in MuJoCo's interactive viewer: ``view_simulation(result)``.

The viewer (``mujoco.viewer.launch_passive``) opens a window on the cell the run was simulated
in and replays the log in real time (``speed`` x), looping until the window is closed: the
logged joint positions are set and ``mj_forward`` is called, nothing is simulated again. The
planned tool path, the actual trace, the contact-force arrow and the payload box are drawn as
in the video (:mod:`forgepath.control.simulation.video`), with the time and the force in the top left.

A window needs a display. On Linux without ``DISPLAY`` or ``WAYLAND_DISPLAY``,
:func:`require_display` (called first by :func:`view_simulation`) raises
:class:`NoDisplayError`; render a video instead (``forgepath simulate ... --video``). On macOS
MuJoCo's passive viewer needs the script to run under ``mjpython``.
"""

from __future__ import annotations

import logging
import os
import sys
import time

import numpy as np

from forgepath.control.simulation.video import SceneDecorations

from .simulate import SimulationResult
from .video import contact_force_vectors, planned_tool_path, simulation_cell

_log = logging.getLogger(__name__)

FRAME_PERIOD_S = 1.0 / 60.0  # s of wall time between viewer updates
PAUSE_AT_END_S = 1.0  # s of wall time the last pose is held before the replay starts again


class NoDisplayError(RuntimeError):
    """There is no display to open the viewer's window on."""


def require_display() -> None:
    """Raise :class:`NoDisplayError` when no window can be opened (Linux: neither ``DISPLAY``
    nor ``WAYLAND_DISPLAY`` is set). Other systems are assumed to have a display."""
    if sys.platform.startswith("linux") and not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")):
        raise NoDisplayError(
            "no display (DISPLAY and WAYLAND_DISPLAY are unset), so MuJoCo's viewer cannot open a window; "
            "render a video of the run instead (--video)"
        )


def view_simulation(result: SimulationResult, *, speed: float = 1.0, loop: bool = True) -> None:
    """Open MuJoCo's viewer on the cell of `result` and replay its log until the window closes.

    Args:
        result: what ``forgepath.simulate`` returned.
        speed: playback speed, x real time.
        loop: start again after the end (holding the last pose PAUSE_AT_END_S s first);
            False: hold the last pose until the window closes.

    Raises:
        NoDisplayError: no display to open a window on (see :func:`require_display`).
        ValueError: `speed` is not > 0.
    """
    if not speed > 0:
        raise ValueError(f"speed must be > 0, got {speed}")
    require_display()
    import mujoco
    import mujoco.viewer

    log = result.log
    cell = simulation_cell(result)
    model, data = cell.model, cell.data
    t = np.asarray(log["t"], dtype=float)
    q = np.asarray(log["q"], dtype=float)
    force = contact_force_vectors(result)
    force_n = np.asarray(log["force_n"], dtype=float)
    decorations = SceneDecorations(model, log["tool_pos"], force, planned_tool_path(result, cell),
                                   result.plan.trajectory.payload(t))  # fmt: skip
    duration = float(log.duration)
    cycle = duration / speed + (PAUSE_AT_END_S if loop else 0.0)
    _log.info("replaying %.2f s of %s in MuJoCo's viewer at %g x real time", duration, result.plan.scenario.name, speed)
    with mujoco.viewer.launch_passive(model, data, show_left_ui=False, show_right_ui=False) as viewer:
        start = time.perf_counter()
        while viewer.is_running():
            elapsed = time.perf_counter() - start
            wall = elapsed % cycle if loop else min(elapsed, duration / speed)
            sim_t = min(wall * speed, duration)
            row = int(np.clip(np.searchsorted(t - t[0], sim_t + 1e-9, side="right") - 1, 0, len(t) - 1))
            with viewer.lock():
                data.qpos[cell.qpos_adr] = q[row]
                mujoco.mj_forward(model, data)
                scn = viewer.user_scn
                scn.ngeom = 0
                decorations.add(scn, data, row)
            # set_texts takes the viewer's lock itself: inside `with viewer.lock()` it deadlocks
            viewer.set_texts((None, mujoco.mjtGridPos.mjGRID_TOPLEFT, "time\ncontact force",
                              f"{t[row]:.2f} s\n{force_n[row]:.1f} N"))  # fmt: skip
            viewer.sync()
            time.sleep(FRAME_PERIOD_S)


__all__ = ["NoDisplayError", "require_display", "view_simulation"]
