"""Step time of the exported C controller alone against the in-simulation controller (the same C
step called from Python through ctypes), on the same inputs.

    python bench/bench_export_c.py [--seconds 26.3] [--repeats 5] [--c-repeats 25] [--flags -O3] [--json out.json]

1. Runs the Python hybrid controller in the MuJoCo cell on the deburring plan (its 6 kg
   spindle unknown to it) for `--seconds` and records every step's measurement.
2. Exports the controller (forgepath.control.export_c), builds bench/export_c_loop.c against
   it with gcc -std=c99 `--flags` (default -O3, the exported Makefile's), and replays the
   recorded measurements through fp_controller_step `--c-repeats` times (reset in between),
   timing each step with clock_gettime.
3. Replays the same measurements into the Python controller `--repeats` times. The C replays
   (~0.2 s each) are split into `--repeats` rounds between the Python replays (~1.5 s each),
   so that they are spread over the benchmark instead of all falling into one slow spell of
   the shared machine.

Replays are deterministic, so the per-step minimum over the repeats removes the time the
process spent preempted by other load; p50/p99/max of the first repeat and of the per-step
minimum are printed for both (and, for C, the median over the repeats of each repeat's p50 and
p99), with the speed-up, the C torques' largest relative difference from the Python ones, and
the size of the generated sources. Target: C p99 <= 10 us.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import tempfile
import time
from pathlib import Path

import numpy as np

import forgepath as fp
from forgepath.control.cell.cell import build_cell
from forgepath.control.export_c.export import export_controller
from forgepath.control.export_c.library import compiler

WARNINGS = ("-std=c99",)  # OSQP's sources are in the same command: the Makefile has the strict warnings
from bench_hybrid_step import Recording  # noqa: E402 (bench/ is on sys.path when this runs as a script)

from forgepath.control.registry import factory  # noqa: E402
from forgepath.control.simulation.loop import run  # noqa: E402
from forgepath.control.simulation.reference import ReferenceGenerator  # noqa: E402

HERE = Path(__file__).resolve().parent
SCENARIO = HERE.parent / "scenarios" / "deburr_casting.yaml"


def percentiles(x: np.ndarray) -> tuple[float, float, float]:
    return float(np.percentile(x, 50)), float(np.percentile(x, 99)), float(np.max(x))


def replay_c(loop: Path, inputs: Path, repeats: int, out: Path, steps: int, n: int):
    """Step times (repeats, steps) in us and the last repeat's torques (steps, n) of the C loop."""
    subprocess.run([str(loop), str(inputs), str(repeats), str(out)], check=True)
    raw = np.fromfile(out)
    return raw[: steps * repeats].reshape(repeats, steps) * 1e-3, raw[steps * repeats :].reshape(steps, n)


def replay_python(python, inputs) -> np.ndarray:
    """Step times (steps,) in us of the Python controller on the recorded inputs."""
    python.reset()
    times = np.empty(len(inputs))
    for k, (t, measurement, reference) in enumerate(inputs):
        tic = time.perf_counter_ns()
        python.compute(t, measurement, reference)
        times[k] = (time.perf_counter_ns() - tic) * 1e-3
    return times


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--seconds", type=float, default=None, help="simulated time (default: the whole plan)")
    parser.add_argument("--repeats", type=int, default=5, help="replays of the Python controller")
    parser.add_argument("--c-repeats", type=int, default=25, help="replays of the C controller")
    parser.add_argument("--flags", default="-O3", help="C compiler flags (default -O3, the Makefile's)")
    parser.add_argument("--json", type=Path, default=None)
    args = parser.parse_args()

    plan = fp.plan(SCENARIO, jerk_limited=False)
    seconds = plan.trajectory.duration if args.seconds is None else args.seconds
    python = factory("hybrid")(plan, {})
    recording = Recording(python)
    run(build_cell(plan.robot, plan.scenario.surfaces), recording, ReferenceGenerator(plan), seconds,
        payload_schedule=plan.trajectory.payload)  # fmt: skip
    steps, n = len(recording.inputs), plan.robot.nq

    work = Path(tempfile.mkdtemp(prefix="bench_export_c."))
    try:
        tic = time.perf_counter()
        exported = export_controller(python, plan, work / "controller")
        export_s = time.perf_counter() - tic
        loop = work / "export_c_loop"
        tic = time.perf_counter()
        subprocess.run([compiler(), *WARNINGS, *args.flags.split(), str(HERE / "export_c_loop.c"),
                        *exported.compiler_inputs(), "-o", str(loop), "-lm"], check=True)  # fmt: skip
        build_s = time.perf_counter() - tic
        rows = np.array([[t, *m.q, *m.qd, *m.wrench] for t, m, _ in recording.inputs], dtype=float)
        with open(work / "inputs.bin", "wb") as out:
            np.array([steps, n], dtype=np.int64).tofile(out)
            rows.tofile(out)
        # C and Python replays alternate, so that the C replays (0.2 s each) are spread over
        # the whole benchmark: a slow spell of the shared host then does not cover all of them.
        c_rounds = np.array_split(np.arange(args.c_repeats), args.repeats)
        c_times, py_times = [], []
        for k in range(args.repeats):
            if len(c_rounds[k]):
                times, c_taus = replay_c(loop, work / "inputs.bin", len(c_rounds[k]), work / "out.bin", steps, n)
                c_times.append(times)
            py_times.append(replay_python(python, recording.inputs))
        c_times, py_times = np.concatenate(c_times), np.array(py_times)
        sizes = exported.source_bytes()
    finally:
        shutil.rmtree(work, ignore_errors=True)

    py_taus = np.array(recording.taus)
    relative = np.abs(c_taus - py_taus).max(axis=1) / np.maximum(np.abs(py_taus).max(axis=1), 1e-12)

    c_first, c_best = percentiles(c_times[0]), percentiles(c_times.min(axis=0))
    c_each = np.percentile(c_times, [50, 99], axis=1)  # (2, repeats)
    c_median_repeat = (float(np.median(c_each[0])), float(np.median(c_each[1])))
    p_first, p_best = percentiles(py_times[0]), percentiles(py_times.min(axis=0))
    print(f"load average {os.getloadavg()[0]:.2f} on {os.cpu_count()} cores; {steps} steps ({seconds:.2f} s), "
          f"{args.c_repeats} C / {args.repeats} Python repeats; C built with {compiler()} {' '.join(WARNINGS)} {args.flags}")  # fmt: skip
    print(f"export {export_s:.2f} s, build {build_s:.1f} s; C torques vs Python: max relative difference "
          f"{relative.max():.2e} (median {np.median(relative):.1e})")  # fmt: skip
    print(f"{'':28s}{'p50 us':>10s}{'p99 us':>10s}{'max us':>10s}")
    for label, (p50, p99, worst) in (("C, first repeat", c_first), ("C, per-step best", c_best),
                                     ("Python, first repeat", p_first), ("Python, per-step best", p_best)):  # fmt: skip
        print(f"{label:28s}{p50:10.2f}{p99:10.2f}{worst:10.1f}")
    print(f"C, median over the repeats: p50 {c_median_repeat[0]:.2f} us, p99 {c_median_repeat[1]:.2f} us")
    print(f"speed-up C over Python (per-step best): p50 {p_best[0] / c_best[0]:.1f}x, p99 {p_best[1] / c_best[1]:.1f}x")
    print(f"target C p99 <= 10 us: {'met' if c_best[1] <= 10.0 else 'NOT met'} (per-step best {c_best[1]:.2f} us, "
          f"first repeat {c_first[1]:.2f} us)")  # fmt: skip
    print("generated sources: " + ", ".join(f"{k} {v / 1024:.0f} KiB" for k, v in sizes.items())
          + f"; total {sum(sizes.values()) / 1024:.0f} KiB")  # fmt: skip
    if args.json:
        args.json.write_text(json.dumps({
            "steps": steps, "max_relative_difference": float(relative.max()),
            "c_first": c_first, "c_best": c_best, "c_median_repeat": c_median_repeat, "python_first": p_first, "python_best": p_best,
            "source_bytes": sizes, "flags": args.flags,
        }, indent=2))  # fmt: skip


if __name__ == "__main__":
    main()
