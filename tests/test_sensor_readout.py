"""What the hybrid controller's C step reads off its sensors, against independent computations.

The step differentiates the velocity readings, moves the wrist reading to the TCP, takes the
payload's own wrench out (the contact force) and updates the model-error observer from the
previous sample and the torque applied since. Here the contact force is computed with numeric
Pinocchio (frame placement, pinocchio.SE3 action, body regressor) and the observer's update
with the robot's generated dynamics functions on numpy values and numpy's filter.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pinocchio as pin
import pytest
from step_inputs import DT, PAYLOAD, model_error, reference_at, state

import forgepath.robots as fr
from forgepath.control.cell.signals import Measurement
from forgepath.control.cell.wrist_sensor import sensor_in_tool
from forgepath.control.hybrid.controller import HybridController, HybridSettings
from forgepath.control.hybrid.disturbance_observer import ObserverSettings


@pytest.fixture(scope="module")
def robot() -> fr.Robot:
    return fr.load("smec6")


def make_controller(robot, enabled=True):
    settings = HybridSettings(known_payload=True, observer=ObserverSettings(enabled=enabled))
    controller = HybridController(robot, settings)
    controller.set_payload(PAYLOAD)
    return controller


def contact_force_at_rest(robot, q, wrench):
    """The payload-compensated force the surface exerts on the tool, world axes, for a tool at
    rest (the payload's wrench is its weight only): numeric Pinocchio."""
    data = robot.model.createData()
    pin.framesForwardKinematics(robot.model, data, q)
    R = data.oMf[robot.tool_frame_id].rotation
    in_tool = sensor_in_tool(robot).act(pin.Force(wrench))
    gravity = pin.Motion(np.concatenate([R.T @ np.array([0.0, 0.0, 9.81]), np.zeros(3)]))
    own = -pin.bodyRegressor(pin.Motion.Zero(), gravity) @ PAYLOAD  # the payload's wrench on the sensor side
    return R @ (in_tool.linear - own[:3])


def test_the_contact_force_is_the_wrist_reading_without_the_payloads_weight(robot):
    """First step (no acceleration yet: the payload's wrench is its weight), pressing on a
    surface: the normal force the step reports is the independent contact force's."""
    controller = make_controller(robot)
    q, _, wrench = state(robot, 1)
    qd = np.zeros(robot.nq)
    controller.compute(0.0, Measurement(0.0, q, qd, wrench), reference_at(robot, q, contact=True))
    expected = contact_force_at_rest(robot, q, wrench)
    np.testing.assert_allclose(controller.last_info["contact_force"], expected, atol=1e-9 * np.abs(wrench).max())
    # the surface's normal is +z: the normal force is the force's z component
    assert controller.last_info["normal_force"] == pytest.approx(expected[2], abs=1e-9)


def test_the_observer_filters_the_model_error_of_the_last_period(robot):
    settings = ObserverSettings()
    controller = make_controller(robot)
    q0, v0, w0 = state(robot, 2)
    reference = reference_at(robot, q0)
    tau0 = controller.compute(0.0, Measurement(0.0, q0, v0, w0), reference)
    np.testing.assert_array_equal(controller.last_info["disturbance"], 0.0)  # nothing to compare yet
    q1, v1, w1 = q0 + v0 * DT, v0 + 0.01, w0 + 1.0
    controller.compute(DT, Measurement(DT, q1, v1, w1), reference)
    raw = model_error(robot, q0, v0, w0, v1, tau0, DT)
    bound = settings.limit_fraction * np.asarray(robot.limits.torque_max)
    expected = np.clip(DT / (settings.filter_time + DT) * raw, -bound, bound)
    np.testing.assert_allclose(controller.last_info["disturbance"], expected, rtol=1e-9, atol=1e-9)
    # the same instant again: no period has passed, the estimate stays
    before = controller.last_info["disturbance"]
    controller.compute(DT, Measurement(DT, q1, v1, w1), reference)
    np.testing.assert_array_equal(controller.last_info["disturbance"], before)


def test_a_disabled_observer_keeps_zero(robot):
    controller = make_controller(robot, enabled=False)
    q, qd, wrench = state(robot, 3)
    reference = reference_at(robot, q)
    for k in range(5):
        controller.compute(k * DT, Measurement(k * DT, q + k * DT * qd, qd + 0.01 * k, wrench), reference)
        np.testing.assert_array_equal(controller.last_info["disturbance"], 0.0)


def test_settings_change_without_a_new_library(robot):
    """Other gains and thresholds are run-time settings of the same compiled step."""
    a = HybridController(robot, HybridSettings())
    gains = dataclasses.replace(HybridSettings().gains, force_integral=5.0)
    b = HybridController(robot, HybridSettings(gains=gains, stiffness_scale=0.5, acceleration_filter_time=0.02))
    assert a.binding.library == b.binding.library
    assert list(a.c_settings.qp_constants) != list(b.c_settings.qp_constants)


def test_braking_a_heavy_payload_is_not_read_as_a_touch():
    # 20 kg carried down to the casting, unknown to the controller, on a model 20 % heavy: at
    # the end of the descent the arm brakes, and the payload's inertia taken out of the reading
    # at the low-passed acceleration alone left 6 N for 50 ms, above the detection force: force
    # control began 0.1 s before the tool touched, and the real touch then came 15 N behind the
    # loading ramp
    import re
    from pathlib import Path

    import forgepath as fp
    from forgepath.scenario import parse_scenario

    scenario = Path("scenarios/deburr_casting.yaml")
    text, count = re.subn(r"mass: 6 kg", "mass: 20 kg", scenario.read_text())
    assert count == 1
    plan = fp.plan(parse_scenario(text, source=scenario))
    load = next(s for s in plan.segments if s.name == "load_force")
    result = fp.simulate(None, plan=plan, duration=load.t_end + 0.05, model_mass_scale=1.2)
    log = result.log
    touched = np.flatnonzero(log["force_n"] > 0.0)[0]
    force_control = np.flatnonzero(log["phase"] == 2)[0]
    assert log["t"][force_control] >= log["t"][touched] - 0.002
    loading = (log["t"] >= load.t_start) & (log["t"] <= load.t_end)
    assert np.sqrt(np.mean((log["force_n"] - log["force_n_ref"])[loading] ** 2)) < 2.0  # N


def test_the_payloads_own_reading_is_what_the_sensor_gives_of_the_payload_at_rest(robot):
    """The wrench the protective stop compensates (tool_measurement's payload_regressor_sensor
    times the payload: the payload alone as the wrist sensor reads it) at rest: the payload's
    weight moved to the sensor frame with numeric Pinocchio; and with it as the reading, no
    contact force."""
    from forgepath.control.cell.contact_force import tool_measurement_function

    measure = tool_measurement_function(robot)
    q, _, _ = state(robot, 1)
    zero = np.zeros(robot.nq)
    data = robot.model.createData()
    pin.framesForwardKinematics(robot.model, data, q)
    R = data.oMf[robot.tool_frame_id].rotation
    gravity = pin.Motion(np.concatenate([R.T @ np.array([0.0, 0.0, 9.81]), np.zeros(3)]))
    own = pin.Force(-pin.bodyRegressor(pin.Motion.Zero(), gravity) @ PAYLOAD)  # tool frame, about the TCP
    expected = sensor_in_tool(robot).actInv(own).vector
    out = measure(q=q, v=zero, a=zero, a_filtered=zero, wrench_sensor=expected, payload=PAYLOAD)
    tolerance = 1e-9 * np.abs(expected).max()
    np.testing.assert_allclose((out["payload_regressor_sensor"] @ PAYLOAD).full().ravel(), expected, atol=tolerance)
    np.testing.assert_allclose(out["contact_force"].full().ravel(), 0.0, atol=tolerance)


def test_the_payloads_own_reading_in_motion_is_what_numeric_pinocchio_gives(robot):
    """The same wrench at a joint velocity and acceleration (the stop asks for it at the
    acceleration it commands): the payload's body regressor at the tool frame's velocity and
    spatial acceleration (gravity added), from numeric Pinocchio's kinematics; and the TCP
    Jacobian, as numeric Pinocchio gives it."""
    from forgepath.control.cell.contact_force import tool_measurement_function

    measure = tool_measurement_function(robot)
    q, v, _ = state(robot, 4)
    a = np.linspace(-2.0, 2.0, robot.nq)  # rad/s^2
    model, data = robot.model, robot.model.createData()
    pin.forwardKinematics(model, data, q, v, a)
    pin.updateFramePlacements(model, data)
    R = data.oMf[robot.tool_frame_id].rotation
    velocity = pin.getFrameVelocity(model, data, robot.tool_frame_id, pin.LOCAL)
    acceleration = pin.getFrameAcceleration(model, data, robot.tool_frame_id, pin.LOCAL)
    acceleration.linear = acceleration.linear + R.T @ np.array([0.0, 0.0, 9.81])  # gravity, as an upward acceleration
    own = pin.Force(-pin.bodyRegressor(velocity, acceleration) @ PAYLOAD)  # tool frame, about the TCP
    expected = sensor_in_tool(robot).actInv(own).vector
    out = measure(q=q, v=v, a=np.zeros(robot.nq), a_filtered=a, wrench_sensor=np.zeros(6), payload=PAYLOAD)
    tolerance = 1e-9 * np.abs(expected).max()
    np.testing.assert_allclose((out["payload_regressor_sensor"] @ PAYLOAD).full().ravel(), expected, atol=tolerance)
    # the TCP Jacobian the supervision's implied force takes (LOCAL_WORLD_ALIGNED)
    jacobian = pin.computeFrameJacobian(model, data, q, robot.tool_frame_id, pin.LOCAL_WORLD_ALIGNED)
    np.testing.assert_allclose(out["jacobian"].full(), jacobian, atol=1e-12 * np.abs(jacobian).max())


def test_the_observers_two_readings_are_the_models_error_with_either(robot):
    """observer_update's two outputs (the reading at the interval's start, and at its end, for
    the collision rule) against the model error on the robot's generated dynamics with numpy."""
    from forgepath.control.hybrid.disturbance_observer import observer_update_function

    update = observer_update_function(robot)
    q0, v0, w0 = state(robot, 5)
    v1, w1 = v0 + 0.02, w0 + np.array([30.0, -10.0, 80.0, 2.0, -1.0, 0.5])
    tau = np.linspace(-50.0, 50.0, robot.nq)
    filter_time, bound = 0.002, 10.0 * np.asarray(robot.limits.torque_max)
    with_start, with_end = update(q0, v0, w0, w1, v1, DT, tau, np.zeros(robot.nq), filter_time, bound)
    for out, wrench in ((with_start, w0), (with_end, w1)):
        expected = DT / (filter_time + DT) * model_error(robot, q0, v0, wrench, v1, tau, DT)
        np.testing.assert_allclose(np.asarray(out).ravel(), expected, rtol=1e-9, atol=1e-9)
    assert np.abs(np.asarray(with_end) - np.asarray(with_start)).max() > 1.0  # the readings differ enough to tell
