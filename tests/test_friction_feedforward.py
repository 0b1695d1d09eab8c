"""The Coulomb friction the C step feeds forward in the direction the reference moves.

The law, against its closed form: ff = coulomb d (1 - tanh(|qd| / 0.01 rad/s)), the direction
d turning from -1 to 1 over ``friction_presliding`` rad of the reference's motion; the
observer, against the robot's generated dynamics on numpy values, learning only what the model
and that feed-forward leave; and in the loop, the slow approach to a stiff die, where without
it the wrist stuck and slipped (hunted) at up to 40 mrad/s.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from sim_helpers import deburr_plan_with
from step_inputs import DT, PAYLOAD, model_error, reference_at, state

import forgepath.robots as fr
from forgepath.control.cell.signals import Measurement
from forgepath.control.hybrid.controller import HybridController, HybridSettings
from forgepath.control.hybrid.disturbance_observer import ObserverSettings
from forgepath.robots.dynamics import FRICTION_SMOOTHING

PRESLIDING = ObserverSettings().friction_presliding
QD_REFERENCE = np.array([1e-4, -1e-4, 5e-6, 0.0, 2e-4, -1e-4])  # rad/s: a slow reference
QD_MEASURED = np.array([0.0, 0.002, -0.004, 0.0, 0.001, 0.0])  # rad/s: joints nearly at rest


@pytest.fixture(scope="module")
def robot() -> fr.Robot:
    return fr.load("smec6")


def controller_for(robot, **observer):
    controller = HybridController(robot, HybridSettings(known_payload=True, observer=ObserverSettings(**observer)))
    controller.set_payload(PAYLOAD)
    return controller


def expected_feedforward(robot, direction, qd):
    return np.asarray(robot.friction_coulomb) * direction * (1.0 - np.tanh(np.abs(qd) / FRICTION_SMOOTHING))


def test_the_friction_is_fed_forward_the_way_the_reference_moved_and_kept_at_rest(robot):
    controller = controller_for(robot)
    q, _, wrench = state(robot, 4)
    moving = dataclasses.replace(reference_at(robot, q), qd=QD_REFERENCE)
    at_rest = reference_at(robot, q)
    reversed_ = dataclasses.replace(moving, qd=-QD_REFERENCE)
    step = 0
    direction = np.zeros(robot.nq)

    def run(reference, steps):
        nonlocal step, direction
        for _ in range(steps):
            if step > 0:  # the first step has no period behind it
                direction = np.clip(direction + reference.qd * DT / (0.5 * PRESLIDING), -1.0, 1.0)
            reading = wrench + 1e-3 * (step % 2)  # not bit-identical: a frozen sensor would stop the arm
            controller.compute(step * DT, Measurement(step * DT, q, QD_MEASURED, reading), reference)
            step += 1
            info = controller.last_info
            assert info["fallback"] == 0 and info["event"] == 0, (
                step,
                info["status"],
                info["event"],
                info["qp_status"],
            )
            np.testing.assert_allclose(info["friction_feedforward"], expected_feedforward(robot, direction, QD_MEASURED),
                                       rtol=1e-12, atol=1e-12)  # fmt: skip

    run(moving, 40)  # part way: the direction grows with the reference's motion
    assert 0.0 < np.abs(direction[0]) < 1.0
    run(moving, 200)  # turned: +-1; part way for the slowest, none for the one at rest
    np.testing.assert_array_equal(np.abs(direction[[0, 1, 4, 5]]), 1.0)
    assert direction[3] == 0.0 and 0.0 < direction[2] < 1.0
    run(at_rest, 50)  # kept while the reference rests
    run(reversed_, 250)  # and turned back by the reverse motion
    np.testing.assert_array_equal(direction[[0, 1, 4, 5]], -np.sign(QD_REFERENCE[[0, 1, 4, 5]]))


def test_off_feeds_nothing_forward(robot):
    controller = controller_for(robot, friction_presliding=0.0)
    q, _, wrench = state(robot, 4)
    reference = dataclasses.replace(reference_at(robot, q), qd=QD_REFERENCE)
    for k in range(20):
        controller.compute(k * DT, Measurement(k * DT, q, QD_MEASURED, wrench + 1e-3 * (k % 2)), reference)
        assert controller.last_info["fallback"] == 0
        np.testing.assert_array_equal(controller.last_info["friction_feedforward"], 0.0)


def test_the_observer_learns_what_the_model_and_the_feedforward_leave(robot):
    # the observer's model torque is the model's plus the friction fed forward: it learns
    # tau - ff - tau_model, not the feed-forward back
    settings = ObserverSettings()
    controller = controller_for(robot)
    q0, v0, w0 = state(robot, 2)
    v0 = QD_MEASURED.copy()
    reference = dataclasses.replace(reference_at(robot, q0), qd=QD_REFERENCE)
    samples = [(q0, v0, w0)]
    for k in (1, 2):
        q, v, w = samples[-1]
        samples.append((q + v * DT, v + 0.0005, w + 1.0))
    taus, feedforwards, estimates = [], [], []
    for k, (q, v, w) in enumerate(samples):
        taus.append(controller.compute(k * DT, Measurement(k * DT, q, v, w), reference).copy())
        feedforwards.append(controller.last_info["friction_feedforward"].copy())
        estimates.append(controller.last_info["disturbance"].copy())
    assert np.all(feedforwards[0] == 0.0) and np.any(np.abs(feedforwards[1]) > 0.05)
    bound = settings.limit_fraction * np.asarray(robot.limits.torque_max)
    expected = np.zeros(robot.nq)
    for k in (1, 2):
        (q0, v0, w0), (_, v1, _) = samples[k - 1], samples[k]
        raw = model_error(robot, q0, v0, w0, v1, taus[k - 1] - feedforwards[k - 1], DT)
        expected = np.clip(expected + DT / (settings.filter_time + DT) * (raw - expected), -bound, bound)
        np.testing.assert_allclose(estimates[k], expected, rtol=1e-9, atol=1e-9)


def test_the_wrist_follows_a_slow_approach_without_sticking_and_slipping():
    # the guarded approach to a 1e9 N/m die: the last 2 mm at 0.086 mm/s, the joints at
    # 0.05-0.11 mrad/s. Fed no friction, the wrist stuck ~1 mrad off its reference while the
    # observer wound its breakaway torque up, then slipped at up to 40 mrad/s
    import forgepath as fp

    plan = deburr_plan_with(1e9, impact_force=25.0)
    contact = next(i for i, c in enumerate(plan.contacts) if c is not None)
    approach = plan.segments[contact - 1]
    result = fp.simulate(None, plan=plan, duration=approach.t_end - 0.3)
    log = result.log
    t = log["t"]
    slow = (t > approach.t_end - 20.0) & (t < approach.t_end - 0.3)
    _, qd_reference, _ = plan.trajectory.sample(t[slow])
    assert np.max(np.abs(qd_reference)) < 3e-4  # it is the slow part
    assert np.max(np.abs(log["qd"][slow] - qd_reference)) < 5e-4  # rad/s
    tool_error = np.linalg.norm(log["tool_pos"][slow] - log["tool_pos_ref"][slow], axis=1)
    assert np.max(tool_error) < 20e-6  # m
