"""Planning time per scenario split by stage, and its scaling with the grid resolution.

    python bench/bench_plan.py [--json OUT] [--no-jerk]

1. Every shipped scenario through ``forgepath.plan``: wall time per stage (IK, TOPP-RA with
   the feasibility refinement, jerk limiting, Ruckig moves, dense verification) and total.
2. One Cartesian path (the billet carry of scenarios/billet_transfer.yaml: a blended polyline
   with the 20 kg billet and tool speed caps) at 100, 1 000 and 10 000 grid points:
   plain TOPP-RA alone (toppra's own constraint classes, same limits) against forgepath's
   end-to-end plan of that path (IK + TOPP-RA + refinement + dense verification), the ratio
   (target: <= 5x at 1 000 points) and the cost per grid point (linear growth: roughly flat).
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

import forgepath as fp
from forgepath.planner import _tcp_pose, cartesian_path
from forgepath.planning import solve_path_ik
from forgepath.planning.constraints import ToolSpeedCap, ToolTangent, plain_toppra_constraints
from forgepath.planning.topp import ToppSettings, parametrize_path, toppra_piece, uniform_gridpoints

SCENARIOS = Path(__file__).resolve().parent.parent / "scenarios"


def bench_scenarios(jerk: bool) -> list[dict]:
    rows = []
    for path in sorted(SCENARIOS.glob("*.yaml")):
        tic = time.perf_counter()
        plan = fp.plan(path, jerk_limited=jerk, progress=False)
        total = time.perf_counter() - tic
        rows.append({"scenario": path.stem, "duration_s": plan.trajectory.duration, "total_s": total,
                     **{f"{k}_s": v for k, v in plan.stage_seconds.items()}})  # fmt: skip
    return rows


def _carry(repeats: int = 3) -> tuple:
    scenario = fp.load_scenario(SCENARIOS / "billet_transfer.yaml")
    plan = fp.plan(scenario, jerk_limited=False, progress=False)
    index = next(i for i, s in enumerate(scenario.segments) if s.name == "carry")
    timing = plan.segments[index]
    q0 = plan.trajectory.sample(np.array([timing.t_start]))[0][0]
    segment = scenario.segments[index]
    carried = scenario.payload_on(index)
    return plan.robot, segment, q0, carried.at(0.0)


def bench_scaling(resolutions=(100, 1000, 10000)) -> list[dict]:
    robot, segment, q0, payload = _carry()
    cap = ToolSpeedCap(float(segment.speed.linear), float(segment.speed.angular))
    rows = []
    for n in resolutions:
        tic = time.perf_counter()
        cart = cartesian_path(segment, _tcp_pose(robot, q0))
        joint_path = solve_path_ik(robot, cart, q0)
        ik_s = time.perf_counter() - tic
        runs = joint_path.runs()
        toppra_s, forgepath_s, d_plain, d_fp = 0.0, 0.0, 0.0, 0.0
        for run in runs:
            path = run.as_toppra_path()
            grid = uniform_gridpoints(path, max(2, int(n * run.length / joint_path.length)))
            plain = plain_toppra_constraints(robot, payload, cap, ToolTangent.from_kinematics(robot, path))
            tic = time.perf_counter()
            piece = toppra_piece(path, plain, grid)
            toppra_s += time.perf_counter() - tic
            d_plain += piece.duration
            tic = time.perf_counter()
            settings = ToppSettings(gridpoints=len(grid), max_gridpoints=max(2000, 2 * len(grid)))
            fixed = parametrize_path(path, robot, payload, tool_speed_cap=cap, gridpoints=len(grid), settings=settings)
            forgepath_s += time.perf_counter() - tic
            d_fp += fixed.duration
        end_to_end = ik_s + forgepath_s
        rows.append({
            "gridpoints": n, "ik_s": ik_s, "toppra_alone_s": toppra_s, "forgepath_topp_s": forgepath_s,
            "end_to_end_s": end_to_end, "ratio_end_to_end_over_toppra": end_to_end / toppra_s,
            "us_per_gridpoint_end_to_end": 1e6 * end_to_end / n, "duration_toppra_s": d_plain,
            "duration_forgepath_s": d_fp, "duration_ratio": d_fp / d_plain,
        })  # fmt: skip
    return rows


def _print_table(rows: list[dict], title: str) -> None:
    print(f"\n{title}")
    keys = list(rows[0])
    print("  ".join(f"{k:>14.14}" for k in keys))
    for row in rows:
        print("  ".join(f"{v:>14.4g}" if isinstance(v, float) else f"{v!s:>14.14}" for v in row.values()))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--json", help="write the results to this file")
    parser.add_argument("--no-jerk", action="store_true", help="plan scenarios without jerk limiting")
    args = parser.parse_args()
    scenarios = bench_scenarios(jerk=not args.no_jerk)
    _print_table(scenarios, "planning time per scenario and stage (s)")
    scaling = bench_scaling()
    _print_table(scaling, "scaling with resolution, billet carry (blended polyline, 20 kg, tool speed caps)")
    if args.json:
        Path(args.json).write_text(json.dumps({"scenarios": scenarios, "scaling": scaling}, indent=2))


if __name__ == "__main__":
    main()
