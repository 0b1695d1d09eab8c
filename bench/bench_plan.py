"""Planning time per scenario split by stage, and its scaling with the grid resolution.

    python bench/bench_plan.py [--json OUT] [--no-jerk]

1. Every shipped scenario through ``forgepath.plan``: wall time per stage (IK, TOPP-RA with
   the feasibility refinement, jerk limiting, Ruckig moves, dense verification, collision
   check, OMPL re-planning, the protective stops' check) and total; the stops' share of it,
   whether they keep the clearance and joint ranges, and their least clearance (mm).
2. One Cartesian path (the billet carry of scenarios/billet_transfer.yaml: a blended polyline
   with the 20 kg billet and tool speed caps) at 100, 1 000 and 10 000 grid points:
   plain TOPP-RA alone (toppra's own constraint classes, same limits) against forgepath's
   end-to-end plan of that path (IK + TOPP-RA + refinement + dense verification) on a grid of
   as many points (the path's knots, which forgepath's grid holds, plus evenly spaced ones;
   ``forgepath_grid`` is the final count), the ratio
   (target: <= 5x at 1 000 points) and the cost per grid point (linear growth: roughly flat).
   Each time is the best of 5 runs (the machine is shared); forgepath's stages (plain
   TOPP-RA reference, tightened solves, dense verification) are those of that run.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np
import toppra.constraint as tc

import forgepath as fp
from forgepath.planner import _tcp_pose, cartesian_path
from forgepath.planning import solve_path_ik
from forgepath.planning.timing.constraints import ToolSpeedCap, ToolTangent, plain_toppra_constraints
from forgepath.planning.timing.inverse_dynamics import InverseDynamics, payload_parameters
from forgepath.planning.timing.topp import ToppSettings, parametrize_path, toppra_piece, uniform_gridpoints
from forgepath.planning.timing.trajectory import path_breakpoints

SCENARIOS = Path(__file__).resolve().parent.parent / "scenarios"
STAGES = ("ik", "toppra", "jerk", "ruckig", "verify", "collision", "replan", "stops")  # plan.stage_seconds


def bench_scenarios(jerk: bool) -> list[dict]:
    rows = []
    for path in sorted(SCENARIOS.glob("*.yaml")):
        tic = time.perf_counter()
        # timed whatever the checks find (press tending without jerk limits brakes into the ram)
        plan = fp.plan(path, jerk_limited=jerk, allow_collisions=True)
        total = time.perf_counter() - tic
        stages = {f"{k}_s": plan.stage_seconds.get(k, 0.0) for k in STAGES}
        stops = plan.stops
        rows.append({"scenario": path.stem, "duration_s": plan.trajectory.duration, "total_s": total, **stages,
                     "stops_share": stages["stops_s"] / total, "stops_kept": not stops.problems(),
                     "stop_room_mm": 1e3 * stops.min_clearance})  # fmt: skip
    return rows


def _carry() -> tuple:
    scenario = fp.load_scenario(SCENARIOS / "billet_transfer.yaml")
    plan = fp.plan(scenario, jerk_limited=False)
    index = next(i for i, s in enumerate(scenario.segments) if s.name == "carry")
    timing = plan.segments[index]
    q0 = plan.trajectory.sample(np.array([timing.t_start]))[0][0]
    segment = scenario.segments[index]
    carried = scenario.payload_on(index)
    return plan.robot, segment, q0, carried.at(0.0)


def _best(repeats: int, run):
    """The fastest of `repeats` runs of `run()` (the machine is shared: the minimum is the
    run least disturbed), as (seconds, result of that run)."""
    best = None
    for _ in range(repeats):
        tic = time.perf_counter()
        result = run()
        seconds = time.perf_counter() - tic
        if best is None or seconds < best[0]:
            best = (seconds, result)
    return best


def toppra_user_constraints(robot, payload, cap, tangent) -> list:
    """The limits as a toppra user writes them: plain_toppra_constraints, but with toppra's own
    JointTorqueConstraint (RNEA per grid point from Python) instead of forgepath's batched
    copy of it, so that "TOPP-RA alone" is what toppra itself costs."""
    dynamics = InverseDynamics(robot)
    torque_max = robot.limits.torque_max
    own = tc.JointTorqueConstraint(dynamics.rnea_function(payload_parameters(payload)),
                                   np.column_stack([-torque_max, torque_max]), robot.friction_coulomb)  # fmt: skip
    plain = plain_toppra_constraints(robot, payload, cap, tangent, dynamics=dynamics)
    return [own if isinstance(c, tc.JointTorqueConstraint) else c for c in plain]


def bench_scaling(resolutions=(100, 1000, 10000), repeats: int = 5) -> list[dict]:
    robot, segment, q0, payload = _carry()
    cap = ToolSpeedCap(float(segment.speed.linear), float(segment.speed.angular))
    rows = []
    ik_s, joint_path = _best(repeats, lambda: solve_path_ik(robot, cartesian_path(segment, _tcp_pose(robot, q0)), q0))
    runs = joint_path.runs()
    for n in resolutions:
        toppra_s = forgepath_s = d_plain = d_fp = 0.0
        grid_fp = solves = 0
        stages = {"reference": 0.0, "solve": 0.0, "verify": 0.0}
        for run in runs:
            path = run.as_toppra_path()
            grid = uniform_gridpoints(path, max(2, int(n * run.length / joint_path.length)))
            plain = toppra_user_constraints(robot, payload, cap, ToolTangent.from_kinematics(robot, path))
            seconds, piece = _best(repeats, lambda: toppra_piece(path, plain, grid))
            toppra_s += seconds
            d_plain += piece.duration
            # The same number of grid points in all: forgepath's grid holds the path's knots
            # (IK samples), so it gets that many fewer evenly spaced ones.
            even = max(2, len(grid) - len(path_breakpoints(path)))
            settings = ToppSettings(gridpoints=even, max_gridpoints=max(2000, 2 * len(grid)))
            seconds, fixed = _best(repeats, lambda: parametrize_path(
                path, robot, payload, tool_speed_cap=cap, gridpoints=even, settings=settings))  # fmt: skip
            forgepath_s += seconds
            d_fp += fixed.duration
            grid_fp += fixed.report.stats.gridpoints
            solves += fixed.report.stats.iterations
            for stage in stages:
                stages[stage] += fixed.report.stats.stage_seconds[stage]
        end_to_end = ik_s + forgepath_s
        rows.append({
            "gridpoints": n, "forgepath_grid": grid_fp, "solves": solves, "ik_s": ik_s, "toppra_alone_s": toppra_s,
            "forgepath_topp_s": forgepath_s,
            **{f"{stage}_s": value for stage, value in stages.items()},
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
