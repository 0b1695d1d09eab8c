"""Where a protective stop takes the arm, checked by `plan` (control/hybrid/stop_envelope.py):
the braking against its closed form, the dense check against coal on a fine resampling, and
plans whose stops would leave a joint's range or hit the cell, refused, then confirmed in
MuJoCo by asking the simulated controller for that very stop."""

from __future__ import annotations

import json
import math
import subprocess
import sys

import numpy as np
import pinocchio as pin
import pytest
from joint_paths import numeric_tool_speeds
from sim_helpers import swing_text

import forgepath as fp
from forgepath.control import faults as F
from forgepath.control.hybrid.controller import HybridController
from forgepath.control.hybrid.fallback import FallbackSettings, stop_limits
from forgepath.control.hybrid.stop_envelope import Braking
from forgepath.planning.collision.task import task_checker
from forgepath.scenario import ScenarioError, parse_scenario
from forgepath.simulate import safety_problems


def _swing(end_deg: float, post_deg: float | None = None, name: str = "swing.yaml"):
    """J1 swings from 0 to `end_deg` at full speed; with `post_deg`, a 30 mm sphere sits where the
    TCP would be at J1 = post_deg (past the end: the plan never goes there)."""
    text = swing_text(end_deg)
    if post_deg is not None:
        robot = fp.plan(parse_scenario(text, name), check_collisions=False).robot
        data = robot.model.createData()
        pin.framesForwardKinematics(robot.model, data, np.radians([post_deg, 0, 0, 0, 90, 0]))
        c = data.oMf[robot.tool_frame_id].translation
        text += ("obstacles:\n  post:\n    type: sphere\n    radius: 30 mm\n"
                 f"    pose: {{position: [{c[0]:.5f} m, {c[1]:.5f} m, {c[2]:.5f} m], rpy: [0 deg, 0 deg, 0 deg]}}\n")  # fmt: skip
    return parse_scenario(text, name)


@pytest.fixture(scope="module")
def deburr():
    return fp.plan("scenarios/deburr_casting.yaml")


def test_a_braking_from_cruise_matches_its_closed_form(deburr):
    """From v0 at a0 = 0: jerk to -a, hold, jerk back, T = v0 / a + a / j (v0 >= a^2 / j), or
    without the hold to the peak sqrt(v0 j), T = 2 sqrt(v0 / j); by symmetry the distance is
    v0 T / 2. Within the limits all along, at rest at the end."""
    robot = deburr.robot
    limits = stop_limits(robot, FallbackSettings())
    library = HybridController(robot).binding.lib
    v0 = np.array([1.5, -1.0, 2.0, 0.5, -3.0, 4.0])
    q0 = np.linspace(-0.2, 0.3, 6)
    braking = Braking(library, q0, v0, np.zeros(6), limits)
    a, j, v = limits[1], limits[2], np.abs(v0)
    held = v >= a**2 / j
    assert held.any() and not held.all()  # both shapes
    duration = np.where(held, v / a + a / j, 2 * np.sqrt(v / j))
    assert braking.duration == pytest.approx(duration.max(), rel=1e-9)
    t = np.linspace(0.0, braking.duration, 4001)
    q, qd, qdd = braking.sample(t)
    np.testing.assert_allclose(q[-1] - q0, v0 * duration / 2, rtol=1e-9, atol=1e-12)
    assert np.all(np.abs(qdd) <= a * (1 + 1e-9)) and np.abs(qd[-1]).max() < 1e-12
    jerk = np.diff(qdd, axis=0) / np.diff(t)[:, None]
    assert np.all(np.abs(jerk) <= j * (1 + 1e-6))
    np.testing.assert_allclose(np.gradient(q, t, axis=0)[1:-1], qd[1:-1], atol=2e-3)  # consistent samples


def test_the_deburring_plans_stops_keep_their_room_by_a_fine_resampling(deburr):
    stops = deburr.stops
    assert stops is not None and not stops.problems()
    assert stops.stops > 300 and 0 < stops.dense < stops.stops
    assert stops.required <= stops.min_clearance < 0.05
    assert deburr.summary()["protective_stops"]["stops_checked"] == stops.stops
    assert len(stops.start_times) == stops.dense and stops.clearances.min() == stops.min_clearance  # clearance.png's
    # the stop that came closest, braked again and sampled every 0.1 ms, measured by coal
    checker = task_checker(deburr.task)
    segment = next(s for s in deburr.segments if s.name == stops.segment)
    checker.carry(deburr.task.carried[deburr.segments.index(segment)])
    q, qd, qdd = deburr.trajectory.sample(np.array([stops.time]))
    braking = Braking(HybridController(deburr.robot).binding.lib, q[0], qd[0], qdd[0],
                      stop_limits(deburr.robot, FallbackSettings()))  # fmt: skip
    path, _, _ = braking.sample(np.arange(0.0, braking.duration, 1e-4))
    pair = checker.model.pair_bodies.index((stops.body_a, stops.body_b)) if (stops.body_a, stops.body_b) in \
        checker.model.pair_bodies else checker.model.pair_bodies.index((stops.body_b, stops.body_a))  # fmt: skip
    distances = [checker.pair_distances(x, [pair])[0] for x in path]
    assert min(distances) == pytest.approx(stops.min_clearance, abs=2e-4)


def test_a_swing_that_ends_short_of_a_joint_stop_is_refused_and_its_stop_does_run_into_it():
    scenario = _swing(184.0, name="short_of_the_stop.yaml")  # J1's range ends at 185 deg
    with pytest.raises(ScenarioError, match=r"short_of_the_stop.yaml:\d+: segments\[0\]: a protective stop at t = "
                       r"[\d.]+ s would brake joint 1 [\d.]+ deg past its range; slow the segment down"):  # fmt: skip
        fp.plan(scenario)
    plan = fp.plan(scenario, allow_collisions=True)
    stops = plan.stops
    assert stops.overrun_joint == 0 and math.degrees(stops.joint_overrun) > 5.0
    assert fp.plan(_swing(150.0)).stops.joint_overrun < 0  # a swing that ends with room stops within it
    # MuJoCo: the controller asked for that stop there runs J1 into its range's end
    res = fp.simulate(None, plan=plan, duration=stops.overrun_time + 0.8, faults=[F.StopRequest(at=stops.overrun_time)])
    assert res.log["q"][:, 0].max() > plan.robot.limits.position_max[0]
    assert any("joint limit violations" in p for p in safety_problems(res))


def test_a_post_past_the_end_of_a_swing_is_hit_by_its_stop_and_the_plan_is_refused(tmp_path):
    scenario = _swing(60.0, post_deg=66.0, name="post.yaml")
    with pytest.raises(ScenarioError, match=r"a protective stop at t = [\d.]+ s \(segment 'swing'\) would make tool "
                       r"and obstacle post collide \([\d.]+ mm deep\) while the arm brakes"):  # fmt: skip
        fp.plan(scenario)
    plan = fp.plan(scenario, allow_collisions=True)
    assert plan.clearance.collision_free  # the plan itself keeps its clearance
    assert plan.stops.min_clearance < 0 and {plan.stops.body_a, plan.stops.body_b} == {"tool", "obstacle post"}
    assert fp.plan(_swing(60.0, post_deg=90.0)).stops.problems() == []  # farther off: the stops keep clear
    res = fp.simulate(None, plan=plan, duration=plan.stops.time + 0.8, faults=[F.StopRequest(at=plan.stops.time)])
    contacts = res.metrics.get("unplanned_contacts", [])
    assert any("obstacle_post" in c["bodies"] for c in contacts), contacts


def test_press_tending_timed_without_jerk_limits_is_refused_for_a_stop_that_hits_the_ram():
    """Found by this check: TOPP-RA's plan swings the preform to the chute at its torque limits;
    braked from there (the stop takes away an acceleration beyond its own at the jerk limit), the
    tool runs into the press's ram. The jerk-limited plan (as shipped) keeps its stops clear."""
    with pytest.raises(ScenarioError, match=r"segment 'over_chute'\) would make payload preform and obstacle ram "
                       r"collide"):  # fmt: skip
        fp.plan("scenarios/press_tending.yaml", jerk_limited=False)
    plan = fp.plan("scenarios/press_tending.yaml", jerk_limited=False, allow_collisions=True)
    at = plan.stops.time + 0.01  # MuJoCo's tool body is the planner's tool and preform together
    res = fp.simulate(None, plan=plan, duration=at + 0.6, faults=[F.StopRequest(at=at)])
    assert any("obstacle_ram" in c["bodies"] for c in res.metrics.get("unplanned_contacts", []))


@pytest.fixture(scope="module")
def billet_allowed():
    return fp.plan("scenarios/billet_transfer.yaml", allow_collisions=True)


def test_a_gentler_stop_than_the_plans_check_is_checked_again_and_refused(billet_allowed):
    # billet transfer keeps 10.07 mm while braking at the default fraction 0.5; braking at
    # 0.35, a stop 0.29 s into the first move runs the wrist into the furnace's side wall
    plan = fp.plan("scenarios/billet_transfer.yaml")
    assert not plan.stops.problems()
    gentle = {"fallback": {"stop_acceleration_fraction": 0.35}}
    with pytest.raises(ScenarioError, match=r"segments\[0\].*furnace_side_wall_right collide.*"
                                            r"stop_acceleration_fraction 0\.35"):  # fmt: skip
        fp.simulate(None, plan=plan, duration=0.01, **gentle)
    # MuJoCo, a plan allowed to collide: that stop hits the wall; at the plan's fraction it does not
    at = 0.29
    for options, hits in ((gentle, True), ({}, False)):
        res = fp.simulate(None, plan=billet_allowed, duration=at + 1.0, faults=[F.StopRequest(at=at)], **options)
        walls = [
            c for c in res.metrics.get("unplanned_contacts", ()) if "obstacle_furnace_side_wall_right" in c["bodies"]
        ]
        assert bool(walls) == hits, (options, res.metrics.get("unplanned_contacts"))
        assert not hits or walls[0]["peak_force_N"] > 1e3
    assert res.plan.stops is billet_allowed.stops  # the default limits: not checked again


def test_a_firmer_stop_is_checked_again_with_its_own_limits(billet_allowed):
    firm = fp.simulate(None, plan=billet_allowed, duration=0.01, fallback={"stop_acceleration_fraction": 0.8})
    plan_stops, stops = billet_allowed.stops, firm.plan.stops
    ratio = stops.stop_acceleration / plan_stops.stop_acceleration
    assert ratio == pytest.approx(np.full(len(ratio), 0.8 / 0.5))
    assert stops.stops == plan_stops.stops and stops.braking_time < plan_stops.braking_time
    # the farthest braking joint (J1, 43 deg) brakes shorter; a joint caught decelerating harder
    # than either limit (J2) need not
    assert stops.braking_distance.max() < 0.9 * plan_stops.braking_distance.max()
    assert not stops.problems()


def _peak_tool_speed(plan, segment) -> float:
    """m/s, the segment's peak TCP speed by numeric Pinocchio at 1 ms."""
    t = np.arange(segment.t_start, segment.t_end, 1e-3)
    q, qd, _ = plan.trajectory.sample(t)
    return float(numeric_tool_speeds(plan.robot, q, qd)[0].max())


def test_press_tending_without_jerk_limits_is_slowed_until_no_stop_hits_the_ram():
    fast = fp.plan("scenarios/press_tending.yaml", jerk_limited=False, allow_collisions=True)
    labels: list[str] = []
    plan = fp.plan("scenarios/press_tending.yaml", jerk_limited=False, slow_for_stops=True,
                   progress=lambda done, total, what: labels.append(what))  # fmt: skip
    assert [s.name for s in plan.slowed] == ["over_chute"], plan.slowed
    # the second pass's progress says it is one, and why
    second = labels[labels.index("planned") + 1 :]
    assert second and all(label.endswith("(pass 2, over_chute slowed for its stops)") for label in second), labels
    assert "preform and obstacle ram collide" in plan.slowed[0].problem
    assert not plan.stops.problems() and plan.summary()["within_limits"]
    assert plan.summary()["slowed_for_stops"][0]["segment"] == "over_chute"
    chute = next(s for s in plan.segments if s.name == "over_chute")
    fast_chute = next(s for s in fast.segments if s.name == "over_chute")
    peak = _peak_tool_speed(plan, chute)
    assert peak <= plan.slowed[0].linear * (1 + 1e-6)
    assert plan.slowed[0].linear == pytest.approx(0.8 * _peak_tool_speed(fast, fast_chute), rel=2e-3)
    # MuJoCo: stops asked for every 10 ms of the slowed move's last 40 % (where the fast one's hit)
    starts = np.arange(chute.t_start + 0.6 * (chute.t_end - chute.t_start), chute.t_end, 0.01)
    for at in starts:
        res = fp.simulate(None, plan=plan, duration=float(at) + 0.6, faults=[F.StopRequest(at=float(at))])
        assert not any("obstacle_ram" in c["bodies"] for c in res.metrics.get("unplanned_contacts", [])), at


def test_a_swing_short_of_its_joint_stop_is_slowed_until_its_stops_stay_in_range(tmp_path):
    path = tmp_path / "short_of_the_stop.yaml"
    path.write_text(swing_text(184.0))
    out = tmp_path / "plan"
    done = subprocess.run([sys.executable, "-m", "forgepath", "plan", str(path), "-o", str(out), "--slow-for-stops",
                           "-q"], capture_output=True, text=True)  # fmt: skip
    assert done.returncode == 0, done.stderr
    assert "slowed for its protective stops: segment 'swing' to" in done.stdout
    summary = json.loads((out / "summary.json").read_text())
    assert len(summary["slowed_for_stops"]) >= 2 and summary["protective_stops"]["joint_range_margin_deg"] > 0
    plan = fp.plan(path, slow_for_stops=True)
    assert len(plan.slowed) == len(summary["slowed_for_stops"]) and plan.stops.joint_overrun < 0
    # MuJoCo: the stop that came closest to the range's end stays inside it
    res = fp.simulate(None, plan=plan, duration=plan.stops.overrun_time + 1.5,
                      faults=[F.StopRequest(at=plan.stops.overrun_time)])  # fmt: skip
    assert res.log["q"][:, 0].max() < plan.robot.limits.position_max[0]
    assert not any("joint limit" in p for p in safety_problems(res))
