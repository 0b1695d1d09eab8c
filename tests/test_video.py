"""Videos of simulated runs (forgepath.control.simulation.video, forgepath.video) and the viewer's no-display error.

Rendering needs offscreen OpenGL: the tests run with MUJOCO_GL=egl (as .ci/run sets it); without
it they fail with RenderingUnavailableError, which names MUJOCO_GL.
"""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap
from pathlib import Path

import mujoco
import numpy as np
import pinocchio as pin
import pytest
from sim_helpers import deburr_plan
from video_frames import read_video, synthetic_motion

import forgepath as fp
from forgepath.control.cell.cell import build_cell
from forgepath.control.simulation.video import (
    CameraView,
    SceneDecorations,
    frame_camera,
    frame_times,
    render_video,
    simplify_path,
)

REPO = Path(__file__).resolve().parent.parent


@pytest.fixture(scope="module")
def plan():
    return deburr_plan()


@pytest.fixture(scope="module")
def cell(plan):
    return build_cell(plan.robot, plan.scenario.surfaces)


# -- the video of a real run ------------------------------------------------------------------------


def test_video_of_a_simulated_run_has_the_frames_size_and_motion_asked_for(plan, tmp_path):
    from forgepath.video import render_simulation_video

    result = fp.simulate(None, controller="pid", plan=plan, duration=2.0)
    calls = []
    out = render_simulation_video(
        result, tmp_path / "run.mp4", speed=2.0, progress=lambda done, total: calls.append((done, total))
    )

    assert out == tmp_path / "run.mp4" and out.stat().st_size > 10_000
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run.mp4"]  # no temporary file left
    meta, frames = read_video(out)
    expected = round(result.log.duration * 30 / 2.0)  # duration * fps / speed
    assert len(frames) == expected == 30
    assert tuple(meta["size"]) == (1280, 720) and meta["fps"] == pytest.approx(30.0)
    assert calls[-1] == (expected, expected) and len(calls) == expected
    first, last = frames[0].astype(float), frames[-1].astype(float)
    assert first.std() > 20  # a picture, not a blank frame
    # the robot moves on the approach: the pictures differ where it is (the overlay's clock too)
    assert np.abs(last - first).mean() > 1.0
    moved = np.abs(last - first).max(axis=2) > 40
    assert moved.mean() > 0.01


# -- pieces -------------------------------------------------------------------------------------------


def test_frame_times_give_duration_times_fps_over_speed_frames():
    assert len(frame_times(2.0, 30, 1.0)) == 60
    assert len(frame_times(2.0, 30, 2.0)) == 30
    assert len(frame_times(1.0, 30, 0.5)) == 60
    times = frame_times(2.0, 30, 2.0)
    assert times[0] == 0.0 and np.allclose(np.diff(times), 2.0 / 30)
    with pytest.raises(ValueError):
        frame_times(1.0, 30, 0.0)


def test_simplified_path_keeps_the_corners_and_stays_within_tolerance():
    side = np.linspace(0.0, 1.0, 500)
    square = np.concatenate([
        np.column_stack([side, 0 * side, 0 * side]), np.column_stack([1 + 0 * side, side, 0 * side]),
        np.column_stack([1 - side, 1 + 0 * side, 0 * side]),
    ])  # fmt: skip
    noisy = square + np.random.default_rng(0).normal(scale=1e-5, size=square.shape)
    keep = simplify_path(noisy, tolerance=1e-3)
    assert keep[0] == 0 and keep[-1] == len(noisy) - 1 and len(keep) <= 6  # 4 corners (a tie may add one)
    for corner in ([1, 0, 0], [1, 1, 0]):
        assert np.linalg.norm(noisy[keep] - corner, axis=1).min() < 1e-4
    for i, j in zip(keep[:-1], keep[1:]):  # every point within the tolerance of its segment
        a, ab = noisy[i], noisy[j] - noisy[i]
        inner = noisy[i : j + 1] - a
        along = np.clip(inner @ ab / (ab @ ab), 0, 1)
        assert np.linalg.norm(inner - along[:, None] * ab, axis=1).max() <= 1e-3
    assert len(simplify_path(noisy, tolerance=1e-6, max_points=50)) <= 50


def test_camera_framing_puts_every_point_in_the_picture():
    rng = np.random.default_rng(1)
    points = rng.uniform([-0.5, -1.0, 0.0], [1.5, 1.0, 1.8], size=(200, 3))
    view = frame_camera(points, azimuth=120.0, elevation=-30.0, fovy=45.0, aspect=16 / 9, margin=1.0)
    az, el = np.radians(view.azimuth), np.radians(view.elevation)
    forward = np.array([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)])
    right = np.array([np.sin(az), -np.cos(az), 0.0])
    up = np.cross(right, forward)
    eye = np.array(view.lookat) - view.distance * forward
    rel = points - eye
    depth = rel @ forward
    tan_y = np.tan(np.radians(22.5))
    assert (depth > 0).all()
    assert (np.abs(rel @ right) / depth <= tan_y * 16 / 9 + 1e-9).all()
    assert (np.abs(rel @ up) / depth <= tan_y + 1e-9).all()
    # tight: some point is on the picture's border
    assert max((np.abs(rel @ right) / depth / (tan_y * 16 / 9)).max(), (np.abs(rel @ up) / depth / tan_y).max()) > 0.999


def test_scene_decorations_draw_path_trace_force_arrow_and_payload_box(cell):
    t, q, tool = synthetic_motion(cell, n=200)
    force = np.zeros((len(t), 3))
    force[150] = [0.0, 0.0, 120.0]
    box = np.array([0.3, 0.1, 0.06])  # a uniform box of these sides, its centre 0.1 m along tool z
    mass = 5.0
    inertia = mass / 12 * np.diag([box[1] ** 2 + box[2] ** 2, box[0] ** 2 + box[2] ** 2, box[0] ** 2 + box[1] ** 2])
    payload = np.tile(pin.Inertia(mass, np.array([0.0, 0.0, 0.1]), inertia).toDynamicParameters(), (len(t), 1))
    payload[:50] = 0.0  # picked up at row 50
    decorations = SceneDecorations(cell.model, tool, force, tool + [0.0, 0.0, 0.01], payload, force_scale=0.001)
    scene = mujoco.MjvScene(cell.model, maxgeom=decorations.max_geoms)
    data = mujoco.MjData(cell.model)

    def drawn(row):
        data.qpos[cell.qpos_adr] = q[row]
        mujoco.mj_forward(cell.model, data)
        scene.ngeom = 0
        decorations.add(scene, data, row)
        return [scene.geoms[i] for i in range(scene.ngeom)]

    geoms = drawn(10)
    kinds = [g.type for g in geoms]
    assert mujoco.mjtGeom.mjGEOM_ARROW not in kinds and mujoco.mjtGeom.mjGEOM_BOX not in kinds
    lines_early = kinds.count(mujoco.mjtGeom.mjGEOM_LINE)
    geoms = drawn(150)
    kinds = [g.type for g in geoms]
    assert kinds.count(mujoco.mjtGeom.mjGEOM_LINE) > lines_early  # the trace grows
    arrow = geoms[kinds.index(mujoco.mjtGeom.mjGEOM_ARROW)]
    assert np.allclose(arrow.pos, tool[150], atol=1e-6)
    assert np.allclose(np.asarray(arrow.mat)[:, 2], [0, 0, 1], atol=1e-6)  # along the force
    box_geom = geoms[kinds.index(mujoco.mjtGeom.mjGEOM_BOX)]
    assert np.allclose(np.sort(box_geom.size), np.sort(box / 2), atol=1e-6)  # the equivalent-inertia box
    site_pos, site_rot = data.site_xpos[cell.tool_site_id], data.site_xmat[cell.tool_site_id].reshape(3, 3)
    assert np.allclose(box_geom.pos, site_pos + site_rot @ [0.0, 0.0, 0.1], atol=1e-6)


def test_a_failed_render_leaves_no_file_and_the_old_video_untouched(cell, tmp_path):
    t, q, tool = synthetic_motion(cell, n=300)
    target = tmp_path / "video.mp4"
    target.write_bytes(b"old video")

    def interrupt(done, total):
        if done == 3:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        render_video(cell, target, t, q, tool, np.zeros_like(tool), tool, width=160, height=90, progress=interrupt,
                     camera=CameraView((1.0, 0.0, 1.0), 3.0, 120.0, -30.0))  # fmt: skip
    assert target.read_bytes() == b"old video"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["video.mp4"]
    with pytest.raises(ValueError, match="even"):
        render_video(cell, target, t, q, tool, np.zeros_like(tool), tool, width=161, height=90)


def test_without_offscreen_opengl_the_error_names_mujoco_gl(tmp_path):
    script = textwrap.dedent(
        """
        import numpy as np
        import forgepath.robots as fr
        from forgepath.control.cell.cell import build_cell
        from forgepath.control.simulation.video import RenderingUnavailableError, render_video
        cell = build_cell(fr.load("smec6"), {})
        q = np.tile(cell.robot.neutral, (10, 1))
        try:
            render_video(cell, "x.mp4", np.arange(10) * 0.001, q, np.zeros((10, 3)), np.zeros((10, 3)), np.zeros((2, 3)))
        except RenderingUnavailableError as exc:
            print("ERROR:", exc)
        """
    )
    env = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY")}
    env["MUJOCO_GL"] = "glfw"  # a window-system context, and no display for it
    done = subprocess.run([sys.executable, "-c", script], cwd=tmp_path, env=env, capture_output=True, text=True,
                          timeout=300)  # fmt: skip
    assert "ERROR:" in done.stdout, done.stderr[-2000:]
    message = done.stdout.split("ERROR:", 1)[1]
    assert "MUJOCO_GL=glfw" in message and "MUJOCO_GL=egl" in message
    assert not (tmp_path / "x.mp4").exists()


# -- the viewer -------------------------------------------------------------------------------------


def test_viewer_without_a_display_says_so_in_one_line(monkeypatch):
    from forgepath.viewer import NoDisplayError, require_display, view_simulation

    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    monkeypatch.setattr(sys, "platform", "linux")
    with pytest.raises(NoDisplayError) as caught:
        require_display()
    message = str(caught.value)
    assert "\n" not in message and "display" in message and "--video" in message
    with pytest.raises(NoDisplayError):
        view_simulation(object())  # refused before the result is looked at
