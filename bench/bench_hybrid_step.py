"""Step time of the hybrid controller as Python sees it, and of its C step alone, p50 / p99.

    python bench/bench_hybrid_step.py [--seconds 4] [--repeats 3]

Records `--seconds` of the deburring plan in the MuJoCo cell (fast free move, descent, guarded
approach, force ramp, tangential motion under 150 N), then replays the recorded measurements
and references into a fresh controller `--repeats` times, timing ``compute`` (what Python sees:
packing the reference, the ctypes call, the info dict) and, in the same calls, the C step's own
clock (``last_info["c_step_us"]``, fp_step_info.step_us). Replays are identical (the controller
is deterministic), so the per-step minimum over the replays removes the time the process spent
preempted by other load on the machine; both figures are printed, with the load average.
Targets: p99 <= 200 us; Python's step within 2x of the C step.
"""

from __future__ import annotations

import argparse
import os
import time
from pathlib import Path

import numpy as np

import forgepath as fp
from forgepath.control.cell.cell import build_cell
from forgepath.control.registry import factory
from forgepath.control.simulation.loop import run
from forgepath.control.simulation.reference import ReferenceGenerator

SCENARIO = Path(__file__).resolve().parent.parent / "scenarios" / "deburr_casting.yaml"


class Recording:
    """Passes compute through to a controller and keeps its inputs and torques (also used by
    bench_export_c.py)."""

    def __init__(self, controller):
        self.controller = controller
        self.inputs, self.taus = [], []

    def reset(self):
        self.controller.reset()

    @property
    def last_info(self):
        return self.controller.last_info

    def compute(self, t, measurement, reference):
        tau = self.controller.compute(t, measurement, reference)
        self.inputs.append((t, measurement, reference))
        self.taus.append(np.array(tau))
        return tau


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--seconds", type=float, default=4.0)
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()

    plan = fp.plan(SCENARIO, jerk_limited=False)
    # The closed loop timed on its own: recording keeps every step's objects alive, and the
    # garbage collector's passes over them would be timed too.
    log = run(build_cell(plan.robot, plan.scenario.surfaces), factory("hybrid")(plan, {}), ReferenceGenerator(plan),
              args.seconds, payload_schedule=plan.trajectory.payload)  # fmt: skip
    recording = Recording(factory("hybrid")(plan, {}))
    run(build_cell(plan.robot, plan.scenario.surfaces), recording, ReferenceGenerator(plan), args.seconds,
        payload_schedule=plan.trajectory.payload)  # fmt: skip
    print(f"load average {os.getloadavg()[0]:.2f} on {os.cpu_count()} cores; {len(recording.inputs)} steps")
    print(f"in the closed loop: step p50 {np.percentile(log['step_us'], 50):.0f} us, "
          f"p99 {np.percentile(log['step_us'], 99):.0f} us; {log.realtime_factor:.2f}x real time")  # fmt: skip

    controller = factory("hybrid")(plan, {})
    steps, c_steps, solves = [], [], []
    for _ in range(args.repeats):
        controller.reset()
        step, c_step, solve = [], [], []
        for t, measurement, reference in recording.inputs:
            tic = time.perf_counter()
            controller.compute(t, measurement, reference)
            step.append(time.perf_counter() - tic)
            info = controller.last_info
            c_step.append(info.get("c_step_us", np.nan))
            solve.append(info["qp_solve_us"])
        steps.append(np.array(step) * 1e6)
        c_steps.append(np.array(c_step))
        solves.append(np.array(solve))
    for k, (step, c_step, solve) in enumerate(zip(steps, c_steps, solves)):
        print(f"replay {k}: step p50 {np.percentile(step, 50):.1f} us, p99 {np.percentile(step, 99):.1f} us; "
              f"C step p50 {np.percentile(c_step, 50):.1f} us, p99 {np.percentile(c_step, 99):.1f} us; "
              f"QP p50 {np.percentile(solve, 50):.1f} us, p99 {np.percentile(solve, 99):.1f} us")  # fmt: skip
    best, best_c, best_solve = np.min(steps, axis=0), np.min(c_steps, axis=0), np.min(solves, axis=0)
    print(f"per-step best of {args.repeats}: step p50 {np.percentile(best, 50):.1f} us, "
          f"p99 {np.percentile(best, 99):.1f} us; C step p50 {np.percentile(best_c, 50):.1f} us, "
          f"p99 {np.percentile(best_c, 99):.1f} us; QP p50 {np.percentile(best_solve, 50):.1f} us, "
          f"p99 {np.percentile(best_solve, 99):.1f} us")  # fmt: skip
    print(
        f"Python step / C step at p50: {np.percentile(best, 50) / np.percentile(best_c, 50):.2f} "
        f"(target <= 2), at p99: {np.percentile(best, 99) / np.percentile(best_c, 99):.2f}"
    )


if __name__ == "__main__":
    main()
