"""The command line fails in one line with its exit code, checks its choices before any work,
treats -o the same everywhere, and the library under it prints nothing."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import mujoco
import pinocchio as pin
import pytest

import forgepath as fp
from forgepath.exit_codes import ExitCode
from forgepath.termination import Terminated, interrupt_exit_code, terminating_signals_interrupt

ROOT = Path(__file__).parent.parent
DEBURR = ROOT / "scenarios" / "deburr_casting.yaml"
PRESS = ROOT / "scenarios" / "billet_transfer.yaml"  # short (3 s); press_tending re-plans two moves with OMPL


def forgepath(*args: str, code: str | None = None) -> subprocess.CompletedProcess:
    """`forgepath ARGS` in a fresh interpreter (after running `code`, e.g. to register a controller)."""
    prelude = textwrap.dedent(code or "")
    script = f"{prelude}\nimport sys\nfrom forgepath.cli import main\nsys.exit(main(sys.argv[1:]))\n"
    return subprocess.run([sys.executable, "-c", script, *args], capture_output=True, text=True, timeout=900, cwd=ROOT)


def one_line(stderr: str) -> str:
    lines = [line for line in stderr.splitlines() if line.strip()]
    assert len(lines) == 1, stderr
    assert "Traceback" not in stderr
    return lines[0]


def test_an_unknown_controller_is_a_usage_error_before_any_planning(tmp_path):
    done = forgepath("simulate", str(DEBURR), "--controller", "pdi", "-o", str(tmp_path / "out"))
    assert done.returncode == ExitCode.USAGE
    line = one_line(done.stderr)
    assert "unknown controller 'pdi'" in line and "did you mean 'pid'" in line
    assert not (tmp_path / "out").exists()


def test_an_unknown_command_or_option_is_one_line():
    done = forgepath("simulat", str(DEBURR))
    assert done.returncode == ExitCode.USAGE
    assert "invalid choice: 'simulat'" in one_line(done.stderr)
    done = forgepath("plan", str(DEBURR), "-o", "never", "--jerk")
    assert done.returncode == ExitCode.USAGE
    assert "--jerk" in one_line(done.stderr)


def test_a_missing_scenario_file_is_bad_input(tmp_path):
    done = forgepath("plan", str(tmp_path / "nope.yaml"), "-o", str(tmp_path / "out"))
    assert done.returncode == ExitCode.BAD_INPUT
    assert "nope.yaml: no such scenario file" in one_line(done.stderr)


def test_a_payload_too_heavy_to_hold_names_file_line_payload_joint_and_excess(tmp_path):
    text = DEBURR.read_text()
    assert "mass: 6 kg" in text
    heavy = tmp_path / "heavy.yaml"
    heavy.write_text(text.replace("mass: 6 kg", "mass: 400 kg"))
    line_no = next(i for i, line in enumerate(heavy.read_text().splitlines(), 1) if "mass: 400 kg" in line)

    with pytest.raises(fp.ScenarioError) as info:
        fp.plan(heavy)
    error = info.value
    assert error.path == heavy and error.line == line_no and error.key_path == "payloads.spindle.mass"
    assert "payload 'spindle' (400 kg)" in error.reason and "joint" in error.reason and "N m" in error.reason

    done = forgepath("plan", str(heavy), "-o", str(tmp_path / "out"))
    assert done.returncode == ExitCode.BAD_INPUT
    line = one_line(done.stderr)
    assert f"heavy.yaml:{line_no}: payloads.spindle.mass" in line and "more than" in line
    assert not (tmp_path / "out").exists()


def test_a_press_deeper_than_the_hybrid_search_names_the_segment_and_runs_nothing(tmp_path):
    # 150 N into 5e3 N/m is 30 mm, beyond the guarded approach's 20 mm max_depth, where the
    # step would report surface_missing in the middle of the press
    text = DEBURR.read_text()
    assert text.count("stiffness: 1e5 N/m") == 1
    soft = tmp_path / "soft.yaml"
    soft.write_text(text.replace("stiffness: 1e5 N/m", "stiffness: 5e3 N/m"))
    done = forgepath("simulate", str(soft), "-o", str(tmp_path / "out"))
    assert done.returncode == ExitCode.BAD_INPUT
    line = one_line(done.stderr)
    assert "soft.yaml:" in line and ": segments[2].contact: presses 150 N on surface 'workpiece'" in line
    assert "30.0 mm deep" in line and "max_depth (20 mm)" in line
    assert not (tmp_path / "out").exists()


def test_output_folders_are_refused_when_not_empty_and_replaced_with_force(tmp_path):
    out = tmp_path / "plan"
    out.mkdir()
    (out / "keep.txt").write_text("mine")
    for command in (["plan", str(PRESS)], ["simulate", str(PRESS)], ["export-c", str(PRESS)], ["run", str(PRESS)]):
        done = forgepath(*command, "-o", str(out))
        assert done.returncode == ExitCode.BAD_INPUT, command
        assert "not empty" in one_line(done.stderr) and "--force" in done.stderr
        assert (out / "keep.txt").read_text() == "mine"

    done = forgepath("plan", str(PRESS), "-o", str(out), "--force", "--no-jerk-limit", "-q")
    assert done.returncode == ExitCode.OK, done.stderr
    assert not (out / "keep.txt").exists() and (out / "summary.json").exists()
    assert done.stderr == ""  # -q: no progress bars, no warnings
    assert [p.name for p in tmp_path.iterdir()] == ["plan"]  # no staging folder left


def test_robots_writes_the_urdf_and_mjcf_the_robot_holds(tmp_path):
    urdf, mjcf = tmp_path / "smec6.urdf", tmp_path / "smec6.xml"
    done = forgepath("robots", "smec6", "--urdf", str(urdf), "--mjcf", str(mjcf))
    assert done.returncode == ExitCode.OK, done.stderr
    robot = fp.robots.load("smec6")
    assert urdf.read_text() == robot.urdf and mjcf.read_text() == robot.mjcf
    model = pin.buildModelFromXML(urdf.read_text())
    assert model.nq == 6
    assert mujoco.MjModel.from_xml_path(str(mjcf)).nu == 6

    again = forgepath("robots", "smec6", "--urdf", str(urdf))
    assert again.returncode == ExitCode.BAD_INPUT and "--force" in one_line(again.stderr)
    both = forgepath("robots", "--urdf", str(tmp_path / "x.urdf"), "smec6", "smec6")
    assert both.returncode == ExitCode.USAGE


REGISTER_NAN = """
import numpy as np
from forgepath.control.registry import register

class NanController:
    def __init__(self, n):
        self.n = n
    def compute(self, t, measurement, reference):
        return np.full(self.n, np.nan)

@register("nan")
def make_nan(plan, options):
    return NanController(plan.robot.nq)

class BrokenController:
    def compute(self, t, measurement, reference):
        raise RuntimeError("the user's controller broke")

@register("broken")
def make_broken(plan, options):
    return BrokenController()
"""


def test_an_unsafe_simulation_exits_with_the_safety_code_and_says_why(tmp_path):
    done = forgepath("simulate", str(PRESS), "--controller", "nan", "--duration", "0.5", "-o", str(tmp_path / "nan"),
                     code=REGISTER_NAN)  # fmt: skip
    assert done.returncode == ExitCode.LIMITS_OR_SAFETY, done.stderr
    assert "non-finite torque commands" in done.stderr and "Traceback" not in done.stderr
    assert (tmp_path / "nan" / "metrics.json").exists()  # written, for inspection


def test_an_unexpected_failure_is_one_line_and_the_internal_error_code(tmp_path):
    done = forgepath("simulate", str(PRESS), "--controller", "broken", "--duration", "0.1", "-o", str(tmp_path / "b"),
                     code=REGISTER_NAN)  # fmt: skip
    assert done.returncode == ExitCode.INTERNAL_ERROR
    line = one_line(done.stderr)
    assert "internal error: RuntimeError" in line and "the user's controller broke" in line and "-v" in line
    assert not (tmp_path / "b").exists()
    verbose = forgepath("simulate", str(PRESS), "--controller", "broken", "--duration", "0.1", "-o", str(tmp_path / "b"),
                        "-v", code=REGISTER_NAN)  # fmt: skip
    assert verbose.returncode == ExitCode.INTERNAL_ERROR and "Traceback" in verbose.stderr


def test_the_library_prints_nothing_and_logs_when_asked(capfd, caplog):
    import logging

    with caplog.at_level(logging.INFO, logger="forgepath"):
        plan = fp.plan(PRESS, jerk_limited=False)
    captured = capfd.readouterr()
    assert captured.out == "" and captured.err == ""
    assert any("planned in" in r.getMessage() for r in caplog.records)
    steps = []
    fp.plan(PRESS, jerk_limited=False, progress=lambda done, total, what: steps.append((done, total)))
    assert steps[0] == (0, len(plan.scenario.segments) + 1) and steps[-1][0] == steps[-1][1]


@pytest.mark.parametrize("signum", [signal.SIGTERM, signal.SIGINT], ids=["SIGTERM", "SIGINT"])
def test_a_signal_while_writing_leaves_no_half_folder_and_exits_128_plus_its_number(tmp_path, signum):
    """A supervisor's SIGTERM (docker stop, systemd, a scheduler) ends a command as Ctrl-C does:
    the folder being written, under its temporary name, is removed, and the last line says why."""
    out = tmp_path / "out"
    # Ctrl-C as in a terminal, even when the tests run in the background (a non-interactive
    # shell starts `&` jobs with SIGINT ignored, and Python then keeps it ignored)
    script = ("import signal, sys\nsignal.signal(signal.SIGINT, signal.default_int_handler)\n"
              "from forgepath.cli import main\nsys.exit(main(sys.argv[1:]))\n")  # fmt: skip
    args = ["simulate", str(PRESS), "--video", "-o", str(out)]
    process = subprocess.Popen([sys.executable, "-c", script, *args], cwd=ROOT, stdout=subprocess.DEVNULL,
                               stderr=subprocess.PIPE, text=True)  # fmt: skip
    deadline = time.monotonic() + 600.0
    # the staging folder exists from the simulation's end until its files and video are written
    while not list(tmp_path.glob(".out.*")) and process.poll() is None and time.monotonic() < deadline:
        time.sleep(0.05)
    assert process.poll() is None, "the command ended before its output folder was staged"
    process.send_signal(signum)
    _, stderr = process.communicate(timeout=120)
    assert process.returncode == 128 + int(signum)
    reason = "interrupted" if signum == signal.SIGINT else "terminated by SIGTERM"
    assert stderr.strip().splitlines()[-1] == f"forgepath: {reason}; no output was written"
    assert list(tmp_path.iterdir()) == []


def test_terminating_signals_raise_in_the_main_thread_and_ignored_ones_stay_ignored():
    previous_hup = signal.signal(signal.SIGHUP, signal.SIG_IGN)  # as nohup starts a command
    previous_term = signal.getsignal(signal.SIGTERM)
    try:
        with pytest.raises(Terminated) as raised, terminating_signals_interrupt():
            assert signal.getsignal(signal.SIGHUP) is signal.SIG_IGN
            os.kill(os.getpid(), signal.SIGHUP)  # ignored: nothing happens
            os.kill(os.getpid(), signal.SIGTERM)
            time.sleep(1.0)  # the handler runs at the next bytecode; never reached
        assert raised.value.signum == signal.SIGTERM and raised.value.signal_name == "SIGTERM"
        assert interrupt_exit_code(raised.value) == 143 and interrupt_exit_code(KeyboardInterrupt()) == 130
        assert signal.getsignal(signal.SIGTERM) is previous_term
    finally:
        signal.signal(signal.SIGHUP, previous_hup)
