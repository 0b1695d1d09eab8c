"""Global pose IK and collision-free move planning times.

    python bench/bench_global_ik.py [--poses N] [--json OUT]

1. Time per pose of the global IK (every branch, 2 pi equivalents, nearest chosen) on smec6:
   the analytic solution against the numeric multi-start (1 + 8 branch seeds + 24 Halton
   seeds, damped Gauss-Newton), over N random reachable poses (FK of random joints); and the
   numeric multi-start on the UR5 (no spherical wrist: the only way there). Median and p90,
   and how often both methods choose the same solution.
2. OMPL planning of smec6 around a 0.3 x 0.3 x 0.9 m pillar (the test obstacle of
   tests/test_collision_free_move.py, coal distances on the URDF's collision shapes, 10 mm
   margin): RRTConnect time, simplification time, dense re-check, and the TOPP-RA +
   jerk-limited timing, over 5 seeds.
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import time
from pathlib import Path

import numpy as np

import forgepath.robots as fr
from forgepath.planning.collision.free_move import plan_collision_free_move, time_collision_free_path
from forgepath.planning.ik.global_ik import solve_pose_ik_global
from forgepath.planning.ik.tool_kinematics import ToolKinematics

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "tests"))


def _stats(values: list[float]) -> dict:
    ordered = sorted(values)
    return {"median_ms": 1e3 * statistics.median(ordered), "p90_ms": 1e3 * ordered[int(0.9 * (len(ordered) - 1))],
            "count": len(ordered)}  # fmt: skip


def bench_ik(robot: fr.Robot, poses: int, methods: tuple[str, ...], seed: int = 0) -> dict:
    kinematics = ToolKinematics.for_robot(robot)
    rng = np.random.default_rng(seed)
    lower = np.maximum(robot.limits.position_min, -np.pi)
    upper = np.minimum(robot.limits.position_max, np.pi)
    times = {m: [] for m in methods}
    chosen = {m: [] for m in methods}
    for _ in range(poses):
        target = kinematics.pose(rng.uniform(lower, upper))
        start = rng.uniform(lower, upper)
        for method in methods:
            tic = time.perf_counter()
            chosen[method].append(solve_pose_ik_global(robot, target, start, method=method))
            times[method].append(time.perf_counter() - tic)
    out = {m: _stats(t) for m, t in times.items()}
    if len(methods) == 2:
        a, b = (chosen[m] for m in methods)
        out["same_choice"] = sum(bool(np.max(np.abs(x - y)) < 1e-4) for x, y in zip(a, b)) / poses
    return out


def bench_ompl(seeds: int = 5) -> dict:
    from test_collision_free_move import Q_A, Q_B, PillarCell

    robot = fr.load("smec6")
    cell = PillarCell(robot)
    rows = []
    for seed in range(seeds):
        tic = time.perf_counter()
        path = plan_collision_free_move(robot, Q_A, Q_B, cell.is_valid, seed=seed)
        total = time.perf_counter() - tic
        tic = time.perf_counter()
        pieces = time_collision_free_path(robot, path)
        timing = time.perf_counter() - tic
        rows.append({"seed": seed, "plan_s": total, **{f"{k}_s": v for k, v in path.seconds.items()},
                     "waypoints": len(path.waypoints), "raw_waypoints": len(path.raw_waypoints),
                     "stops": len(path.joint_path.corners), "timing_s": timing,
                     "duration_s": sum(p.duration for p in pieces)})  # fmt: skip
    return {"rows": rows, "median_plan_s": statistics.median(r["plan_s"] for r in rows),
            "median_planner_s": statistics.median(r["planner_s"] for r in rows)}  # fmt: skip


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--poses", type=int, default=50)
    parser.add_argument("--json", type=Path)
    args = parser.parse_args()
    from conftest import ur5_urdf_path

    results = {
        "smec6_ik": bench_ik(fr.load("smec6"), args.poses, ("analytic", "numeric")),
        "ur5_ik": bench_ik(fr.load(ur5_urdf_path()), max(10, args.poses // 2), ("numeric",)),
        "ompl_pillar": bench_ompl(),
    }
    for name in ("smec6_ik", "ur5_ik"):
        for method, row in results[name].items():
            if isinstance(row, dict):
                print(f"{name} {method:9s}: median {row['median_ms']:.1f} ms, p90 {row['p90_ms']:.1f} ms per pose "
                      f"({row['count']} poses)")  # fmt: skip
        if "same_choice" in results[name]:
            print(
                f"{name}: analytic and numeric choose the same solution for {100 * results[name]['same_choice']:.0f} %"
            )
    for row in results["ompl_pillar"]["rows"]:
        print(
            "ompl seed {seed}: plan {plan_s:.2f} s (RRTConnect {planner_s:.2f}, simplify {simplify_s:.2f}, "
            "check {check_s:.2f}), {raw_waypoints} -> {waypoints} waypoints, {stops} stops; "
            "timing {timing_s:.2f} s, move {duration_s:.3f} s".format(**row)
        )
    if args.json:
        args.json.write_text(json.dumps(results, indent=2))


if __name__ == "__main__":
    main()
