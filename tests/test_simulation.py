"""The closed loop: time steps, measurement delay and noise, NaN and saturation handling,
payload changes seen by the wrist sensor, determinism, metrics and ``forgepath.simulate``.

Short stretches (1-2 s) of the deburring plan, tracked by the test's own joint PD + gravity
compensation (``sim_helpers``), so the loop is tested independently of forgepath's controllers.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pinocchio as pin
import pytest
from sim_helpers import JointPDGravity, PlanJointReference, deburr_plan

import forgepath as fp
import forgepath.robots as fr
from forgepath.control import registry
from forgepath.control.cell.cell import build_cell
from forgepath.control.simulation.log import SimulationLog
from forgepath.control.simulation.loop import SimulationSettings, run
from forgepath.control.simulation.metrics import compute_metrics, force_overshoot_pct

GRAVITY = np.array([0.0, 0.0, -9.81])


@pytest.fixture(scope="module")
def plan():
    return deburr_plan()


@pytest.fixture(scope="module")
def cell(plan):
    return build_cell(plan.robot, plan.scenario.surfaces)


def _run(plan, cell, controller=None, duration=1.0, settings=SimulationSettings(), **kwargs) -> SimulationLog:
    controller = JointPDGravity(plan.robot) if controller is None else controller
    kwargs.setdefault("payload_schedule", plan.trajectory.payload)
    return run(cell, controller, PlanJointReference(plan), duration, settings, **kwargs)


def _hold_reference(plan):
    """Stand still at the plan's start (the plan's reference at t = 0, at any time)."""
    at_start = PlanJointReference(plan)(0.0)
    return lambda t: dataclasses.replace(at_start, t=t)


def _deterministic(log: SimulationLog) -> dict[str, np.ndarray]:
    return {key: log[key] for key in log.keys() if key not in log.wall_clock_keys}


# --- settings and time steps ------------------------------------------------------------


def test_physics_step_is_at_most_1ms_and_the_control_period_a_multiple_of_it(plan, cell):
    with pytest.raises(ValueError, match="physics_dt"):
        SimulationSettings(physics_dt=0.002)
    with pytest.raises(ValueError, match="multiple"):
        SimulationSettings(physics_dt=0.001, control_dt=0.0015)
    with pytest.raises(ValueError, match="delay_samples"):
        SimulationSettings(delay_samples=-1)
    settings = SimulationSettings(physics_dt=0.0005, control_dt=0.002)
    log = _run(plan, cell, duration=0.5, settings=settings)
    assert cell.model.opt.timestep == 0.0005
    assert len(log) == 250
    np.testing.assert_allclose(np.diff(log["t"]), 0.002)
    assert abs(cell.time - 0.5) < 1e-9  # 4 physics steps per control step
    assert log.diverged_at is None


def test_logged_tool_pose_is_mujocos_and_matches_forward_kinematics(plan, cell):
    log = _run(plan, cell, duration=0.5)
    data = plan.robot.model.createData()
    for k in range(0, len(log), 50):
        pin.framesForwardKinematics(plan.robot.model, data, log["q"][k])
        np.testing.assert_allclose(log["tool_pos"][k], data.oMf[plan.robot.tool_frame_id].translation, atol=1e-9)
        np.testing.assert_allclose(log["tool_rot"][k], data.oMf[plan.robot.tool_frame_id].rotation, atol=1e-9)
    assert log["tool_pos"].shape == (500, 3) and log["tool_rot"].shape == (500, 3, 3)
    assert np.max(np.linalg.norm(log["tool_pos"] - log["tool_pos_ref"], axis=1)) < 0.1  # it does track


# --- measurement: delay and noise -------------------------------------------------------


def test_one_sample_delay_delivers_the_previous_sample(plan, cell):
    undelayed, delayed = JointPDGravity(plan.robot), JointPDGravity(plan.robot)
    log0 = _run(plan, cell, undelayed, duration=0.3, settings=SimulationSettings(delay_samples=0))
    log1 = _run(plan, cell, delayed, duration=0.3, settings=SimulationSettings(delay_samples=1))
    q_seen0 = np.array([m.q for m in undelayed.seen])
    q_seen1 = np.array([m.q for m in delayed.seen])
    np.testing.assert_array_equal(q_seen0, log0["q"])
    np.testing.assert_array_equal(q_seen1[1:], log1["q"][:-1])  # one control period old
    np.testing.assert_array_equal(q_seen1[0], log1["q"][0])  # nothing older at the start
    wrench_seen1 = np.array([m.wrench for m in delayed.seen])
    np.testing.assert_array_equal(wrench_seen1[1:], log1["wrench_true"][:-1])
    assert [m.t for m in delayed.seen][1:] == pytest.approx(list(log1["t"][:-1]))
    assert not np.array_equal(log0["q"], log1["q"])  # and the delay changes the closed loop


def test_noise_is_seeded_reproducible_and_of_the_given_size(plan, cell):
    settings = SimulationSettings(noise_q=1e-4, noise_qd=2e-3, noise_wrench=(1.5, 0.05), seed=5)
    a = _run(plan, cell, duration=1.0, settings=settings)
    b = _run(plan, cell, duration=1.0, settings=settings)
    c = _run(plan, cell, duration=1.0, settings=dataclasses.replace(settings, seed=6))
    np.testing.assert_array_equal(a["q_meas"], b["q_meas"])
    np.testing.assert_array_equal(a["wrench"], b["wrench"])
    assert not np.array_equal(a["q_meas"], c["q_meas"])
    noise = {
        "q": (a["q_meas"] - a["q"]).std(),
        "qd": (a["qd_meas"] - a["qd"]).std(),
        "force": (a["wrench"] - a["wrench_true"])[:, :3].std(),
        "torque": (a["wrench"] - a["wrench_true"])[:, 3:].std(),
    }
    assert noise == pytest.approx({"q": 1e-4, "qd": 2e-3, "force": 1.5, "torque": 0.05}, rel=0.05)
    noiseless = _run(plan, cell, duration=0.2)
    np.testing.assert_array_equal(noiseless["q_meas"], noiseless["q"])


def test_same_scenario_and_seed_give_identical_logs(plan):
    settings = SimulationSettings(noise_q=1e-5, noise_qd=1e-4, noise_wrench=0.5, delay_samples=1, seed=3)
    # Separate cells: nothing carried over from one run to the next.
    a = _run(plan, build_cell(plan.robot, plan.scenario.surfaces), duration=1.0, settings=settings)
    b = _run(plan, build_cell(plan.robot, plan.scenario.surfaces), duration=1.0, settings=settings)
    assert a.keys() == b.keys() and a.wall_clock_keys == ["step_us"]
    for key, value in _deterministic(a).items():
        np.testing.assert_array_equal(value, b[key], err_msg=key)


# --- commands: NaN, saturation, controller info -----------------------------------------


class Faulty(JointPDGravity):
    """PD + gravity that returns NaN (or inf) torques on the given steps and reports info."""

    def __init__(self, robot, bad_steps, value=np.nan):
        super().__init__(robot)
        self.bad_steps = set(bad_steps)
        self.value = value
        self.k = 0

    def compute(self, t, measurement, reference):
        tau = super().compute(t, measurement, reference)
        bad = self.k in self.bad_steps
        self.last_info = {"qp_solve_us": 10.0 + self.k % 7, "fallback": bad, "mode": "free", "iterations": 3,
                          "contact_force": np.array([0.0, 0.0, self.k]), "step_us": -1.0}  # fmt: skip
        self.k += 1
        if bad:
            tau = tau.copy()
            tau[self.k % 6] = self.value
        return tau


def test_nan_torques_never_reach_mujoco(plan, cell):
    bad = list(range(100, 160)) + [300, 301, 450]
    sent = []  # MuJoCo's controls as each step finds them: what the step before sent

    class Watched(Faulty):
        def compute(self, t, measurement, reference):
            sent.append(cell.data.ctrl.copy())
            return super().compute(t, measurement, reference)

    log = _run(plan, cell, Watched(plan.robot, bad), duration=0.6)
    sent.append(cell.data.ctrl.copy())
    assert len(sent) == 601 and np.all(np.isfinite(sent))  # the reset's, then each step's
    ctrl = np.array(sent)[1:][:, cell.actuator_ids]  # (steps, n): what each step sent
    finite = ~log["nan_hold"]
    np.testing.assert_allclose(ctrl[finite] * cell.gear, log["tau_cmd"][finite], rtol=1e-12)
    assert np.flatnonzero(log["nan_hold"]).tolist() == bad
    assert np.all(np.isnan(log["tau_cmd"][bad]).any(axis=1))  # the log keeps what was commanded
    assert np.all(np.isfinite(log["tau"])) and np.all(np.isfinite(log["q"]))
    assert log.diverged_at is None
    # The hold brakes: the arm, at up to 3.8 rad/s when the commands fail, nearly stops in 60 ms.
    assert np.max(np.abs(log["qd"][159])) < 0.1 * np.max(np.abs(log["qd"][100]))
    infinite = _run(plan, cell, Faulty(plan.robot, [50], value=np.inf), duration=0.1)
    assert np.flatnonzero(infinite["nan_hold"]).tolist() == [50]


def test_commands_beyond_table1_saturate_and_are_counted(plan, cell):
    class Overdrive(JointPDGravity):
        def compute(self, t, measurement, reference):
            tau = super().compute(t, measurement, reference)
            if 0.2 <= t < 0.22:
                tau = tau.copy()
                tau[1] = 3.0 * plan.robot.limits.torque_max[1]
            return tau

    log = run(cell, Overdrive(plan.robot), _hold_reference(plan), 0.5, payload_schedule=plan.trajectory.payload)
    saturated = log["saturated"]
    assert np.flatnonzero(saturated.any(axis=1)).tolist() == list(range(200, 220))
    assert np.all(saturated[200:220, 1])
    np.testing.assert_allclose(log["tau"][200:220, 1], plan.robot.limits.torque_max[1])
    unsaturated = ~log["saturated"].any(axis=1)
    np.testing.assert_allclose(log["tau"][unsaturated], log["tau_cmd"][unsaturated], atol=1e-9)
    metrics = compute_metrics(log, plan.robot, plan.segments)
    assert metrics["torque_saturation_s"] == pytest.approx(0.02)


def test_controller_info_is_logged_and_summarised(plan, cell):
    log = _run(plan, cell, Faulty(plan.robot, [20]), duration=0.2)
    assert set(log.controller_info) == {"qp_solve_us", "fallback", "iterations", "contact_force", "step_us"}
    assert log["fallback"][20] == 1.0 and log["fallback"].sum() == 1.0  # numbers and bools, not strings
    np.testing.assert_array_equal(log["contact_force"][:, 2], np.arange(200))  # arrays keep their shape
    # The controller's own step_us does not hide the loop's measurement of compute().
    assert np.all(log["step_us"] > 0) and np.all(log.controller_info["step_us"] == -1.0)
    assert log.keys().count("step_us") == 1
    metrics = compute_metrics(log, plan.robot, plan.segments)
    assert metrics["qp_solve_us_p50"] == pytest.approx(np.percentile(10.0 + np.arange(200) % 7, 50))
    assert 10.0 <= metrics["qp_solve_us_p99"] <= 16.0
    assert metrics["step_us_p99"] > 0 and metrics["realtime_factor"] > 0
    plain = compute_metrics(_run(plan, cell, duration=0.1), plan.robot, plan.segments)
    assert np.isnan(plain["qp_solve_us_p50"]) and np.isnan(plain["qp_solve_us_p99"])


# --- payload: attach, pour, detach --------------------------------------------------------


def test_wrist_sensor_follows_attach_pour_and_detach(plan, cell):
    """Holding still, the F/T force is the carried weight: it steps at attach and detach and
    falls with the mass while pouring (the schedule is what plan.trajectory.payload gives)."""
    ladle = fr.Payload(mass=25.0, com=(0.05, 0.12, 0.0), inertia=np.diag([0.28, 0.28, 0.37]))

    def schedule(t):
        t = np.asarray(t)
        mass = np.where(t < 0.3, 0.0, np.where(t < 0.8, 25.0, 25.0 - 17.0 * np.clip((t - 0.8) / 0.6, 0, 1)))
        mass = np.where(t >= 1.7, 0.0, mass)
        return np.array([ladle.dynamic_parameters() * (m / 25.0) for m in mass])  # inertia scales with mass

    q_hold = plan.trajectory.sample(np.array([0.0]))[0][0]
    hold = _hold_reference(plan)

    def reference(t):
        return dataclasses.replace(hold(t), payload=schedule(np.array([t]))[0])

    log = run(cell, JointPDGravity(plan.robot), reference, 2.0, payload_schedule=schedule)
    _, sensor_rot = cell.sensor_pose()
    force_world = np.einsum("ij,nj->ni", sensor_rot, log["wrench_true"][:, :3])
    expected = np.outer(schedule(log["t"])[:, 0], GRAVITY)
    np.testing.assert_allclose(log["payload_mass"], schedule(log["t"])[:, 0])
    held = np.zeros(len(log), dtype=bool)
    for start, end in [(0.1, 0.3), (0.5, 0.8), (1.0, 1.4), (1.5, 1.7), (1.9, 2.0)]:
        held |= (log["t"] >= start) & (log["t"] < end)
    # Steady phases (slow mass change while pouring): within 1.5 % of the largest weight.
    assert np.max(np.abs(force_world[held] - expected[held])) < 0.015 * 25.0 * 9.81
    # The reading jumps in the very sample the payload appears or goes; not by the full
    # weight, since the arm, still under the previous torque, starts to sag (or rise) with it.
    attach, detach = int(round(0.3 / log.control_dt)), int(round(1.7 / log.control_dt))
    assert force_world[attach, 2] - force_world[attach - 1, 2] < -0.5 * 25.0 * 9.81
    assert force_world[detach, 2] - force_world[detach - 1, 2] > 0.5 * 8.0 * 9.81
    assert np.max(np.abs(log["q"] - q_hold)) < 0.01


def test_plan_payload_is_carried(plan, cell):
    log = _run(plan, cell, duration=0.2)
    np.testing.assert_allclose(log["payload_mass"], 6.0)  # the deburring spindle
    # At t = 0 the arm is at rest and held: the sensor reads the spindle's weight alone.
    assert np.linalg.norm(log["wrench_true"][0, :3]) == pytest.approx(6.0 * 9.81, rel=1e-9)


# --- metrics -------------------------------------------------------------------------------


def _synthetic_log(n=100) -> SimulationLog:
    t = np.arange(n) * 0.001
    rot = np.repeat(np.eye(3)[None], n, axis=0)
    angle = np.radians(2.0)
    rot_actual = rot.copy()
    rot_actual[:, :2, :2] = [[np.cos(angle), -np.sin(angle)], [np.sin(angle), np.cos(angle)]]
    pos_ref = np.zeros((n, 3))
    pos = pos_ref + [0.003, 0.0, -0.004]  # 3 mm tangential, 4 mm into the surface
    contact = t >= 0.05
    normal = np.where(contact[:, None], [0.0, 0.0, 1.0], 0.0)
    force_ref = np.where(contact, 100.0, 0.0)
    force_ref = np.where(t >= 0.09, 100.0 - 50.0 * (t - 0.09) / 0.01, force_ref)  # unloading at the end
    force = force_ref + np.where(np.isclose(t, 0.06), 20.0, 0.0) + np.where(t > 0.09, 30.0, 0.0)  # lags it
    arrays = dict(
        t=t, q=np.zeros((n, 6)), segment=np.where(t < 0.02, 0, 1), tool_pos=pos, tool_pos_ref=pos_ref,
        tool_rot=rot_actual, tool_rot_ref=rot, contact_ref=contact, contact_normal_ref=normal, force_n=force,
        force_n_ref=force_ref, saturated=np.zeros((n, 6), dtype=bool), nan_hold=np.zeros(n, dtype=bool),
        step_us=np.full(n, 5.0),
    )  # fmt: skip
    return SimulationLog(arrays, control_dt=0.001, realtime_factor=2.0)


def test_metrics_count_tangential_error_in_contact_and_the_overshoot(plan):
    segments = [dataclasses.replace(plan.segments[0], index=0, kind="move"),
                dataclasses.replace(plan.segments[1], index=1, kind="line")]  # fmt: skip
    metrics = compute_metrics(_synthetic_log(), plan.robot, segments)
    # Steps 20-49 free (5 mm error), 50-99 in contact (3 mm tangential only); steps 0-19 a move.
    assert metrics["max_position_error_mm"] == pytest.approx(5.0)
    assert metrics["rms_position_error_mm"] == pytest.approx(np.sqrt((30 * 25 + 50 * 9) / 80))
    assert metrics["rms_orientation_error_deg"] == pytest.approx(2.0)
    assert metrics["force_overshoot_pct"] == pytest.approx(20.0)  # the lag while unloading is no overshoot
    assert metrics["rms_force_error_N"] == pytest.approx(np.sqrt((400 + 9 * 900) / 50))
    assert metrics["joint_limit_violations"] == 0 and metrics["torque_saturation_s"] == 0.0


def test_a_force_coming_down_to_a_lower_setpoint_is_no_overshoot_and_one_past_it_is():
    """150 -> 60 N between two segments: the force's way down (150 N against 60 N) is lag,
    not the 60 % the old rule read; above the 60 N once it has reached it counts."""
    k = np.arange(100)
    reference = np.where((k >= 30) & (k < 60), 60.0, 150.0)
    force = reference.copy()
    force[30:40] = 150.0 - 9.0 * (k[30:40] - 30)  # lags the step down: 150 ... 69 N, 60 N at 40
    force[50] = 60.0 + 6.0  # past the lower setpoint: 4 % of the phase's 150 N
    force[70] = 150.0 + 3.0  # past the upper one: 2 %
    log = SimulationLog({"t": k * 1e-3, "contact_ref": np.ones(100, dtype=bool), "force_n_ref": reference,
                         "force_n": force}, control_dt=1e-3)  # fmt: skip
    assert force_overshoot_pct(log) == pytest.approx(4.0)
    force[50] = 60.0
    assert force_overshoot_pct(log) == pytest.approx(2.0)
    force[36] = 60.0 - 1.0  # reached (from above) before the lag's end: 150 - 9*7 = 87 N past it is over
    assert force_overshoot_pct(log) == pytest.approx(100.0 * (150.0 - 9.0 * 7 - 60.0) / 150.0)


# --- public API ----------------------------------------------------------------------------


def test_simulate_runs_a_controller_object_and_passes_overrides(plan):
    result = fp.simulate(None, controller=JointPDGravity(plan.robot), plan=plan, seed=4, duration=1.0,
                         noise_q=1e-5, delay_samples=1, control_dt=0.002)  # fmt: skip
    assert result.plan is plan and result.robot is plan.robot
    assert result.settings.seed == 4 and result.settings.delay_samples == 1 and len(result.log) == 500
    for key in ("rms_position_error_mm", "max_position_error_mm", "rms_orientation_error_deg", "rms_force_error_N",
                "force_overshoot_pct", "torque_saturation_s", "joint_limit_violations", "qp_solve_us_p50",
                "qp_solve_us_p99", "step_us_p99", "realtime_factor"):  # fmt: skip
        assert key in result.metrics
    again = fp.simulate(None, controller=JointPDGravity(plan.robot), plan=plan, seed=4, duration=1.0,
                        noise_q=1e-5, delay_samples=1, control_dt=0.002)  # fmt: skip
    for key, value in _deterministic(result.log).items():
        np.testing.assert_array_equal(value, again.log[key], err_msg=key)
    with pytest.raises(TypeError, match="gain"):
        fp.simulate(None, controller=JointPDGravity(plan.robot), plan=plan, duration=0.1, gain=3.0)


def test_simulate_takes_a_plan_as_its_first_argument_and_names_a_wrong_one(plan):
    result = fp.simulate(plan, controller=JointPDGravity(plan.robot), duration=0.05)
    assert result.plan is plan and len(result.log) == 50
    with pytest.raises(ValueError, match="give the plan once"):
        fp.simulate(plan, plan=plan, duration=0.05)
    with pytest.raises(TypeError, match="not Robot"):
        fp.simulate(plan.robot, duration=0.05)
    with pytest.raises(ValueError, match="plan is of scenario 'deburr_casting', not 'billet_transfer'"):
        fp.export_c("scenarios/billet_transfer.yaml", "unused", plan=plan)


def test_the_path_error_plot_draws_what_the_metrics_count_and_apart_what_they_leave_out(plan):
    """The working-path figure's first error line is the metric's error (its max is
    max_position_error_mm); the joint moves and the press along the contact normal are drawn
    apart, so that the figure and the table agree (3.5 s: a move, the approach and the press)."""
    from forgepath.simulation_output import cartesian_path_figure

    result = fp.simulate(None, "hybrid", plan=plan, duration=3.5)
    counted, moves, along_normal = cartesian_path_figure(result, "test").axes[1].lines
    assert np.nanmax(counted.get_ydata()) == pytest.approx(result.metrics["max_position_error_mm"], rel=1e-12)
    steps = len(result.log)
    assert np.isfinite(counted.get_ydata()).sum() + np.isfinite(moves.get_ydata()).sum() == steps
    assert np.isfinite(moves.get_ydata()).any()  # the plan starts with a joint move
    pressed = result.log["contact_ref"] & (result.log["force_n"] > 100.0)
    stiffness = plan.scenario.surfaces["workpiece"].stiffness
    np.testing.assert_allclose(  # the press is F / k_e deep, where the metrics do not look
        np.asarray(along_normal.get_ydata())[pressed],
        1e3 * result.log["force_n"][pressed] / stiffness,
        rtol=0.05,
        atol=0.02,
    )


def test_simulate_resolves_controller_names_through_the_registry(plan, monkeypatch):
    monkeypatch.setattr(registry, "CONTROLLERS", dict(registry.CONTROLLERS))
    received = {}

    @registry.register("test_pd")
    def make(plan_, options):
        received.update(options)
        return JointPDGravity(plan_.robot, **options)

    result = fp.simulate(None, controller="test_pd", plan=plan, duration=0.2, kp=(3e4,) * 6, friction=0.0)
    assert received == {"kp": (3e4,) * 6}  # friction is a cell option, not the controller's
    assert len(result.log) == 200
    with pytest.raises(KeyError, match="unknown controller 'no_such'"):
        fp.simulate(None, controller="no_such", plan=plan, duration=0.1)


def test_log_saves_every_array(plan, cell, tmp_path):
    log = _run(plan, cell, Faulty(plan.robot, []), duration=0.05)
    saved = np.load(log.save(tmp_path / "new" / "log.npz"))  # its folder is made
    assert [p.name for p in (tmp_path / "new").iterdir()] == ["log.npz"]  # nothing partial beside it
    for key in log.arrays:
        np.testing.assert_array_equal(saved[key], log[key])
    np.testing.assert_array_equal(saved["info.qp_solve_us"], log["qp_solve_us"])
    assert list(saved["surface_names"]) == list(plan.scenario.surfaces)


def test_a_stiff_die_the_plan_presses_gets_a_physics_step_whose_plate_is_light(plan):
    # 4 k dt^2 <= 10 kg with f = 1 / (4 pi dt); nothing changes up to 2.5e6 N/m
    from forgepath.control.cell.scene import CellOptions, stiff_surface_step

    assert stiff_surface_step(1e5, 1e-3) is None and stiff_surface_step(2.5e6, 1e-3) is None
    for k, n in ((1e7, 2), (1e8, 7), (1e9, 20)):
        dt, f = stiff_surface_step(k, 1e-3)
        assert dt == pytest.approx(1e-3 / n) and f == pytest.approx(1.0 / (4.0 * np.pi * dt))
        assert CellOptions(surface_frequency_hz=f).plate_mass(k) <= 10.0 + 1e-9 < 4.0 * k * (1e-3 / (n - 1)) ** 2
    # the deburring scenario's fixture (5e6 N/m) is never pressed: its step stays 1 ms
    assert max(s.stiffness for s in plan.task.surfaces.values()) > 2.5e6
    result = fp.simulate(None, plan=plan, duration=0.01)
    assert result.settings.physics_dt == 1e-3 and result.cell_options.surface_frequency_hz == 80.0
    given = fp.simulate(None, plan=plan, duration=0.01, physics_dt=5e-4)
    assert given.settings.physics_dt == 5e-4
