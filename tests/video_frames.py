"""Reading a rendered video back, and a joint motion to render: helpers of the video and
report tests."""

from __future__ import annotations

from pathlib import Path

import imageio_ffmpeg
import mujoco
import numpy as np


def read_video(path: Path) -> tuple[dict, list[np.ndarray]]:
    """The metadata and the RGB frames (H, W, 3) of a video, read back by imageio-ffmpeg's ffmpeg."""
    reader = imageio_ffmpeg.read_frames(str(path))
    meta = next(reader)
    width, height = meta["size"]
    frames = [np.frombuffer(frame, dtype=np.uint8).reshape(height, width, 3) for frame in reader]
    return meta, frames


def synthetic_motion(cell, n: int = 1000, dt: float = 0.001):
    """A joint motion away from the neutral pose and its TCP positions (m, world): t, q, tool_pos."""
    t = np.arange(n) * dt
    s = 0.5 - 0.5 * np.cos(np.pi * t / t[-1])
    q = cell.robot.neutral + s[:, None] * np.array([0.6, 0.3, -0.2, 0.3, 0.2, 0.5])
    data = mujoco.MjData(cell.model)
    tool = np.empty((n, 3))
    for k in range(n):
        data.qpos[cell.qpos_adr] = q[k]
        mujoco.mj_kinematics(cell.model, data)
        tool[k] = data.site_xpos[cell.tool_site_id]
    return t, q, tool
