"""The wrist reading the dynamics compensate near a surface stiffer than the force loop can
follow, unpressed, is low-passed (GuardedApproach.wrench_filter_time).

In the loop on the case it is for: the slow approach to a 1e9 N/m die (0.086 mm/s at a 25 N
impact budget) with the sweeps' F/T noise (2 N, 0.1 N m) and a period of delay. Compensated
sample by sample, that noise shook the tool along the normal by 47 um/s (std, seed 0) and the
touch came at 79 um/s, 31 N; filtered, 12 um/s and 17 N. The filter's law against its closed
form on that run's log, and the QP's dynamics equality with the filtered reading, against the
robot's generated dynamics on numpy values.
"""

from __future__ import annotations

import functools

import numpy as np
import pytest
from sim_helpers import deburr_plan_with
from test_qp import Recorder, check_dynamics, closed_loop

import forgepath as fp
from forgepath.control.hybrid.contact_switch import ContactPhase, GuardedApproach
from forgepath.control.hybrid.controller import HybridController
from forgepath.control.simulation.reference import upcoming_contacts

NOISE = {"noise_wrench": (2.0, 0.1), "delay_samples": 1, "seed": 0}
SETPOINT = 150.0  # N, the first pressed edge's force
FILTER_TIME = GuardedApproach().wrench_filter_time
DT = 1e-3  # s, the control period


@functools.cache
def _stiff_plan():
    """The deburring plan on a 1e9 N/m die at a 25 N impact budget (planned once)."""
    return deburr_plan_with(1e9, impact_force=25.0)


@pytest.fixture(scope="module")
def plan():
    return _stiff_plan()


def _first_contact(plan) -> int:
    return next(i for i, c in enumerate(plan.contacts) if c is not None)


@functools.cache
def _approach_log(wrench_filter_time: float):
    """The noisy 1e9 N/m run until 0.1 s into the first pressed segment."""
    plan = _stiff_plan()
    duration = plan.segments[_first_contact(plan)].t_start + 0.1
    return plan, fp.simulate(None, plan=plan, duration=duration, approach={"wrench_filter_time": wrench_filter_time},
                             **NOISE).log  # fmt: skip


def _touch_figures(wrench_filter_time: float):
    """(normal speed error over the last second before the touch, m/s; peak force in the 50 ms
    after it, N)."""
    plan, log = _approach_log(wrench_filter_time)
    t, force = log["t"], log["force_n"]
    touch = int(np.argmax((force > 1.0) & (t > plan.segments[_first_contact(plan) - 1].t_start)))
    assert force[touch] > 1.0, "the tool never touched the die"
    normal = log["contact_normal_ref"][np.argmax(log["contact_ref"])]
    speed_error = np.gradient((log["tool_pos"] - log["tool_pos_ref"]) @ normal, t)
    last_second = (t > t[touch] - 1.0) & (t < t[touch])
    return speed_error[last_second], float(np.max(force[touch : touch + 50]))


def test_the_filtered_reading_keeps_the_noisy_approach_steady_and_the_impact_in_budget():
    speed_error, peak = _touch_figures(FILTER_TIME)
    assert np.std(speed_error) < 25e-6  # m/s: 12 um/s
    assert peak <= 0.2 * SETPOINT  # issue 14's impact budget (31 N unfiltered)


def test_the_raw_reading_shakes_the_approach():
    # the same run compensating the raw reading: the check above would fail
    speed_error, _ = _touch_figures(0.0)
    assert np.std(speed_error) > 35e-6  # m/s: 47 um/s


def test_the_filter_is_a_first_order_low_pass_started_from_the_reading_and_off_while_pressed():
    # each step compensated either the reading it received, or w + dt / (T + dt) (reading - w)
    # of the step before's w; pressed, always the reading
    _, log = _approach_log(FILTER_TIME)
    used, reading, phase = log["compensated_wrench"], log["wrench"], log["phase"]
    filtered = np.zeros(len(used), dtype=bool)
    for k in range(1, len(used)):
        if phase[k] == ContactPhase.CONTACT or np.array_equal(used[k], reading[k]):
            np.testing.assert_array_equal(used[k], reading[k])
            continue
        low_pass = used[k - 1] + DT / (FILTER_TIME + DT) * (reading[k] - used[k - 1])
        np.testing.assert_allclose(used[k], low_pass, rtol=1e-12, atol=1e-12)
        filtered[k] = True
    assert np.count_nonzero(filtered) > 10_000  # the last 5 mm of the approach, at 0.1-1 mm/s
    assert not filtered[phase == ContactPhase.CONTACT].any()
    assert np.std(used[filtered, 2]) < 0.2 * np.std(reading[filtered, 2])  # the 2 N noise, 20 ms vs 1 ms


def test_the_qp_dynamics_hold_with_the_filtered_reading(plan):
    # M qdd + h + d_hat - J^T w = tau with w the reading the step compensated, 1 s before the
    # plan's contact (the tool ~0.1 mm above the die, the filter on)
    controller = Recorder(HybridController(plan.robot, upcoming_contact=upcoming_contacts(plan).get))
    closed_loop(plan, controller, plan.segments[_first_contact(plan)].t_start - 1.0, 0.3)
    checked = 0
    for measurement, _, _, solution, info in controller.steps[5::7]:
        assert info["fallback"] == 0 and solution.solved
        if np.array_equal(info["compensated_wrench"], measurement.wrench):
            continue
        disturbance = info["disturbance"] + info["friction_feedforward"]
        assert check_dynamics(plan.robot, measurement, solution, disturbance, info["compensated_wrench"]) <= 1.0
        checked += 1
    assert checked >= 20
