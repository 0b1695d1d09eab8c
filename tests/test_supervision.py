"""Supervision in the C step (issue 14): each rule's event, the protective stop (force relieved,
at rest within the stop's limits), the 20 kg unknown payload not tripping the collision rule,
and the exported library giving the same event at the same step on the logged inputs.

Real MuJoCo / OSQP; short runs of the deburring plan (planned without jerk limits)."""

from __future__ import annotations

import numpy as np
import pytest

import forgepath as fp
from forgepath.control import faults as F
from forgepath.control.cell.signals import Measurement
from forgepath.control.hybrid.controller import HybridSettings
from forgepath.control.hybrid.fallback import stop_limits
from forgepath.control.hybrid.step_status import EVENT_KINDS
from forgepath.controllers import build_controller
from forgepath.scenario import ScenarioError
from forgepath.simulate import safety_problems

SCENARIO = "scenarios/deburr_casting.yaml"
T = 4.0  # s: pressing on edge_front
EVENTS = {name: value for value, name in EVENT_KINDS.items()}  # its value by name (read from the C enum)


@pytest.fixture(scope="module")
def plan():
    return fp.plan(SCENARIO, jerk_limited=False)


def _event(log):
    k = np.flatnonzero(log["event"] > 0)
    return (None, None) if not k.size else (int(log["event"][k[0]]), k[0])


def _at_rest(log, after: float, plan) -> None:
    t, qd = log["t"], log["qd"]
    assert np.isfinite(log["tau_cmd"]).all() and np.isfinite(log["q"]).all()
    rest = t >= after
    assert rest.any()
    assert np.max(np.abs(qd[rest])) < 1e-2, np.max(np.abs(qd[rest]))
    assert np.all(np.abs(log["tau_cmd"]) <= np.asarray(plan.robot.limits.torque_max) * (1 + 1e-9))


def _run(plan, duration, faults=(), **options):
    return fp.simulate(None, plan=plan, duration=duration, faults=list(faults), **options)


@pytest.mark.parametrize(
    "label, faults, kind, within",
    [
        ("F/T NaN", [F.FTDropout(at=T, duration=0.1)], "ft_nonfinite", 0.006),
        ("encoder jump", [F.EncoderJump(joint=1, offset=2e-3, at=T)], "encoder_jump", 0.002),
        ("F/T dropout to zero", [F.FTDropout(at=T, duration=0.1, value="zero")], "ft_dropout", 0.012),
        ("F/T freeze", [F.FTFreeze(at=T, duration=0.5)], "ft_frozen", 0.012),
    ],
)
def test_sensor_faults_stop_the_arm(plan, label, faults, kind, within):
    res = _run(plan, T + 1.0, faults)
    log = res.log
    event, k = _event(log)
    assert event == EVENTS[kind], (label, event)
    reaction = log["t"][k] - T
    assert 0 <= reaction <= within, (label, reaction)
    # force relieved along the normal, then at rest
    after = log["t"] >= log["t"][k] + 0.1
    assert np.max(log["force_n"][after]) < 50.0, np.max(log["force_n"][after])
    _at_rest(log, log["t"][k] + 0.6, plan)
    # nothing pushes after a sensor fault: braking and retraction within the braking's own
    # acceleration limits (MuJoCo's velocities differenced against fallback.stop_limits)
    _, acceleration_max, _ = stop_limits(plan.robot, HybridSettings().fallback)
    stop = slice(k, k + 300)
    qdd = np.gradient(log["qd"][stop], log.control_dt, axis=0)
    assert np.all(np.abs(qdd).max(axis=0) <= acceleration_max), np.abs(qdd).max(axis=0) / acceleration_max
    assert len(log) == int(round((T + 1.0) / log.control_dt))
    m = res.metrics["protective_stop"]
    assert m["kind"] == kind and abs(m["t"] - log["t"][k]) < 1e-12


def test_an_out_of_range_reading_in_free_motion_is_not_compensated_by_the_stop(plan):
    # the wrist torque reading jumps to 10 kN m (20x the sensor's range) one period into the
    # run, in free motion: the stop must hold the arm with the payload it carried, not
    # press with the reading that raised it (which drove every joint into saturation and the
    # tool 0.9 m across the cell)
    jump = F.FTBiasDrift(rate=(0, 0, 0, 1e7, 0, 0), at=0.0, duration=0.001)
    res = _run(plan, 0.6, [jump])
    log = res.log
    event, k = _event(log)
    assert event == EVENTS["ft_range"] and log["event_index"][k] == 3 and log["t"][k] <= 0.002
    travel = np.linalg.norm(log["tool_pos"][k:] - log["tool_pos"][k], axis=1)
    assert np.max(travel) < 0.01, np.max(travel)
    _at_rest(log, 0.3, plan)


def test_a_drifting_reading_does_not_drive_the_arm_after_its_stop(plan):
    # a bias growing at 2 kN/s along z in free motion, within the sensor's range: no F/T event,
    # but the arm compensating it leaves its path, and a stop follows. The stop compensates the
    # payload the controller knows, not the reading, so the drift no longer drives the arm
    # (compensated, it went on 148 mm in the 0.66 s left, and never came to rest)
    drift = F.FTBiasDrift(rate=(0, 0, 2e3, 0, 0, 0), at=0.2)
    res = _run(plan, 2.0, [drift])
    log = res.log
    event, k = _event(log)
    assert event is not None and log["t"][k] > 0.2
    travel = np.linalg.norm(log["tool_pos"][k:] - log["tool_pos"][k], axis=1)
    assert np.max(travel) < 0.005, np.max(travel)
    _at_rest(log, log["t"][k] + 0.5, plan)


def _press_without_jerk_limits():
    """Press tending timed by TOPP-RA alone (quick to plan). Its swing to the chute at 4.5 s
    is refused as planned, a stop there would brake the tool into the ram
    (test_stop_envelope.py); these runs stop well before it."""
    return fp.plan("scenarios/press_tending.yaml", jerk_limited=False, allow_collisions=True)


def test_a_stop_holding_a_payload_heavier_than_the_one_carried_comes_to_rest():
    # press tending: the 12 kg preform slips out of the tongs at 1.2 s, and an encoder jump
    # stops the arm at 1.5 s, while the controller still holds the preform it was told of
    # (known_payload) or had estimated. The stop compensates the payload's model at the
    # acceleration it commands; at the measured one (filtered, a period late) the model's
    # inertia fed that acceleration back, and the wrist oscillated, growing to 4.4 rad/s within
    # the second (the tool went 36 mm)
    press = _press_without_jerk_limits()
    faults = [F.PayloadDrop(at=1.2), F.EncoderJump(joint=1, offset=3e-3, at=1.5)]
    for known in (True, False):
        log = _run(press, 2.6, faults, known_payload=known).log
        event, k = _event(log)
        assert event == EVENTS["encoder_jump"] and abs(log["t"][k] - 1.5) < 1e-9
        travel = np.linalg.norm(log["tool_pos"][k:] - log["tool_pos"][k], axis=1)
        assert np.max(travel) < 0.01, (known, np.max(travel))  # the model's 12 kg lift it 7.5 mm
        _at_rest(log, 2.0, press)


def test_a_reading_drifting_within_the_payload_estimates_warm_up_does_not_drive_the_arm():
    # press tending: the F/T reading drifts at 20 kN/s along z from 0.2 s, before the payload
    # estimate has warmed up (nothing else tells the payload then). The joint torque residual
    # (whose model holds the reading) catches it as a collision; the stop then holds the
    # prior's payload, not the reading, which drove the tool 0.76 m on and 21 kN into the press
    press = _press_without_jerk_limits()
    log = _run(press, 1.2, [F.FTBiasDrift(rate=(0, 0, 2e4, 0, 0, 0), at=0.2)]).log
    event, k = _event(log)
    assert event == EVENTS["collision"] and log["event_index"][k] >= 0 and log["t"][k] < 0.5
    travel = np.linalg.norm(log["tool_pos"][k:] - log["tool_pos"][k], axis=1)
    assert np.max(travel) < 0.1, np.max(travel)  # 57 mm: the reflex's give along the residual
    assert not np.any(log["unplanned_contact_force_n"] > 0)
    _at_rest(log, log["t"][k] + 0.6, press)


@pytest.fixture(scope="module")
def billet_plans():
    return {jerk: fp.plan("scenarios/billet_transfer.yaml", jerk_limited=jerk) for jerk in (True, False)}


def _between(log, start: float, end: float) -> float:
    """The largest joint speed (rad/s) over [start, end] s."""
    window = (log["t"] >= start) & (log["t"] <= end)
    assert window.any()
    return float(np.max(np.abs(log["qd"][window])))


def test_a_pick_that_comes_due_during_a_stop_does_not_hand_the_stop_a_drifting_reading(billet_plans):
    # billet transfer: the reading drifts at 2 kN/s from 0.18 s; the arm, compensating it,
    # leaves its path, and the tracking rule stops it at 1.34 s, before the tongs close on the
    # billet (1.40 s in the plan). That pick restarted the payload estimate's warm-up, so the
    # stop went back to compensating the reading, and the drift pushed the tongs 0.23 m on
    # into the furnace's back wall (1967 N). Since, the stop halts the cell's program, so the
    # pick is not made and the controller not told of it (tests/test_program_halt.py); a pick
    # the cell tells it of in a stop is the ladle's case below
    # (the model-error and payload-mismatch rules, which hold the payload's model, are off: this
    # is the stop of any event that believes the reading)
    off = {"supervision": {"model_error_fraction": 0.0, "payload_mismatch_time": 0.0}}
    log = _run(billet_plans[True], 3.2, [F.FTBiasDrift(rate=(0, 0, 2e3, 0, 0, 0), at=0.18)], **off).log
    event, k = _event(log)
    assert event == EVENTS["tracking"] and 1.3 < log["t"][k] < 1.4
    travel = np.linalg.norm(log["tool_pos"][k:] - log["tool_pos"][k], axis=1)
    assert np.max(travel) < 0.005, np.max(travel)
    assert not np.any(log["unplanned_contact_force_n"] > 0)
    assert _between(log, log["t"][k] + 0.3, 3.2) < 1e-2


def test_a_stop_before_the_warm_up_holds_the_reading_it_had_when_the_arm_came_to_rest(billet_plans):
    # the same drift from 0.5 s on the plan without jerk limits: the tracking stop comes at
    # 1.58 s while the billet is carried, 0.26 s after the pick restarted the estimate's
    # warm-up, so the stop compensates the reading. Live, the drift went on pushing the held
    # arm (0.07 rad/s 1.4 s later, never at rest); its joint torques held once the arm has
    # settled, the arm rests. The plan opens the tongs at 2.28 s: the stop takes the reading
    # live again for 0.1 s (the billet leaves it), drift and all, and rests again
    off = {"supervision": {"model_error_fraction": 0.0, "payload_mismatch_time": 0.0}}  # (as above)
    log = _run(billet_plans[False], 3.0, [F.FTBiasDrift(rate=(0, 0, 2e3, 0, 0, 0), at=0.5)], **off).log
    event, k = _event(log)
    assert event == EVENTS["tracking"] and 1.5 < log["t"][k] < 1.7
    assert _between(log, 2.7, 3.0) < 1e-2
    assert not np.any(log["unplanned_contact_force_n"] > 0)


class _ToldOfEachPayload:
    """The hybrid controller, told by the cell of each payload change as it happens
    (``set_payload``), stop or not; without ``stopped``, so the loop's cell program does not
    halt with the stop (an operator filling a held ladle)."""

    def __init__(self, controller):
        self.controller, self.told = controller, None

    def reset(self):
        self.controller.reset()
        self.told = None

    def compute(self, t, measurement, reference):
        if self.told is not None and not np.array_equal(reference.payload, self.told):
            self.controller.set_payload(reference.payload)
        self.told = reference.payload
        return self.controller.compute(t, measurement, reference)

    @property
    def last_info(self):
        return self.controller.last_info


def test_a_stop_before_the_warm_up_takes_a_payload_set_while_it_holds():
    # ladle pouring: an encoder jump stops the arm at 0.2 s, before the estimate's warm-up,
    # and the ladle is filled (8 to 25 kg) from 1.67 s while it is held, the controller told.
    # The stop takes the reading live for a moment after each payload set, so the arm stays at
    # rest; holding the torque of the empty ladle, the wrist sank at 0.08 rad/s
    ladle = fp.plan("scenarios/ladle_pouring.yaml", jerk_limited=False)
    told = _ToldOfEachPayload(build_controller(ladle, "hybrid", {}))
    log = fp.simulate(None, plan=ladle, controller=told, duration=3.2,
                      faults=[F.EncoderJump(joint=1, offset=0.01, at=0.2)]).log  # fmt: skip
    event, k = _event(log)
    assert event == EVENTS["encoder_jump"] and log["t"][k] < 0.21
    assert log.program_halted_at is None and log["payload_mass"][-1] > 20.0  # filled while held
    assert _between(log, 1.0, 3.2) < 1e-3


def test_the_stops_estimated_payload_is_a_point_mass_as_numeric_pinocchio_gives_it(plan):
    """fpc_point_mass: the estimate's mass and first moments kept, its rotational inertia that
    of the mass alone at its centre (about the TCP): pinocchio.Inertia(m, c, 0)'s dynamic
    parameters. A mass not above zero is no payload."""
    import ctypes

    import pinocchio as pin

    from forgepath.control.hybrid.controller import HybridController

    lib = HybridController(plan.robot).binding.lib
    lib.fpc_point_mass.argtypes = [ctypes.c_void_p, ctypes.c_void_p]
    rng = np.random.default_rng(7)
    for m in (6.0, 0.3, 25.0):
        c = rng.uniform(-0.3, 0.3, 3)
        estimate = np.concatenate([[m], m * c, rng.normal(0.0, 0.1, 6)])  # inertia: anything, negative too
        out = np.zeros(10)
        lib.fpc_point_mass(estimate.ctypes.data, out.ctypes.data)
        expected = pin.Inertia(m, c, np.zeros((3, 3))).toDynamicParameters()
        np.testing.assert_allclose(out, expected, rtol=1e-12, atol=1e-15)
    for m in (0.0, -1.5):
        out = np.ones(10)
        lib.fpc_point_mass(np.array([m, 0.1, 0.2, 0.3, 1, 0, 1, 0, 0, 1.0]).ctypes.data, out.ctypes.data)
        assert np.all(out == 0.0)


def test_a_stop_on_an_estimate_with_a_negative_inertia_stays_stable():
    # ur10_deburr: the reading drifts at 100 N/s from 0.2 s, and the payload estimate, fitting
    # it, comes out with Izz = -0.09 kg m^2 about the TCP. The tool-collision rule stops the
    # arm while loading the force. Compensating that estimate at the commanded acceleration,
    # the stop spun joint 6 to 245 rad/s within 14 ms and threw the arm into the plate and the
    # stand (0.6 m, 1351 joint limit violations); as a point mass, it brakes and rests.
    # The approach at the speed that case had (its move's caps lifted: before the planner kept
    # a move's caps, it ran at full speed, 0.23 s; capped, 2.9 s, the drift's stop comes later
    # and elsewhere: bench/RESULTS.md, session 23)
    from forgepath.overrides import with_values

    fast = {"segments.approach.speed.linear": "10 m/s", "segments.approach.speed.angular": "3000 deg/s"}
    ur10 = fp.plan(with_values("scenarios/ur10_deburr.yaml", fast).scenario, jerk_limited=False)
    assert ur10.segments[0].t_end < 0.3
    # (payload_mismatch, which names the drift at 0.7 s and holds the model, off)
    log = _run(ur10, 2.4, [F.FTBiasDrift(rate=(0, 0, 100.0, 0, 0, 0), at=0.2)],
               supervision={"payload_mismatch_time": 0.0}).log  # fmt: skip
    event, k = _event(log)
    assert event == EVENTS["collision"] and 1.5 < log["t"][k] < 1.7
    travel = np.linalg.norm(log["tool_pos"][k:] - log["tool_pos"][k], axis=1)
    assert np.max(travel) < 0.02, np.max(travel)
    assert not np.any(log["unplanned_contact_force_n"] > 0)
    _at_rest(log, log["t"][k] + 0.5, ur10)


def test_a_stop_on_an_estimate_centred_metres_away_holds_the_plans_payload_instead():
    # ur10_deburr as shipped (its approach capped at 100 mm/s), the reading drifting at 100 N/s
    # from 0.2 s: the estimate, fitting it, put its 2 kg 9.8 m above the tool (19 kg m of first
    # moment). The model_error stop at 2.09 s compensated that as a point mass: joints 2-5 at
    # their torque limits from its first step, joint 6 at 48 rad/s, the tool 1.7 kN on the plate,
    # never at rest. An estimate centred beyond PAYLOAD_COM_RADIUS_MAX (1 m) is not compensated:
    # the plan's payload is
    ur10 = fp.plan("scenarios/ur10_deburr.yaml", jerk_limited=False)
    off = {"supervision": {"payload_mismatch_time": 0.0}}  # (which names the drift at 0.7 s)
    res = _run(ur10, 5.0, [F.FTBiasDrift(rate=(0, 0, 100.0, 0, 0, 0), at=0.2)], **off)
    log = res.log
    event, k = _event(log)
    assert event == EVENTS["model_error"] and 1.9 < log["t"][k] < 2.3
    estimate = res.controller.payload_estimate
    assert np.linalg.norm(estimate[1:4]) / estimate[0] > 1.0  # the case the rule is for
    assert not np.any(log["unplanned_contact_force_n"] > 0)
    assert np.abs(log["tau_cmd"][k:]).max(axis=0)[1] < 0.5 * ur10.robot.limits.torque_max[1]  # joint 2 not at its limit
    travel = np.linalg.norm(log["tool_pos"][k:] - log["tool_pos"][k], axis=1)
    assert np.max(travel) < 0.1, np.max(travel)
    _at_rest(log, log["t"][k] + 2.0, ur10)


@pytest.mark.parametrize("kept", [0.0, 0.5])
def test_a_payload_dropped_in_free_motion_stops_the_arm(billet_plans, kept):
    # billet transfer carries 20 kg from 1.40 s. Dropped at 1.8 s (or half of it broken off),
    # nothing else saw it: the arm takes the reading as it is and tracked on within 0.9 mm, the
    # estimator rejected every observation from then on (its estimate stuck at 16 kg), and the
    # run ended clean. The reading is now off the payload learnt by what was lost: m g
    at, plan = 1.8, billet_plans[True]
    res = _run(plan, 3.2, [F.PayloadDrop(at=at, fraction_kept=kept)])
    log = res.log
    event, k = _event(log)
    assert event == EVENTS["payload_mismatch"] and at < log["t"][k] <= at + 0.35, (event, log["t"][k])
    assert log["event_value"][k] == pytest.approx((1.0 - kept) * 20.0 * 9.81, rel=0.1)
    _at_rest(log, log["t"][k] + 0.6, plan)
    assert not np.any(log["unplanned_contact_force_n"] > 0)
    assert any("payload_mismatch" in p for p in safety_problems(res))


@pytest.mark.parametrize("rate", [200.0, 2e3])
def test_a_reading_drifting_off_the_payload_learnt_is_a_payload_mismatch(billet_plans, rate):
    # billet transfer, a bias drifting along the sensor's z from 0.2 s: by the end of the
    # estimate's warm-up the reading is off what it learnt. At 200 N/s nothing saw it before
    # (0.52 of the model error's bound at the end, 0.8 kN of false reading); at 2 kN/s
    # model_error stopped the arm at 0.99 s. Held on the payload's model, the arm rests at once
    log = _run(billet_plans[True], 2.0, [F.FTBiasDrift(rate=(0, 0, rate, 0, 0, 0), at=0.2)]).log
    event, k = _event(log)
    assert event == EVENTS["payload_mismatch"] and log["t"][k] < 0.8, (event, log["t"][k])
    travel = np.linalg.norm(log["tool_pos"][k:] - log["tool_pos"][k], axis=1)
    assert np.max(travel) < 0.005, np.max(travel)
    assert not np.any(log["unplanned_contact_force_n"] > 0)
    _at_rest(log, log["t"][k] + 0.5, billet_plans[True])


def test_picks_places_and_pours_are_no_payload_mismatch(billet_plans):
    # the estimator restarts at each payload the plan sets (a pick, a place, a pour's every
    # step), so what the plan carries is never a mismatch; with the rule's time at 10 ms (20x
    # shorter), with F/T noise of 1 N and the links' model 20 % off, none is raised
    ladle = fp.plan("scenarios/ladle_pouring.yaml")
    for plan in (billet_plans[True], ladle):
        for options in ({"noise_wrench": 1.0}, {"model_mass_scale": 1.2}):
            res = _run(plan, plan.trajectory.duration, supervision={"payload_mismatch_time": 0.01}, **options)
            assert _event(res.log)[0] is None, (plan.scenario.name, options, res.metrics.get("protective_stop"))


def test_a_reading_that_drifts_beyond_what_the_model_error_may_carry_stops_the_arm(billet_plans):
    # billet transfer, a bias drifting at 500 N/s from 0.2 s: the slow observer takes up what
    # the model (the reading in it) does not explain of the joint torques, so the collision
    # residual stays small, and the arm keeps its path: 1.8 kN of false reading by the end and
    # no event at all. The observer near its bound names it (payload_mismatch, which names such
    # a drift first, off)
    log = _run(billet_plans[True], 4.5, [F.FTBiasDrift(rate=(0, 0, 500.0, 0, 0, 0), at=0.2)],
               supervision={"payload_mismatch_time": 0.0}).log  # fmt: skip
    event, k = _event(log)
    assert event == EVENTS["model_error"] and 0 <= log["event_index"][k] < 6 and log["t"][k] < 3.75
    assert abs(log["event_value"][k]) > log["event_threshold"][k] > 0.0
    assert not np.any(log["unplanned_contact_force_n"] > 0)
    assert _between(log, log["t"][k] + 0.5, 4.5) < 1e-2


@pytest.mark.parametrize("implied_force, kind, by", [(True, "implied_force", 3.0), (False, "model_error", 7.5)])
def test_a_tool_pressing_on_a_drifting_reading_is_stopped_and_lifted_off(plan, implied_force, kind, by):
    # deburring, a bias drifting at 300 N/s from 2.5 s: the force loop holds the reading at
    # 150 N while the true force grows (1.5 kN, with force_limit reading 150 N). The joints
    # see it (implied_force) within 0.4 s; without that rule, model_error within 5 s. The stop
    # retracts from as deep below the planned surface as the tool is: retract_distance alone
    # left it 9 mm in, pressing
    options = {} if implied_force else {"supervision": {"implied_force_filter_time": 0.0}}
    log = _run(plan, 8.0, [F.FTBiasDrift(rate=(0, 0, 300.0, 0, 0, 0), at=2.5)], **options).log
    event, k = _event(log)
    assert event == EVENTS[kind] and log["t"][k] < by
    after = log["t"] > log["t"][k] + 0.5
    assert np.max(log["force_n"][after]) == 0.0
    _at_rest(log, log["t"][k] + 0.5, plan)


def test_a_reading_drifting_while_pressing_is_named_as_the_joints_see_the_force_limit_passed(plan):
    """Deburring, a bias drifting at 20 N/s from 4.0 s: the reading holds 150 N while the
    surface takes 20 N/s more. implied_force names it as the true force (MuJoCo's) passes
    force_limit (225 N), and its value is the force the joint torques imply as numeric
    Pinocchio's TCP Jacobian gives it from the logged d_hat: the reading less d_hat's
    force along the normal, (J^T n).d_hat / |J^T n|^2, since 0.3 s into the press, low-passed
    over 0.05 s."""
    import pinocchio as pin

    result = _run(plan, 8.5, [F.FTBiasDrift(rate=(0, 0, 20.0, 0, 0, 0), at=4.0)])
    log = result.log
    event, k = _event(log)
    assert event == EVENTS["implied_force"] and log["event_threshold"][k] == 225.0
    assert 225.0 <= log["force_n"][k] < 235.0  # the true force, as the limit passed
    info, robot = log.controller_info, plan.robot
    data = robot.model.createData()
    pressing = np.flatnonzero((info["phase"] == 2) & log["contact_ref"])
    pressing = pressing[pressing <= k]
    gaps = np.flatnonzero(np.diff(pressing) != 1)
    start = pressing[gaps[-1] + 1] if gaps.size else pressing[0]  # this press (the touch may bounce)
    assert pressing[-1] == k and log["t"][start] < 2.5
    along = np.empty(k + 1 - start)
    for j, i in enumerate(range(start, k + 1)):
        J = pin.computeFrameJacobian(robot.model, data, log["q_meas"][i], robot.tool_frame_id, pin.LOCAL_WORLD_ALIGNED)
        g = J[:3].T @ log["contact_normal_ref"][i]
        along[j] = g @ info["disturbance"][i] / (g @ g)
    t = log["t"][start : k + 1]
    base = int(np.flatnonzero(t - t[0] >= 0.3 - 1e-9)[0])
    implied = info["normal_force"][start : k + 1] - (along - along[base])
    lowpass = implied[base]
    for value in implied[base + 1 :]:
        lowpass += 1e-3 / (0.05 + 1e-3) * (value - lowpass)
    assert log["event_value"][k] == pytest.approx(lowpass, rel=2e-3)
    assert np.all(info["normal_force"][start + base : k + 1] < 225.0)  # the reading never passed it
    # the step reports it (NaN before the press settles, and in the stop), and the force plot draws it
    assert info["implied_force"][k - 1] == pytest.approx(lowpass, rel=2e-3)
    assert np.isnan(info["implied_force"][start + base - 1]) and np.isnan(info["implied_force"][k + 1 :]).all()
    from forgepath.simulation_output import normal_force_figure

    lines = {line.get_label(): line for line in normal_force_figure(result, "test").axes[0].lines}
    np.testing.assert_array_equal(lines["implied by the joint torques"].get_ydata(), info["implied_force"])
    assert lines["protective stop (implied_force)"].get_xdata()[0] == pytest.approx(log["t"][k])


def test_force_limit_stops_and_relieves_the_force(plan):
    # a lower limit than the 150 N the plan presses with: the first press trips it
    res = _run(plan, T, supervision={"force_limit": 100.0})
    log = res.log
    event, k = _event(log)
    assert event == EVENTS["force_limit"]
    assert log["event_value"][k] > 100.0 and log["event_threshold"][k] == 100.0
    assert np.max(log["force_n"][log["t"] >= log["t"][k] + 0.1]) < 50.0
    _at_rest(log, log["t"][k] + 0.6, plan)
    # what the CLI prints (and exits 4 with): the rule, the time, the value and its unit
    (problem,) = safety_problems(res)
    assert problem.startswith("protective stop (force_limit) at t = ") and problem.endswith(" N (threshold 100 N)")


def test_a_tool_collision_while_pressing_is_caught_in_5_ms(plan):
    # an unmodelled bolt on the workpiece, across the pressed edge: the tool runs into it at
    # 80 mm/s; the side force of the contact is the rule (a frictionless surface gives none)
    ahead = (1.10, -0.20, 0.60)
    bolt = F.UnplannedObstacle(name="bolt", shape="sphere", size=(0.02,),
                               position=(ahead[0] + 0.03, ahead[1], ahead[2] + 0.02))  # fmt: skip
    res = _run(plan, 5.5, [bolt])
    log = res.log
    t, on_bolt = log["t"], log["unplanned_contact_force_n"]
    first = np.flatnonzero(on_bolt > 0)[0]
    event, k = _event(log)
    assert event == EVENTS["collision"] and log["event_index"][k] == -1
    assert 0.0 <= t[k] - t[first] <= 0.005, t[k] - t[first]
    later = t >= t[k] + 0.1
    assert np.max(on_bolt[later]) < 50.0 and np.max(log["force_n"][later]) < 50.0
    _at_rest(log, t[k] + 0.6, plan)


def test_a_workpiece_that_breaks_away_stops_the_arm_at_max_depth(plan):
    # the surface removed while pressing: the guarded approach goes down at approach_speed
    # to max_depth (20 mm at 10 mm/s) below the planned surface, finds nothing, and stops
    res = _run(plan, T + 3.0, [F.SurfaceRemoved(surface="workpiece", at=T)])
    log = res.log
    event, k = _event(log)
    assert event == EVENTS["surface_missing"]
    assert log["event_value"][k] == pytest.approx(0.02, abs=2e-3) and log["event_threshold"][k] == 0.02
    assert 1.5 < log["t"][k] - T < 2.5
    _at_rest(log, log["t"][k] + 0.6, plan)


def test_the_search_for_a_missing_workpiece_is_bounded_in_time(plan):
    # at a stiff die's slow approach speed max_depth would take minutes: the search also ends
    # after max_search_time's worth of its ramp beyond the planned surface (0.5 s: 5 mm at 10
    # mm/s here), below the depth the tool was pressed to when the surface went
    res = _run(plan, T + 2.0, [F.SurfaceRemoved(surface="workpiece", at=T)], approach={"max_search_time": 0.5})
    log = res.log
    event, k = _event(log)
    assert event == EVENTS["surface_missing"]
    pressed = 150.0 / 1e5  # m: the workpiece's compression under the 150 N setpoint
    assert log["event_threshold"][k] == pytest.approx(pressed + 0.005, abs=5e-4)
    assert log["event_value"][k] == pytest.approx(log["event_threshold"][k], abs=1e-3)
    assert 0.4 < log["t"][k] - T < 0.7
    _at_rest(log, log["t"][k] + 0.6, plan)


def test_a_contact_that_ends_before_the_surface_is_found_stops_the_arm(plan):
    # the workpiece gone 0.5 s before the pressed stretch ends, with 2 s of search left: the
    # plan's contact ends with nothing found, which is a missing workpiece too, not a run that
    # goes on as if the edges had been pressed
    index = next(i for i, c in enumerate(plan.contacts) if c is not None)
    while plan.contacts[index + 1] is not None:
        index += 1
    end = plan.segments[index].t_end
    res = _run(plan, end + 1.0, [F.SurfaceRemoved(surface="workpiece", at=end - 0.5)])
    log = res.log
    event, k = _event(log)
    assert event == EVENTS["surface_missing"]
    assert abs(log["t"][k] - end) <= 2e-3
    # searched 0.5 s at 10 mm/s below the pressed depth, short of max_depth
    assert 0.004 < log["event_value"][k] == log["event_threshold"][k] < 0.008
    _at_rest(log, log["t"][k] + 0.6, plan)


@pytest.fixture(scope="module")
def soft_plan():
    from sim_helpers import deburr_plan_with

    return deburr_plan_with(1e4, jerk_limited=False)  # 150 N: 15 mm deep


def test_a_soft_workpiece_that_breaks_away_is_reported_when_the_tool_falls_past_max_depth(soft_plan):
    # at 1e4 N/m the 150 N press is 15 mm deep. When the workpiece goes, the tool falls, and
    # the payload compensation, lagging the fall, reads as a contact for tens of ms: the tool
    # was in force control, not in the search, when it passed max_depth, and the search's end
    # was only found 70 ms later at 27.5 mm (31.6 mm deepest). The depth, with next to no
    # force for it, is the rule.
    plan = soft_plan
    index = next(i for i, c in enumerate(plan.contacts) if c is not None)
    at = plan.segments[index].t_end + 0.5
    log = _run(plan, at + 1.0, [F.SurfaceRemoved(surface="workpiece", at=at)]).log
    event, k = _event(log)
    assert event == EVENTS["surface_missing"]
    assert 0.0 < log["t"][k] - at < 0.05, log["t"][k] - at
    assert log["event_threshold"][k] == 0.02 and 0.02 <= log["event_value"][k] < 0.0205, log["event_value"][k]
    surface = plan.surfaces["workpiece"]
    depth = -(log["tool_pos"] - np.asarray(surface.position)) @ np.asarray(surface.normal)
    assert np.max(depth[log["t"] >= at]) < 0.023, np.max(depth[log["t"] >= at])
    _at_rest(log, log["t"][k] + 0.6, plan)


def test_a_workpiece_that_softens_is_pressed_on_past_max_depth_without_a_stop(soft_plan):
    # the same workpiece at half its stiffness: 150 N sink the tool 30 mm in, past max_depth,
    # but the surface pushes back with the force asked for, so it is there (the depth rule
    # alone called this surface_missing)
    plan = soft_plan
    index = next(i for i, c in enumerate(plan.contacts) if c is not None)
    at = plan.segments[index].t_end + 0.5
    log = _run(plan, at + 1.5, [F.StiffnessChange(surface="workpiece", factor=0.5, at=at)]).log
    assert _event(log) == (None, None)
    surface = plan.surfaces["workpiece"]
    depth = -(log["tool_pos"] - np.asarray(surface.position)) @ np.asarray(surface.normal)
    late = log["t"] >= at + 1.0
    assert np.all(depth[late] > 0.025), np.min(depth[late])
    assert np.all(np.abs(log["force_n"][late] - log["force_n_ref"][late]) < 5.0)


def test_a_press_as_deep_as_max_depth_is_refused_before_the_run(soft_plan):
    with pytest.raises(
        ScenarioError,
        match=r"segments\[2\].contact: presses 150 N on surface 'workpiece' \(10000 N/m\): 15.0 mm deep.*max_depth \(10 mm\)",
    ):
        _run(soft_plan, 0.1, approach={"max_depth": 0.01})


def test_a_force_loop_that_chatters_is_stopped_by_force_tracking():
    # 12 kg on a 1e4 N/m casting with the schedule's payload bound off: the loop, at 40 rad/s
    # and 1.4 times the payload's frequency, chatters at 500 Hz, bouncing on the casting with
    # 5-50 N of its 150 N. Nothing stopped it for the whole program before this rule.
    from sim_helpers import deburr_plan_with

    heavy = deburr_plan_with(1e4, jerk_limited=False, spindle_mass=12.0)
    first = next(s for s, c in zip(heavy.segments, heavy.contacts) if c is not None)
    res = _run(heavy, first.t_start + 3.0, gains={"payload_gain_margin": 0.0})
    log = res.log
    event, k = _event(log)
    assert event == EVENTS["force_tracking"], res.metrics.get("protective_stop")
    assert first.t_start + 0.5 <= log["t"][k] < first.t_start + 1.5, log["t"][k] - first.t_start
    limit = 0.25 * log["force_n_ref"][k] + 5.0
    assert log["event_threshold"][k] == pytest.approx(limit) and log["event_value"][k] > limit
    assert res.metrics["protective_stop"]["unit"] == "N"
    assert np.max(log["force_n"][log["t"] >= log["t"][k] + 0.1]) < 50.0
    _at_rest(log, log["t"][k] + 0.6, heavy)
    # with the bound (the default) the same press holds its force: no event
    assert _event(_run(heavy, first.t_start + 3.0).log) == (None, None)


def test_a_link_collision_is_caught_by_the_joint_residual_and_the_arm_gives_way(plan):
    # an unmodelled post where the forearm passes on the first free move (0.3 m/s)
    post = F.UnplannedObstacle(name="post", shape="sphere", size=(0.03,), position=(0.484, -0.098, 1.428))
    res = _run(plan, 1.2, [post])
    log = res.log
    t, on_post = log["t"], log["unplanned_contact_force_n"]
    first = np.flatnonzero(on_post > 0)[0]
    event, k = _event(log)
    assert event == EVENTS["collision"] and log["event_index"][k] >= 0  # a joint: the residual rule
    assert 0.0 <= t[k] - t[first] <= 0.005, t[k] - t[first]
    assert np.max(on_post[t >= t[k] + 0.1]) < 50.0  # it backed off the post
    _at_rest(log, t[k] + 0.6, plan)


@pytest.mark.parametrize("scenario, until", [("ladle_pouring", 1.0), ("billet_transfer", 1.6)])
def test_the_acceleration_steps_of_a_plan_without_jerk_limits_are_no_collision(scenario, until):
    # TOPP-RA's timing steps the acceleration; the torque step changes the payload's inertial
    # force within the interval the step is sent for, which the reading at its start does not
    # hold: read there, the collision rule stopped the ladle at 0.56 s (34 N m on joint 5,
    # threshold 27) and the billet at 1.42 s (267 N m on joint 3, threshold 190). The rule
    # takes the reading of either end of the interval (the one nearer the model error)
    plan = fp.plan(f"scenarios/{scenario}.yaml", jerk_limited=False)
    res = _run(plan, until)
    assert _event(res.log) == (None, None), res.metrics.get("protective_stop")


def test_tracking_error_bound(plan):
    res = _run(plan, 1.0, supervision={"tracking_error_max": 1e-5})
    event, k = _event(res.log)
    assert event == EVENTS["tracking"]
    _at_rest(res.log, res.log["t"][k] + 0.6, plan)


def test_unknown_20kg_payload_does_not_trip_supervision():
    # the whole task carrying 20 kg the controller does not know (it estimates the payload
    # from zero), on a model whose links are 20 % heavy: the free motion to the casting (the
    # collision rule) and the pressed edges (the force limit: at the sharp turn from edge_back
    # to edge_near the compensated reading spikes by 600 N tangentially, not along the normal)
    from sim_helpers import deburr_plan_with

    plan20 = deburr_plan_with(1e5, jerk_limited=False, spindle_mass=20.0)  # the scenario's casting
    first_contact = next(s.t_start for s, c in zip(plan20.segments, plan20.contacts) if c is not None)
    res = _run(plan20, None, model_mass_scale=1.2)
    assert _event(res.log)[0] is None, res.metrics.get("protective_stop")
    before_contact = res.log["t"] < first_contact
    assert res.log["payload_mass"][before_contact][-1] > 15.0  # it was estimated meanwhile
    assert res.metrics["rms_position_error_mm"] < 0.5
    assert res.metrics["rms_force_error_N"] < 0.05 * 150.0


def test_noiseless_zero_readings_of_an_unloaded_sensor_are_no_fault():
    # nothing carried and a noiseless sensor: exact zeros in free motion and in the approach
    # before the touch are what it reads; only a jump to zeros while pressing is a dropout
    import re
    from pathlib import Path

    from forgepath.scenario import parse_scenario

    text, count = re.subn(r"\n\s*payload: spindle", "", Path(SCENARIO).read_text())
    assert count == 1
    bare = fp.plan(parse_scenario(text, source=Path(SCENARIO)), jerk_limited=False)
    res = _run(bare, 6.0)
    assert not np.any(res.log["wrench"][: len(res.log) // 4])  # zeros indeed, before the touch
    assert _event(res.log)[0] is None, res.metrics.get("protective_stop")
    assert res.metrics["rms_force_error_N"] < 0.05 * 150.0


BOLT = F.UnplannedObstacle(name="bolt", shape="sphere", size=(0.02,), position=(1.13, -0.20, 0.62))


POST = F.UnplannedObstacle(name="post", shape="sphere", size=(0.03,), position=(0.484, -0.098, 1.428))


@pytest.mark.parametrize(
    "faults, kind, duration, options",
    [
        ([F.EncoderJump(joint=1, offset=2e-3, at=T)], "encoder_jump", T + 0.05, {}),
        ([F.FTDropout(at=T, duration=0.1)], "ft_nonfinite", T + 0.05, {}),
        ([F.FTDropout(at=T, duration=0.1, value="zero")], "ft_dropout", T + 0.05, {}),
        ([F.FTFreeze(at=T, duration=0.5)], "ft_frozen", T + 0.05, {}),
        ([BOLT], "collision", T + 0.5, {}),
        ([POST], "collision", 1.2, {}),
        ([F.SurfaceRemoved(surface="workpiece", at=T)], "surface_missing", T + 2.5, {}),
        ([], "force_limit", T, {"supervision": {"force_limit": 100.0}}),
        ([], "tracking", 1.0, {"supervision": {"tracking_error_max": 1e-5}}),
        ([F.PayloadDrop(at=1.0)], "payload_mismatch", 1.3, {}),
        ([F.FTBiasDrift(rate=(0, 0, 300.0, 0, 0, 0), at=T)], "implied_force", T + 0.5, {}),
    ],
    ids=["encoder_jump", "ft_nonfinite", "ft_zero", "ft_freeze", "tool_collision", "link_collision",
         "surface_missing", "force_limit", "tracking", "payload_drop", "implied_force"],
)  # fmt: skip
def test_exported_library_gives_the_same_event_at_the_same_step(plan, tmp_path, faults, kind, duration, options):
    # the logged inputs of the simulated run replayed into the exported C controller's API
    from forgepath.control.export_c.export import export_controller
    from forgepath.control.export_c.library import CController, build_shared_library
    from forgepath.control.simulation.reference import ReferenceGenerator, upcoming_contacts

    res = _run(plan, duration, faults, **options)
    log = res.log
    event, k = _event(log)
    assert event == EVENTS[kind]
    exported = export_controller(res.controller, plan, tmp_path / "controller")
    library = build_shared_library(exported, ("-O2",))
    c = CController(library, exported.nq, exported.constants, feed_reference=True,
                    upcoming_contact=upcoming_contacts(plan).get)  # fmt: skip
    reference = ReferenceGenerator(plan)
    replayed = None
    for j in range(k + 1):
        t = float(log["t"][j])
        c.compute(t, Measurement(t, log["q_meas"][j], log["qd_meas"][j], log["wrench"][j]), reference(t))
        if c.last_info["event"]:
            replayed = j
            break
    assert replayed == k
    assert c.last_info["event"] == event and c.last_info["event_index"] == log["event_index"][k]
    assert c.last_info["event_value"] == pytest.approx(log["event_value"][k], rel=1e-9)


def test_every_event_of_the_c_steps_enum_is_named_documented_and_has_a_unit():
    """The names come from the header's enum fp_event (step_status); each has its row in
    docs/controllers.md's table, "`name` (value)", and a unit for its value and threshold."""
    from pathlib import Path

    from forgepath.control.simulation.metrics import event_unit

    assert EVENT_KINDS[1] == "force_limit" and EVENT_KINDS[5] == "ft_frozen" and 0 not in EVENT_KINDS
    assert len(EVENT_KINDS) >= 10
    table = (Path(__file__).parents[1] / "docs" / "controllers.md").read_text()
    for value, kind in EVENT_KINDS.items():
        assert f"| `{kind}` ({value})" in table, f"docs/controllers.md has no row for {kind} ({value})"
        assert event_unit(kind, -1) and event_unit(kind, 0), kind


def test_the_tool_force_baseline_filters_over_seconds_at_any_control_period():
    """A wrist force drifting at 40 N/s in free motion lags its 0.2 s baseline by 8 N: below a
    10 N collision_force at a 1 ms period and at 4 ms alike (the baseline's filter once took
    its step as 1 ms, so at 4 ms it lagged by 4 x 0.2 s and called the drift a collision)."""
    import dataclasses

    from step_inputs import reference_at

    import forgepath.robots as fr
    from forgepath.control.hybrid.controller import HybridController, HybridSettings, SupervisionSettings

    robot = fr.load("smec6")
    q = np.asarray(robot.neutral, dtype=float)
    reference = dataclasses.replace(reference_at(robot, q), payload=np.zeros(10))
    watch = SupervisionSettings(collision_force=10.0, collision_force_filter_time=0.2, collision_torque_fraction=10.0)
    for period in (0.001, 0.004):
        controller = HybridController(robot, HybridSettings(known_payload=True, supervision=watch))
        for k in range(int(round(1.5 / period))):
            t = k * period
            wrench = np.array([0.0, 0.0, 40.0 * t, 0.0, 0.0, 0.0])
            controller.compute(t, Measurement(t, q, np.zeros(robot.nq), wrench), dataclasses.replace(reference, t=t))
            assert controller.last_info["event"] == 0, (period, t, controller.last_info["event_value"])
        # the check can fail: the same drift over a 10x shorter threshold is a collision
    strict = SupervisionSettings(collision_force=1.0, collision_force_filter_time=0.2, collision_torque_fraction=10.0)
    controller = HybridController(robot, HybridSettings(known_payload=True, supervision=strict))
    for k in range(1500):
        t = k * 0.001
        controller.compute(t, Measurement(t, q, np.zeros(robot.nq), np.array([0, 0, 40.0 * t, 0, 0, 0])),
                           dataclasses.replace(reference, t=t))  # fmt: skip
    assert controller.last_info["event"] == EVENTS["collision"] and controller.last_info["event_index"] == -1


@pytest.mark.parametrize("label, at, options", [
    ("at speed", 0.1, {}),
    ("pressing", T, {}),
    ("pressing, supervision off", T, {"supervision": {"enabled": False}}),
])  # fmt: skip
def test_a_stop_the_cell_requests_is_made_at_the_next_step_within_the_stop_limits(plan, label, at, options):
    """The cell's safety input (fp_controller_request_stop): named at the very step, made with
    supervision off too; out of a pressed surface, braking within the stop's limits, then at rest."""
    res = _run(plan, at + 1.0, [F.StopRequest(at=at)], **options)
    log = res.log
    event, k = _event(log)
    assert event == EVENTS["stop_requested"] and log["t"][k] == pytest.approx(at, abs=1e-9), (label, event)
    assert np.all(log["stopping"][k:] == 1)
    _at_rest(log, at + 0.6, plan)
    # within the stop's acceleration limits, or the acceleration the arm had when asked (a
    # move at full acceleration: the braking takes it away at the jerk limit), 5 % tracking
    _, acceleration_max, _ = stop_limits(plan.robot, HybridSettings().fallback)
    qdd = np.abs(np.gradient(log["qd"][k - 5 : k + 400], log.control_dt, axis=0))
    allowed = np.maximum(acceleration_max, qdd[:5].max(axis=0))
    assert np.all(qdd[5:].max(axis=0) <= 1.05 * allowed), (label, qdd[5:].max(axis=0) / allowed)
    if at == T:  # lifted off the casting
        assert log["force_n"][k - 1] > 100.0 and np.max(log["force_n"][log["t"] >= at + 0.1]) < 1.0
    stop = res.metrics["protective_stop"]  # its value: how fast the arm went when asked
    assert stop["index"] == int(np.argmax(np.abs(log["qd"][k]))) or stop["value"] < 0.01
    assert stop["value"] == pytest.approx(np.abs(log["qd"][k]).max(), rel=0.05, abs=2e-3)
    problems = safety_problems(res)
    assert any("stop_requested" in p and "asked for by the cell" in p for p in problems), problems


@pytest.mark.parametrize("controller", ["pid", "ctc"])
def test_the_baselines_hold_where_the_stop_was_requested(plan, controller):
    at = 0.1  # the first move, accelerating
    res = fp.simulate(None, plan=plan, controller=controller, duration=at + 1.0, faults=[F.StopRequest(at=at)])
    log = res.log
    k = int(round(at / log.control_dt))
    assert res.metrics["protective_stop"]["kind"] == "stop_requested"
    assert res.metrics["protective_stop"]["t"] == pytest.approx(at)
    moving = np.abs(log["qd"][k]).max()
    assert moving > 0.1  # stopped in a move
    travel = np.abs(log["q"][-1] - log["q"][k]).max()
    assert travel < 0.02 and np.abs(log["qd"][-100:]).max() < 0.05, (travel, np.abs(log["qd"][-100:]).max())


def test_a_stop_request_needs_a_controller_with_that_input(plan):
    from forgepath.control.cell.cell import build_cell
    from forgepath.control.simulation.loop import run
    from forgepath.control.simulation.reference import ReferenceGenerator

    class Gravityless:  # a user's controller without request_stop()
        def compute(self, t, measurement, reference):
            return np.zeros(plan.robot.nq)

    cell = build_cell(plan.robot, plan.scenario.surfaces)
    with pytest.raises(ValueError, match="stop_request needs a controller with a protective stop input"):
        run(cell, Gravityless(), ReferenceGenerator(plan), 0.1, faults=[F.StopRequest(at=0.05)])
