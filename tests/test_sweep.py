"""Robustness sweeps (forgepath.sweep) on a real Dask LocalCluster of 2 worker processes.

One small sweep (a short press on a plate; 2 payload masses, one too heavy to hold, x 2 assumed
stiffnesses x 2 delays x 2 seeds = 16 runs of 0.6 s simulated) is run three ways: uninterrupted,
killed midway and resumed (the command line in a subprocess), and with a worker process killed
mid-sweep. All three must give the same table. The criteria are judged again with a stricter
bound (the sweep's median) to see pass, fail and error rows and the summary's pass rates, so
the test does not depend on how well the controller does.
"""

from __future__ import annotations

import json
import math
import os
import shutil
import signal
import subprocess
import sys
import textwrap
import threading
import time
from pathlib import Path

import numpy as np
import pytest
from tiny_press import SCENARIO

from forgepath.sweep import SweepError, load_sweep, read_table, run_sweep
from forgepath.sweep.results import JOURNAL, TIMING_COLUMNS, TIMING_METRICS

SWEEP = """\
version: 1
scenario: tiny.yaml
planning: {jerk_limited: false}
duration: 0.6 s
controllers: [hybrid]
seeds: 2
set:
  noise_wrench: 0.5
dimensions:
  payloads.spindle.mass: [6 kg, 2000 kg]  # two plans; 2000 kg cannot be held: its runs are error rows
  stiffness_scale: [0.5, 2.0]             # the stiffness the controller assumes: the same plan
  delay_samples: [0, 1]
metrics:
  rms_position_error_mm: {max: 5.0}
  rms_force_error_N: {max: FORCE_BOUND}
"""

RUNS = 16
WORKERS = 2


@pytest.fixture(scope="module")
def files(tmp_path_factory) -> Path:
    folder = tmp_path_factory.mktemp("sweep")
    (folder / "tiny.yaml").write_text(SCENARIO)
    (folder / "tiny_sweep.yaml").write_text(SWEEP.replace("FORCE_BOUND", "1000"))
    return folder


@pytest.fixture(scope="module")
def client():
    """One LocalCluster of 2 worker processes for every sweep of this file (the workers'
    imports and plans are paid once): in-process, and for the command line (--scheduler)."""
    from dask.distributed import Client, LocalCluster

    with LocalCluster(n_workers=WORKERS, threads_per_worker=1, processes=True, dashboard_address=None) as cluster, \
            Client(cluster) as client:  # fmt: skip
        yield client


@pytest.fixture(scope="module")
def reference(files, client):
    """The uninterrupted sweep."""
    return run_sweep(load_sweep(files / "tiny_sweep.yaml"), files / "reference", client=client)


def _comparable(table: dict) -> dict:
    """The table without what depends on the machine (timings, the worker's name)."""
    return {k: v for k, v in table.items() if k not in TIMING_COLUMNS and k not in TIMING_METRICS}


def _same(a, b) -> bool:
    if isinstance(a, float) and isinstance(b, float) and math.isnan(a) and math.isnan(b):
        return True
    return a == b


def _assert_same_table(actual: dict, expected: dict) -> None:
    actual, expected = _comparable(actual), _comparable(expected)
    assert list(actual) == list(expected)
    for column in expected:
        pairs = list(zip(actual[column], expected[column]))
        assert len(actual[column]) == len(expected[column]) and all(_same(a, b) for a, b in pairs), column


def ran_rows(table: dict) -> list[int]:
    return [i for i, status in enumerate(table["status"]) if status != "error"]


def _journal_lines(folder: Path) -> int:
    try:
        return (folder / JOURNAL).read_text().count("\n")
    except FileNotFoundError:
        return 0


def _cli(files: Path, out: Path, *cluster: str) -> list[str]:
    return [sys.executable, "-m", "forgepath", "sweep", "-q", str(files / "tiny_sweep.yaml"), "-o", str(out), *cluster]


def test_sweep_end_to_end(reference, files):
    table = read_table(reference.folder)
    assert reference.ran == RUNS and reference.skipped == 0
    assert table["run_id"] == sorted(table["run_id"]) and len(set(table["run_id"])) == RUNS
    # A failing run is a row with its error, not a crashed sweep: a plan that cannot be made
    # makes an error row of each of its runs.
    for mass, status, error in zip(table["payloads.spindle.mass"], table["status"], table["error"]):
        if mass == 2000:
            assert (
                status == "error" and error.startswith("planning: payloads.spindle.mass: ") and "cannot hold" in error
            )
        else:
            assert status in ("pass", "fail") and error is None
    # Runs differing only in simulation settings share their plan: 2 plan keys for 16 runs,
    # each plan made (or failed) once in the sweep, its planning time on one of its rows.
    assert len(set(table["plan_key"])) == 2
    assert reference.plans_made == 2
    for key in set(table["plan_key"]):
        times = [t for k, t in zip(table["plan_key"], table["plan_s"]) if k == key]
        assert sum(t > 0 for t in times) == 1, times
    # The assumed stiffness (a controller option) reaches the controller: where the tool
    # pressed on the plate, the two give other forces.
    peak: dict = {}
    for i in ran_rows(table):
        key = (table["payloads.spindle.mass"][i], table["delay_samples"][i], table["seed"][i])
        peak.setdefault(key, {})[table["stiffness_scale"][i]] = table["max_force_N"][i]
    pressed = [p for p in peak.values() if min(p.values()) > 1.0]
    assert pressed and all(p[0.5] != p[2.0] for p in pressed)
    # Seeds are per run: every point and seed has its own noise (one controller here).
    assert len(set(table["noise_seed"])) == RUNS
    summary = json.loads((reference.folder / "summary.json").read_text())
    assert summary["runs"] == RUNS and summary["errors"] == RUNS // 2
    assert summary["pass_rate"] == pytest.approx(table["status"].count("pass") / RUNS)
    force_errors = sorted(v for v, s in zip(table["rms_force_error_N"], table["status"]) if s != "error")
    assert summary["metrics"]["rms_force_error_N"]["worst"] == pytest.approx(force_errors[-1])
    assert summary["metrics"]["rms_force_error_N"]["p50"] == pytest.approx(float(np.percentile(force_errors, 50)))
    assert summary["metrics"]["failed_solves"]["worst"] == 0  # summarised without a criterion: held steps show
    plots = {p.name for p in (reference.folder / "plots").iterdir()}
    assert {"metric_rms_force_error_N.png", "metric_rms_position_error_mm.png", "pass_map.png"} <= plots
    # Running it again finds every row done and runs nothing (no cluster is started).
    again = run_sweep(load_sweep(files / "tiny_sweep.yaml"), reference.folder, plots=False)
    assert again.ran == 0 and again.skipped == RUNS
    _assert_same_table(read_table(again.folder), table)


def test_stricter_criteria_rejudge_the_rows(reference, files):
    """Only the criteria changed: the same sweep (resumed, nothing runs), its rows judged
    again; pass, fail and error rows, and the summary's pass rates are the rows'."""
    table = read_table(reference.folder)
    median = float(np.median([v for v, s in zip(table["rms_force_error_N"], table["status"]) if s != "error"]))
    strict = files / "strict.yaml"
    strict.write_text(SWEEP.replace("FORCE_BOUND", repr(median)))
    folder = files / "strict"
    shutil.copytree(reference.folder, folder)
    outcome = run_sweep(load_sweep(strict), folder, plots=False)
    assert outcome.ran == 0 and outcome.skipped == RUNS
    rejudged = read_table(folder)
    assert set(rejudged["status"]) == {"pass", "fail", "error"}
    for force, status, reason in zip(rejudged["rms_force_error_N"], rejudged["status"], rejudged["reason"]):
        if status != "error":
            assert ("rms_force_error_N" in (reason or "")) == (force > median)
            assert (status == "pass") == (reason is None)
    summary = outcome.summary
    passed = rejudged["status"].count("pass")
    assert summary["passed"] == passed and summary["pass_rate"] == pytest.approx(passed / RUNS)
    for dimension in ("payloads.spindle.mass", "stiffness_scale"):
        for entry in summary["by_dimension"][dimension]["values"]:
            rows = [s for v, s in zip(rejudged[dimension], rejudged["status"]) if v == entry["value"]]
            assert entry["runs"] == len(rows) and entry["pass_rate"] == pytest.approx(rows.count("pass") / len(rows))
    within = sum(f <= median for f, s in zip(rejudged["rms_force_error_N"], rejudged["status"]) if s != "error")
    assert summary["metrics"]["rms_force_error_N"]["within"] == within


def test_runs_sharing_a_plan_get_it_made_once(files, client, tmp_path):
    """Runs that differ only in simulation parameters share their plan: it is made once in the
    sweep, on one worker, and shipped to the others (not once per worker); a plan made before
    the sweep is used as it is (none is made) and gives the same rows."""
    import forgepath as fp
    from forgepath.sweep import sweep_from_data

    scenario = files / "tiny.yaml"
    data = {"name": "one_plan", "scenario": str(scenario), "planning": {"jerk_limited": False}, "duration": "0.3 s",
            "seeds": 2, "dimensions": {"stiffness_scale": [0.5, 2.0], "delay_samples": [0, 1]}}  # fmt: skip
    sweep = sweep_from_data(data, scenario_path=scenario)
    assert len(client.nthreads()) == WORKERS
    outcome = run_sweep(sweep, tmp_path / "made", client=client, plots=False)
    table = read_table(outcome.folder)
    assert outcome.ran == 8 and len(set(table["plan_key"])) == 1 and set(table["status"]) <= {"pass", "fail"}
    assert outcome.plans_made == 1
    assert sum(t > 0 for t in table["plan_s"]) == 1
    given = run_sweep(sweep, tmp_path / "given", client=client, plots=False, plan=fp.plan(scenario, jerk_limited=False))
    assert given.ran == 8 and given.plans_made == 0
    _assert_same_table(read_table(given.folder), table)


def test_killed_sweep_resumes_to_the_same_table(reference, files, client):
    out = files / "resumed"
    scheduler = ("--scheduler", client.scheduler.address)
    process = subprocess.Popen(
        _cli(files, out, *scheduler), stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, start_new_session=True
    )
    try:
        deadline = time.monotonic() + 150
        # killed after a few rows: the runs take tens of ms, so the rest of the 16 must not finish
        # between the poll and the kill
        while _journal_lines(out) < 3 and process.poll() is None and time.monotonic() < deadline:
            time.sleep(0.005)
        assert process.poll() is None, (
            f"the sweep ended before it could be killed: {process.stderr.read().decode()[-2000:]}"
        )
        os.killpg(process.pid, signal.SIGKILL)  # the command (the cluster's workers live on)
    finally:
        process.wait(timeout=30)
    done = _journal_lines(out)
    assert 3 <= done < RUNS and not (out / "results.parquet").exists()
    # The same command again: the folder holds the same sweep, so no --force is needed.
    finished = subprocess.run(_cli(files, out, *scheduler), capture_output=True, text=True, timeout=170)
    assert finished.returncode == 0, finished.stderr[-2000:]
    assert f"{RUNS - done} runs" in finished.stdout and f"({done} found done)" in finished.stdout
    assert _journal_lines(out) == RUNS
    _assert_same_table(read_table(out), read_table(reference.folder))


def test_lost_worker_is_retried(reference, files, client):
    out = files / "lost_worker"
    pids = client.run(os.getpid)
    outcome: dict = {}
    thread = threading.Thread(
        target=lambda: outcome.update(result=run_sweep(load_sweep(files / "tiny_sweep.yaml"), out, client=client))
    )
    thread.start()
    killed = None
    deadline = time.monotonic() + 150
    while killed is None and thread.is_alive() and time.monotonic() < deadline:
        if _journal_lines(out) >= 3:
            busy = [address for address, keys in client.processing().items() if keys and address in pids]
            if busy:
                killed = pids[busy[0]]
                os.kill(killed, signal.SIGKILL)  # a worker process of this test's cluster, mid-run
        time.sleep(0.02)
    thread.join(timeout=170)
    assert killed is not None, "no worker was busy to be killed"
    client.wait_for_workers(WORKERS, timeout=60)
    assert killed not in client.run(os.getpid).values()  # its nanny started a new worker process
    result = outcome["result"]
    table = read_table(out)
    assert result.ran == RUNS and len(table["run_id"]) == RUNS
    assert not any((e or "").startswith("lost") for e in table["error"])
    _assert_same_table(table, read_table(reference.folder))


def test_sweep_file_errors_name_file_line_and_key(files, tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text(
        textwrap.dedent(f"""\
        scenario: {files / "tiny.yaml"}
        dimensions:
          delay_samples: [0, 1]
          payloads.spindle.mas: [6 kg, 9 kg]
        """)
    )
    with pytest.raises(SweepError) as error:
        load_sweep(bad)
    assert str(error.value).startswith(f"{bad}:4: dimensions.payloads.spindle.mas: at 6 kg: unknown key 'mas'")
    assert "did you mean 'mass'" in str(error.value)

    bad.write_text(f"scenario: {files / 'tiny.yaml'}\ndimensions:\n  paylods.spindle.mass: 0..9kg:3\n")
    with pytest.raises(
        SweepError, match=r"bad.yaml:3: dimensions.paylods.spindle.mass: unknown key path .*did you mean 'payloads'"
    ):
        load_sweep(bad)
    bad.write_text(f"scenario: {files / 'tiny.yaml'}\ndimensions:\n  surfaces.plate.stiffness: [1e5, 2e5]\n")
    with pytest.raises(SweepError, match=r"bad.yaml:3: .*at 100000: missing unit"):
        load_sweep(bad)
    bad.write_text(f"scenario: {files / 'tiny.yaml'}\ndimensions:\n  delay_samples: [0, -1]\n")
    with pytest.raises(
        SweepError, match=r"bad.yaml:3: dimensions.delay_samples: at -1: delay_samples must be a whole number >= 0"
    ):
        load_sweep(bad)
    bad.write_text(f"scenario: {files / 'tiny.yaml'}\nseeds: 2\nmetrics:\n  rms_force_eror_N: {{max: 3}}\n")
    with pytest.raises(SweepError, match=r"bad.yaml:4: metrics.rms_force_eror_N: .*did you mean 'rms_force_error_N'"):
        load_sweep(bad)

    bad.write_text(f"scenario: {files / 'tiny.yaml'}\ndimensions: 3\nmin_pass_rate: often\n")
    with pytest.raises(SweepError) as error:  # both problems, each at its line
        load_sweep(bad)
    assert [(p.key_path, p.line) for p in (error.value, *error.value.more)] == [("dimensions", 2), ("min_pass_rate", 3)]

    # one reason for a bad seeds value (the union of a count and a list gave one per member)
    for seeds, reason in (('"three"', 'not "three"'), ("true", "not true"), ("[1, x]", 'seed 1 is "x"')):
        bad.write_text(f"scenario: {files / 'tiny.yaml'}\nseeds: {seeds}\n")
        with pytest.raises(SweepError) as error:
            load_sweep(bad)
        assert error.value.more == () and reason in str(error.value)
        assert str(error.value).startswith(f"{bad}:2: seeds: ")


def test_command_line_errors_and_folder_rule(files, reference, tmp_path):
    from forgepath.cli import main

    scenario = str(files / "tiny.yaml")
    assert main(["sweep", "-q", scenario, "--vary", "payloads.spindle.mass=0..25:3", "-o", str(tmp_path / "a")]) == 3
    # A folder holding another sweep is refused without --force; the same sweep is resumed.
    other = tmp_path / "other"
    other.mkdir()
    (other / "notes.txt").write_text("x")
    assert main(["sweep", "-q", str(files / "tiny_sweep.yaml"), "-o", str(other)]) == 3
    assert main(["sweep", "-q", str(files / "tiny_sweep.yaml"), "-o", str(reference.folder), "--no-plots"]) == 0
    assert main(["sweep", "-q", scenario, "--vary", "delay_samples=0,1", "-o", str(reference.folder)]) == 3


def test_default_sweep_shares_one_plan(files):
    from forgepath.sweep import default_sweep, expand

    sweep = default_sweep(files / "tiny.yaml", duration=0.6)
    expansion = expand(sweep)
    assert len(expansion.plans) == 1 and len(expansion.runs) == 3 * 2 * 2 * 2  # stiffness, model, noise, seeds
    assert sweep.criteria["rms_force_error_N"].max == pytest.approx(0.05 * 50)  # 5 % of the 50 N setpoint
    assert sweep.criteria["rms_position_error_mm"].max == 1.0


class _BrokenController:
    """A user's controller with a bug: it fails 0.1 s into the run."""

    def __init__(self, n: int):
        self.n = n

    def compute(self, t, measurement, reference):
        if t > 0.1:
            raise ZeroDivisionError("the user's controller divided by zero")
        return np.zeros(self.n)


def test_a_run_that_ends_in_a_bug_makes_the_sweep_exit_with_the_internal_error_code(files, tmp_path, capfd):
    """A run whose controller raises is an error row with code INTERNAL_ERROR and its traceback
    in the journal, and the sweep exits INTERNAL_ERROR, not 0; rows at a point that cannot be
    planned (2000 kg) are results (code BAD_INPUT) and leave the exit code to the pass rate."""
    import logging

    from dask.distributed import LocalCluster

    from forgepath.cli import main
    from forgepath.control.registry import CONTROLLERS, register
    from forgepath.exit_codes import ExitCode

    register("divides_by_zero")(lambda plan, options: _BrokenController(plan.robot.nq))
    sweep = tmp_path / "bug.yaml"
    sweep.write_text(
        textwrap.dedent(f"""\
        scenario: {files / "tiny.yaml"}
        planning: {{jerk_limited: false}}
        duration: 0.2 s
        controllers: [divides_by_zero]
        dimensions:
          payloads.spindle.mass: [6 kg, 2000 kg]
        """)
    )
    unplannable = tmp_path / "unplannable.yaml"
    unplannable.write_text(sweep.read_text().replace("[6 kg, 2000 kg]", "[2000 kg]"))
    handlers = logging.getLogger("forgepath").handlers[:]  # main() logs to capfd's stderr, closed after this test
    try:  # workers in this process: they see the controller registered here
        with LocalCluster(n_workers=1, threads_per_worker=1, processes=False, dashboard_address=None) as cluster:
            on = ("--scheduler", cluster.scheduler_address, "--no-plots", "-q")
            assert main(["sweep", str(sweep), "-o", str(tmp_path / "bug"), *on]) == ExitCode.INTERNAL_ERROR
            assert main(["sweep", str(unplannable), "-o", str(tmp_path / "unplannable"), *on]) == ExitCode.OK
        err = capfd.readouterr().err
    finally:
        CONTROLLERS.pop("divides_by_zero")
        logging.getLogger("forgepath").handlers[:] = handlers
    assert "1 of 2 runs ended in an internal error" in err
    rows = {r["params"]["payloads.spindle.mass"]: r for r in map(json.loads, (tmp_path / "bug" / JOURNAL).open())}
    bug, heavy = rows[6.0], rows[2000.0]
    assert bug["status"] == "error" and bug["error"] == "ZeroDivisionError: the user's controller divided by zero"
    assert bug["error_code"] == ExitCode.INTERNAL_ERROR and "in compute" in bug["traceback"]
    assert heavy["error_code"] == ExitCode.BAD_INPUT and heavy["error"].startswith("planning: ")
    assert "traceback" not in heavy
    summary = json.loads((tmp_path / "bug" / "summary.json").read_text())
    assert summary["error_codes"] == {"1": 1, "3": 1}


def test_a_runs_rerun_command_gives_its_row(reference, files, tmp_path):
    """The summary's command for a run (forgepath simulate with the run's controller, noise
    seed, duration, planning option and a --set per value the sweep gave it) gives the run's
    metrics again, to the bit: the heaviest-payload, stiffest-assumed, delayed run of seed 1."""
    import shlex

    from forgepath.cli import main
    from forgepath.sweep.rerun import rerun_command

    sweep = load_sweep(files / "tiny_sweep.yaml")
    rows = [json.loads(line) for line in (reference.folder / JOURNAL).open()]
    record = next(r for r in rows if r["params"] == {"payloads.spindle.mass": 6.0, "stiffness_scale": 2.0,
                                                     "delay_samples": 1} and r["seed"] == 1)  # fmt: skip
    command = rerun_command(sweep, record, output=str(tmp_path / "again"))
    words = shlex.split(command)
    assert words[:2] == ["forgepath", "simulate"] and "--no-jerk-limit" in words
    assert "payloads.spindle.mass=6.0 kg" in words and "stiffness_scale=2.0" in words and "noise_wrench=0.5" in words
    assert main([*words[1:], "-q"]) == 0
    again = json.loads((tmp_path / "again" / "metrics.json").read_text())
    for name, value in record["metrics"].items():
        if name not in TIMING_METRICS and isinstance(value, float):
            assert again[name] == value or (math.isnan(value) and math.isnan(again[name])), name
    # ... which a run differing in one value does not: the comparison can tell them apart.
    other = next(r for r in rows if r["params"] == {**record["params"], "stiffness_scale": 0.5} and r["seed"] == 1)
    assert other["metrics"]["rms_force_error_N"] != again["rms_force_error_N"]
    summary = json.loads((reference.folder / "summary.json").read_text())
    worst = summary["metrics"]["rms_force_error_N"]["worst_run"]
    assert worst["rerun"].startswith("forgepath simulate ") and f"_{worst['run_id']}" in worst["rerun"]


def test_run_values_give_the_sweeps_own_variant_offsets_and_factors_resolved(files):
    """What the rerun command sets (run_values, read back as --set reads it) is, for every run,
    the scenario and the simulate keywords the sweep itself gives that run: an offset added to
    the plate's height and a factor on the spindle's mass become absolute values."""
    import yaml

    from forgepath import with_values
    from forgepath.scenario import parse_scenario
    from forgepath.sweep import expand, sweep_from_data
    from forgepath.sweep.rerun import run_values
    from forgepath.sweep.runs import _apply_all

    sweep = sweep_from_data({
        "scenario": str(files / "tiny.yaml"),
        "set": {"noise_wrench": [2.0, 0.1]},
        "dimensions": {"surfaces.plate.position[2]": {"from": "-1 mm", "to": "1 mm", "count": 3, "relative": "add"},
                       "payloads.spindle.mass": {"values": [0.5, 1.5], "relative": "scale"},
                       "controller.approach.max_depth": ["15 mm", "30 mm"]},
    }, scenario_path=files / "tiny.yaml")  # fmt: skip
    expansion = expand(sweep)
    runs = expansion.runs
    assert len(runs) == 12
    for run in runs:
        values = run_values(sweep, {"params": run.params})
        changed = with_values(files / "tiny.yaml", values)
        data, overrides = _apply_all(sweep, expansion.points[run.point])
        assert changed.scenario == parse_scenario(yaml.safe_dump(data, sort_keys=False), source=files / "tiny.yaml")
        assert changed.simulate_keywords() == overrides
    first = run_values(sweep, {"params": runs[0].params})
    assert first["surfaces.plate.position[2]"] == f"{1.10 - 0.001!r} m" and first["payloads.spindle.mass"] == "3.0 kg"


def test_a_script_without_the_main_guard_is_told_so(files, tmp_path):
    """The local cluster's spawned workers import the calling script; without the
    ``if __name__ == "__main__":`` guard each would run the sweep again. run_sweep refuses in
    them with the reason, instead of the folder lock's message, and the script fails."""
    import subprocess
    import sys

    script = tmp_path / "unguarded.py"
    script.write_text(
        "from forgepath.sweep import load_sweep, run_sweep\n"
        f"run_sweep(load_sweep({str(files / 'tiny_sweep.yaml')!r}), {str(tmp_path / 'out')!r}, n_workers=1)\n"
    )
    done = subprocess.run([sys.executable, str(script)], capture_output=True, text=True, timeout=300, cwd=tmp_path)
    assert done.returncode != 0
    assert (
        "run_sweep was called while a spawned worker process imported the calling script: put the script" in done.stderr
    )
    assert "another sweep is writing this folder" not in done.stderr
