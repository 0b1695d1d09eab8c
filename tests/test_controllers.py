"""Closed-loop behaviour of the controllers in the MuJoCo cell, against the paper's predictions.

- free space, exact model: the task-space error decays as e'' + kv e' + kp e = 0 (eq. 13-14);
- in contact, exact model: the force error decays as eq. 20 and settles on the setpoint (21);
- guarded approach and early contact: the impact stays below 150 % of the setpoint;
- the payload estimate from the wrist wrench converges in free motion;
- the baselines (joint PID with anti-windup, computed torque), the registry and its options;
- the reference generator against the generated kinematics and the scenario.

"Exact model" means the cell without Coulomb friction and the controller without it too:
MuJoCo's frictionloss is a constraint (it sticks at rest), the controller's model a smooth
tanh, and the difference near zero speed is a model error the tests of eq. 13 and 20 leave out.
Short stretches only (0.6-3.5 s simulated, a few s of wall time in all).
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pinocchio as pin
import pytest
from sim_helpers import deburr_plan

from forgepath.control.baselines.pid import JointPid
from forgepath.control.cell.cell import build_cell
from forgepath.control.cell.signals import Measurement
from forgepath.control.hybrid.controller import HybridController, HybridSettings, SupervisionSettings
from forgepath.control.hybrid.gains import PidGains
from forgepath.control.registry import factory
from forgepath.control.simulation.loop import run
from forgepath.control.simulation.reference import ReferenceGenerator, force_sample, upcoming_contacts


@pytest.fixture(scope="module")
def plan():
    return deburr_plan()


def exact_model_cell(plan, surfaces=None):
    """The cell and a controller robot that agree exactly: no Coulomb friction in either."""
    cell = build_cell(plan.robot, plan.scenario.surfaces if surfaces is None else surfaces)
    cell.model.dof_frictionloss[:] = 0.0
    robot = dataclasses.replace(plan.robot, friction_coulomb=np.zeros(plan.robot.nq))
    return cell, robot


def spindle(plan):
    payload = plan.trajectory.payload(np.array([0.0]))[0]
    return lambda t: np.tile(payload, (len(t), 1))


def critically_damped(t, w):
    """Solution of e'' + 2 w e' + w^2 e = 0 with e(0) = 1, e'(0) = 0."""
    return (1.0 + w * t) * np.exp(-w * t)


def test_reference_generator_agrees_with_numeric_pinocchio_and_the_scenario(plan):
    reference = ReferenceGenerator(plan)
    model, frame = plan.robot.model, plan.robot.tool_frame_id
    data = model.createData()
    for t in (0.1, 1.0, 2.5, 5.0, 25.0):
        r = reference(t)
        pin.forwardKinematics(model, data, r.q, r.qd, r.qdd)
        pose = pin.updateFramePlacement(model, data, frame)
        twist = pin.getFrameVelocity(model, data, frame, pin.LOCAL_WORLD_ALIGNED).vector
        accel = pin.getFrameClassicalAcceleration(model, data, frame, pin.LOCAL_WORLD_ALIGNED).vector
        np.testing.assert_allclose(r.pose.homogeneous, pose.homogeneous, atol=1e-12)
        np.testing.assert_allclose(r.twist, twist, atol=1e-12)
        np.testing.assert_allclose(r.accel, accel, atol=1e-10)
        q, qd, qdd = (x[0] for x in plan.trajectory.sample(np.array([t])))
        np.testing.assert_array_equal(r.q, q)
        np.testing.assert_array_equal(r.qdd, qdd)
    load = next(s for s in plan.segments if s.name == "load_force")
    edge = next(s for s in plan.segments if s.name == "edge_front")
    descend = next(s for s in plan.segments if s.name == "descend")
    r = reference(load.t_start + 0.25)
    assert r.segment == load.index and r.contact is not None
    assert r.contact.force == pytest.approx(75.0) and r.contact.force_rate == pytest.approx(300.0)
    np.testing.assert_array_equal(r.contact.normal, [0.0, 0.0, 1.0])
    assert r.contact.stiffness == 1e5 and r.contact.point[2] == 0.6
    assert reference(load.t_start + 0.55).contact.force_rate == 0.0
    assert reference(edge.t_start + 1.0).contact.force == 150.0
    assert reference(descend.t_start + 0.5).contact is None
    assert reference(descend.t_start).segment == descend.index  # a boundary belongs to the later one
    assert set(upcoming_contacts(plan)) == {descend.index}
    assert force_sample(plan.contacts[load.index].force, 0.6).force == 150.0
    # off the control grid the same values, sampled directly
    off = ReferenceGenerator(plan, period=None)(1.0)
    np.testing.assert_allclose(off.q, reference(1.0).q, atol=1e-12)
    # the packed vector the C step is loaded with: the fields' values, in their order; a
    # reference made anew from one (its twist changed) does not keep it
    on = reference(1.0)
    assert on.packed is not None and off.packed is None
    fields = (on.q, on.qd, on.qdd, on.position, on.rotation.reshape(9), on.twist, on.accel)
    np.testing.assert_array_equal(on.joint_and_tool(), np.concatenate(fields))
    changed = dataclasses.replace(on, twist=np.full(6, np.nan))
    assert changed.packed is None and np.isnan(changed.joint_and_tool()[3 * len(on.q) + 12 :][:6]).all()
    # and so is a contact's: on the grid the chunk's row, the same numbers its fields pack to
    on_grid = round((load.t_start + 0.25) / 0.001) * 0.001
    pressing = reference(on_grid).contact
    unpacked = ReferenceGenerator(plan, period=None)(on_grid).contact
    assert pressing.packed is not None and unpacked.packed is None
    np.testing.assert_array_equal(pressing.pack(), unpacked.pack())
    np.testing.assert_array_equal(unpacked.pack()[:7], [0.0, 0.0, 1.0, *unpacked.point, 1e5])
    assert tuple(unpacked.pack()[7:]) == (unpacked.force, unpacked.force_rate, unpacked.force_accel)
    changed = dataclasses.replace(pressing, force=0.0)
    assert changed.packed is None and changed.pack()[7] == 0.0


def test_free_space_tracking_error_decays_as_eq_13_14(plan):
    """From an offset of ~3 cm and ~2 deg at rest, holding the start pose: every component of
    the position error and of the SO(3) log orientation error follows e0 (1 + w t) e^(-w t)."""
    cell, robot = exact_model_cell(plan)
    # Supervision off: the offset is beyond the tracking-error bound on purpose (it would stop
    # the arm), and this test is about the law's decay, not the protective stop.
    controller = HybridController(robot, HybridSettings(supervision=SupervisionSettings(enabled=False)))
    start = ReferenceGenerator(plan)(0.0)
    hold = lambda t: dataclasses.replace(start, t=t)  # noqa: E731
    q0 = start.q + np.array([0.02, -0.015, 0.02, 0.03, -0.02, 0.03])
    log = run(cell, controller, hold, 0.6, payload_schedule=spindle(plan), initial_q=q0)
    t = log["t"]
    position = log["tool_pos_ref"] - log["tool_pos"]
    orientation = np.array([pin.log3(Rr @ R.T) for Rr, R in zip(log["tool_rot_ref"], log["tool_rot"])])
    gains = controller.settings.gains
    loops = ((position, gains.translation), (orientation, gains.orientation))
    for error, loop in loops:
        predicted = error[0] * critically_damped(t, loop.natural_frequency)[:, None]
        deviation = np.linalg.norm(error - predicted, axis=1).max() / np.linalg.norm(error[0])
        print(f"eq. 13: |e0| = {np.linalg.norm(error[0]):.4f}, largest deviation from the model "
              f"{100 * deviation:.2f} % of |e0|")  # fmt: skip
        assert deviation < 0.03
        assert np.linalg.norm(error[-1]) < 1e-3 * np.linalg.norm(error[0])  # eq. 14
    assert not np.any(log.controller_info["fallback"])


def test_force_settles_on_the_setpoint_as_eq_20_21(plan):
    """In contact with the workpiece (k_e = 1e5 N/m), a setpoint step 100 -> 150 N: the force
    error follows eq. 20, critically damped at the force gains' natural frequency."""
    cell, robot = exact_model_cell(plan)
    controller = HybridController(robot, HybridSettings(known_payload=True))
    load = next(s for s in plan.segments if s.name == "load_force")
    at_surface = ReferenceGenerator(plan)(load.t_start + 0.55)
    t_step, f1, f2 = 0.6, 100.0, 150.0

    def reference(t):
        contact = dataclasses.replace(at_surface.contact, force=f1 if t < t_step else f2, force_rate=0.0)
        return dataclasses.replace(at_surface, t=t, contact=contact)

    log = run(cell, controller, reference, 1.0, payload_schedule=spindle(plan), initial_q=at_surface.q)
    t, f = log["t"], log["force_n"]
    k = int(round(t_step / log.control_dt))
    assert abs(f[k] - f1) < 0.5, "settled on the first setpoint before the step"
    w = controller.settings.gains.force.natural_frequency
    predicted = f2 - (f2 - f[k]) * critically_damped(t[k:] - t_step, w)
    deviation = np.abs(f[k:] - predicted).max() / (f2 - f1)
    print(f"eq. 20: largest deviation from the model {100 * deviation:.2f} % of the step; final {f[-1]:.3f} N")
    assert deviation < 0.05
    assert abs(f[-1] - f2) < 0.1  # eq. 21
    assert np.all(log.controller_info["phase"][k:] == 2)


@pytest.mark.parametrize("offset", [-0.003, 0.002], ids=["surface_3mm_low", "surface_2mm_high"])
def test_guarded_approach_and_early_contact_keep_the_impact_below_150_percent(plan, offset):
    """The deburring plan from the start, with the casting 3 mm lower (contact found by the
    guarded approach) or 2 mm higher (touched while still descending) than planned."""
    surfaces = dict(plan.scenario.surfaces)
    w = surfaces["workpiece"]
    surfaces["workpiece"] = w.model_copy(update={"position": (w.position[0], w.position[1], w.position[2] + offset)})
    cell = build_cell(plan.robot, surfaces)
    controller = factory("hybrid")(plan, {})
    load = next(s for s in plan.segments if s.name == "load_force")
    log = run(cell, controller, ReferenceGenerator(plan), load.t_end + 0.5, payload_schedule=plan.trajectory.payload)
    f = log["force_n"]
    first = int(np.argmax(f > 0.0))
    print(f"contact at {log['t'][first]:.3f} s in phase {int(log.controller_info['phase'][first])}, "
          f"peak {f.max():.1f} N ({100 * f.max() / 150:.0f} % of 150 N), final {f[-1]:.1f} N")  # fmt: skip
    assert f.max() <= 1.5 * 150.0
    assert abs(f[-1] - 150.0) < 5.0
    if offset > 0:  # touched during the descent: force-limited before the dwell began
        assert log["t"][first] < load.t_start and f[: int(load.t_start / log.control_dt)].max() < 100.0
    assert not np.any(log.controller_info["fallback"])


def test_payload_estimate_from_the_wrist_wrench_converges_in_free_motion(plan):
    true = plan.trajectory.payload(np.array([0.0]))[0]
    controller = factory("hybrid")(plan, {})
    run(build_cell(plan.robot, plan.scenario.surfaces), controller, ReferenceGenerator(plan), 1.0,
        payload_schedule=plan.trajectory.payload)  # fmt: skip
    estimate = controller.payload_estimate
    print(f"payload estimate: mass {estimate[0]:.4f} kg (true {true[0]}), "
          f"m c {np.round(estimate[1:4], 4)} kg m (true {true[1:4]})")  # fmt: skip
    assert estimate[0] == pytest.approx(true[0], rel=0.01)
    np.testing.assert_allclose(estimate[1:4], true[1:4], atol=0.02 * true[0] * 0.13)


def test_joint_pid_stops_integrating_while_saturated():
    gains = PidGains(kp=(100.0,), ki=(50.0,), kd=(0.0,))
    pid = JointPid(gains, torque_max=np.array([10.0]))
    reference = dataclasses.replace(ReferenceGenerator(deburr_plan())(0.0), q=np.array([1.0]), qd=np.zeros(1))
    for k in range(100):
        tau = pid.compute(k * 0.01, Measurement(k * 0.01, np.zeros(1), np.zeros(1)), reference)
    assert tau[0] == 10.0 and pid.integral[0] == 0.0  # saturated from the start: no windup
    # out of saturation it integrates again
    pid.compute(1.0, Measurement(1.0, np.array([0.95]), np.zeros(1)), reference)
    pid.compute(1.01, Measurement(1.01, np.array([0.95]), np.zeros(1)), reference)
    assert pid.integral[0] == pytest.approx(2 * 0.05 * 0.01)  # two unsaturated periods of 10 ms


@pytest.mark.parametrize("name", ["pid", "ctc"])
def test_baselines_track_the_first_move(plan, name):
    controller = factory(name)(plan, {})
    log = run(build_cell(plan.robot, plan.scenario.surfaces), controller, ReferenceGenerator(plan), 0.6,
              payload_schedule=plan.trajectory.payload)  # fmt: skip
    error = np.linalg.norm(log["tool_pos"] - log["tool_pos_ref"], axis=1)
    print(f"{name}: largest position error in the first move {1000 * error.max():.1f} mm, "
          f"at the end {1000 * error[-1]:.2f} mm")  # fmt: skip
    assert np.all(np.isfinite(log["tau_cmd"]))
    assert error.max() < (0.1 if name == "pid" else 0.02)


def test_computed_torque_with_the_exact_model_decays_like_a_second_order_joint_loop(plan):
    cell, robot = exact_model_cell(plan)
    from forgepath.control.baselines.ctc import ComputedTorque
    from forgepath.control.hybrid.gains import JointPdGains

    controller = ComputedTorque(robot, JointPdGains.uniform(6, 20.0), known_payload=True)
    start = ReferenceGenerator(plan)(0.0)
    q0 = start.q + np.array([0.02, -0.015, 0.02, 0.03, -0.02, 0.03])
    log = run(cell, controller, lambda t: dataclasses.replace(start, t=t), 0.5, payload_schedule=spindle(plan),
              initial_q=q0)  # fmt: skip
    error = start.q - log["q"]
    predicted = (start.q - q0) * critically_damped(log["t"], 20.0)[:, None]
    assert np.abs(error - predicted).max() < 0.02 * np.abs(start.q - q0).max()


def test_registry_options_reach_the_controller(plan):
    gains = {"force": {"natural_frequency": 30.0}, "translation": [15.0, 0.9]}
    options = {"model_mass_scale": 1.2, "stiffness_scale": 0.5, "known_payload": True, "gains": gains}
    hybrid = factory("hybrid")(plan, options)
    nominal = plan.robot.model
    assert hybrid.robot.model.inertias[2].mass == pytest.approx(1.2 * nominal.inertias[2].mass)
    assert hybrid.robot.model.armature[1] == nominal.armature[1]
    assert hybrid.c_settings.stiffness_scale == 0.5 and hybrid.c_settings.known_payload == 1
    assert hybrid.settings.gains.force.kp == pytest.approx(900.0)
    normal_gains = next(p for p in hybrid.qp_data.constants if p.name == "normal_gains").value
    assert normal_gains[1] == pytest.approx(900.0)  # what the C step's QP reads (fp_settings.qp_constants)
    assert hybrid.settings.gains.translation.natural_frequency == pytest.approx(15.0)
    assert hybrid.settings.gains.translation.damping_ratio == pytest.approx(0.9)
    with pytest.raises(ValueError, match="unknown option"):
        factory("hybrid")(plan, {"gain": {}})
    ctc = factory("ctc")(plan, {"model_mass_scale": 1.2, "gains": {"natural_frequency": 10.0}})
    assert ctc.kp[0] == pytest.approx(100.0)
    pid = factory("pid")(plan, {"gains": {"kp": [1.0] * 6}})
    assert pid.kp.tolist() == [1.0] * 6 and pid.ki[0] > 0


@pytest.mark.parametrize(
    "name, options, message",
    [
        ("hybrid", {"gains": {"force": {"kp": -5.0}}}, r"gains\.force\.kp is a finite number >= 0, got -5"),
        ("hybrid", {"qp": {"max_iter": "abc"}}, r"qp\.max_iter is a whole number >= 0, got 'abc'"),
        ("hybrid", {"observer": {"enabled": 1}}, r"observer\.enabled is true or false, got 1"),
        ("hybrid", {"approach": 5}, r"approach is a group of options, not 5"),
        ("hybrid", {"estimator": {"prior_std": "wide"}}, r"estimator\.prior_std is a list of 3 numbers"),
        ("hybrid", {"gains": {"force": {"natural_frequency": float("nan")}}}, r"gains\.force is a finite number"),
        ("hybrid", {"stiffness_scale": 0.0}, r"stiffness_scale is a factor > 0, got 0\.0"),
        ("hybrid", {"known_payload": "yes"}, r"known_payload is true or false"),
        ("hybrid", {"fallback": {"failures_before_stop": 0}}, r"refused .*: failures_before_stop must count 1 to 20"),
        ("hybrid", {"fallback": {"failures_before_stop": 21}}, r"refused .*: failures_before_stop .* open loop\)"),
        ("hybrid", {"fallback": {"stop_acceleration_fraction": 0.0}}, r"refused .*brake_acceleration_max .* > 0"),
        ("hybrid", {"estimator": {"forgetting_time": 0.0}}, r"refused .*: estimator_forgetting_time must be > 0 s"),
        ("hybrid", {"supervision": {"collision_steps": 0}}, r"refused .*collision_steps and .* at least 1"),
        # 10 for 10 mm: a 10 m joint step from the Jacobian (it drove the arm past its joint limits)
        ("hybrid", {"supervision": {"retract_distance": 10.0}}, r"refused .*retract_distance must be <= 0\.05 m"),
        ("hybrid", {"supervision": {"collision_retract_angle": 0.3}}, r"refused .*collision_retract_angle <= 0\.2 rad"),
        ("pid", {"model_mass_scale": -1.0}, r"model_mass_scale is a factor > 0"),
        ("pid", {"gains": {"bandwidth": "fast"}}, r"pid gains: could not convert"),
        ("ctc", {"gains": {"kp": [1.0] * 6}}, r"ctc gains: .*give kp and kv per joint"),
    ],
)
def test_a_bad_option_value_is_named_not_a_crash(plan, name, options, message):
    """A value a setting cannot take fails in its factory as ControllerOptionError (the
    command line's BAD_INPUT), naming the option, before any step runs."""
    from forgepath.control.registry import ControllerOptionError

    with pytest.raises(ControllerOptionError, match=message):
        factory(name)(plan, options)


def test_the_c_step_refuses_limits_its_clipping_and_its_stop_cannot_use(plan):
    """A torque limit <= 0 would clip every torque to a wrong sign or to zero; a braking limit
    <= 0 left the stop's profile unset (the stop then drove every joint to 0 rad): init and
    set_settings refuse both, with the field's name."""
    import ctypes

    controller = factory("hybrid")(plan, {})
    lib = controller.binding.lib
    for field, value, named in (("torque_max", 0.0, b"torque_max must be > 0"),
                                ("torque_max", -100.0, b"torque_max must be > 0"),
                                ("brake_jerk_max", 0.0, b"brake_jerk_max must be > 0"),
                                ("brake_velocity_max", float("nan"), b"must be finite")):  # fmt: skip
        settings = type(controller.c_settings).from_buffer_copy(controller.c_settings)
        getattr(settings, field)[2] = value
        assert named in lib.fp_settings_problem(ctypes.addressof(settings)), (field, value)
        assert lib.fp_controller_set_settings(controller.binding.address, ctypes.addressof(settings)) == 5
    assert lib.fp_settings_problem(ctypes.addressof(controller.c_settings)) is None


def test_osqp_refusing_the_qp_settings_is_an_option_error(plan, capsys):
    """OSQP's own reason is in the error, not printed beside it (the command line's one line)."""
    from forgepath.control.registry import ControllerOptionError

    with pytest.raises(ControllerOptionError, match=r"OSQP refused the QP settings \(error 2: validate_settings: "
                       r"alpha must be strictly between 0 and 2\).*alpha=5\.0"):  # fmt: skip
        factory("hybrid")(plan, {"qp": {"alpha": 5.0}})
    assert capsys.readouterr().out == ""


def test_step_time_of_the_hybrid_controller_is_reported(plan):
    """Not a timed test: prints the step and QP times of 3 s of the deburring plan (free motion
    and contact), so that test logs show them; they depend on the machine's load."""
    controller = factory("hybrid")(plan, {})
    log = run(build_cell(plan.robot, plan.scenario.surfaces), controller, ReferenceGenerator(plan), 3.0,
              payload_schedule=plan.trajectory.payload)  # fmt: skip
    step, qp = log["step_us"][1:], log.controller_info["qp_solve_us"][1:]
    print(f"hybrid step p50 {np.percentile(step, 50):.0f} us, p99 {np.percentile(step, 99):.0f} us; "
          f"OSQP solve p50 {np.percentile(qp, 50):.0f} us, p99 {np.percentile(qp, 99):.0f} us")  # fmt: skip
    assert np.all(np.isfinite(step))
