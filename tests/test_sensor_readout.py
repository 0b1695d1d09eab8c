"""The hybrid controller's one-call sensor readout against its parts evaluated on their own.

The readout (control/sensor_readout.py) inlines ``tool_measurement`` and ``observer_update``
and differentiates the velocity readings itself. Here each output is compared with the part
it stands for, evaluated separately: the acceleration with numpy's difference quotient and
first-order filter, the measurement and the observer update with the two CasADi functions
run in CasADi's virtual machine on the same inputs (the readout runs compiled C).
"""

from __future__ import annotations

import numpy as np
import pytest

import forgepath.robots as fr
from forgepath.control.disturbance_observer import ObserverSettings
from forgepath.control.sensor_readout import SensorReadout

FILTER_TIME = 0.01
PAYLOAD = np.array([20.0, 0.0, 0.0, 2.4, 0.5, 0.0, 0.0, 0.5, 0.0, 0.2])  # 20 kg, com 0.12 m along z


@pytest.fixture(scope="module")
def robot() -> fr.Robot:
    return fr.load("smec6")


def make_readout(robot, enabled=True):
    n = robot.nq
    state = (np.zeros(n), np.zeros(n), np.zeros(6))
    torque_max = np.asarray(robot.limits.torque_max, dtype=float)
    return SensorReadout(robot, torque_max, ObserverSettings(enabled=enabled), FILTER_TIME, state), state


def write(state, q, qd, wrench):
    for buffer, value in zip(state, (q, qd, wrench)):
        buffer[:] = value


def test_the_first_sample_has_no_acceleration_and_leaves_the_estimate(robot):
    readout, state = make_readout(robot)
    rng = np.random.default_rng(0)
    write(state, rng.uniform(-1, 1, 6), rng.uniform(-1, 1, 6), rng.uniform(-50, 50, 6))
    r = readout.update(0.0, PAYLOAD, tau_applied=rng.uniform(-100, 100, 6))
    np.testing.assert_array_equal(r.qdd, np.zeros(6))
    np.testing.assert_array_equal(r.qdd_filtered, np.zeros(6))
    np.testing.assert_array_equal(r.disturbance, np.zeros(6))


def test_each_output_equals_its_part_evaluated_on_its_own(robot):
    readout, state = make_readout(robot)
    rng = np.random.default_rng(1)
    samples = [(k * 1e-3, rng.uniform(-1, 1, 6), rng.uniform(-1, 1, 6), rng.uniform(-50, 50, 6)) for k in range(4)]
    taus = [None] + [rng.uniform(-200, 200, 6) for _ in samples[1:]]
    filtered, estimate = np.zeros(6), np.zeros(6)
    previous = None
    for (t, q, qd, wrench), tau in zip(samples, taus):
        write(state, q, qd, wrench)
        r = readout.update(t, PAYLOAD, tau)
        if previous is None:
            qdd = np.zeros(6)
        else:
            t0, q0, qd0, wrench0 = previous
            dt = t - t0
            qdd = (qd - qd0) / dt
            filtered = filtered + dt / (FILTER_TIME + dt) * (qdd - filtered)
            observed = readout.observer_function(q0, qd0, wrench0, qd, dt, tau, estimate)
            estimate = np.asarray(observed).ravel()
        np.testing.assert_allclose(r.qdd, qdd, rtol=1e-12, atol=1e-9)
        np.testing.assert_allclose(r.qdd_filtered, filtered, rtol=1e-12, atol=1e-9)
        np.testing.assert_allclose(r.disturbance, estimate, rtol=1e-10, atol=1e-9)
        parts = readout.measurement_function(q, qd, qdd, filtered, wrench, PAYLOAD)
        for got, expected in zip(r.tool, parts):
            np.testing.assert_allclose(got, np.asarray(expected).reshape(got.shape), rtol=1e-10, atol=1e-9)
        previous = (t, q, qd, wrench)
    assert np.abs(estimate).max() > 0.0  # the observer did run


def test_the_estimate_waits_for_a_torque_and_a_later_instant(robot):
    readout, state = make_readout(robot)
    rng = np.random.default_rng(2)
    q, qd, wrench = rng.uniform(-1, 1, 6), rng.uniform(-1, 1, 6), rng.uniform(-50, 50, 6)
    write(state, q, qd, wrench)
    readout.update(0.0, PAYLOAD, None)
    readout.update(1e-3, PAYLOAD, None)  # no torque known yet: no update
    np.testing.assert_array_equal(readout.estimate, np.zeros(6))
    readout.update(2e-3, PAYLOAD, rng.uniform(-200, 200, 6))
    kept = readout.estimate.copy()
    assert np.abs(kept).max() > 0.0
    readout.update(2e-3, PAYLOAD, rng.uniform(-200, 200, 6))  # the same instant again: no update
    np.testing.assert_array_equal(readout.estimate, kept)


def test_a_disabled_observer_keeps_zero(robot):
    readout, state = make_readout(robot, enabled=False)
    rng = np.random.default_rng(3)
    for k in range(3):
        write(state, rng.uniform(-1, 1, 6), rng.uniform(-1, 1, 6), rng.uniform(-50, 50, 6))
        readout.update(k * 1e-3, PAYLOAD, rng.uniform(-200, 200, 6))
    np.testing.assert_array_equal(readout.estimate, np.zeros(6))
