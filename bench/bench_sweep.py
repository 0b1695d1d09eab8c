"""Sweep throughput on Dask: 1 and 2 local workers, the overhead per run, runs per hour.

    python bench/bench_sweep.py [--runs 24] [--duration 1.5] [--append]

The sweep: the deburring scenario planned once without jerk limits (``jerk_limited=False``),
short runs (`--duration` s simulated) of the hybrid controller over the wrist sensor's noise
(3 levels) x the stiffness the controller assumes (x0.8, x1.25) x seeds: every run shares the
one plan, as a campaign over simulation parameters does.

1. In-process: the plan made here, then the sweep's own run function
   (``forgepath.sweep.worker.execute``, the same code a worker runs) on `--baseline` runs, the
   first (which loads the controller's compiled library) left out; once before and once after
   the cluster runs (the machine is shared: its load drifts).
2. ``run_sweep`` on a LocalCluster of 1, then 2 worker processes (one thread each), each into
   a new folder. Steady throughput is counted from the first row to the last (the cluster's
   start, the workers' imports and the one plan task are before the first row and reported as
   "start"). The overhead per run is the 1-worker steady time per run minus the in-process
   time, in wall time (which the other jobs on the machine inflate) and in CPU time (the
   worker process's, all its threads, over each run but the first on each worker: what Dask
   itself costs a run).

Target: 2 workers >= 1.8 x the throughput of 1 on a 2-core machine. What this machine can give
at that moment is measured too: 2 processes spinning for 2 s against 1 (the CPU time they get
together over what one gets). On a shared machine with the kernel's autogroup scheduling
(``/proc/sys/kernel/sched_autogroup_enabled``), the processes of one session share one
session's CPU share: while another session keeps a core busy, 2 workers get 1 core between
them, and that ratio is ~1.0. With --append the figures go to bench/RESULTS.md as a dated
section (appended; the file is shared).
"""

from __future__ import annotations

import argparse
import datetime
import os
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
SCENARIO = ROOT / "scenarios" / "deburr_casting.yaml"


def _spin(seconds: float, queue) -> None:
    tic, cpu = time.perf_counter(), time.process_time()
    while time.perf_counter() - tic < seconds:
        pass
    queue.put(time.process_time() - cpu)


def available_parallelism(seconds: float = 2.0) -> float:
    """CPU time 2 spinning processes get together over what 1 gets (2.0: two free cores)."""
    import multiprocessing

    context = multiprocessing.get_context("spawn")
    got = []
    for n in (1, 2):
        queue = context.Queue()
        processes = [context.Process(target=_spin, args=(seconds, queue)) for _ in range(n)]
        for p in processes:
            p.start()
        for p in processes:
            p.join()
        got.append(sum(queue.get() for _ in range(n)))
    return got[1] / got[0]


def make_sweep(runs: int, duration: float, scenario: Path):
    from forgepath.sweep import sweep_from_data

    seeds = max(1, round(runs / 6))
    data = {
        "name": "bench_sweep",
        "scenario": str(scenario),
        "planning": {"jerk_limited": False},
        "duration": f"{duration!r} s",
        "controllers": ["hybrid"],
        "seeds": seeds,
        "dimensions": {"noise_wrench": [[0.0, 0.0], [1.0, 0.05], [2.0, 0.1]], "stiffness_scale": [0.8, 1.25]},
        "metrics": {"rms_force_error_N": {"max": 7.5}},
    }
    return sweep_from_data(data, scenario_path=scenario)


def in_process(sweep, count: int) -> dict:
    """Plan here, then time `count` runs of the sweep's run function in this process."""
    from forgepath.sweep import expand
    from forgepath.sweep.runner import _tasks
    from forgepath.sweep.worker import execute

    expansion = expand(sweep)
    tasks = _tasks(sweep, expansion, list(expansion.runs))
    tic = time.perf_counter()
    first = execute(tasks[0])  # plans, loads the dynamics and the controller library
    first_s = time.perf_counter() - tic
    assert not first["error"], first["error"]
    times, sims, cpus = [], [], []
    for task in tasks[1 : count + 1]:
        tic = time.perf_counter()
        row = execute(task)
        times.append(time.perf_counter() - tic)
        sims.append(row.get("sim_s") or 0.0)
        cpus.append(row["cpu_s"])
        assert not row["error"], row["error"]
    return {"plan_s": first["plan_s"], "first_s": first_s, "per_run_s": _mean(times), "sim_s": _mean(sims),
            "cpu_s": _mean(cpus), "runs": len(times)}  # fmt: skip


def _mean(values: list[float]) -> float:
    return sum(values) / len(values)


def on_cluster(sweep, workers: int) -> dict:
    from forgepath.sweep import run_sweep

    arrivals: list[float] = []
    tic = time.perf_counter()
    with tempfile.TemporaryDirectory(prefix="bench_sweep_") as folder:
        outcome = run_sweep(sweep, Path(folder) / "out", n_workers=workers, plots=False,
                            progress=lambda p: arrivals.append(time.perf_counter()))  # fmt: skip
    total = time.perf_counter() - tic
    records = outcome.records
    errors = [r["error"] for r in records if r.get("error")]
    assert not errors, errors[:3]
    steady = (arrivals[-1] - arrivals[0]) / (len(arrivals) - 1)  # seconds per run, all workers together
    # each worker's slowest run left out: its first, which loads the controller's compiled
    # library (the plan itself is made once, in its own task, and shipped)
    slowest = {}
    for r in records:
        if r["sim_s"] > slowest.get(r["worker"], (-1.0, None))[0]:
            slowest[r["worker"]] = (r["sim_s"], r["run_id"])
    later = [r for r in records if r["run_id"] not in {run_id for _, run_id in slowest.values()}]
    return {
        "workers": workers,
        "runs": len(records),
        "total_s": total,
        "start_s": arrivals[0] - tic,
        "steady_s_per_run": steady,
        "runs_per_min": 60.0 / steady,
        "worker_sim_s": _mean([r["sim_s"] for r in later]),
        "worker_cpu_s": _mean([r["cpu_s"] for r in later]),
        "plans_made": outcome.plans_made,
    }


def report(before: dict, after: dict, results: list[dict], loads: tuple, duration: float, parallel: tuple) -> str:
    one, two = results
    base = {k: (before[k] + after[k]) / 2 for k in ("per_run_s", "sim_s", "cpu_s")}
    speedup = two["runs_per_min"] / one["runs_per_min"]
    overhead = one["steady_s_per_run"] - base["per_run_s"]
    cpu_overhead = one["worker_cpu_s"] - base["cpu_s"]
    lines = [
        f"## {datetime.date.today().isoformat()}: sweep throughput on Dask (`python bench/bench_sweep.py --runs {one['runs']} --duration {duration:g}`)",
        "",
        f"{os.cpu_count()} shared cores, load average {loads[0]:.1f} before / {loads[1]:.1f} after (other jobs run on",
        "the machine: absolute times are inflated). The deburring scenario planned once without jerk limits,",
        f"{one['runs']} runs of the hybrid controller of {duration:g} s simulated (noise 3 levels x assumed stiffness",
        "x0.8 / x1.25 x seeds), one plan for all of them.",
        "",
        "| | in-process | 1 worker | 2 workers |",
        "|---|---|---|---|",
        f"| wall time per run, steady | {base['per_run_s']:.2f} s | {one['steady_s_per_run']:.2f} s | {two['steady_s_per_run']:.2f} s |",
        f"| runs per minute | {60 / base['per_run_s']:.1f} | {one['runs_per_min']:.1f} | {two['runs_per_min']:.1f} |",
        f"| runs per hour | {3600 / base['per_run_s']:.0f} | {60 * one['runs_per_min']:.0f} | {60 * two['runs_per_min']:.0f} |",
        f"| time in simulate() per run | {base['sim_s']:.2f} s | {one['worker_sim_s']:.2f} s | {two['worker_sim_s']:.2f} s |",
        f"| CPU time per run (the process's) | {base['cpu_s']:.2f} s | {one['worker_cpu_s']:.2f} s | {two['worker_cpu_s']:.2f} s |",
        f"| start (cluster, imports, planning) before the first row | plan {before['plan_s']:.1f} s | {one['start_s']:.1f} s | {two['start_s']:.1f} s |",
        f"| plans made | 1 | {one['plans_made']} | {two['plans_made']} |",
        f"| whole sweep | | {one['total_s']:.0f} s | {two['total_s']:.0f} s |",
        "",
        f"In-process: {before['per_run_s']:.2f} s per run before the cluster runs, {after['per_run_s']:.2f} s after (the",
        "column is their mean).",
        "",
        f"2 workers / 1 worker: **{speedup:.2f}x** the steady throughput (target >= 1.8x); 2 spinning processes got",
        f"{parallel[0]:.2f}x / {parallel[1]:.2f}x the CPU time of 1 just before / after (what the machine gave). Overhead per run on",
        f"Dask (1 worker, steady, against the same run in-process): {1e3 * overhead:+.0f} ms wall"
        f" ({100 * overhead / base['per_run_s']:+.1f} %), {1e3 * cpu_overhead:+.0f} ms CPU"
        f" ({100 * cpu_overhead / base['cpu_s']:+.1f} %).",
        "",
    ]
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=24, help="runs per sweep (rounded to a multiple of 6)")
    parser.add_argument("--duration", type=float, default=1.5, help="simulated seconds per run")
    parser.add_argument("--baseline", type=int, default=6, help="in-process runs timed")
    parser.add_argument("--scenario", type=Path, default=SCENARIO)
    parser.add_argument("--append", action="store_true", help="append the figures to bench/RESULTS.md")
    args = parser.parse_args()
    load_before = os.getloadavg()[0]
    parallel_before = available_parallelism()
    print(f"2 spinning processes get {parallel_before:.2f}x the CPU time of 1")
    sweep = make_sweep(args.runs, args.duration, args.scenario)
    before = in_process(sweep, args.baseline)
    print(f"in-process: plan {before['plan_s']:.1f} s, first run {before['first_s']:.1f} s, then {before['per_run_s']:.2f} s "
          f"per run ({before['cpu_s']:.2f} s CPU)")  # fmt: skip
    results = []
    for workers in (1, 2):
        results.append(on_cluster(sweep, workers))
        r = results[-1]
        print(f"{workers} worker(s): {r['runs']} runs, start {r['start_s']:.1f} s, steady {r['steady_s_per_run']:.2f} s per run "
              f"({r['runs_per_min']:.1f} runs/min, {r['worker_cpu_s']:.2f} s CPU), whole sweep {r['total_s']:.0f} s")  # fmt: skip
    after = in_process(sweep, args.baseline)
    print(f"in-process again: {after['per_run_s']:.2f} s per run ({after['cpu_s']:.2f} s CPU)")
    parallel_after = available_parallelism()
    text = report(
        before, after, results, (load_before, os.getloadavg()[0]), args.duration, (parallel_before, parallel_after)
    )
    print()
    print(text)
    if args.append:
        path = ROOT / "bench" / "RESULTS.md"
        with open(path, "a", encoding="utf-8") as f:
            f.write("\n" + text)
        print(f"appended to {path}")


if __name__ == "__main__":  # the LocalCluster's worker processes are spawned: guard the entry point
    main()
