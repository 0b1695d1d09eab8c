"""The numbered examples run as a user runs them, and do what they say."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).parent.parent
EXAMPLES = ROOT / "examples"


def run_example(name: str, *args: str) -> str:
    done = subprocess.run([sys.executable, str(EXAMPLES / name), *args], capture_output=True, text=True,
                          timeout=1200, cwd=ROOT)  # fmt: skip
    assert done.returncode == 0, done.stdout[-2000:] + done.stderr[-4000:]
    return done.stdout


def test_the_examples_are_numbered_and_documented():
    names = sorted(p.name for p in EXAMPLES.glob("*.py"))
    assert [n[:3] for n in names] == [f"{i:02d}_" for i in range(1, len(names) + 1)]
    for name in names:
        assert (EXAMPLES / name).read_text().startswith('"""'), name


def test_01_plan_a_scenario(tmp_path):
    out = run_example("01_plan_a_scenario.py", str(ROOT / "scenarios" / "billet_transfer.yaml"), str(tmp_path / "plan"))
    assert "within limits: True" in out
    assert (tmp_path / "plan" / "summary.json").exists() and (tmp_path / "plan" / "trajectory.npz").exists()


def test_02_simulate_and_plot(tmp_path):
    png = tmp_path / "force.png"
    out = run_example("02_simulate_and_plot.py", str(ROOT / "scenarios" / "deburr_casting.yaml"), str(png))
    errors = {line.split(":")[0].strip(): float(line.split("RMS force error")[1].split("N")[0])
              for line in out.splitlines() if "RMS force error" in line}  # fmt: skip
    assert set(errors) == {"hybrid", "pid"}
    assert errors["hybrid"] < errors["pid"]
    assert png.stat().st_size > 10_000


def test_03_export_and_run_the_c_controller(tmp_path):
    out = run_example("03_export_and_run_the_c_controller.py", str(ROOT / "scenarios" / "billet_transfer.yaml"),
                      str(tmp_path / "controller"))  # fmt: skip
    assert "exported to" in out
    assert (tmp_path / "controller" / "demo").exists()


def test_04_external_urdf_arm():
    out = run_example("04_external_urdf_arm.py")
    difference = float(out.split("largest difference")[1].split("N m")[0])
    assert np.isfinite(difference) and difference < 1e-9
    assert "joint move to" in out


def test_05_sweep_and_rerun(tmp_path):
    out = run_example("05_sweep_and_rerun.py", str(ROOT / "scenarios" / "deburr_casting.yaml"), str(tmp_path / "sweep"))
    assert "of 4 runs passed" in out and (tmp_path / "sweep" / "results.parquet").exists()
    worst = float(out.split("worst run ")[1].split("RMS force error")[1].split("N")[0])
    again = float(out.split("again, alone: RMS force error")[1].split("N")[0])
    assert worst == again and "(the same: True)" in out
    assert "on the command line: forgepath simulate " in out and "--set stiffness_scale=" in out
