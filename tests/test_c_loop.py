"""The simulation loop, which runs in C (control/simulation/loop_c/fp_loop.c): what it logs of
MuJoCo's contacts is what MuJoCo holds, summed here on their own; the hybrid controller's C
step called from C, on a row of the plan grid's table, steps as when Python hands it each
reference; which steps call Python; an error in Python's part of a step stops the run and is
raised (real MuJoCo, the real C step)."""

from __future__ import annotations

from pathlib import Path

import mujoco
import numpy as np
import pytest
from blocked_descent import BLOCK, SCENARIO
from sim_helpers import tip_surface_force

import forgepath as fp
from forgepath.control.cell.cell import build_cell
from forgepath.control.registry import factory
from forgepath.control.simulation.loop import SimulationSettings, run
from forgepath.control.simulation.reference import ReferenceGenerator

ROOT = Path(__file__).parent.parent


class PythonSide:
    """The hybrid controller as a controller written in Python: the loop hands it every step
    through ``compute`` (each Reference loaded by the binding), never calls its C step from C.
    `watch(k)`, if given, runs first each step, with MuJoCo's data at the step's sensors."""

    def __init__(self, hybrid, watch=None):
        self.hybrid, self.watch, self.k = hybrid, watch, 0

    def reset(self):
        self.hybrid.reset()
        self.k = 0

    def compute(self, t, measurement, reference):
        if self.watch is not None:
            self.watch(self.k)
        self.k += 1
        return self.hybrid.compute(t, measurement, reference)

    def info_recorder(self, steps):
        return self.hybrid.info_recorder(steps)


@pytest.fixture(scope="module")
def blocked(tmp_path_factory):
    path = tmp_path_factory.mktemp("blocked") / "blocked.yaml"
    path.write_text(SCENARIO.format(name="blocked", extra=BLOCK))
    return fp.plan(path, jerk_limited=False, allow_collisions=True)


def _assert_same(python, c) -> None:
    assert set(python.keys()) == set(c.keys())
    for key in python.keys():
        if key in python.wall_clock_keys:  # the clocks' readings differ from run to run
            continue
        a, b = np.asarray(python[key]), np.asarray(c[key])
        assert a.shape == b.shape, key
        assert np.array_equal(a, b, equal_nan=a.dtype.kind == "f"), f"{key} differs"
    assert python.diverged_at == c.diverged_at


@pytest.mark.parametrize(
    "case",
    [
        ("deburr_casting", {"duration": 3.0, "noise_q": 1e-5, "noise_qd": 1e-3, "noise_wrench": (2.0, 0.1),
                            "delay_samples": 2}),
        ("billet_transfer", {"physics_dt": 0.0005}),
    ],
    ids=["contact-noise-delay", "pick-and-place"],
)  # fmt: skip
def test_the_c_step_from_c_steps_as_when_python_hands_it_each_reference(case):
    name, options = case
    plan = fp.plan(ROOT / "scenarios" / f"{name}.yaml", jerk_limited=False)
    from_c = fp.simulate(None, controller="hybrid", plan=plan, seed=0, **options).log
    from_python = fp.simulate(None, controller=PythonSide(factory("hybrid")(plan, {})), plan=plan, seed=0,
                              **options).log  # fmt: skip
    assert from_python.steps_in_c == 0 and from_c.steps_in_c > 0.9 * len(from_c)
    _assert_same(from_python, from_c)
    if name == "billet_transfer":  # segments and payloads changed on the way
        assert len(np.unique(from_c["payload_mass"])) > 1 and len(np.unique(from_c["segment"])) > 3


def test_logged_contacts_are_mujocos(blocked):
    """The arm runs into a block: several geom pairs press at once. Each step, the log's
    contact columns are MuJoCo's contacts of that step's state (the descent touches nothing
    intended, so every contact of what moves with the arm is unplanned)."""
    cell = build_cell(blocked.robot, blocked.surfaces, obstacles=(), task=blocked.task)
    m, d = cell.model, cell.data
    seen = []

    def watch(k):  # MuJoCo's data as the loop's step k sees it, after its mj_forward
        force, pairs = np.zeros(6), []
        for i in range(d.ncon):
            mujoco.mj_contactForce(m, d, i, force)
            pairs.append((max(force[0], 0.0), int(d.contact[i].geom1), int(d.contact[i].geom2)))
        seen.append((tip_surface_force(cell), pairs))

    controller = PythonSide(factory("hybrid")(blocked, {}), watch)
    log = run(cell, controller, ReferenceGenerator(blocked.task), 2.0, SimulationSettings(),
              payload_schedule=blocked.trajectory.payload)  # fmt: skip
    assert len(seen) == len(log)
    pairs_logged = log["unplanned_contact_geoms"]
    several = 0
    for k, (tip_force, pairs) in enumerate(seen):
        assert log["force_n"][k] == pytest.approx(tip_force, abs=1e-9)
        unplanned = sorted((p for p in pairs if p[0] > 0.0), key=lambda p: -p[0])
        assert log["unplanned_contact_force_n"][k] == pytest.approx(sum(p[0] for p in unplanned), rel=1e-12, abs=1e-9)
        width = pairs_logged.shape[1]
        np.testing.assert_allclose(log["unplanned_contact_pair_force_n"][k, : len(unplanned[:width])],
                                   [p[0] for p in unplanned[:width]], rtol=1e-12)  # fmt: skip
        for (_, g1, g2), logged in zip(unplanned[:width], pairs_logged[k]):
            assert {g1, g2} == set(logged.tolist())
        several += len(unplanned) > 1
    assert several > 100  # the case is one: several pairs at once


def test_only_steps_that_need_python_call_it():
    plan = fp.plan(ROOT / "scenarios" / "deburr_casting.yaml", jerk_limited=False)
    hybrid = fp.simulate(None, controller="hybrid", plan=plan, duration=1.0).log
    faulted = fp.simulate(None, controller="hybrid", plan=plan, duration=1.0,
                          faults=[{"kind": "ft_freeze", "at": "0.5 s", "duration": "0.1 s"}]).log  # fmt: skip
    pid = fp.simulate(None, controller="pid", plan=plan, duration=1.0).log
    # the C step runs from C but at the grid's chunk starts and where the segment changes,
    # faults or not (the faults' own part of a step is Python's)
    assert hybrid.steps_in_c > 0.98 * len(hybrid) and faulted.steps_in_c == hybrid.steps_in_c
    assert faulted["fault_active"][500:600].all() and not faulted["fault_active"][:500].any()
    assert pid.steps_in_c == 0


def test_an_error_in_a_python_step_stops_the_run_and_is_raised(blocked):
    cell = build_cell(blocked.robot, blocked.surfaces, task=blocked.task)

    class Broken:
        def __init__(self):
            self.k = 0

        def compute(self, t, measurement, reference):
            self.k += 1
            return np.zeros(cell.nq if self.k < 40 else cell.nq + 1)

    broken = Broken()
    with pytest.raises(ValueError, match=r"torques of shape \(7,\), expected \(6,\)"):
        run(cell, broken, ReferenceGenerator(blocked.task), 1.0)
    assert broken.k == 40  # it stopped at once

    def progress(t, duration):
        if t > 0.3:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        run(cell, factory("hybrid")(blocked, {}), ReferenceGenerator(blocked.task), 1.0, progress=progress)


def test_without_a_c_compiler_the_loop_says_what_is_missing(tmp_path, monkeypatch):
    from forgepath.control.simulation import loop_binding

    monkeypatch.delenv("CC", raising=False)
    monkeypatch.setenv("PATH", str(tmp_path))  # no compiler on it
    monkeypatch.setenv("FORGEPATH_CACHE_DIR", str(tmp_path / "cache"))  # nothing built yet
    loop_binding.loop_library.cache_clear()
    try:
        with pytest.raises(RuntimeError, match="needs a C compiler.*system-packages.sh"):
            loop_binding.loop_library()
    finally:
        loop_binding.loop_library.cache_clear()  # the next run builds (or finds) it again
