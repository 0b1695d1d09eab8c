"""The hybrid controller's QP and fallback: dynamics equality and torque bounds met, feedback
linearization (eq. 8) recovered when no limit is active, the predicted warm start, a failed QP
falling back to the torque last sent (a damped hold before any) and a jerk-limited stop, the CasADi pieces, determinism.

The controller is its C step (control/hybrid/controller_c/); every check computes what it compares
against independently of it: the dynamics with the generated casadi.Functions called on numpy
values, the Jacobian and the SO(3) log with numeric Pinocchio, the wrench transform with
pinocchio.SE3, the QPs with OSQP's Python interface (``osqp``) on the step's own QP data, the
stop profile against its closed form and finite differences.
"""

from __future__ import annotations

import casadi
import numpy as np
import osqp
import pinocchio as pin
import pytest
from sim_helpers import deburr_plan

from forgepath.control.cell.cell import build_cell
from forgepath.control.cell.signals import Measurement
from forgepath.control.cell.wrist_sensor import sensor_in_tool
from forgepath.control.hybrid import step_status
from forgepath.control.hybrid.contact_switch import ContactPhase
from forgepath.control.hybrid.controller import HybridController, HybridSettings, SupervisionSettings, default_limits
from forgepath.control.hybrid.controller_binding import ControllerBinding
from forgepath.control.hybrid.limits import Constraint, JointPositionLimit, JointVelocityLimit, Limit, TorqueLimit
from forgepath.control.hybrid.payload_estimation import body_wrench_regressor
from forgepath.control.hybrid.qp import QpSettings, osqp_settings
from forgepath.control.hybrid.so3 import log3
from forgepath.control.simulation.reference import ReferenceGenerator, upcoming_contacts


@pytest.fixture(scope="module")
def plan():
    return deburr_plan()


class Solution:
    """The QP part of one step: (qdd, tau) of the QP and its data."""

    def __init__(self, controller):
        self.qdd, self.tau = controller.qp_solution()
        self.snapshot = controller.qp_snapshot()
        info = controller.last_info
        self.solved = info["fallback"] == 0
        self.iterations = info["qp_iterations"]
        self.status = info["qp_status"]


class Recorder:
    """Wraps a controller; keeps each step's inputs and the QP solution it produced."""

    def __init__(self, controller):
        self.controller = controller
        self.steps = []

    def reset(self):
        self.controller.reset()

    @property
    def last_info(self):
        return self.controller.last_info

    def compute(self, t, measurement, reference):
        tau = self.controller.compute(t, measurement, reference)
        self.steps.append((measurement, reference, tau, Solution(self.controller), dict(self.controller.last_info)))
        return tau


def closed_loop(plan, controller, t0: float, duration: float):
    """Run `controller` in the cell on the plan from t0 (s) for `duration` (s)."""
    from forgepath.control.simulation.loop import run

    reference = ReferenceGenerator(plan)
    cell = build_cell(plan.robot, plan.scenario.surfaces)
    shifted = lambda t: reference(t0 + t)  # noqa: E731
    return run(cell, controller, shifted, duration, payload_schedule=lambda t: plan.trajectory.payload(t + t0),
               initial_q=reference(t0).q, initial_qd=reference(t0).qd)  # fmt: skip


def wrench_at_tcp_world(robot, q, wrench_sensor):
    """The wrist reading as the wrench on the arm at the TCP in world axes (numeric Pinocchio)."""
    data = robot.model.createData()
    pin.framesForwardKinematics(robot.model, data, q)
    tool = data.oMf[robot.tool_frame_id]
    in_tool = sensor_in_tool(robot).act(pin.Force(wrench_sensor))
    R = tool.rotation
    return np.concatenate([R @ in_tool.linear, R @ in_tool.angular])


def osqp_tolerance(size: float, settings=QpSettings()) -> float:
    """OSQP's termination bound on the primal residual for rows of magnitude up to `size`."""
    return settings.eps_abs + settings.eps_rel * size


def check_dynamics(robot, measurement, solution, disturbance, wrench, settings=QpSettings()):
    """Residual of M qdd + h + d_hat - J^T w - tau (dynamics from the generated functions on
    numpy values, d_hat the disturbance observer's estimate the step used plus the friction it
    fed forward, w the wrist reading `wrench` it compensated) over OSQP's own termination bound
    eps_abs + eps_rel max(|A x|, |z|)."""
    dyn = robot.dynamics()
    q, qd = measurement.q, measurement.qd
    zero = np.zeros(10)
    M = np.array(dyn.mass_matrix(q, zero))
    h = np.array(dyn.nonlinear_effects(q, qd, zero)).ravel() + np.array(dyn.friction(qd)).ravel()
    J = np.array(dyn.jacobian(q))
    rhs = J.T @ wrench_at_tcp_world(robot, q, wrench) - h - disturbance
    Ax = M @ solution.qdd - solution.tau
    # The other rows of A x are tau and qdd themselves (the limits' rows).
    size = max(np.abs(Ax).max(), np.abs(rhs).max(), np.abs(solution.tau).max(), np.abs(solution.qdd).max())
    return float(np.abs(Ax - rhs).max() / (settings.eps_abs + settings.eps_rel * size))


def test_qp_solutions_satisfy_the_dynamics_equality_and_torque_bounds_in_free_motion_and_contact(plan):
    load = next(s for s in plan.segments if s.name == "load_force")
    controller = Recorder(HybridController(plan.robot, upcoming_contact=upcoming_contacts(plan).get))
    closed_loop(plan, controller, 0.0, load.t_end + 0.3)
    phases = {info["phase"] for *_, info in controller.steps}
    assert {ContactPhase.FREE, ContactPhase.CONTACT} <= phases
    tau_max = plan.robot.limits.torque_max
    worst = 0.0
    for measurement, _, tau, solution, info in controller.steps[::7]:
        assert info["fallback"] == 0 and solution.solved
        # a surface the force loop follows: the raw reading is compensated (tests/test_wrench_filter.py)
        np.testing.assert_array_equal(info["compensated_wrench"], measurement.wrench)
        disturbance = info["disturbance"] + info["friction_feedforward"]
        worst = max(worst, check_dynamics(plan.robot, measurement, solution, disturbance, measurement.wrench))
        assert np.all(np.abs(solution.tau) <= tau_max * (1 + 1e-6))
        np.testing.assert_allclose(tau, solution.tau, atol=1e-9 * tau_max.max())
    assert worst <= 1.0, f"dynamics residual {worst:.2g} x tolerance"


def test_active_torque_bounds_hold_and_keep_the_dynamics(plan):
    # A third of Table 1's torque: the fast first move needs more, so the bounds bind.
    settings = HybridSettings()
    limits = default_limits(plan.robot, settings)
    limits[0] = TorqueLimit(plan.robot.limits.torque_max / 3.0)
    controller = Recorder(HybridController(plan.robot, settings, limits=limits))
    closed_loop(plan, controller, 0.0, 0.25)
    bound = plan.robot.limits.torque_max / 3.0
    active = 0
    for measurement, _, tau, solution, info in controller.steps:
        if info["fallback"]:
            continue
        # to OSQP's tolerance: rows of A x reach the largest torque
        assert np.all(np.abs(solution.tau) <= bound + osqp_tolerance(np.abs(solution.tau).max()))
        disturbance = info["disturbance"] + info["friction_feedforward"]
        assert check_dynamics(plan.robot, measurement, solution, disturbance, info["compensated_wrench"]) <= 1.0
        active += int(np.any(np.abs(solution.tau) >= bound * (1 - 1e-3)))
    assert active >= 10, "the reduced torque bound should be active in some steps"


def test_without_active_limits_the_qp_gives_the_feedback_linearizing_torque_of_eq_8(plan):
    """tau = M J^-1 (y - Jdot qd) + h - J^T w with y the outer loops' task accelerations
    (eq. 12 for position, the SO(3) log loop for orientation), computed here with numeric
    Pinocchio; the posture task's small weight moves it only slightly."""
    # Supervision off: the random state is tens of mm off the reference, beyond the tracking
    # bound that would start a protective stop instead of solving the QP this test checks.
    controller = HybridController(plan.robot, HybridSettings(supervision=SupervisionSettings(enabled=False)))
    reference = ReferenceGenerator(plan)(0.1)  # mid-move: velocities and accelerations non-zero
    rng = np.random.default_rng(3)
    q = reference.q + rng.normal(scale=0.01, size=6)
    qd = reference.qd + rng.normal(scale=0.05, size=6)
    wrench = np.array([1.0, -2.0, -60.0, 0.5, -0.3, 0.1])
    controller.compute(0.1, Measurement(0.1, q, qd, wrench), reference)
    solution = Solution(controller)
    assert solution.solved

    model, data = plan.robot.model, plan.robot.model.createData()
    frame = plan.robot.tool_frame_id
    pin.forwardKinematics(model, data, q, qd, np.zeros(6))
    pose = pin.updateFramePlacement(model, data, frame)
    twist = pin.getFrameVelocity(model, data, frame, pin.LOCAL_WORLD_ALIGNED).vector
    drift = pin.getFrameClassicalAcceleration(model, data, frame, pin.LOCAL_WORLD_ALIGNED).vector
    J = pin.computeFrameJacobian(model, data, q, frame, pin.LOCAL_WORLD_ALIGNED)
    g = controller.settings.gains
    y = np.concatenate([
        reference.accel[:3] + g.translation.kv * (reference.twist[:3] - twist[:3])
        + g.translation.kp * (reference.pose.translation - pose.translation),
        reference.accel[3:] + g.orientation.kv * (reference.twist[3:] - twist[3:])
        + g.orientation.kp * pin.log3(reference.pose.rotation @ pose.rotation.T),
    ])  # fmt: skip
    qdd = np.linalg.solve(J, y - drift)
    np.testing.assert_allclose(solution.qdd, qdd, rtol=2e-3, atol=2e-3 * np.abs(qdd).max())
    dyn = plan.robot.dynamics()
    tau = (np.array(dyn.rnea(q, qd, qdd, np.zeros(10))).ravel() + np.array(dyn.friction(qd)).ravel()
           - J.T @ wrench_at_tcp_world(plan.robot, q, wrench))  # fmt: skip
    np.testing.assert_allclose(solution.tau, tau, rtol=2e-3, atol=2e-3 * np.abs(tau).max())


class ContradictoryTorqueLimit(Limit):
    """tau >= 2 tau_max: together with the torque limit, a primal infeasible QP."""

    def __init__(self, torque_max):
        n = len(torque_max)
        G = np.hstack([np.zeros((n, n)), np.eye(n)])
        self.constraint = Constraint(G, casadi.DM(2.0 * np.asarray(torque_max)), casadi.DM(np.full(n, 1e9)))

    def compute_qp_inequalities(self, terms):
        return self.constraint


class CrossedBounds(Limit):
    """Lower bound above the upper bound (OSQP refuses the data)."""

    def __init__(self, n):
        G = np.hstack([np.eye(n), np.zeros((n, n))])
        self.constraint = Constraint(G, casadi.DM(np.ones(n)), casadi.DM(-np.ones(n)))

    def compute_qp_inequalities(self, terms):
        return self.constraint


class CrossedAtOneAngle(Limit):
    """Bounds crossed (OSQP refuses the data) only within 1e-9 rad of one joint 1 angle: a
    single failed solve in a move fed its own reference."""

    def __init__(self, n, angle):
        self.G, self.angle = np.hstack([np.eye(n)[:1], np.zeros((1, n))]), angle

    def compute_qp_inequalities(self, terms):
        at = casadi.fabs(terms.q[0] - self.angle) < 1e-9
        return Constraint(self.G, casadi.if_else(at, 1.0, -1e9), casadi.if_else(at, -1.0, 1e9))


def test_a_single_failed_solve_at_speed_holds_the_torque_sent_instead_of_stepping_it(plan):
    """Over one failed solve the step sends the torque it sent last (its model share with this
    step's friction feed forward), as a drive holds its command over a missed cycle; the QP
    takes over again at the next step. The damped hold that this replaces, M (-kd qd) + h
    (the generated dynamics on numpy values), would have stepped it by thousands of N m."""
    reference = ReferenceGenerator(plan)
    ts = np.arange(0.0, plan.trajectory.duration, 0.01)
    t_fail = ts[np.argmax([abs(reference(t).qd[0]) for t in ts])]  # joint 1 at its fastest
    assert abs(reference(t_fail).qd[0]) > 0.1  # rad/s: 1e-4 rad a step, far outside the band
    settings = HybridSettings()
    limits = [*default_limits(plan.robot, settings), CrossedAtOneAngle(plan.robot.nq, reference(t_fail).q[0])]
    controller = HybridController(plan.robot, settings, limits=limits)
    steps = []
    for t in t_fail + 1e-3 * np.arange(-30, 3):
        r = reference(t)
        tau = controller.compute(t, Measurement(t, r.q, r.qd), r)
        steps.append((r, tau, dict(controller.last_info)))
    statuses = [info["status"] for *_, info in steps]
    assert statuses == [0] * 30 + [step_status.QP_FAILED, 0, 0], statuses
    (_, sent, before), (r, held, info) = steps[29], steps[30]
    assert info["qp_status"] == -100 and info["fallback"] == 1  # FP_QP_REFUSED
    np.testing.assert_allclose(held - info["friction_feedforward"], sent - before["friction_feedforward"],
                               rtol=0, atol=1e-9)  # fmt: skip
    dyn = plan.robot.dynamics()
    damped = (np.array(dyn.rnea(r.q, r.qd, -settings.fallback.hold_damping * r.qd, np.zeros(10))).ravel()
              + np.array(dyn.friction(r.qd)).ravel())  # fmt: skip
    assert np.abs(held - sent).max() < 0.1 * np.abs(damped - sent).max(), (held - sent, damped - sent)
    assert np.abs(damped - sent).max() > 500.0  # N m (2.7 kN m on joint 3 at 2.6 rad/s): what the hold spares the arm


@pytest.mark.parametrize("bad_limit", ["infeasible", "crossed"])
def test_a_failed_qp_falls_back_to_a_damped_hold_then_a_stop_with_finite_torques(plan, bad_limit):
    settings = HybridSettings()
    limits = default_limits(plan.robot, settings)
    n, tau_max = plan.robot.nq, plan.robot.limits.torque_max
    limits.append(ContradictoryTorqueLimit(tau_max) if bad_limit == "infeasible" else CrossedBounds(n))
    controller = Recorder(HybridController(plan.robot, settings, limits=limits))
    log = closed_loop(plan, controller, 0.1, 0.3)  # starts mid-move, at speed
    infos = [info for *_, info in controller.steps]
    assert all(info["fallback"] == 1 for info in infos)
    refused = -100  # FP_QP_REFUSED
    first = infos[0]["qp_status"]
    assert first in (osqp.SolverStatus.OSQP_PRIMAL_INFEASIBLE, refused), first  # (rows merged: bounds crossed)
    taus = np.array([tau for _, _, tau, _, _ in controller.steps])
    assert np.all(np.isfinite(taus)) and np.all(np.abs(taus) <= tau_max * (1 + 1e-12))
    # The first failures held (the damped hold: nothing was sent before), then the stop
    # (latched, no QP solved any more).
    k = settings.fallback.failures_before_stop
    assert [info["stopping"] for info in infos[: k - 1]] == [0] * (k - 1)
    assert all(info["stopping"] == 1 and info["qp_iterations"] == 0 for info in infos[k:])
    # The stop brings the arm to rest well within the run, and it stays there.
    assert np.linalg.norm(log["qd"][-1]) < 0.05, "the arm should stand still at the end of the stop"
    assert np.abs(log["qd"][-50:]).max() < 0.05
    assert not np.any(log["nan_hold"])


def test_failed_solves_are_counted_and_named_as_safety_problems_as_is_the_stop_they_make(plan):
    """A QP held by the fallback is counted (failed_solves) and named, with its time, as a
    safety problem (the command line's exit 4), and so is the stop that failures_before_stop of
    them in a row make; a run without a QP (PID) has no count, a run whose QPs all solve a count
    of 0 and no problem."""
    import forgepath as fp
    from forgepath.simulate import safety_problems

    starved = fp.simulate(None, "hybrid", plan=plan, duration=0.05, qp={"max_iter": 1})
    held = HybridSettings().fallback.failures_before_stop - 1  # the next failure starts the stop
    assert starved.metrics["failed_solves"] == held
    # the status values read from the header are those the step returns: held, then the stop
    status = starved.log.controller_info["status"]
    assert list(status[: held + 1]) == [step_status.QP_FAILED] * held + [step_status.STOPPING]
    assert step_status.QP_FAILED != step_status.STOPPING
    problems = safety_problems(starved)
    assert f"{held} failed QP solves held by the fallback for one control period each (first at t = 0.000 s; " \
           "the step's qp_status and qp_iterations are in the log)" in problems  # fmt: skip
    assert any(p.startswith("protective stop (qp_failures)") for p in problems)
    solved = fp.simulate(None, "hybrid", plan=plan, duration=0.05)
    assert solved.metrics["failed_solves"] == 0 and safety_problems(solved) == []
    pid = fp.simulate(None, "pid", plan=plan, duration=0.05)
    assert np.isnan(pid.metrics["failed_solves"]) and not any("failed QP" in p for p in safety_problems(pid))


@pytest.fixture(scope="module")
def stop_library(plan):
    return HybridController(plan.robot).binding


def stop_profile(binding: ControllerBinding, q0, v0, a0, v_max, a_max, j_max):
    """fp_stop_plan of the C step, and a sampler of it (fp_stop_sample)."""
    import ctypes

    lib = binding.lib
    profile = (ctypes.c_double * 10)()  # fp_stop_profile: 10 doubles, duration last
    lib.fp_stop_plan.argtypes = [ctypes.c_double] * 6 + [ctypes.c_void_p]
    lib.fp_stop_sample.argtypes = [ctypes.c_void_p, ctypes.c_double, ctypes.c_void_p]
    assert lib.fp_stop_plan(q0, v0, a0, v_max, a_max, j_max, profile) == 0
    out = (ctypes.c_double * 3)()

    def sample(t):
        lib.fp_stop_sample(profile, float(t), out)
        return np.array(out)

    return profile[9], sample


@pytest.mark.parametrize("v0, a0", [(2.0, 0.0), (0.05, 0.0), (-1.5, 3.0), (1.0, 8.0), (0.3, -10.0), (-3.9, -1.0)])
def test_the_stop_is_jerk_limited_within_the_limits_and_reaches_rest(stop_library, v0, a0):
    """Finite differences of the sampled profile stay within velocity, acceleration and jerk
    limits; the joint ends at rest; from a0 = 0 the duration is the closed form
    v/A + A/J (acceleration limit reached) or 2 sqrt(v/J) (not reached)."""
    v_max, a_max, j_max = 4.0, 10.0, 100.0
    duration, sample = stop_profile(stop_library, 0.3, v0, a0, v_max, a_max, j_max)
    dt = 1e-4
    t = np.arange(0.0, duration + 0.05, dt)
    x = np.array([sample(tk) for tk in t])
    q, v, a = x.T
    np.testing.assert_allclose(np.diff(q) / dt, 0.5 * (v[1:] + v[:-1]), atol=1e-6)  # consistent
    np.testing.assert_allclose(np.diff(v) / dt, 0.5 * (a[1:] + a[:-1]), atol=j_max * dt)  # (kinks of a)
    assert np.abs(v).max() <= max(v_max, abs(v0)) + 1e-9
    assert np.abs(a).max() <= a_max + 1e-9
    assert np.abs(np.diff(a) / dt).max() <= j_max * (1 + 1e-6)
    assert sample(duration + 1.0)[1] == 0.0 and sample(duration + 1.0)[2] == 0.0
    assert abs(sample(duration)[1]) < 1e-9 and abs(sample(duration)[2]) < 1e-9
    if a0 == 0.0:
        speed = abs(v0)
        expected = speed / a_max + a_max / j_max if speed >= a_max**2 / j_max else 2.0 * np.sqrt(speed / j_max)
        assert duration == pytest.approx(expected, rel=1e-12)


def test_same_inputs_give_identical_outputs(plan):
    contacts = upcoming_contacts(plan).get
    logs = [closed_loop(plan, HybridController(plan.robot, upcoming_contact=contacts), 2.0, 0.6) for _ in range(2)]
    for key in ("tau_cmd", "q", "force_n"):
        assert np.array_equal(logs[0][key], logs[1][key]), key
    # and a reset controller replays the same sequence
    controller = HybridController(plan.robot, upcoming_contact=contacts)
    measurement = Measurement(0.0, logs[0]["q"][0], logs[0]["qd"][0], logs[0]["wrench"][0])
    reference = ReferenceGenerator(plan)(2.0)
    first = controller.compute(0.0, measurement, reference)
    controller.compute(0.001, measurement, reference)
    controller.reset()
    assert np.array_equal(controller.compute(0.0, measurement, reference), first)


def test_compiled_model_pieces_match_pinocchio():
    R = casadi.SX.sym("R", 3, 3)
    log = casadi.Function("log3", [R], [log3(R)])
    v, a = casadi.SX.sym("v", 6), casadi.SX.sym("a", 6)
    regressor = casadi.Function("Y", [v, a], [body_wrench_regressor(v, a)])
    rng = np.random.default_rng(0)
    for angle in (0.0, 1e-9, 1e-5, 0.3, 2.0, np.pi - 1e-3):
        axis = rng.normal(size=3)
        rotation = pin.exp3(axis / np.linalg.norm(axis) * angle)
        np.testing.assert_allclose(np.array(log(rotation)).ravel(), pin.log3(rotation), atol=1e-9)
    for _ in range(5):
        vv, aa = rng.normal(size=6), rng.normal(size=6)
        expected = pin.bodyRegressor(pin.Motion(vv), pin.Motion(aa))
        np.testing.assert_allclose(np.array(regressor(vv, aa)), expected, atol=1e-12)


def test_joint_limits_become_qdd_bounds_that_a_planned_stop_satisfies():
    limit = JointPositionLimit(np.array([-1.0]), np.array([1.0]), horizon=0.1)
    velocity = JointVelocityLimit(np.array([2.0]), horizon=0.02)
    q, qd = casadi.SX.sym("q"), casadi.SX.sym("qd")
    terms = type("T", (), {"q": q, "qd": qd})()

    def bounds(lim):
        c = lim.compute_qp_inequalities(terms)
        f = casadi.Function("f", [q, qd] + [p.symbol for p in lim.parameters], [c.lower, c.upper])
        return lambda x, v: [float(b) for b in f(x, v, *[p.value for p in lim.parameters])]

    position_bounds, velocity_bounds = bounds(limit), bounds(velocity)
    for distance, speed in [(0.5, 1.0), (0.05, 1.0), (0.01, 0.3)]:
        upper = position_bounds(1.0 - distance, speed)[1]
        stop = -(speed**2) / (2 * distance)  # braking to rest exactly at the limit
        assert stop <= upper + 1e-9
        lower, upper = velocity_bounds(1.0 - distance, speed)
        assert lower < 0.0 < upper


class PythonOsqp:
    """OSQP's Python interface on recorded QPs of the controller (same sparsity, settings)."""

    def __init__(self, data, settings: dict, setup):
        self.data = data
        P, A = data.matrices(setup)
        self.solver = osqp.OSQP()
        self.solver.setup(P, setup.q, A, setup.l, setup.u, **settings)

    def solve(self, snapshot, start=None):
        s = snapshot
        self.solver.update(q=s.q, l=s.l, u=s.u, Px=s.Px, Ax=s.Ax)
        if start is not None:
            self.solver.warm_start(x=start[0], y=start[1])
        result = self.solver.solve(raise_error=False)
        return np.array(result.x), np.array(result.y), int(result.info.iter), int(result.info.status_val)


def recorded_qps(plan, duration: float):
    """The QPs, solutions and iterations of a closed-loop run of the hybrid controller from t = 0."""
    controller = Recorder(HybridController(plan.robot, upcoming_contact=upcoming_contacts(plan).get))
    closed_loop(plan, controller, 0.0, duration)
    return controller.controller, [step[3] for step in controller.steps]


def test_the_predicted_warm_start_needs_fewer_iterations_for_the_same_torques(plan):
    """The C step's QPs of free motion, impact and contact, solved by OSQP's Python interface
    from the last solution alone (OSQP's warm start) and to 1e-10 (the reference): the step,
    starting from the extrapolated last two solutions, needs fewer iterations and its torques
    are as close to the reference as the tolerance allows."""
    load = next(s for s in plan.segments if s.name == "load_force")
    controller, recorded = recorded_qps(plan, load.t_end + 0.3)
    data = controller.qp_data
    setup = data.setup_data(controller.code.equality_rows)
    plain = PythonOsqp(data, osqp_settings(QpSettings()), setup)
    exact = PythonOsqp(data, osqp_settings(QpSettings(eps_abs=1e-10, eps_rel=1e-10, max_iter=100000,
                                                      check_termination=1, scaling=10)), setup)  # fmt: skip
    n = plan.robot.nq
    predicted_iterations, plain_iterations, errors = [], [], []
    for solution in recorded:
        x, _, _, status = exact.solve(solution.snapshot)
        assert solution.solved and status == osqp.SolverStatus.OSQP_SOLVED
        plain_iterations.append(plain.solve(solution.snapshot)[2])
        predicted_iterations.append(solution.iterations)
        errors.append(np.abs(solution.tau - x[n:]).max() / np.abs(x[n:]).max())
    errors = np.array(errors)
    mean_predicted, mean_plain = np.mean(predicted_iterations), np.mean(plain_iterations)
    print(
        f"iterations: predicted {mean_predicted:.2f}, plain {mean_plain:.2f} (mean of {len(recorded)}); "
        f"torque error against 1e-10: p99 {np.percentile(errors, 99):.1e}, max {errors.max():.1e}"
    )
    assert mean_predicted <= 0.7 * mean_plain
    assert np.percentile(errors, 99) <= 1e-4 and np.median(errors) <= 1e-5


def test_the_step_runs_osqps_iterations_on_its_qp_data(plan):
    """OSQP's Python interface, set up with the data the step's solver was generated from and
    fed the step's QPs with the start 2 s1 - s0 computed here: the same iterations, status
    and solution as the C step (the embedded solver is OSQP's own code)."""
    controller, recorded = recorded_qps(plan, 0.3)
    data = controller.qp_data
    python = PythonOsqp(data, osqp_settings(controller.settings.qp), controller.qp_data.setup_data(
        controller.code.equality_rows))  # fmt: skip
    history = []
    n = plan.robot.nq
    for k, solution in enumerate(recorded):
        start = None if len(history) < 2 else tuple(2.0 * b - a for a, b in zip(*history))
        x, y, iterations, status = python.solve(solution.snapshot, start)
        assert iterations == solution.iterations and status == solution.status, k
        np.testing.assert_allclose(x[n:], solution.tau, rtol=0, atol=1e-9 * np.abs(x[n:]).max())
        history = (history + [(x, y)])[-2:]
    assert np.median([s.iterations for s in recorded]) <= 6


def test_the_qps_of_fast_joint_moves_converge_in_tens_of_iterations():
    """In the billet transfer's fast joint moves (velocity and torque bounds near) a single
    Ruiz pass left the QP ill-scaled: the 99th percentile of the moves' solves took 254
    iterations and one reached the 1000-iteration cap. The default equilibration (five passes)
    keeps them to tens of iterations, with a worst case well clear of the cap."""
    import forgepath as fp

    plan = fp.plan("scenarios/billet_transfer.yaml")
    moves = [s.index for s in plan.segments if s.kind == "move"]
    result = fp.simulate(None, "hybrid", plan=plan)
    iterations = result.log.controller_info["qp_iterations"][np.isin(result.log["segment"], moves)]
    assert iterations.size > 500
    assert np.percentile(iterations, 99) <= 100, np.percentile(iterations, 99)
    assert iterations.max() < QpSettings().max_iter / 2, iterations.max()
    assert result.metrics["failed_solves"] == 0
