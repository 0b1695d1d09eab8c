"""Cost of the collision check (issue 13): dense checking per second of trajectory, and the
planning time of each shipped scenario without and with it, in the same run.

    python bench/bench_collision.py [--no-jerk-limit] [--repeat N]

Prints a Markdown table (append it to bench/RESULTS.md with the date).
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import forgepath as fp
from forgepath.planning.collision.task import check_task, task_checker

SCENARIOS = sorted((Path(__file__).parent.parent / "scenarios").glob("*.yaml"))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--no-jerk-limit", action="store_true")
    parser.add_argument("--repeat", type=int, default=1, help="plans per scenario and setting (best kept)")
    args = parser.parse_args()
    jerk = not args.no_jerk_limit
    rows = []
    for path in SCENARIOS:
        best = {}
        for check in (False, True):
            times = []
            for _ in range(args.repeat):
                tic = time.perf_counter()
                plan = fp.plan(path, jerk_limited=jerk, check_collisions=check)
                times.append(time.perf_counter() - tic)
            best[check] = (min(times), plan)
        plan = best[True][1]
        checker = task_checker(plan.task)
        tic = time.perf_counter()
        report = check_task(plan.task, checker)
        seconds = time.perf_counter() - tic
        checks = sum(s.checks for s in report.segments)
        pairs = len(checker.model.pair_bodies)
        tic = time.perf_counter()
        for _ in range(2000):
            checker.clearance(plan.task.robot.neutral)
        per_query = (time.perf_counter() - tic) / 2000
        closest = report.closest
        rows.append([path.stem, f"{plan.trajectory.duration:.2f}", str(pairs), str(checks), f"{1e6 * per_query:.0f}",
                     f"{1e3 * seconds / plan.trajectory.duration:.0f}", f"{best[False][0]:.1f}", f"{best[True][0]:.1f}",
                     f"{100 * (best[True][0] / best[False][0] - 1):+.0f} %",
                     f"{1e3 * closest.min_clearance:.1f} mm ({closest.body_a} / {closest.body_b})"])  # fmt: skip
    header = ["scenario", "duration s", "pairs", "checks", "query us", "check ms per s of motion", "plan s, no check",
              "plan s, checked", "planning time", "min clearance (pair)"]  # fmt: skip
    print("| " + " | ".join(header) + " |")
    print("|" + "---|" * len(header))
    for row in rows:
        print("| " + " | ".join(row) + " |")


if __name__ == "__main__":
    main()
