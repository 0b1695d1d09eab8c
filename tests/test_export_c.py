"""The exported C controller: strict C99 builds, no global state, agreement with the Python
controller in the MuJoCo loop, non-finite inputs, payload changes, sanitizers.

The deburring plan's controller is exported once per module; the C library is loaded with
ctypes (control/export_c/library.py) and runs beside the Python controller on the very same
measurements ("shadow": the Python torques drive the cell, both controllers see the same
inputs every step), and on its own (the C torques drive the cell).
"""

from __future__ import annotations

import dataclasses
import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from forgepath.control.cell import build_cell
from forgepath.control.export_c.export import export_controller
from forgepath.control.export_c.library import SANITIZERS, CController, build_shared_library, compiler
from forgepath.control.metrics import compute_metrics
from forgepath.control.reference import ReferenceGenerator
from forgepath.control.registry import factory
from forgepath.control.signals import Measurement
from forgepath.control.simulation import run

from sim_helpers import deburr_plan

AGREEMENT = 1e-6  # relative, every step (the bound)


@pytest.fixture(scope="module")
def plan():
    return deburr_plan()


@pytest.fixture(scope="module")
def exported(plan, tmp_path_factory):
    controller = factory("hybrid")(plan, {})
    return export_controller(controller, plan, tmp_path_factory.mktemp("export") / "controller")


@pytest.fixture(scope="module")
def library(exported):
    return build_shared_library(exported, ("-O2",))


class Shadow:
    """Drives the cell with the Python controller and runs the C one on the same inputs."""

    def __init__(self, python, c, events=None):
        self.python, self.c = python, c
        self.events = events or {}  # step index -> callable(python, c), before both compute
        self.rows: list[tuple] = []

    def reset(self):
        self.python.reset()
        self.c.reset()
        self.rows = []

    @property
    def last_info(self):
        return self.python.last_info

    def compute(self, t, measurement, reference):
        k = len(self.rows)
        if k in self.events:
            self.events[k](self.python, self.c)
        tau_python = self.python.compute(t, measurement, reference)
        tau_c = self.c.compute(t, measurement, reference)
        self.rows.append((tau_python, tau_c, self.python.last_info["phase"], self.c.last_info["phase"],
                          self.python.last_info["qp_iterations"], self.c.last_info["qp_iterations"],
                          self.python.last_info["payload_mass"], self.c.last_info["payload_mass"]))  # fmt: skip
        return tau_python


def shadow_run(plan, library, duration, events=None, options=None):
    shadow = Shadow(factory("hybrid")(plan, dict(options or {})), CController(library, plan.robot.nq), events)
    log = run(build_cell(plan.robot, plan.scenario.surfaces), shadow, ReferenceGenerator(plan), duration,
              payload_schedule=plan.trajectory.payload)  # fmt: skip
    rows = shadow.rows
    tau_python = np.array([r[0] for r in rows])
    tau_c = np.array([r[1] for r in rows])
    relative = np.abs(tau_c - tau_python).max(axis=1) / np.abs(tau_python).max(axis=1)
    return log, rows, relative


def test_the_export_builds_with_strict_warnings_through_make_and_cmake(exported, tmp_path):
    for tool in ("make", "cmake"):
        if shutil.which(tool) is None:
            pytest.fail(f"{tool} is needed to test the exported build files")
    source = exported.directory
    by_make = tmp_path / "make"
    shutil.copytree(source, by_make, ignore=shutil.ignore_patterns("build"))
    made = subprocess.run(["make", "-j2", f"CC={compiler()}"], cwd=by_make, capture_output=True, text=True)
    assert made.returncode == 0, made.stdout + made.stderr
    assert "-std=c99 -Wall -Wextra -Werror" in made.stdout
    assert (by_make / "libforgepath_controller.a").exists()
    demo = subprocess.run([str(by_make / "demo")], capture_output=True, text=True, timeout=60)
    assert demo.returncode == 0, demo.stderr
    assert "torques" in demo.stdout and "nan" not in demo.stdout.lower()

    build = tmp_path / "cmake-build"
    configured = subprocess.run(["cmake", "-S", str(source), "-B", str(build), f"-DCMAKE_C_COMPILER={compiler()}"],
                                capture_output=True, text=True)  # fmt: skip
    assert configured.returncode == 0, configured.stdout + configured.stderr
    built = subprocess.run(["cmake", "--build", str(build), "-j2"], capture_output=True, text=True)
    assert built.returncode == 0, built.stdout + built.stderr
    assert subprocess.run([str(build / "demo")], capture_output=True, timeout=60).returncode == 0


def test_the_library_has_no_writable_globals_and_needs_only_libc_and_libm(exported, library):
    objects = subprocess.run(["nm", "--defined-only", str(library)], capture_output=True, text=True, check=True)
    writable = [line for line in objects.stdout.splitlines() if line.split()[1:2] and line.split()[1] in "DdBb"
                and not line.split()[-1].startswith(("__", "_DYNAMIC", "_GLOBAL_OFFSET_TABLE_", "completed."))]
    assert writable == [], writable
    needed = subprocess.run(["readelf", "-d", str(library)], capture_output=True, text=True, check=True).stdout
    libraries = sorted(line.split("[")[1].rstrip("]") for line in needed.splitlines() if "(NEEDED)" in line)
    assert all(name.startswith(("libc.so", "libm.so")) for name in libraries), libraries
    # no heap: neither malloc nor its relatives are referenced
    undefined = subprocess.run(["nm", "-u", str(library)], capture_output=True, text=True, check=True).stdout
    assert not any(f in undefined.split() for f in ("malloc", "calloc", "realloc", "free")), undefined


def test_c_and_python_controllers_agree_at_every_step_over_the_deburring_run(plan, library):
    log, rows, relative = shadow_run(plan, library, plan.trajectory.duration)
    check_agreement(log, rows, relative)


def test_they_agree_with_a_20_kg_payload_unknown_and_link_masses_off_by_20_percent(tmp_path):
    """The benchmark's case: braking with 20 kg leaves force transients the contact switch
    must see alike, and the observer works against a model 20 % heavy."""
    import re

    import forgepath as fp
    from forgepath.scenario import parse_scenario

    source = Path(__file__).parent.parent / "scenarios" / "deburr_casting.yaml"
    text, count = re.subn(r"mass: 6 kg", "mass: 20 kg", source.read_text())
    assert count == 1
    plan = fp.plan(parse_scenario(text, source=source), jerk_limited=False)
    options = {"model_mass_scale": 1.2}
    exported = export_controller(factory("hybrid")(plan, options), plan, tmp_path / "controller")
    library = build_shared_library(exported)
    log, rows, relative = shadow_run(plan, library, plan.trajectory.duration, options=options)
    check_agreement(log, rows, relative)


def check_agreement(log, rows, relative):
    assert len(rows) == len(log["t"]) > 20000
    assert relative.max() <= AGREEMENT, f"worst step {relative.argmax()}: {relative.max():.2e}"
    assert [r[2] for r in rows] == [r[3] for r in rows], "contact phases differ"
    assert [r[4] for r in rows] == [r[5] for r in rows], "QP iterations differ"
    phases = {r[2] for r in rows}
    assert phases == {0, 1, 2}, "the run should cover free motion, approach and force control"


def test_the_c_controller_alone_reproduces_the_python_run_metrics(plan, library):
    duration = plan.trajectory.duration
    runs = {}
    for name, controller in (("python", factory("hybrid")(plan, {})), ("c", CController(library, plan.robot.nq))):
        log = run(build_cell(plan.robot, plan.scenario.surfaces), controller, ReferenceGenerator(plan), duration,
                  payload_schedule=plan.trajectory.payload)  # fmt: skip
        runs[name] = (log, compute_metrics(log, plan.robot, plan.segments))
    (log_p, metrics_p), (log_c, metrics_c) = runs["python"], runs["c"]
    assert np.abs(log_c["tau_cmd"] - log_p["tau_cmd"]).max() <= AGREEMENT * np.abs(log_p["tau_cmd"]).max()
    for key in ("rms_position_error_mm", "max_position_error_mm", "rms_orientation_error_deg", "rms_force_error_N",
                "force_overshoot_pct", "torque_saturation_s", "joint_limit_violations"):  # fmt: skip
        assert metrics_c[key] == pytest.approx(metrics_p[key], rel=1e-6, abs=1e-9), key
    assert metrics_p["rms_position_error_mm"] < 0.5 and metrics_p["rms_force_error_N"] < 7.5


def test_non_finite_inputs_give_a_status_and_a_safe_finite_torque_without_touching_the_state(plan, library):
    c, fresh = CController(library, plan.robot.nq), CController(library, plan.robot.nq)
    reference = ReferenceGenerator(plan)
    r0 = reference(0.0)
    q, qd, wrench = np.array(r0.q), np.zeros(6), np.array([0.0, 0.0, 196.0, 0.0, 0.0, 0.0])
    tau_max = np.asarray(plan.robot.limits.torque_max)
    for k in range(5):
        c.step(k * 1e-3, q, qd, wrench)
        fresh.step(k * 1e-3, q, qd, wrench)
    gravity_hold = None
    for field, index in (("t", None), ("q", 2), ("qd", 4), ("wrench", 1)):
        for bad in (np.nan, np.inf, -np.inf):
            args = {"t": 5e-3, "q": q.copy(), "qd": qd.copy(), "wrench": wrench.copy()}
            if index is None:
                args[field] = bad
            else:
                args[field][index] = bad
            result = c.step(args["t"], args["q"], args["qd"], args["wrench"])
            assert result.status == 3, (field, bad)  # FP_NONFINITE_INPUT
            assert np.isfinite(result.tau).all() and (np.abs(result.tau) <= tau_max).all(), (field, bad)
            if field == "q":
                gravity_hold = result.tau  # the model's gravity at the last finite q
    # gravity at the last finite q holds the arm: it matches the model's static torque there
    static = factory("hybrid")(plan, {}).model(q, np.zeros(6)).bias
    np.testing.assert_allclose(gravity_hold, np.clip(static, -tau_max, tau_max), rtol=1e-9, atol=1e-9)
    # nothing of the state moved: the next good samples give what a controller that never
    # saw the bad ones gives
    for k in range(5, 10):
        good, reference_good = c.step(k * 1e-3, q, qd, wrench), fresh.step(k * 1e-3, q, qd, wrench)
        assert good.status == reference_good.status
        np.testing.assert_array_equal(good.tau, reference_good.tau)
    assert c.set_payload(np.full(10, np.nan)) == 3
    # a reference fed sample by sample is an input too
    fed = CController(library, plan.robot.nq, feed_reference=True)
    bad_reference = dataclasses.replace(reference(0.01), twist=np.array([0.0, np.nan, 0.0, 0.0, 0.0, 0.0]))
    tau = fed.compute(0.01, Measurement(0.01, q, qd, wrench), bad_reference)
    assert fed.last_status == 3 and np.isfinite(tau).all() and (np.abs(tau) <= tau_max).all()


def test_a_payload_set_at_run_time_is_taken_by_both_controllers_alike(plan, library):
    # The tool carried weighs 6 kg; the cell claims 20 kg (centre of mass 0.12 m along the tool axis).
    payload = np.zeros(10)
    payload[0], payload[3] = 20.0, 20.0 * 0.12

    def tell_both(python, c):
        python.set_payload(payload)
        assert c.set_payload(payload) == 0

    change = 1500  # in the free move (t = 1.5 s)
    log, rows, relative = shadow_run(plan, library, 3.0, events={change: tell_both})
    assert relative.max() <= AGREEMENT
    masses_python = np.array([r[6] for r in rows])
    masses_c = np.array([r[7] for r in rows])
    np.testing.assert_allclose(masses_c, masses_python, rtol=1e-9)
    assert masses_c[change - 1] == pytest.approx(6.0, abs=0.5)  # converged on the tool
    assert masses_c[change] == pytest.approx(20.0, abs=0.5)  # restarted from what the cell said
    assert masses_c[change + 700] < 12.0  # and back towards the 6 kg the wrench shows


def test_a_full_closed_loop_run_under_address_and_undefined_behaviour_sanitizers(plan, exported, tmp_path):
    cc = compiler()
    runtime = subprocess.run([cc, "-print-file-name=libasan.so"], capture_output=True, text=True).stdout.strip()
    if not os.path.isabs(runtime) or not Path(runtime).exists():
        pytest.fail(f"{cc} has no AddressSanitizer runtime ({runtime!r}): install libasan")
    library = build_shared_library(exported, ("-O1", *SANITIZERS), name="libforgepath_controller_sanitized.so")
    script = tmp_path / "sanitized_run.py"
    script.write_text(f"""
import json, sys
sys.path.insert(0, {str(Path(__file__).parent)!r})
import numpy as np
from sim_helpers import deburr_plan
from forgepath.control.cell import build_cell
from forgepath.control.export_c.library import CController
from forgepath.control.reference import ReferenceGenerator
from forgepath.control.simulation import run
plan = deburr_plan()
controller = CController({str(library)!r}, plan.robot.nq)
log = run(build_cell(plan.robot, plan.scenario.surfaces), controller, ReferenceGenerator(plan), plan.trajectory.duration,
          payload_schedule=plan.trajectory.payload)
nan = np.full(6, np.nan)
statuses = [controller.step(0.0, nan, nan, nan).status, controller.set_payload(np.full(10, np.inf))]
far = [controller.step(t, log["q"][-1], np.zeros(6), np.zeros(6)).tau for t in (1e300, -1e300, 5e18)]
finite = bool(np.isfinite(log["tau_cmd"]).all() and np.isfinite(far).all())
print(json.dumps({{"steps": len(log["t"]), "finite": finite, "statuses": statuses}}))
""")
    # The ASan runtime must come first; libstdc++ with it, or ASan's __cxa_throw interceptor
    # finds no real one when a C++ extension (matplotlib's) throws.
    cxx = subprocess.run([cc, "-print-file-name=libstdc++.so"], capture_output=True, text=True).stdout.strip()
    preload = " ".join([runtime] + ([cxx] if os.path.isabs(cxx) and Path(cxx).exists() else []))
    # FORGEPATH_NO_COMPILE: the Python side (reference, logging) runs CasADi's virtual machine
    # instead of dlopen-ing compiled functions, which CasADi does with RTLD_DEEPBIND, and
    # that the sanitizer runtime refuses.
    env = dict(os.environ, LD_PRELOAD=preload, FORGEPATH_NO_COMPILE="1", ASAN_OPTIONS="detect_leaks=0:abort_on_error=1",
               UBSAN_OPTIONS="print_stacktrace=1:halt_on_error=1")  # fmt: skip
    done = subprocess.run([sys.executable, str(script)], capture_output=True, text=True, env=env, timeout=1200,
                          cwd=Path(__file__).parent.parent)  # fmt: skip
    report = done.stderr
    assert done.returncode == 0, report[-4000:]
    assert "runtime error" not in report and "AddressSanitizer" not in report, report[-4000:]
    result = json.loads(done.stdout.strip().splitlines()[-1])
    assert result["steps"] > 20000 and result["finite"] and result["statuses"] == [3, 3]


def test_cli_export_c_writes_the_folder_and_refuses_to_overwrite(tmp_path):
    out = tmp_path / "press"
    scenario = Path(__file__).parent.parent / "scenarios" / "press_tending.yaml"
    done = subprocess.run([sys.executable, "-m", "forgepath", "export-c", str(scenario), "-o", str(out)],
                          capture_output=True, text=True, timeout=600)  # fmt: skip
    assert done.returncode == 0, done.stderr
    names = {p.name for p in out.iterdir()}
    assert {"forgepath_controller.h", "forgepath_controller.c", "fp_casadi.c", "fp_reference_table.c", "osqp",
            "Makefile", "CMakeLists.txt", "demo.c", "README.md"} <= names  # fmt: skip
    assert "fp_controller_step" in (out / "forgepath_controller.h").read_text()
    assert "make -C" in done.stdout

    again = subprocess.run([sys.executable, "-m", "forgepath", "export-c", str(scenario), "-o", str(out)],
                           capture_output=True, text=True, timeout=600)  # fmt: skip
    assert again.returncode == 3 and "Traceback" not in again.stderr and "not empty" in again.stderr
    missing = subprocess.run([sys.executable, "-m", "forgepath", "export-c", str(tmp_path / "nope.yaml"), "-o",
                              str(tmp_path / "never")], capture_output=True, text=True, timeout=600)  # fmt: skip
    assert missing.returncode == 3 and "Traceback" not in missing.stderr and "nope.yaml" in missing.stderr
    assert not (tmp_path / "never").exists()


def test_without_the_predicted_qp_start_they_agree_too(plan, library, tmp_path):
    """QpSettings.predict_warm_start off reaches the C solver too (FP_PREDICT_WARM_START 0):
    both then start from the last solution alone, their iterations still equal, and more of
    them than with the prediction (the default export)."""
    options = {"qp": {"predict_warm_start": False}}
    exported = export_controller(factory("hybrid")(plan, options), plan, tmp_path / "controller")
    assert "#define FP_PREDICT_WARM_START 0" in (exported.directory / "fp_config.h").read_text()
    log, rows, relative = shadow_run(plan, build_shared_library(exported), 3.0, options=options)
    assert relative.max() <= AGREEMENT, f"worst step {relative.argmax()}: {relative.max():.2e}"
    assert [r[4] for r in rows] == [r[5] for r in rows], "QP iterations differ"
    _, predicted_rows, _ = shadow_run(plan, library, 3.0)
    plain, predicted = np.mean([r[5] for r in rows]), np.mean([r[5] for r in predicted_rows])
    assert predicted <= 0.8 * plain, f"C iterations: {predicted:.2f} predicted, {plain:.2f} plain"


@pytest.mark.parametrize("name", ["billet_transfer", "press_tending", "ladle_pouring"])
def test_the_other_scenarios_export_and_agree_too(name, tmp_path):
    """Payloads picked and poured, a force ramp on a press die: the same law, other data."""
    import forgepath as fp

    plan = fp.plan(Path(__file__).parent.parent / "scenarios" / f"{name}.yaml", jerk_limited=False)
    exported = export_controller(factory("hybrid")(plan, {}), plan, tmp_path / "controller")
    library = build_shared_library(exported)
    log, rows, relative = shadow_run(plan, library, plan.trajectory.duration)
    assert relative.max() <= AGREEMENT, f"worst step {relative.argmax()}: {relative.max():.2e}"
    assert [r[2] for r in rows] == [r[3] for r in rows]


def test_the_embedded_reference_is_the_python_reference(plan, library):
    c = CController(library, plan.robot.nq)
    python = ReferenceGenerator(plan)
    assert c.period == 1e-3 and c.duration == pytest.approx(plan.trajectory.duration)
    for t in (0.0, 0.5, 2.4, 2.9, 7.0, 15.0, 25.0, plan.trajectory.duration + 1.0):
        r, e = python(t), c.embedded_reference(t)
        for name in ("q", "qd", "qdd", "twist", "accel"):
            np.testing.assert_array_equal(e[name], getattr(r, name), err_msg=f"{name} at {t}")
        np.testing.assert_array_equal(e["position"], r.pose.translation)
        np.testing.assert_array_equal(e["rotation"], r.pose.rotation)
        assert e["in_contact"] == (r.contact is not None)
        if r.contact is not None:
            assert (e["force"], e["force_rate"], e["stiffness"]) == (r.contact.force, r.contact.force_rate,
                                                                     r.contact.stiffness)  # fmt: skip
            np.testing.assert_array_equal(e["normal"], r.contact.normal)


def test_references_fed_sample_by_sample_give_the_same_torques(plan, library):
    from forgepath.control.reference import upcoming_contacts

    fed = CController(library, plan.robot.nq, feed_reference=True, upcoming_contact=upcoming_contacts(plan).get)
    shadow = Shadow(factory("hybrid")(plan, {}), fed)
    run(build_cell(plan.robot, plan.scenario.surfaces), shadow, ReferenceGenerator(plan), 8.0,
        payload_schedule=plan.trajectory.payload)  # fmt: skip
    tau_python = np.array([r[0] for r in shadow.rows])
    tau_c = np.array([r[1] for r in shadow.rows])
    assert np.abs(tau_c - tau_python).max() <= AGREEMENT * np.abs(tau_python).max()
    assert {r[3] for r in shadow.rows} == {0, 1, 2}
