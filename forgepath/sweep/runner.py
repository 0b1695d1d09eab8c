"""Running a sweep on Dask: the runs not yet in the folder, their rows as they arrive.

    from forgepath.sweep import load_sweep, run_sweep
    outcome = run_sweep(load_sweep("sweeps/deburr_robustness.yaml"), "out/deburr_robustness")
    outcome.summary["pass_rate"], outcome.table     # results.parquet, summary.json, plots/

* **The cluster.** By default a ``LocalCluster`` of worker processes on this machine
  (`n_workers` = the cores, one thread each); ``scheduler="tcp://host:8786"`` uses a running
  cluster instead, whose workers need forgepath installed (docs/sweeps.md).
* **Plans.** Each distinct plan is made once per sweep, as a task of its own on some worker,
  whose future every run of that plan takes: Dask ships the plan to the workers that run
  them (see :mod:`.worker`). Runs are submitted grouped by plan key, so that few plans are
  held at a time; a plan is released when its last run is done. A plan made before the sweep
  (``plan=``) is used instead of planning the nominal scenario again.
* **Rows as they arrive.** A sliding window of submitted runs (a few per worker thread) is
  drained with ``as_completed``; each result is judged and appended to the journal at once.
* **Nothing lost.** A run that fails is an error row; a run whose worker died is rerun by
  Dask (``retries``, and the scheduler reschedules a lost worker's tasks), and only if that
  too fails is it an error row (``lost: ...``). Rerunning an interrupted sweep skips the rows
  already written.
"""

from __future__ import annotations

import logging
import multiprocessing
import os
import time
import uuid
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

from forgepath.exit_codes import ExitCode
from forgepath.output_folder import OutputExistsError

from . import results
from .dimensions import SIMULATION_ONLY_SECTIONS, DimensionError
from .runs import Expansion, Run, expand, nominal_plan_key
from .spec import Sweep
from .summary import judge, summarize
from .worker import MadePlan, RunTask, execute, given_plan, make_plan, plan_task, warm_up

_log = logging.getLogger(__name__)

RETRIES = 2
WINDOW_PER_THREAD = 4


@dataclass(frozen=True)
class SweepProgress:
    """What a progress callback is told after each row: runs done (this session and before),
    the total, and the counts of pass / fail / error so far."""

    done: int
    total: int
    skipped: int
    passed: int
    failed: int
    errors: int
    elapsed_s: float


@dataclass
class SweepOutcome:
    """A finished (or resumed and finished) sweep.

    Attributes:
        folder: the sweep folder.
        summary: summary.json's content.
        records: one judged record per run.
        ran, skipped: runs done in this call, and found done in the folder.
        elapsed_s: wall time of this call.
        workers: the number of worker threads used (0 if nothing ran).
        plans_made: plans made in this call (also those that failed, and a plan made again
            because the worker holding it was lost); a plan given to ``run_sweep`` is not one.
        figures: the plots written.
    """

    folder: Path
    summary: dict
    records: list[dict]
    ran: int
    skipped: int
    elapsed_s: float
    workers: int = 0
    plans_made: int = 0
    figures: list[Path] = field(default_factory=list)

    @property
    def table(self) -> Path:
        return self.folder / results.TABLE


def manifest_of(sweep: Sweep, expansion: Expansion) -> dict:
    """The manifest written first into the sweep folder."""
    from forgepath import __version__

    return {
        "format": results.FORMAT,
        "name": sweep.name,
        "sweep_key": sweep.key(),
        "sweep_file": None if sweep.source is None else str(sweep.source),
        "scenario_file": str(sweep.scenario_path),
        "forgepath_version": __version__,
        "runs": len(expansion.runs),
        "plans": len(expansion.plans),
        "dimensions": [
            {
                "key": d.key,
                "label": d.label,
                "unit": d.unit,
                "kind": d.target.kind,
                "affects_plan": d.target.affects_plan,
                "values": d.values,
                "low": d.low,
                "high": d.high,
                "log": d.log,
                "relative": d.relative,
            }
            for d in sweep.dimensions
        ],  # fmt: skip
        "identity": sweep.identity(),
    }


# Dask settings of the workers this module starts (workers of a cluster started elsewhere:
# docs/sweeps.md says what to set).
# - Dask's statistical profiler samples the running task's stack every 10 ms; for a run, which
#   is Python stepping a controller a thousand times a simulated second, that cost about 0.3 s
#   per 1 s run on a loaded machine: off.
WORKER_CONFIG = {"distributed": {"worker": {"profile": {"enabled": False}}}}
# - The nanny starts workers with MALLOC_TRIM_THRESHOLD_=65536 (glibc then returns freed heap
#   to the system eagerly); the run's many small numpy arrays then cost 15 % more CPU time
#   (0.75 -> 0.87 s per 1.5 s run, bench/bench_sweep.py's runs in one process): glibc's own
#   (adaptive) threshold instead.
NANNY_CONFIG = {"distributed.nanny.pre-spawn-environ.MALLOC_TRIM_THRESHOLD_": None}


def _client(scheduler: str | None, n_workers: int | None):
    """(client, cluster or None): a LocalCluster of processes, or a client of `scheduler`."""
    import dask
    from dask.distributed import Client, LocalCluster

    if scheduler:
        return Client(scheduler), None
    with dask.config.set(NANNY_CONFIG):  # each nanny keeps it for its worker's (re)starts
        cluster = LocalCluster(
            n_workers=n_workers or os.cpu_count() or 1,
            threads_per_worker=1,
            processes=True,
            dashboard_address=None,
            silence_logs=logging.ERROR,
            # each nanny hands this to its worker process, restarted ones too
            config=dask.config.merge(dask.config.config, WORKER_CONFIG),
        )
    return Client(cluster), cluster


def _tasks(sweep: Sweep, expansion: Expansion, runs: list[Run]) -> list[RunTask]:
    path = str(sweep.scenario_path.resolve())
    tasks = []
    for run in runs:
        planning = expansion.plans[run.plan_key]
        scenario = expansion.scenarios[run.scenario_key]
        simulation_only = all(scenario.get(k) == planning.get(k) for k in set(scenario) | set(planning)
                              if k not in SIMULATION_ONLY_SECTIONS)  # fmt: skip
        tasks.append(RunTask(run, planning, scenario, path, sweep.jerk_limited, sweep.duration, simulation_only))
    return tasks


def record_of(run: Run, result: dict, sweep: Sweep) -> dict:
    """The journal's record of a run: its parameters, its result, its judgement."""
    record = {
        "run_id": run.run_id,
        "point": run.point,
        "controller": run.controller,
        "seed": run.seed,
        "noise_seed": run.noise_seed,
        "plan_key": run.plan_key,
        "params": run.params,
        **{k: result.get(k) for k in ("metrics", "events", "error", "error_code", *results.TIMING_COLUMNS)},
    }
    if result.get("traceback"):  # an internal error: where it happened, for the bug report
        record["traceback"] = result["traceback"]
    record["status"], record["reason"] = judge(record, sweep.criteria)
    return record


def rejudge(records: list[dict], sweep: Sweep) -> list[dict]:
    """`records` judged by the sweep's current criteria."""
    for record in records:
        record["status"], record["reason"] = judge(record, sweep.criteria)
    return records


def _lost(run: Run, exc: BaseException) -> dict:
    text = str(exc).strip().splitlines()[0] if str(exc).strip() else ""
    return {
        "run_id": run.run_id,
        "metrics": {},
        "events": [],
        "error": f"lost: {type(exc).__name__}: {text}".rstrip(": "),
        "error_code": int(ExitCode.INTERNAL_ERROR),  # its worker died every time it ran it
    }


def _refuse_in_a_spawned_import() -> None:
    """A worker the local cluster spawns imports the user's script while it starts: without
    the main guard the script's run_sweep call would run the whole sweep again in each worker
    (and stop on the folder's lock, a message that hides why). Said plainly instead, with the
    test multiprocessing itself makes (``_check_not_importing_main``): a process still
    inheriting its parent's state is importing the main script."""
    if getattr(multiprocessing.current_process(), "_inheriting", False):
        raise RuntimeError(
            "run_sweep was called while a spawned worker process imported the calling script: put the "
            "script's sweep under if __name__ == \"__main__\": (the local cluster's workers import the script)"
        )


def run_sweep(
    sweep: Sweep,
    output: str | Path,
    *,
    force: bool = False,
    scheduler: str | None = None,
    n_workers: int | None = None,
    client=None,
    progress: Callable[[SweepProgress], None] | None = None,
    plots: bool = True,
    plan=None,
) -> SweepOutcome:
    """Run every run of `sweep` not yet in `output`, then write the table, summary and plots.

    Args:
        sweep: the sweep (``load_sweep`` / ``sweep_from_data`` / ``default_sweep``).
        output: the sweep folder: new, empty, or holding this same sweep (resumed).
        force: replace `output` if it holds anything else (or start this sweep over).
        scheduler: address of a running Dask scheduler; default a LocalCluster.
        n_workers: worker processes of the LocalCluster (default: the cores).
        client: an existing ``dask.distributed.Client`` to use (then `scheduler` and
            `n_workers` are ignored and the client is left open).
        progress: called after each row with a :class:`SweepProgress`.
        plots: write plots/*.png.
        plan: a ``forgepath.planner.Plan`` already made of the sweep's scenario as the sweep
            file gives it (its ``set:`` values applied) with the sweep's planning options: the
            runs of that plan use it instead of planning it again (``forgepath run --sweep``
            hands the sweep the plan it made). It is sent to the workers as it is: the caller
            vouches that it is that plan.

    Raises:
        OutputExistsError: `output` holds something else and `force` is False.
        SweepError: the sweep's design repeats a run.
        RuntimeError: called while a spawned process imports the calling script (a script
            without the ``if __name__ == "__main__":`` guard, run on a local cluster).
    """
    from filelock import FileLock, Timeout

    _refuse_in_a_spawned_import()
    tic = time.perf_counter()
    try:
        expansion = expand(sweep)
    except DimensionError as exc:
        raise sweep.error(("dimensions",), str(exc)) from None
    store, resumed = results.open_store(output, manifest_of(sweep, expansion), force)
    lock = FileLock(str(store.folder / ".lock"))
    try:
        lock.acquire(timeout=0)
    except Timeout:
        store.close()
        raise OutputExistsError(f"{store.folder}: another sweep is writing this folder right now") from None
    try:
        with store:
            wanted = {r.run_id for r in expansion.runs}
            done = store.done_ids() & wanted
            pending = [r for r in expansion.runs if r.run_id not in done]
            if resumed:
                _log.info("%s: resuming, %d of %d runs done", store.folder, len(done), len(expansion.runs))
            given = {} if plan is None else {nominal_plan_key(sweep): plan}
            ran, threads, plans_made = _run_pending(sweep, expansion, pending, store, len(done), scheduler, n_workers,
                                                    client, progress, tic, given)  # fmt: skip
            records = rejudge([r for r in store.records() if r["run_id"] in wanted], sweep)
        outcome = finish(sweep, store.folder, records, len(expansion.runs), plots)
    finally:
        lock.release()
    outcome.ran, outcome.skipped = ran, len(done)
    outcome.elapsed_s, outcome.workers, outcome.plans_made = time.perf_counter() - tic, threads, plans_made
    return outcome


def finish(sweep: Sweep, folder: Path, records: list[dict], planned_runs: int, plots: bool = True) -> SweepOutcome:
    """Write results.parquet / .csv, summary.json and the plots from judged `records`."""
    folder = Path(folder)
    keys = [d.key for d in sweep.dimensions]
    results.write_table(folder, records, keys, {"sweep": sweep.name, "sweep_key": sweep.key()})
    summary = summarize(records, sweep, planned_runs)
    results.write_atomically(folder / results.SUMMARY, results.dumps(summary, indent=2) + "\n")
    figures: list[Path] = []
    if plots and records:
        from .plots import sweep_figures, write_figures

        figures = write_figures(sweep_figures(records, sweep), folder / results.PLOTS)
    return SweepOutcome(folder, summary, records, 0, 0, 0.0, figures=figures)


def _run_pending(sweep, expansion, pending, store, skipped, scheduler, n_workers, client, progress, tic, given):
    """Submit `pending` in a sliding window, each plan once, and store each row as it completes.

    Returns (runs done, worker threads, plans made)."""
    counts = {"pass": 0, "fail": 0, "error": 0}
    total = len(expansion.runs)
    if not pending:
        if progress is not None:
            progress(SweepProgress(skipped, total, skipped, 0, 0, 0, 0.0))
        return 0, 0, 0
    from dask.distributed import as_completed

    # Grouped by plan, in the order the plans first appear: few plans are held at a time.
    order = {key: i for i, key in enumerate(dict.fromkeys(r.plan_key for r in expansion.runs))}
    pending = sorted(pending, key=lambda r: order[r.plan_key])
    tasks = _tasks(sweep, expansion, pending)
    waiting = Counter(task.run.plan_key for task in tasks)  # runs of each plan not yet done
    own = client is None
    cluster = None
    if own:
        client, cluster = _client(scheduler, n_workers)
    session = uuid.uuid4().hex[:8]
    plans: dict = {}  # plan key -> the future of its plan, while runs of it are to come
    made: set[str] = set()  # tokens of the plans made (a plan made again has a new one)
    try:
        client.run(warm_up)  # imports on every worker, in parallel, before the first run
        threads = sum(client.nthreads().values()) or 1
        window = max(8, WINDOW_PER_THREAD * threads)
        futures: dict = {}
        queue = iter(tasks)

        def plan_future(task: RunTask):
            key = task.run.plan_key
            if key not in plans:
                # Before the runs queued earlier (priority): a plan is what its runs wait for.
                name = f"forgepath-plan-{key}-{session}"
                if key in given:  # in a task (not scattered): the scheduler can send it again
                    plans[key] = client.submit(given_plan, MadePlan(given[key], 0.0, None), key=name, pure=False,
                                               priority=1)  # fmt: skip
                else:
                    plans[key] = client.submit(make_plan, plan_task(task), key=name, retries=RETRIES, pure=False,
                                               priority=1)  # fmt: skip
            return plans[key]

        def submit_next():
            task = next(queue, None)
            if task is None:
                return None
            future = client.submit(execute, task, plan_future(task), key=f"forgepath-run-{task.run.run_id}-{session}",
                                   retries=RETRIES, pure=False)  # fmt: skip
            futures[future] = task.run
            return future

        for _ in range(window):
            if submit_next() is None:
                break
        ran = 0
        completed = as_completed(list(futures))
        for future in completed:
            run = futures.pop(future)
            try:
                result = future.result()
            except Exception as exc:  # noqa: BLE001 - KilledWorker after the retries, a cancelled task
                result = _lost(run, exc)
            finally:
                future.release()
            waiting[run.plan_key] -= 1
            if not waiting[run.plan_key]:
                plans.pop(run.plan_key).release()  # its last run: the cluster may forget the plan
            _count_plan(result, made)
            record = record_of(run, result, sweep)
            store.append(record)
            counts[record["status"]] += 1
            ran += 1
            if progress is not None:
                progress(SweepProgress(skipped + ran, total, skipped, counts["pass"], counts["fail"], counts["error"],
                                       time.perf_counter() - tic))  # fmt: skip
            following = submit_next()
            if following is not None:
                completed.add(following)
        return ran, threads, len(made)
    finally:
        for future in plans.values():
            future.release()
        if own:
            client.close()
            if cluster is not None:
                cluster.close()


def _count_plan(result: dict, made: set[str]) -> None:
    """Note the plan a row's run used: its planning time goes on the first row of each plan
    made (``plan_s``), 0 on the others."""
    token, seconds = result.pop("plan", None) or (None, 0.0)
    if token is not None and token not in made:
        made.add(token)
        result["plan_s"] = seconds


__all__ = ["SweepOutcome", "SweepProgress", "finish", "manifest_of", "record_of", "rejudge", "run_sweep"]
