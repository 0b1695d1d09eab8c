"""Rendering time of the run videos (forgepath.control.simulation.video) at 720p.

    MUJOCO_GL=egl python bench/bench_video.py [--duration 10] [--controller hybrid] [--width 1280 --height 720]

Plans scenarios/deburr_casting.yaml (without jerk re-timing, ~3 s), simulates `--duration` s of it
and renders the video of that run twice:

- frames only: ``ReplayRenderer.frame`` (mj_forward, scene, decorations, OpenGL render and read
  back, text overlay), no encoding;
- the whole video: ``render_video`` (the same, plus H.264 encoding by ffmpeg in its own process,
  which runs alongside on the other core), timed per frame by the progress callback, and the
  total wall time including ffmpeg's finish.

Prints ms per frame p50 / p99, frames per second, and the ratio of render time to the video's
duration (1.0: rendering takes as long as the video plays). Without a GPU, EGL is Mesa's software
rasteriser (llvmpipe), which uses every core: what else runs on the machine shows in the figures.
"""

from __future__ import annotations

import argparse
import os
import resource
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parent.parent


def _stats(label: str, seconds: np.ndarray, video_s: float) -> None:
    ms = 1e3 * np.asarray(seconds)
    total = float(np.sum(seconds))
    print(f"{label:>14}: {len(ms)} frames, p50 {np.percentile(ms, 50):.1f} ms, p99 {np.percentile(ms, 99):.1f} ms, "
          f"{len(ms) / total:.1f} frames/s; render time / video duration {total / video_s:.2f}")  # fmt: skip


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--duration", type=float, default=10.0, help="simulated seconds (default 10)")
    parser.add_argument("--controller", default="hybrid")
    parser.add_argument("--width", type=int, default=1280)
    parser.add_argument("--height", type=int, default=720)
    parser.add_argument("--fps", type=float, default=30.0)
    parser.add_argument("--frames-only", type=int, default=60, help="frames rendered without encoding (default 60)")
    parser.add_argument("--no-shadows", action="store_true", help="render without shadows")
    args = parser.parse_args()
    if "MUJOCO_GL" not in os.environ:
        print("note: MUJOCO_GL is unset; without a display set MUJOCO_GL=egl", file=sys.stderr)

    import forgepath as fp
    from forgepath.control.simulation.video import ReplayRenderer, frame_times, render_video
    from forgepath.video import contact_force_vectors, planned_tool_path, simulation_cell

    plan = fp.plan(REPO / "scenarios" / "deburr_casting.yaml", jerk_limited=False)
    result = fp.simulate(None, controller=args.controller, plan=plan, duration=args.duration)
    log = result.log
    cell = simulation_cell(result)
    t = np.asarray(log["t"])
    arrays = dict(t=t, q=log["q"], tool_pos=log["tool_pos"], force=contact_force_vectors(result),
                  planned_path=planned_tool_path(result, cell))  # fmt: skip
    extra = dict(force_ref=log["force_n_ref"], payload=plan.trajectory.payload(t), width=args.width, height=args.height,
                 shadows=not args.no_shadows)  # fmt: skip
    video_s = log.duration
    print(
        f"deburr_casting / {args.controller}: {video_s:.2f} s simulated, {args.width}x{args.height} at {args.fps:g} fps"
    )

    times = frame_times(video_s, args.fps)
    with ReplayRenderer(cell, **arrays, **extra) as replay:
        rows = replay.row_at(times)
        pick = np.linspace(0, len(rows) - 1, min(args.frames_only, len(rows))).round().astype(int)
        replay.frame(int(rows[pick[0]]))  # warm-up: textures, shadow map
        spent, cpu = [], time.process_time()
        for k in pick:
            tic = time.perf_counter()
            replay.frame(int(rows[k]), float(times[k]))
            spent.append(time.perf_counter() - tic)
        cpu = time.process_time() - cpu
    _stats("frames only", np.array(spent), len(spent) / args.fps)
    print(
        f"{'':>14}  CPU time (all of this process's threads, llvmpipe's too): {1e3 * cpu / len(spent):.1f} ms a frame"
    )

    stamps = []
    children = resource.getrusage(resource.RUSAGE_CHILDREN)
    with tempfile.TemporaryDirectory() as tmp:
        start = time.perf_counter()
        render_video(cell, Path(tmp) / "bench.mp4", **arrays, **extra, duration=video_s, fps=args.fps,
                     progress=lambda done, total: stamps.append(time.perf_counter()))  # fmt: skip
        wall = time.perf_counter() - start
        size = (Path(tmp) / "bench.mp4").stat().st_size
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    ffmpeg_cpu = (after.ru_utime + after.ru_stime) - (children.ru_utime + children.ru_stime)
    per_frame = np.diff(np.array(stamps))  # frame k+1 done after frame k: render, overlay, pipe to ffmpeg
    _stats("whole video", per_frame, len(per_frame) / args.fps)
    print(f"{'total':>14}: {wall:.1f} s wall (set-up, every frame, ffmpeg's finish) for {video_s:.2f} s of video: "
          f"ratio {wall / video_s:.2f}; {size / 1e6:.1f} MB ({8 * size / video_s / 1e6:.2f} Mbit/s)")  # fmt: skip
    print(f"{'':>14}  ffmpeg (libx264) CPU time: {1e3 * ffmpeg_cpu / len(stamps):.1f} ms a frame")
    print(f"load average at the end: {', '.join(f'{x:.1f}' for x in os.getloadavg())} ({os.cpu_count()} cores)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
