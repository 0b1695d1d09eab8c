"""``--set KEY=VALUE`` changes one scenario value, simulation setting or controller option for
one command, in a sweep's key paths and units: a soft plate the default max_depth refuses is run
once the approach may go deeper, bad values fail in one line naming the option, and a value a
command does not use is an error, not ignored."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest
from tiny_press import SCENARIO

from forgepath.control.hybrid.controller_library import C_LAW
from forgepath.exit_codes import ExitCode

# 50 N on 2e3 N/m is 25 mm deep: beyond the guarded approach's default max_depth of 20 mm.
SOFT = "surfaces.plate.stiffness=2e3N/m"
DEEPER = "controller.approach.max_depth=40mm"


@pytest.fixture(scope="module")
def scenario(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("set") / "tiny.yaml"
    path.write_text(SCENARIO)
    return path


def forgepath(*args: str) -> subprocess.CompletedProcess:
    command, *rest = args
    return subprocess.run([sys.executable, "-m", "forgepath", command, "-q", *rest], capture_output=True, text=True,
                          timeout=900)  # fmt: skip


def error_line(done: subprocess.CompletedProcess) -> str:
    lines = [line for line in done.stderr.splitlines() if line.strip()]
    assert len(lines) == 1 and "Traceback" not in done.stderr, done.stderr
    return lines[0]


def test_a_scenario_value_and_a_controller_option_for_one_run(scenario, tmp_path):
    refused = forgepath("simulate", str(scenario), "-o", str(tmp_path / "refused"), "--set", SOFT)
    assert refused.returncode == ExitCode.BAD_INPUT
    line = error_line(refused)
    assert "25.0 mm deep" in line and "(2000 N/m)" in line and "--set controller.approach.max_depth" in line
    assert not (tmp_path / "refused").exists()

    done = forgepath("simulate", str(scenario), "-o", str(tmp_path / "deeper"), "--set", SOFT, "--set", DEEPER)
    assert done.returncode == ExitCode.OK, done.stderr
    assert json.loads((tmp_path / "deeper" / "set.json").read_text()) == {
        "surfaces.plate.stiffness": "2e3N/m",
        "controller.approach.max_depth": "40mm",
    }
    soft = json.loads((tmp_path / "deeper" / "metrics.json").read_text())
    nominal = forgepath("simulate", str(scenario), "-o", str(tmp_path / "nominal"))
    assert nominal.returncode == ExitCode.OK and not (tmp_path / "nominal" / "set.json").exists()
    stiff = json.loads((tmp_path / "nominal" / "metrics.json").read_text())
    # The soft plate is what was simulated: a 25 mm press the approach reaches slowly.
    assert soft["rms_force_error_N"] > 5 * stiff["rms_force_error_N"]


def test_bad_values_fail_in_one_line_naming_the_option(scenario, tmp_path):
    cases = {
        (
            "simulate",
            "--set",
            "payloads.spindel.mass=3kg",
        ): "--set payloads.spindel.mass: payloads has no key 'spindel'",
        ("simulate", "--set", "payloads.spindle.mass=-3kg"): "--set payloads.spindle.mass: '-3.0 kg' must be at least",
        ("simulate", "--set", "payloads.spindle.mass"): "write --set KEY=VALUE",
        ("simulate", "--set", "controller.approach.max_dept=40mm"): "--set controller.approach.max_dept: hybrid: "
        "unknown option(s) ['max_dept'] for GuardedApproach",
        ("simulate", "--set", "noise_wrench=abc"): "--set noise_wrench: noise_wrench is a number, or a pair",
        ("simulate", "--set", "delay_samples=-1"): "--set delay_samples: delay_samples must be a whole number >= 0",
        ("simulate", "--set", "controller.qp.max_iter=0"): "--set controller.qp.max_iter: hybrid: OSQP refused",
        ("simulate", "--set", "stiffness_scale=-1"): "--set stiffness_scale: hybrid: stiffness_scale is a factor > 0",
        ("plan", "--set", "noise_wrench=2"): "--set noise_wrench: a simulation setting, which 'forgepath plan' does",
        ("export-c", "--set", "delay_samples=1"): "--set delay_samples: a simulation setting",
    }
    for (command, *options), expected in cases.items():
        done = forgepath(command, str(scenario), "-o", str(tmp_path / "out"), *options)
        assert done.returncode == ExitCode.BAD_INPUT, (options, done.stderr)
        assert expected in error_line(done), options
        assert not (tmp_path / "out").exists()


def test_compare_tunes_the_hybrid_controller_only(scenario):
    done = forgepath("compare", str(scenario), "--controllers", "hybrid", "pid", "--set", SOFT, "--set", DEEPER)
    assert done.returncode == ExitCode.OK, done.stderr  # PID would refuse approach= (an unknown pid option)
    assert done.stdout.splitlines()[0].endswith(
        ", seed 0, surfaces.plate.stiffness=2e3N/m, controller.approach.max_depth=40mm"
    )
    assert forgepath("compare", str(scenario), "--controllers", "pid", "--set", DEEPER).returncode == ExitCode.USAGE


def test_with_values_keeps_the_file_and_its_lines(scenario):
    from forgepath import load_scenario
    from forgepath.overrides import with_values
    from forgepath.scenario import ScenarioError

    original = load_scenario(scenario)
    changed = with_values(scenario, {"payloads.spindle.mass": "25 kg", "noise_wrench": [2.0, 0.1],
                                     "controller.approach.max_depth": "30 mm", "model_mass_scale": 1.2})  # fmt: skip
    assert changed.scenario.payloads["spindle"].mass == 25.0 and original.payloads["spindle"].mass == 6.0
    assert changed.scenario.source == scenario
    assert changed.scenario.location_of(1, "contact") == original.location_of(1, "contact")
    assert changed.simulation == {"noise_wrench": [2.0, 0.1]}
    assert changed.controller == {"approach": {"max_depth": pytest.approx(0.03)}, "model_mass_scale": 1.2}
    assert changed.simulate_keywords(controller_options=False) == {"noise_wrench": [2.0, 0.1], "model_mass_scale": 1.2}
    # settings refused only together name both; given together, they are taken
    together = with_values(scenario, ["physics_dt=0.0005", "control_dt=0.0015"])
    assert together.simulation == {"physics_dt": 0.0005, "control_dt": 0.0015}
    with pytest.raises(ScenarioError, match=r"--set control_dt: control_dt \(0.0015 s\) must be a whole multiple"):
        with_values(scenario, ["control_dt=0.0015"])
    assert changed.kinds == {"payloads.spindle.mass": "scenario", "noise_wrench": "simulation",
                             "controller.approach.max_depth": "controller", "model_mass_scale": "controller"}  # fmt: skip


def test_sweep_set_option_joins_the_sweep_files_set(scenario):
    import argparse

    from forgepath.cli import build_parser
    from forgepath.sweep.command import load_command_sweep

    args = build_parser().parse_args(["sweep", str(scenario), "--vary", "delay_samples=0,1", "--set", "noise_wrench=2",
                                      "--set", "payloads.spindle.mass=8kg"])  # fmt: skip
    assert isinstance(args, argparse.Namespace)
    sweep = load_command_sweep(args)
    assert {f.key: (f.value, f.unit) for f in sweep.fixed} == {"noise_wrench": (2, None),
                                                               "payloads.spindle.mass": (8.0, "kg")}  # fmt: skip


def test_the_robustness_sweep_of_run_keeps_the_values(scenario):
    from forgepath.sweep import default_sweep

    sweep = default_sweep(scenario, values={"noise_wrench": 2, "payloads.spindle.mass": "8kg"})
    assert {d.key for d in sweep.dimensions} == {"stiffness_scale", "model_mass_scale"}  # noise_wrench is set
    assert {f.key: (f.value, f.unit) for f in sweep.fixed} == {"noise_wrench": (2, None),
                                                               "payloads.spindle.mass": (8.0, "kg")}  # fmt: skip


def test_export_c_writes_the_controller_the_values_ask_for(scenario, tmp_path):
    refused = forgepath("export-c", str(scenario), "-o", str(tmp_path / "refused"), "--set", SOFT)
    assert refused.returncode == ExitCode.BAD_INPUT  # was an internal error: the refusal is the scenario's
    assert "25.0 mm deep" in error_line(refused) and not (tmp_path / "refused").exists()
    done = forgepath("export-c", str(scenario), "-o", str(tmp_path / "c"), "--set", SOFT, "--set", DEEPER)
    assert done.returncode == ExitCode.OK, done.stderr
    assert ".max_depth = 0.04," in (tmp_path / "c" / "fp_scenario_settings.c").read_text()
    law = sum((tmp_path / "c" / name).stat().st_size for name in C_LAW)
    assert f"controller law {law / 1024:.0f} KiB" in done.stdout  # sized before the folder moved into place


def test_the_report_of_run_says_which_values_were_changed(scenario, tmp_path):
    done = forgepath("run", str(scenario), "-o", str(tmp_path / "report"), "--no-video", "--set", "noise_wrench=1",
                     "--set", "payloads.spindle.mass=7kg")  # fmt: skip
    assert done.returncode == ExitCode.OK, done.stderr
    page = (tmp_path / "report" / "index.html").read_text()
    assert "Run with values changed from the scenario file" in page
    assert "<code>noise_wrench=1</code>, <code>payloads.spindle.mass=7kg</code>" in page
    plain = forgepath("run", str(scenario), "-o", str(tmp_path / "plain"), "--no-video")
    assert plain.returncode == ExitCode.OK and "values changed" not in (tmp_path / "plain" / "index.html").read_text()
