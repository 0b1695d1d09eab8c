"""How far the collision rule's joint residual stays below its threshold in runs without faults.

The C step does not report its fast residual, so this replays it offline from the logged run:
the same `observer_update` function the step compiles, on the logged measurements (q, qd, the
wrist reading), the torque sent over each interval (less the friction fed forward, as the step
keeps it) and the step's own d_hat. It prints, per scenario, planned with and without jerk
limits, the largest |fast residual - d_hat| / (floor + factor |d_hat|) over free motion, where 1
is the rule's threshold (it then needs `collision_steps` in a row):

- with the reading at the interval's start alone (the rule before session 20);
- with, per joint, the end of the interval whose residual is nearer d_hat (the rule now).

    python bench/bench_collision_margin.py [--scenario press_tending ...]
"""

from __future__ import annotations

import argparse
import os
import time

import numpy as np

import forgepath as fp
from forgepath.control.hybrid.controller import HybridSettings
from forgepath.control.hybrid.disturbance_observer import observer_update_function

SCENARIOS = ("ladle_pouring", "billet_transfer", "press_tending", "deburr_casting", "ur10_deburr")


def residual_margins(result) -> tuple[float, float]:
    """(start's reading, nearer end): the largest residual over its threshold in free motion."""
    log, robot = result.log, result.plan.robot
    update = observer_update_function(robot)
    supervision = HybridSettings().supervision
    torque_max = np.asarray(robot.limits.torque_max)
    floor, bound = supervision.collision_torque_fraction * torque_max, 10.0 * torque_max
    t, q, qd, wrench = log["t"], log["q_meas"], log["qd_meas"], log["wrench"]
    tau = log["tau_cmd"] - log["friction_feedforward"]
    d_hat, free = log["disturbance"], log["phase"] == 0
    start_only, nearer = np.zeros(robot.nq), np.zeros(robot.nq)
    worst = np.zeros(2)
    for k in range(1, len(log)):
        args = (q[k - 1], qd[k - 1], wrench[k - 1], wrench[k], qd[k], t[k] - t[k - 1], tau[k - 1])
        start_only = np.asarray(update(*args, start_only, supervision.collision_filter_time, bound)[0]).ravel()
        with_start, with_end = (np.asarray(x).ravel() for x in update(*args, nearer, supervision.collision_filter_time,
                                                                       bound))  # fmt: skip
        nearer = np.where(np.abs(with_end - d_hat[k]) < np.abs(with_start - d_hat[k]), with_end, with_start)
        if free[k] and k > 5:  # (the first steps fill the torque history)
            limit = floor + supervision.collision_residual_factor * np.abs(d_hat[k])
            worst = np.maximum(worst, [np.max(np.abs(r - d_hat[k]) / limit) for r in (start_only, nearer)])
    return float(worst[0]), float(worst[1])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenario", nargs="+", default=list(SCENARIOS))
    args = parser.parse_args()
    print(f"load average {os.getloadavg()[0]:.2f}; hybrid, no faults; 1.00 = the threshold")
    print(f"{'scenario':18s} {'jerk limits':>11s} {'start only':>11s} {'nearer end':>11s}  event")
    for name in args.scenario:
        for jerk_limited in (True, False):
            started = time.perf_counter()
            result = fp.simulate(None, plan=fp.plan(f"scenarios/{name}.yaml", jerk_limited=jerk_limited))
            start_only, nearer = residual_margins(result)
            stop = result.metrics.get("protective_stop")
            print(f"{name:18s} {'yes' if jerk_limited else 'no':>11s} {start_only:11.2f} {nearer:11.2f}  "
                  f"{stop['kind'] if stop else '-'} ({time.perf_counter() - started:.0f} s)", flush=True)  # fmt: skip


if __name__ == "__main__":
    main()
