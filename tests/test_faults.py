"""Fault injection (issue 14): each fault does what it says in the simulated physics or in the
measurement, runs are deterministic, and the scenario's `faults:` section loads and converts.

Real MuJoCo, short runs of a joint PD + gravity controller (tests/sim_helpers.py) holding or
slowly moving the deburring tool near the workpiece; no mocks.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
from sim_helpers import JointPDGravity, PlanJointReference, deburr_plan, solve_tcp_pose, tcp_pose

from forgepath.control import faults as F
from forgepath.control.cell.cell import build_cell
from forgepath.control.cell.scene import TIP_GEOM
from forgepath.control.cell.signals import Reference
from forgepath.control.simulation.loop import SimulationSettings, run
from forgepath.control.simulation.metrics import compute_metrics

WALL_CLOCK = ("step_us",)


@pytest.fixture(scope="module")
def plan():
    return deburr_plan()


@pytest.fixture(scope="module")
def spindle(plan):
    return plan.trajectory.payload(np.array([0.0]))[0]


@pytest.fixture(scope="module")
def touch(plan):
    """Joint positions with the TCP on the workpiece (start of the force loading)."""
    load_force = next(s for s in plan.segments if s.name == "load_force")
    return plan.trajectory.sample(np.array([load_force.t_start]))[0][0]


def _q_at(plan, touch, height: float) -> np.ndarray:
    """Joints with the TCP `height` (m) above its touching pose (negative: pressed in)."""
    pose = tcp_pose(plan.robot, touch)
    return solve_tcp_pose(plan.robot, pin.SE3(pose.rotation, pose.translation + [0.0, 0.0, height]), touch)


class JointLine:
    """reference(t): joints going linearly from `q0` to `q1` over `duration` (s), then held; the
    plan's payload (the 6 kg spindle) all along."""

    def __init__(self, q0, q1, duration, payload):
        self.q0, self.q1, self.duration, self.payload = np.asarray(q0), np.asarray(q1), duration, payload

    def __call__(self, t: float) -> Reference:
        s = min(t / self.duration, 1.0) if self.duration > 0 else 1.0
        q = self.q0 + s * (self.q1 - self.q0)
        qd = (self.q1 - self.q0) / self.duration if 0 < s < 1 else np.zeros(len(q))
        zero = np.zeros(len(q))
        return Reference(t, q, qd, zero, np.zeros(3), np.eye(3), np.zeros(6), np.zeros(6), None, self.payload, 0)


class Recording(JointPDGravity):
    """The test PD, remembering the payload mass the reference gives it."""

    def __init__(self, robot):
        super().__init__(robot)
        self.planned_mass: list[float] = []

    def compute(self, t, measurement, reference):
        self.planned_mass.append(float(reference.payload[0]))
        return super().compute(t, measurement, reference)


def _run(plan, reference, duration, faults=(), obstacles=(), settings=SimulationSettings(), controller=None,
         initial_q=None):  # fmt: skip
    cell = build_cell(plan.robot, plan.surfaces, obstacles=obstacles)
    controller = controller or JointPDGravity(plan.robot)
    schedule = getattr(reference, "payload", None)
    schedule = plan.trajectory.payload if schedule is None else (lambda t: np.tile(reference.payload, (len(t), 1)))
    log = run(cell, controller, reference, duration, settings, initial_q=initial_q, faults=faults,
              payload_schedule=schedule)  # fmt: skip
    return log, cell


@pytest.fixture(scope="module")
def pressing(plan, touch, spindle):
    """Hold the TCP 3 mm into the workpiece (it presses with ~100 N)."""
    return JointLine(touch, _q_at(plan, touch, -3e-3), 0.1, spindle)


def _window(log, start, end):
    t = log["t"]
    return (t >= start - 1e-9) & (t < end - 1e-9)


# --- the surface ---------------------------------------------------------------------------


def test_a_removed_surface_carries_no_more_force(plan, touch, pressing):
    fault = F.SurfaceRemoved(surface="workpiece", at=0.4)
    log, cell = _run(plan, pressing, 0.6, [fault], initial_q=touch)
    before, after = _window(log, 0.3, 0.4), _window(log, 0.401, 0.6)
    assert np.min(log["force_n"][before]) > 50.0
    assert np.all(log["force_n"][after] == 0.0) and not log["in_contact"][after].any()
    np.testing.assert_array_equal(log["fault_active"][:, 0], log["t"] >= 0.4)
    assert cell.model.geom_conaffinity[cell.model.geom("surface_workpiece_geom").id] == 0


def test_a_surface_moved_up_3_mm_is_touched_3_mm_earlier(plan, touch, spindle):
    """The tool comes down at 10 mm/s from 8 mm above; the contact begins 3 mm higher."""
    down = JointLine(_q_at(plan, touch, 8e-3), _q_at(plan, touch, -2e-3), 1.0, spindle)
    first_contact = []
    for faults in ((), [F.SurfaceMoved(surface="workpiece", offset=(0.0, 0.0, 3e-3))]):
        log, _ = _run(plan, down, 1.0, faults)
        k = int(np.argmax(log["in_contact"]))
        assert log["in_contact"][k]
        first_contact.append(log["tool_pos"][k, 2])
    assert first_contact[1] - first_contact[0] == pytest.approx(3e-3, abs=0.2e-3)


def test_a_surface_moved_at_t_moves_then(plan, touch, pressing):
    fault = F.SurfaceMoved(surface="workpiece", offset=(0.0, 0.0, -10e-3), at=0.3)  # falls 10 mm: contact lost
    log, _ = _run(plan, pressing, 0.5, [fault], initial_q=touch)
    assert np.min(log["force_n"][_window(log, 0.2, 0.3)]) > 50.0
    assert np.all(log["force_n"][_window(log, 0.31, 0.5)] == 0.0)


def test_a_stiffness_spike_makes_the_force_jump_and_then_recede(plan, touch, pressing):
    fault = F.StiffnessChange(surface="workpiece", factor=3.0, at=0.4, duration=0.1)
    log, cell = _run(plan, pressing, 0.7, [fault], initial_q=touch)
    force, (k0, k1) = log["force_n"], np.flatnonzero(np.diff(_window(log, 0.4, 0.5).astype(int))) + 1
    # The plate is pressed in by x: its force k_e x becomes 3 k_e x at once, and back at the end
    # (the PD-held arm yields in between).
    assert force[k0] == pytest.approx(3.0 * force[k0 - 1], rel=0.01) and force[k0 - 1] > 50.0
    assert force[k1] == pytest.approx(force[k1 - 1] / 3.0, rel=0.01)
    assert np.mean(force[k0:k1]) > 1.3 * force[k0 - 1]
    np.testing.assert_array_equal(log["fault_active"][:, 0], _window(log, 0.4, 0.5))
    assert cell.surface_stiffness("workpiece") == pytest.approx(1e5)  # back to k_e after the window


def test_a_stiffness_change_over_a_region_acts_only_where_the_tip_is(plan, touch, pressing):
    tcp = tcp_pose(plan.robot, touch).translation
    here = F.StiffnessChange(surface="workpiece", factor=3.0, center=tuple(tcp), radius=0.01, at=0.3)
    elsewhere = F.StiffnessChange(surface="workpiece", factor=3.0, center=tuple(tcp + [0.1, 0, 0]), radius=0.01, at=0.3)
    log, _ = _run(plan, pressing, 0.5, [here, elsewhere], initial_q=touch)
    assert log["fault_active"][_window(log, 0.3, 0.5), 0].all() and not log["fault_active"][:, 1].any()
    k0 = int(np.argmax(log["t"] >= 0.3 - 1e-9))
    assert log["force_n"][k0] == pytest.approx(3.0 * log["force_n"][k0 - 1], rel=0.01)


# --- the F/T sensor ------------------------------------------------------------------------

NOISY = SimulationSettings(noise_wrench=(1.0, 0.05), seed=4)


def test_a_frozen_ft_sensor_repeats_its_last_reading(plan, touch, pressing):
    log, _ = _run(plan, pressing, 0.5, [F.FTFreeze(at=0.2, duration=0.1)], settings=NOISY, initial_q=touch)
    window = _window(log, 0.2, 0.3)
    last = np.flatnonzero(window)[0] - 1
    np.testing.assert_array_equal(log["wrench"][window], np.tile(log["wrench"][last], (window.sum(), 1)))
    after = log["wrench"][_window(log, 0.3, 0.5)]
    assert len(np.unique(after[:, 2])) == len(after)  # fresh noisy readings again


@pytest.mark.parametrize("value", ["nan", "zero"])
def test_an_ft_dropout_delivers_nan_or_zeros(plan, touch, pressing, value):
    log, _ = _run(plan, pressing, 0.4, [F.FTDropout(at=0.2, duration=0.1, value=value)], initial_q=touch)
    window = _window(log, 0.2, 0.3)
    dropped = log["wrench"][window]
    assert np.isnan(dropped).all() if value == "nan" else np.array_equal(dropped, np.zeros_like(dropped))
    np.testing.assert_array_equal(log["wrench"][~window], log["wrench_true"][~window])
    assert log["wrench_true"][window, 2].min() != 0.0


def test_an_ft_bias_drifts_at_its_rate_then_stays(plan, touch, pressing):
    rate = (0.0, 0.0, 5.0, 0.0, 0.2, 0.0)  # N/s, N m/s
    log, _ = _run(plan, pressing, 0.6, [F.FTBiasDrift(rate=rate, at=0.2, duration=0.3)], initial_q=touch)
    bias = log["wrench"] - log["wrench_true"]
    window = _window(log, 0.2, 0.5)
    slopes = np.polyfit(log["t"][window], bias[window], 1)[0]
    np.testing.assert_allclose(slopes, rate, atol=1e-9)
    np.testing.assert_allclose(bias[_window(log, 0.5, 0.6)], np.tile(np.multiply(rate, 0.3), (100, 1)), atol=1e-9)
    assert not bias[log["t"] < 0.2].any()


# --- encoders and delay --------------------------------------------------------------------


def test_an_encoder_noise_burst_has_its_std_in_its_window_only(plan, touch, pressing):
    burst = F.EncoderNoiseBurst(std=1e-3, at=0.1, duration=0.3)
    log, _ = _run(plan, pressing, 0.5, [burst], initial_q=touch)
    error = log["q_meas"] - log["q"]
    window = _window(log, 0.1, 0.4)
    assert np.std(error[window]) == pytest.approx(1e-3, rel=0.08)
    assert abs(np.mean(error[window])) < 2e-4
    assert not error[~window].any()


def test_an_encoder_jump_offsets_one_joint(plan, touch, pressing):
    jump = F.EncoderJump(joint=1, offset=0.002, at=0.2, duration=0.1)
    log, _ = _run(plan, pressing, 0.4, [jump], initial_q=touch)
    error = log["q_meas"] - log["q"]
    window = _window(log, 0.2, 0.3)
    np.testing.assert_allclose(error[window, 1], 0.002, atol=1e-15)
    assert not np.delete(error, 1, axis=1).any() and not error[~window].any()


def test_extra_delay_lags_the_measurement_by_its_samples(plan):
    """During the approach move (fast joint motion): q_meas(k) = q(k - 1 - 3) in the window."""
    log, _ = _run(plan, PlanJointReference(plan), 0.3, [F.ExtraDelay(samples=3, at=0.1, duration=0.1)],
                  settings=SimulationSettings(delay_samples=1))  # fmt: skip
    q, q_meas = log["q"], log["q_meas"]
    for k in range(len(log)):
        lag = 4 if 0.1 - 1e-9 <= log["t"][k] < 0.2 - 1e-9 else 1
        np.testing.assert_array_equal(q_meas[k], q[max(k - lag, 0)])
    assert np.abs(q[150] - q[146]).max() > 1e-5  # the lag is visible: the arm moves


# --- the payload ---------------------------------------------------------------------------


def test_a_dropped_payload_changes_the_true_wrench_not_the_controllers_schedule(plan, touch, spindle):
    hold = JointLine(_q_at(plan, touch, 0.05), _q_at(plan, touch, 0.05), 0.0, spindle)  # 50 mm above: free
    controller = Recording(plan.robot)
    log, cell = _run(plan, hold, 0.5, [F.PayloadDrop(at=0.3)], controller=controller, initial_q=hold.q0)
    weight = float(spindle[0]) * 9.81
    before, after = log["wrench_true"][_window(log, 0.25, 0.3)], log["wrench_true"][_window(log, 0.45, 0.5)]
    assert np.linalg.norm(before[:, :3], axis=1).mean() == pytest.approx(weight, rel=0.02)
    assert np.linalg.norm(after[:, :3], axis=1).max() < 0.02 * weight
    np.testing.assert_array_equal(log["payload_mass"], np.where(log["t"] >= 0.3, 0.0, spindle[0]))
    assert controller.planned_mass == [pytest.approx(spindle[0])] * len(log)  # told nothing
    assert cell.payload[0] == 0.0


def test_a_payload_slip_moves_its_centre_of_mass(spindle):
    shift = (0.01, -0.02, 0.05)
    slipped = F.PayloadSlip(shift=shift, at=0.0).apply(spindle[None, :])[0]
    before = pin.Inertia.FromDynamicParameters(spindle)
    expected = pin.Inertia(before.mass, before.lever + shift, before.inertia).toDynamicParameters()
    np.testing.assert_allclose(slipped, expected, atol=1e-12)


# --- an obstacle the plan does not know ----------------------------------------------------


def test_an_unplanned_obstacle_is_hit_by_the_tool(plan, touch, spindle):
    """The tool comes down 30 mm from 50 mm above the workpiece onto a sphere whose top is
    20 mm below its start: contact with the tip appears, force on the obstacle, none before."""
    start = tcp_pose(plan.robot, _q_at(plan, touch, 0.05)).translation
    sphere = F.UnplannedObstacle(name="bolt", shape="sphere", size=(0.01,), position=tuple(start - [0, 0, 0.03]))
    down = JointLine(_q_at(plan, touch, 0.05), _q_at(plan, touch, 0.02), 1.0, spindle)
    log, cell = _run(plan, down, 1.0, [sphere], obstacles=[sphere], initial_q=down.q0)
    hit = np.flatnonzero(log["obstacle_force_n"] > 0.0)
    assert hit.size and log["tool_pos"][hit[0], 2] == pytest.approx(start[2] - 0.02, abs=1e-3)
    assert np.max(log["obstacle_force_n"]) > 50.0 and not log["in_contact"].any()
    cell.forward()
    assert ("bolt", TIP_GEOM) in cell.obstacle_contacts()
    metrics = compute_metrics(log, plan.robot, plan.segments)
    assert metrics["max_obstacle_force_N"] > 50.0 and metrics["faults"][0]["kind"] == "unplanned_obstacle"


def test_an_unplanned_obstacle_collides_with_every_colliding_geom_and_no_surface(plan):
    obstacle = F.UnplannedObstacle(name="box", shape="box", size=(0.1, 0.1, 0.1), position=(2.0, 0.0, 0.5))
    cell = build_cell(plan.robot, plan.surfaces, obstacles=[obstacle])
    m = cell.model
    box = m.geom("unplanned_box_geom").id
    surfaces = {m.geom(f"surface_{n}_geom").id for n in plan.surfaces}
    for g in range(m.ngeom):
        collides = bool((m.geom_contype[g] & m.geom_conaffinity[box]) or (m.geom_contype[box] & m.geom_conaffinity[g]))
        assert collides == (m.geom_contype[g] != 0 and g not in surfaces and g != box), m.geom(g).name
    assert m.geom_contype[m.geom(TIP_GEOM).id] != 0


def test_an_obstacle_fault_needs_the_obstacle_in_the_cell(plan, spindle, touch):
    sphere = F.UnplannedObstacle(name="bolt", shape="sphere", size=(0.01,), position=(2.0, 0.0, 0.5))
    with pytest.raises(ValueError, match="build_cell"):
        _run(plan, JointLine(touch, touch, 0.0, spindle), 0.01, [sphere])
    with pytest.raises(ValueError, match="no surface 'die'"):
        _run(plan, JointLine(touch, touch, 0.0, spindle), 0.01, [F.SurfaceRemoved(surface="die")])


# --- determinism, records ------------------------------------------------------------------


def _faulty_run(plan, pressing, touch, seed):
    faults = [F.EncoderNoiseBurst(std=1e-4, at=0.05, duration=0.1), F.FTFreeze(at=0.1, duration=0.05),
              F.StiffnessChange(surface="workpiece", factor=2.0, at=0.12, duration=0.03)]  # fmt: skip
    settings = SimulationSettings(noise_q=1e-5, noise_wrench=0.5, seed=seed)
    return _run(plan, pressing, 0.2, faults, settings=settings, initial_q=touch)[0]


def test_the_same_seed_gives_the_same_log_and_another_seed_other_noise(plan, touch, pressing):
    a, b, c = (_faulty_run(plan, pressing, touch, seed) for seed in (3, 3, 4))
    assert set(a.keys()) == set(b.keys())
    for key in a.keys():
        if key not in WALL_CLOCK:
            np.testing.assert_array_equal(a[key], b[key], err_msg=key)
    burst = _window(a, 0.05, 0.15)
    assert not np.array_equal((a["q_meas"] - a["q"])[burst], (c["q_meas"] - c["q"])[burst])


def test_metrics_list_the_faults_with_their_times(plan, touch, pressing):
    log = _faulty_run(plan, pressing, touch, 0)
    report = compute_metrics(log, plan.robot, plan.segments)["faults"]
    assert [f["kind"] for f in report] == ["encoder_noise_burst", "ft_freeze", "stiffness_change"]
    assert report[1] | {} == report[1] and report[1]["at"] == 0.1 and report[1]["end"] == pytest.approx(0.15)
    assert report[1]["first_active_s"] == pytest.approx(0.1) and report[1]["active_s"] == pytest.approx(0.05)
    assert report[2]["factor"] == 2.0 and report[2]["surface"] == "workpiece"
    assert "faults" not in compute_metrics(_run(plan, pressing, 0.01, initial_q=touch)[0], plan.robot, plan.segments)


@pytest.mark.parametrize(
    "make, match",
    [
        (lambda: F.FTDropout(value="garbage"), "nan, zero"),
        (lambda: F.StiffnessChange(surface="w", factor=0.0), "factor"),
        (lambda: F.StiffnessChange(surface="w", factor=2.0, center=(0, 0, 0)), "radius"),
        (lambda: F.FTFreeze(at=-1.0), "at"),
        (lambda: F.ExtraDelay(samples=0), "samples"),
        (lambda: F.UnplannedObstacle(name="b", shape="box", size=(0.1,), position=(0, 0, 0)), "3 edge lengths"),
        (lambda: F.PayloadDrop(fraction_kept=1.0), "fraction_kept"),
    ],
)
def test_bad_fault_values_are_refused(make, match):
    with pytest.raises(ValueError, match=match):
        make()


# --- the scenario's faults: section and fp.simulate(faults=...) ----------------------------

FAULTS_YAML = """
faults:
  - {kind: ft_freeze, at: 2.0 s, duration: 0.5 s}
  - {kind: surface_moved, surface: workpiece, offset: [0 mm, 0 mm, 3 mm]}
  - {kind: stiffness_change, surface: workpiece, factor: 3, at: 3 s, duration: 50 ms, center: [1.1 m, -0.2 m, 0.6 m], radius: 10 mm}
  - {kind: ft_bias_drift, force_rate: [0 N/s, 0 N/s, 2 N/s], torque_rate: [0 N m/s, 0.1 N m/s, 0 N m/s], at: 1 s}
  - {kind: encoder_noise_burst, std: 0.01 deg, at: 1 s, duration: 0.2 s, joints: [1, 2]}
  - {kind: encoder_jump, joint: 3, offset: 0.05 deg, at: 4 s}
  - {kind: extra_delay, samples: 2, at: 2 s}
  - {kind: payload_drop, at: 5 s}
  - {kind: payload_slip, at: 5 s, shift: [0 mm, 0 mm, 20 mm]}
  - {kind: unplanned_obstacle, name: bolt, shape: sphere, radius: 20 mm, position: [1.0 m, 0 m, 0.9 m]}
  - {kind: ft_dropout, value: zero, at: 2 s, duration: 10 ms}
  - {kind: surface_removed, surface: workpiece, at: 20 s}
  - {kind: stop_request, at: 1500 ms}
"""


def _deburr_with(faults_yaml: str, path="scenarios/deburr_casting.yaml"):
    from forgepath.scenario import parse_scenario

    return parse_scenario(open("scenarios/deburr_casting.yaml").read() + faults_yaml, path)


def test_scenario_faults_load_convert_and_round_trip():
    from forgepath.scenario import parse_scenario
    from forgepath.simulate import _faults

    scenario = _deburr_with(FAULTS_YAML)
    again = parse_scenario(__import__("yaml").safe_dump(scenario.model_dump(mode="json", by_alias=True)), "dumped.yaml")
    assert again.faults == scenario.faults
    values = _faults(None, scenario, scenario.load_robot())
    assert [v.kind for v in values] == [spec.kind for spec in scenario.faults]
    assert values[1] == F.SurfaceMoved(surface="workpiece", offset=(0.0, 0.0, 0.003))
    assert values[3].rate == (0.0, 0.0, 2.0, 0.0, 0.1, 0.0)
    assert values[4].joints == (0, 1) and values[4].std == pytest.approx(np.radians(0.01))
    assert values[5].joint == 2 and values[7].fraction_kept == 0.0 and values[9].size == (0.02,)
    assert values[12] == F.StopRequest(at=1.5)


@pytest.mark.parametrize(
    "fault, match",
    [
        ("{kind: ft_frieze, at: 1 s}", "unknown kind 'ft_frieze'"),
        ("{kind: ft_freeze, at: 1}", "missing unit"),
        ("{kind: ft_freeze, at: 1 s, durration: 1 s}", "unknown key 'durration'"),
        ("{kind: ft_dropout, value: garbage}", "value"),
        ("{kind: stiffness_change, surface: workpiece, factor: 2, center: [1 m, 0 m, 0.6 m]}", "center' and 'radius"),
        ("{kind: unplanned_obstacle, name: b, shape: box, radius: 1 cm, position: [1 m, 0 m, 1 m]}", "needs 'size'"),
        ("{kind: extra_delay, samples: 0}", "samples"),
    ],
)
def test_a_bad_fault_is_one_line_naming_file_and_line(fault, match):
    from forgepath.scenario import ScenarioError

    lines = len(open("scenarios/deburr_casting.yaml").read().splitlines())
    with pytest.raises(ScenarioError, match=match) as error:
        _deburr_with(f"faults:\n  - {{kind: ft_freeze, at: 1 s}}\n  - {fault}\n", "cell.yaml")
    message = str(error.value)
    assert "\n" not in message and message.startswith("cell.yaml") and f":{lines + 3}" in message


def test_a_fault_on_an_unknown_surface_or_joint_points_at_its_line():
    from forgepath.scenario import ScenarioError
    from forgepath.simulate import _faults

    for fault, match in (("{kind: surface_removed, surface: die, at: 1 s}", "unknown surface 'die'"),
                         ("{kind: encoder_jump, joint: 7, offset: 1 deg}", "joint 7 does not exist")):  # fmt: skip
        scenario = _deburr_with(f"faults:\n  - {{kind: ft_freeze, at: 1 s}}\n  - {fault}\n", "cell.yaml")
        lines = len(open("scenarios/deburr_casting.yaml").read().splitlines())
        with pytest.raises(ScenarioError, match=match) as error:
            _faults(None, scenario, scenario.load_robot())
        assert f"cell.yaml:{lines + 3}" in str(error.value)


def test_fp_simulate_injects_api_faults_with_pid(plan):
    import forgepath as fp

    faults = [{"kind": "ft_dropout", "at": "0.1 s", "duration": "50 ms"}, F.EncoderJump(joint=0, offset=1e-3, at=0.2)]
    result = fp.simulate(None, controller="pid", plan=plan, duration=0.3, faults=faults)
    log = result.log
    assert np.isnan(log["wrench"][_window(log, 0.1, 0.15)]).all()
    np.testing.assert_allclose((log["q_meas"] - log["q"])[_window(log, 0.2, 0.3), 0], 1e-3, atol=1e-15)
    assert [f["kind"] for f in result.metrics["faults"]] == ["ft_dropout", "encoder_jump"]
    with pytest.raises(ValueError, match=r"faults\[0\]"):
        fp.simulate(None, controller="pid", plan=plan, duration=0.01, faults=[{"kind": "ft_freeze", "at": 1}])


def test_the_faults_call_python_only_where_they_change_something(plan):
    """The loop runs in C and calls the injector back only at the steps python_steps names:
    a cell fault where its activity changes, a regional stiffness change all through its
    window (its region follows the TCP), sensor faults while active and one step before (a
    freeze holds the sample taken before it); fault_active is known for every step anyway."""
    cell = build_cell(plan.robot, plan.surfaces)
    faults = [F.SurfaceMoved(surface="workpiece", offset=(0.0, 0.0, 0.001), at=0.2),
              F.StiffnessChange(surface="workpiece", factor=2.0, at=0.3, duration=0.05, center=(1.1, 0.0, 0.6),
                                radius=0.01),
              F.FTFreeze(at=0.5, duration=0.1), F.FTBiasDrift(rate=(0, 0, 1.0, 0, 0, 0), at=0.9),
              F.StopRequest(at=0.7)]  # fmt: skip
    injector = F.FaultInjector(faults, cell, seed=0, steps=1000, control_dt=0.001)
    on_cell, on_sensed = injector.python_steps()
    assert np.flatnonzero(injector.stop_requests()).tolist() == [700]  # once: the request's edge
    assert np.flatnonzero(on_cell).tolist() == [0, 200, *range(300, 351)]
    assert np.flatnonzero(on_sensed).tolist() == [*range(499, 600), *range(899, 1000)]
    active = injector.active
    assert active[:, 0].tolist() == [k >= 200 for k in range(1000)]
    assert np.flatnonzero(active[:, 2]).tolist() == list(range(500, 600))
    assert active[:, 3].tolist() == [k >= 900 for k in range(1000)]  # the drift's bias stays after it
