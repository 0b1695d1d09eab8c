"""The exported C controller: strict C99 builds, no global state, the same code as the
in-simulation controller, non-finite inputs, payload changes, sanitizers.

The hybrid controller in the simulation is the C step bound through ctypes
(control/hybrid/controller_library.py); the export ships the same sources with the plan. The
exported library is loaded with ctypes (control/export_c/library.py) and runs beside the
in-simulation controller on the very same measurements ("shadow"): being the same code, the
torques are the same numbers (a cheap sanity check of the export, not a second implementation).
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
from sim_helpers import deburr_plan

from forgepath.control.cell.cell import build_cell
from forgepath.control.cell.signals import Measurement
from forgepath.control.export_c.export import export_controller
from forgepath.control.export_c.library import SANITIZERS, CController, build_shared_library, compiler
from forgepath.control.hybrid.controller_library import C_LAW
from forgepath.control.registry import factory
from forgepath.control.simulation.loop import run
from forgepath.control.simulation.reference import ReferenceGenerator, upcoming_contacts


@pytest.fixture(scope="module")
def plan():
    return deburr_plan()


@pytest.fixture(scope="module")
def exported(plan, tmp_path_factory):
    controller = factory("hybrid")(plan, {})
    return export_controller(controller, plan, tmp_path_factory.mktemp("export") / "controller")


@pytest.fixture(scope="module")
def library(exported):
    # -O2 and no -march, where the simulation's library is -O3 -march=native: the torques
    # compared to the bit below then show that the build's flags do not change the numbers.
    return build_shared_library(exported, ("-O2",))


def c_controller(exported, library, **options):
    return CController(library, exported.nq, exported.constants, **options)


class Shadow:
    """Drives the cell with the in-simulation controller and runs the exported one on the same inputs."""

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
                          self.python.last_info["payload_mass"], self.c.last_info["payload_mass"]))  # fmt: skip
        return tau_python


def shadow_run(plan, c, duration, events=None, options=None):
    shadow = Shadow(factory("hybrid")(plan, dict(options or {})), c, events)
    log = run(build_cell(plan.robot, plan.scenario.surfaces), shadow, ReferenceGenerator(plan), duration,
              payload_schedule=plan.trajectory.payload)  # fmt: skip
    return log, shadow.rows


def test_the_export_builds_with_strict_warnings_through_make_and_cmake(exported, tmp_path):
    for tool in ("make", "cmake"):
        if shutil.which(tool) is None:
            pytest.fail(f"{tool} is needed to test the exported build files")
    source = exported.directory
    by_make = tmp_path / "make"
    shutil.copytree(source, by_make, ignore=shutil.ignore_patterns("build"))
    made = subprocess.run(["make", "-j2", f"CC={compiler()}"], cwd=by_make, capture_output=True, text=True)
    assert made.returncode == 0, made.stdout + made.stderr
    assert "-std=c99 -Wall -Wextra -Werror" in made.stdout  # the controller's own sources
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
    writable = [
        line
        for line in objects.stdout.splitlines()
        if line.split()[1:2]
        and line.split()[1] in "DdBb"
        and not line.split()[-1].startswith(("__", "_DYNAMIC", "_GLOBAL_OFFSET_TABLE_", "completed."))
    ]
    assert writable == [], writable
    needed = subprocess.run(["readelf", "-d", str(library)], capture_output=True, text=True, check=True).stdout
    libraries = sorted(line.split("[")[1].rstrip("]") for line in needed.splitlines() if "(NEEDED)" in line)
    assert all(name.startswith(("libc.so", "libm.so")) for name in libraries), libraries
    # no heap: neither malloc nor its relatives are referenced
    undefined = subprocess.run(["nm", "-u", str(library)], capture_output=True, text=True, check=True).stdout
    assert not any(f in undefined.split() for f in ("malloc", "calloc", "realloc", "free")), undefined


def test_the_steps_own_files_define_no_global_name_outside_fp(exported, tmp_path):
    """The step's files share functions through fp_internal.h, prefixed fpc_: a program linking
    the library keeps every other name for itself."""
    defined = []
    for name in C_LAW:
        obj = tmp_path / f"{name}.o"
        subprocess.run([compiler(), "-std=c99", "-O2", "-c", *(f"-I{exported.directory / d}" for d in exported.include_dirs),
                        str(exported.directory / name), "-o", str(obj)], check=True)  # fmt: skip
        symbols = subprocess.run(["nm", "--defined-only", "--extern-only", str(obj)], capture_output=True, text=True,
                                 check=True).stdout.split()[2::3]  # fmt: skip
        defined += symbols
    assert "fpc_switch_update" in defined and "fp_controller_step_measured" in defined
    assert [s for s in defined if not s.startswith(("fp_", "fpc_"))] == []


def test_the_exported_library_computes_the_in_simulation_controllers_torques(plan, exported, library):
    """The same C step: the same torques to the bit, with the reference fed sample by sample
    and with the embedded one (the same plan samples and tool motion)."""
    for feed in (True, False):
        c = c_controller(exported, library, feed_reference=feed, upcoming_contact=upcoming_contacts(plan).get)
        log, rows = shadow_run(plan, c, 4.0)
        tau_python, tau_c = np.array([r[0] for r in rows]), np.array([r[1] for r in rows])
        np.testing.assert_array_equal(tau_c, tau_python)
        assert {r[2] for r in rows} == {0, 1, 2}, "the run should cover free motion, approach and force control"


def test_non_finite_inputs_give_a_status_and_a_safe_finite_torque_without_touching_the_state(plan):
    """A non-finite input sends the torque last sent again (as over a failed solve); before any
    was sent, the model's static torque (the damped hold at rest) at the measured q, or at the
    last finite one (zero before any) when q is not finite."""
    c, fresh = factory("hybrid")(plan, {}), factory("hybrid")(plan, {})
    reference = ReferenceGenerator(plan)
    r0 = reference(0.0)
    q, qd, wrench = np.array(r0.q), np.zeros(6), np.array([0.0, 0.0, 196.0, 0.0, 0.0, 0.0])
    tau_max = np.asarray(plan.robot.limits.torque_max)

    def step(controller, t, q, qd, wrench, r=r0):
        tau = controller.compute(t, Measurement(t, q, qd, wrench), r)
        return controller.last_info["status"], tau

    def static(q):
        dyn = plan.robot.dynamics()
        torque = np.array(dyn.nonlinear_effects(q, np.zeros(6), np.zeros(10))).ravel()
        return np.clip(torque + np.array(dyn.friction(np.zeros(6))).ravel(), -tau_max, tau_max)

    for bad_q, at in ((q, q), (np.full(6, np.nan), np.zeros(6))):  # nothing sent yet
        status, tau = step(factory("hybrid")(plan, {}), 0.0, bad_q, qd, np.full(6, np.nan))
        assert status == 3
        np.testing.assert_allclose(tau, static(at), rtol=1e-9, atol=1e-9)
    for k in range(5):
        _, sent = step(c, k * 1e-3, q, qd, wrench)
        step(fresh, k * 1e-3, q, qd, wrench)
    for field, index in (("t", None), ("q", 2), ("qd", 4), ("wrench", 1)):
        for bad in (np.nan, np.inf, -np.inf):
            args = {"t": 5e-3, "q": q.copy(), "qd": qd.copy(), "wrench": wrench.copy()}
            if index is None:
                args[field] = bad
            else:
                args[field][index] = bad
            status, tau = step(c, args["t"], args["q"], args["qd"], args["wrench"])
            assert status == 3, (field, bad)  # FP_NONFINITE_INPUT
            np.testing.assert_array_equal(tau, sent, err_msg=f"{field} = {bad}")
    # nothing of the state moved: the next good samples give what a controller that never
    # saw the bad ones gives
    for k in range(5, 10):
        good, expected = step(c, k * 1e-3, q, qd, wrench), step(fresh, k * 1e-3, q, qd, wrench)
        assert good[0] == expected[0]
        np.testing.assert_array_equal(good[1], expected[1])
    assert c.binding.set_payload(np.full(10, np.nan)) == 3
    # the reference is an input too
    bad_reference = dataclasses.replace(reference(0.01), twist=np.array([0.0, np.nan, 0.0, 0.0, 0.0, 0.0]))
    status, tau = step(c, 0.01, q, qd, wrench, bad_reference)
    assert status == 3 and np.isfinite(tau).all() and (np.abs(tau) <= tau_max).all()


def test_a_payload_set_at_run_time_restarts_the_estimate_from_it(plan, exported, library):
    # The tool carried weighs 6 kg; the cell claims 20 kg (centre of mass 0.12 m along the tool axis).
    payload = np.zeros(10)
    payload[0], payload[3] = 20.0, 20.0 * 0.12

    def tell_both(python, c):
        python.set_payload(payload)
        assert c.set_payload(payload) == 0

    change = 1500  # in the free move (t = 1.5 s)
    c = c_controller(exported, library, feed_reference=True, upcoming_contact=upcoming_contacts(plan).get)
    log, rows = shadow_run(plan, c, 3.0, events={change: tell_both})
    masses = np.array([r[4] for r in rows])
    np.testing.assert_array_equal(np.array([r[5] for r in rows]), masses)
    assert masses[change - 1] == pytest.approx(6.0, abs=0.5)  # converged on the tool
    assert masses[change] == pytest.approx(20.0, abs=0.5)  # restarted from what the cell said
    assert masses[change + 700] < 12.0  # and back towards the 6 kg the wrench shows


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
from forgepath.control.cell.cell import build_cell
from forgepath.control.export_c.library import CController
from forgepath.control.simulation.reference import ReferenceGenerator
from forgepath.control.simulation.loop import run
plan = deburr_plan()
controller = CController({str(library)!r}, {exported.nq}, {exported.constants})
log = run(build_cell(plan.robot, plan.scenario.surfaces), controller, ReferenceGenerator(plan), 6.0,
          payload_schedule=plan.trajectory.payload)
from forgepath.control.cell.signals import Measurement
nan = np.full(6, np.nan)
controller.compute(0.0, Measurement(0.0, nan, nan, nan))
statuses = [controller.last_info["status"], controller.set_payload(np.full(10, np.inf))]
far = [controller.compute(t, Measurement(t, log["q"][-1], np.zeros(6), np.zeros(6))) for t in (1e300, -1e300, 5e18)]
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
    assert result["steps"] == 6000 and result["finite"] and result["statuses"] == [3, 3]


def test_cli_export_c_writes_the_folder_and_refuses_to_overwrite(tmp_path):
    out = tmp_path / "press"
    scenario = Path(__file__).parent.parent / "scenarios" / "press_tending.yaml"
    done = subprocess.run([sys.executable, "-m", "forgepath", "export-c", str(scenario), "-o", str(out)],
                          capture_output=True, text=True, timeout=600)  # fmt: skip
    assert done.returncode == 0, done.stderr
    names = {p.name for p in out.iterdir()}
    assert {"forgepath_controller.h", "forgepath_controller.c", "fp_casadi.c", "fp_reference_table.c", "osqp",
            "Makefile", "CMakeLists.txt", "demo.c", "README.md"} <= names  # fmt: skip
    assert "fp_controller_step_reference" in (out / "forgepath_controller.h").read_text()
    assert "fp_scenario_settings" in (out / "fp_scenario_settings.c").read_text()
    assert "make -C" in done.stdout

    again = subprocess.run([sys.executable, "-m", "forgepath", "export-c", str(scenario), "-o", str(out)],
                           capture_output=True, text=True, timeout=600)  # fmt: skip
    assert again.returncode == 3 and "Traceback" not in again.stderr and "not empty" in again.stderr
    missing = subprocess.run([sys.executable, "-m", "forgepath", "export-c", str(tmp_path / "nope.yaml"), "-o",
                              str(tmp_path / "never")], capture_output=True, text=True, timeout=600)  # fmt: skip
    assert missing.returncode == 3 and "Traceback" not in missing.stderr and "nope.yaml" in missing.stderr
    assert not (tmp_path / "never").exists()


def test_reading_the_embedded_reference_between_steps_changes_no_torque(plan, exported, library):
    """embedded_reference has its own buffer: it once wrote into the one the fed reference is
    loaded into, whose contact flags load rewrites only when they change."""
    c = c_controller(exported, library, feed_reference=True, upcoming_contact=upcoming_contacts(plan).get)
    look = {k: (lambda python, c: c.embedded_reference(0.0)) for k in range(2000, 4000, 25)}  # free, before contact
    _, rows = shadow_run(plan, c, 4.0, events=look)
    in_contact = ReferenceGenerator(plan)(3.5).contact is not None
    assert in_contact  # the looks fall in force control too
    np.testing.assert_array_equal(np.array([r[1] for r in rows]), np.array([r[0] for r in rows]))


def test_the_embedded_reference_is_the_python_reference(plan, exported, library):
    c = c_controller(exported, library)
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


def test_a_stop_the_cell_requests_is_the_same_in_the_export(plan, exported, library):
    """fp_controller_request_stop in the shipped library: the same stop, to the bit."""
    c = c_controller(exported, library, feed_reference=True, upcoming_contact=upcoming_contacts(plan).get)
    request = 1200  # in the free move

    def request_both(python, c):
        python.request_stop()
        c.request_stop()

    log, rows = shadow_run(plan, c, 2.0, events={request: request_both})
    np.testing.assert_array_equal(np.array([r[1] for r in rows]), np.array([r[0] for r in rows]))
    assert np.abs(log["qd"][request]).max() > 0.05 and np.abs(log["qd"][-100:]).max() < 1e-2
    assert c.last_info["stopping"] == 1
