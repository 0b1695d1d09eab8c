"""The loop's stretches in C (control/simulation/loop_c/fp_loop.c) log what the loop logs in
Python, to the bit: the steps are MuJoCo's and the C step's either way, only who calls them
differs (real MuJoCo and the real C step; FORGEPATH_PYTHON_LOOP=1 runs every step in Python)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from blocked_descent import BLOCK, SCENARIO

import forgepath as fp
from forgepath.control.cell.cell import build_cell
from forgepath.control.cell.sensing import MeasurementChannel
from forgepath.control.registry import factory
from forgepath.control.simulation.fast_loop import FastLoop
from forgepath.control.simulation.loop import SimulationSettings, _Recorder
from forgepath.control.simulation.reference import ReferenceGenerator

ROOT = Path(__file__).parent.parent


def _both(monkeypatch, plan, **options):
    logs = []
    for python_loop in ("1", ""):
        monkeypatch.setenv("FORGEPATH_PYTHON_LOOP", python_loop)
        logs.append(fp.simulate(None, controller="hybrid", plan=plan, seed=0, **options).log)
    return logs


def _assert_same(python, c) -> None:
    assert set(python.keys()) == set(c.keys())
    assert python.steps_in_c == 0 and c.steps_in_c > 0.9 * len(c)
    for key in python.keys():
        if key in python.wall_clock_keys:  # the clocks' readings differ from run to run
            continue
        a, b = np.asarray(python[key]), np.asarray(c[key])
        assert a.shape == b.shape, key
        assert np.array_equal(a, b, equal_nan=a.dtype.kind == "f"), f"{key} differs"
    assert python.diverged_at == c.diverged_at


def test_an_unplanned_collision_is_logged_the_same_pair_by_pair(monkeypatch, tmp_path):
    path = tmp_path / "blocked.yaml"
    path.write_text(SCENARIO.format(name="blocked", extra=BLOCK))
    plan = fp.plan(path, jerk_limited=False, allow_collisions=True)
    python, c = _both(monkeypatch, plan)
    _assert_same(python, c)
    # the case is one: several pairs in contact at once
    assert (c["unplanned_contact_geoms"][:, 1, 0] >= 0).sum() > 100


@pytest.mark.parametrize("physics_dt", [0.001, 0.0005])
def test_a_pick_and_place_with_payload_changes_is_logged_the_same(monkeypatch, physics_dt):
    plan = fp.plan(ROOT / "scenarios" / "billet_transfer.yaml", jerk_limited=False)
    python, c = _both(monkeypatch, plan, physics_dt=physics_dt)
    _assert_same(python, c)
    assert len(np.unique(c["payload_mass"])) > 1  # it picked something up


@pytest.mark.parametrize(
    "channel",
    [{}, {"noise_q": 1e-5, "noise_qd": 1e-3, "noise_wrench": (2.0, 0.1), "delay_samples": 1}, {"delay_samples": 3}],
    ids=["sensors", "noise-and-delay", "delay"],
)
def test_pressing_a_surface_is_logged_the_same(monkeypatch, channel):
    plan = fp.plan(ROOT / "scenarios" / "deburr_casting.yaml", jerk_limited=False)
    python, c = _both(monkeypatch, plan, duration=4.0, **channel)
    _assert_same(python, c)
    assert c["contact_ref"].any()
    if channel:  # the controller got the channel's samples, not the sensors'
        assert not np.array_equal(c["q_meas"], c["q"]) and not np.array_equal(c["wrench"], c["wrench_true"])
    else:
        assert c["in_contact"].any()


def test_only_the_c_step_without_faults_runs_in_c():
    plan = fp.plan(ROOT / "scenarios" / "deburr_casting.yaml", jerk_limited=False)
    cell = build_cell(plan.robot, plan.surfaces, task=plan.task)
    hybrid, pid = (factory(name)(plan, {}) for name in ("hybrid", "pid"))

    def fast(controller, settings=SimulationSettings(), faulty=False, period=0.001):
        reference = ReferenceGenerator(plan.task, period=period)
        recorder = controller.info_recorder(10) if hasattr(controller, "info_recorder") else None
        arrays = _Recorder(10, cell.nq).arrays
        channel = MeasurementChannel(settings.noise, settings.delay_samples, settings.seed)
        return FastLoop.build(cell, controller, reference, channel, faulty, arrays, recorder, settings,
                              np.ones(cell.nq))  # fmt: skip

    assert fast(hybrid) is not None
    assert fast(hybrid, SimulationSettings(noise_q=1e-5, delay_samples=2)) is not None
    assert fast(pid) is None  # a controller in Python
    assert fast(hybrid, faulty=True) is None
    assert fast(hybrid, period=0.002) is None  # the reference is not the control grid
