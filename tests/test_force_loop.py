"""The sampled force loop's analysis (control/hybrid/force_loop.py) against a direct simulation of
the same recursion, and the gain schedule the C step applies, read back from a run."""

from __future__ import annotations

import numpy as np
import pytest
from sim_helpers import deburr_plan_with

from forgepath.control.hybrid.force_loop import (
    closed_loop_poles,
    contact_frequency,
    max_bandwidth,
    scheduled_bandwidth,
    spectral_radius,
    stiffness_limit,
)


def _simulate(w: float, T: float, delay: int, steps: int, zeta: float = 1.0, payload_frequency: float = np.inf):
    """The loop written out step by step (force error after a 1 N step of the setpoint); with a
    payload, each reading also holds its inertia m_p a of the period before it."""
    kp, kv = w * w, 2 * zeta * w
    f, phi, read = [0.0] * (delay + 1), [0.0] * (delay + 1), [0.0] * (delay + 1)  # histories, newest last
    out = []
    for _ in range(steps):
        u = kv * (0.0 - phi[-1 - delay]) + kp * (1.0 - read[-1 - delay])  # k_e a
        f.append(f[-1] + T * phi[-1] + 0.5 * T * T * u)
        phi.append(phi[-1] + T * u)
        read.append(f[-1] + u / payload_frequency**2)  # + m_p a = (m_p / k_e) u = u / w_p^2
        out.append(1.0 - f[-1])
    return np.array(out)


@pytest.mark.parametrize("delay", [0, 1, 2])
def test_poles_predict_the_recursion(delay):
    T = 1e-3
    w_max = max_bandwidth(T, delay)
    # inside: the error decays as fast as the slowest pole says; outside: it grows
    inside = _simulate(0.9 * w_max, T, delay, 4000)
    with np.errstate(over="ignore", invalid="ignore"):
        outside = _simulate(1.1 * w_max, T, delay, 4000)
    assert abs(inside[-1]) < 1e-3
    assert not np.isfinite(outside).all() or np.abs(outside[-200:]).max() > 10.0  # grown without bound
    w = 0.3 * w_max
    rho = spectral_radius(w, T, delay)
    e = np.abs(_simulate(w, T, delay, 200))
    decay = e[50:60].max() / e[10:20].max()  # over 40 steps: rho^40 up to the double pole's factor
    assert 0.1 * rho**40 < decay < 10.0 * rho**40, (decay, rho**40)


def test_max_bandwidth_is_where_the_radius_crosses_one():
    for delay in (0, 1, 3):
        w = max_bandwidth(1e-3, delay)
        assert spectral_radius(0.999 * w, 1e-3, delay) < 1.0 <= spectral_radius(1.001 * w, 1e-3, delay)
    # more delay, less bandwidth; and the continuous limit (no delay, T -> 0) has none
    assert max_bandwidth(1e-3, 2) < max_bandwidth(1e-3, 1) < max_bandwidth(1e-3, 0)
    assert max_bandwidth(1e-4, 1) == pytest.approx(10 * max_bandwidth(1e-3, 1), rel=1e-6)  # w T only


def test_poles_at_small_w_T_are_the_continuous_ones():
    w, T = 10.0, 1e-4  # double pole at s = -w: z = exp(-w T) (and one at 0 per delay step)
    poles = np.sort_complex(closed_loop_poles(w, T, delay=1))
    big = poles[np.abs(poles) > 0.5]
    np.testing.assert_allclose(np.abs(big), np.exp(-w * T), rtol=1e-3)


def test_a_payload_in_the_reading_limits_the_loop_to_its_frequency():
    # the payload's inertia read back: a pole that leaves the unit circle at z = -1 once
    # (w / w_p)^2 passes about 1; the step-by-step recursion agrees on both sides
    T, w_p = 1e-3, 28.9  # 12 kg on 1e4 N/m
    for delay in (0, 1):
        w_max = max_bandwidth(T, delay, payload_frequency=w_p)
        assert 0.95 * w_p < w_max < w_p
        with np.errstate(over="ignore", invalid="ignore"):
            inside = _simulate(0.9 * w_max, T, delay, 4000, payload_frequency=w_p)
            outside = _simulate(1.1 * w_max, T, delay, 4000, payload_frequency=w_p)
        assert abs(inside[-1]) < 1e-3
        assert not np.isfinite(outside).all() or np.abs(outside[-200:]).max() > 10.0
        poles = closed_loop_poles(1.1 * w_max, T, delay, payload_frequency=w_p)
        dominant = poles[np.argmax(np.abs(poles))]
        if delay == 0:  # a chatter at half the sampling rate: z < -1, the error alternates
            assert dominant.real < -1.0 and abs(dominant.imag) < 1e-9
            grown = outside[np.isfinite(outside)][-50:]
            assert np.all(np.sign(np.diff(grown)[1:]) != np.sign(np.diff(grown)[:-1]))
        else:  # a period's delay: at a quarter of it (z = +-j), as fast again
            assert abs(abs(np.angle(dominant)) - np.pi / 2) < 0.1, dominant
    # as w T -> 0 the limit is w_p itself (the pole is -(w / w_p)^2); without a payload, the old loop
    assert max_bandwidth(1e-6, 0, payload_frequency=w_p) == pytest.approx(w_p, rel=1e-3)
    assert max_bandwidth(T, 1, payload_frequency=1e9) == pytest.approx(max_bandwidth(T, 1), rel=1e-9)


def test_the_step_keeps_the_force_loop_below_the_payloads_frequency():
    # 12 kg on a 1e4 N/m casting: at the nominal 40 rad/s (w_p = 28.9 rad/s) the reading swung
    # +-900 N about a 5 N contact and the force never built up (105 N RMS force error); the
    # schedule now keeps w at sqrt(k_e / m_p), m_p the payload the step estimated
    import forgepath as fp

    plan = deburr_plan_with(1e4, jerk_limited=False, spindle_mass=12.0)
    result = fp.simulate(None, plan=plan)
    log, metrics = result.log, result.metrics
    assert metrics.get("protective_stop") is None
    assert metrics["rms_force_error_N"] < 3.0, metrics["rms_force_error_N"]
    w = log.controller_info["force_bandwidth"]
    pressed = np.flatnonzero(w > 0)
    estimate = log.controller_info["payload_mass"][pressed[0]]
    assert estimate == pytest.approx(12.0, rel=0.02)
    assert w[pressed[0]] == pytest.approx(np.sqrt(1e4 / estimate), rel=1e-9)


def test_schedule_clamps_between_nominal_and_the_cap():
    T, m = 1e-3, 84.0
    cap = max_bandwidth(T, 1) / 2.0
    assert scheduled_bandwidth(1e5, m, 40.0, T, 1) == 40.0  # w_c 34.5: the nominal design
    assert scheduled_bandwidth(1e6, m, 40.0, T, 1) == pytest.approx(contact_frequency(1e6, m))  # 109
    assert scheduled_bandwidth(1e9, m, 40.0, T, 1) == pytest.approx(cap)
    assert stiffness_limit(m, T, 1) == pytest.approx(m * cap**2)


def test_the_step_schedules_the_gains_of_a_stiff_contact():
    # the C step on the deburring path with the workpiece at 1e6 N/m: the logged bandwidth is
    # sqrt(k_e / m_eff) with the planner's effective mass at the touch pose (an independent
    # Pinocchio computation), and nominal at 1e5 N/m
    import forgepath as fp
    from forgepath.planning.timing.impact_speed import effective_mass
    from forgepath.robots.payload import PAYLOAD_SIZE

    for k, expect in ((1e6, None), (1e5, 40.0)):
        plan = deburr_plan_with(k, jerk_limited=False)
        first = next(s for s, c in zip(plan.segments, plan.contacts) if c is not None)
        result = fp.simulate(None, plan=plan, duration=first.t_start + 0.3)
        w = result.log["force_bandwidth"]
        entered = np.flatnonzero(w > 0)
        assert entered.size
        # the step's model is the arm up to the wrist sensor (the payload is in the reading):
        # Pinocchio's m_eff of the bare arm at the logged pose where the contact began
        q = result.log["q"][entered[0]]
        m_eff = effective_mass(plan.robot, q, plan.surfaces["workpiece"].normal, np.zeros(PAYLOAD_SIZE))
        want = contact_frequency(k, m_eff) if expect is None else expect
        entered = w[entered]
        assert entered[-1] == pytest.approx(want, rel=0.02), (entered[-1], want)


def test_a_contact_stiffer_than_the_loop_is_pressed_with_the_applied_force():
    # 1e8 N/m, 26 times beyond what the 1 kHz loop can follow at 84 kg: the step compensates
    # only the share m_eff w_max^2 / k_e of the reading (an independent Pinocchio m_eff at the
    # logged pose) and applies the command for the rest. Before, compensating the whole reading
    # one period late pushed back with what the spring gave a period ago, and the force ran
    # away to the force limit within 15 ms of the touch.
    import math

    import forgepath as fp
    from forgepath.control.hybrid.gains import default_force_bandwidth_max
    from forgepath.planning.timing.impact_speed import effective_mass
    from forgepath.robots.payload import PAYLOAD_SIZE

    k = 1e8
    plan = deburr_plan_with(k, impact_force=30.0, jerk_limited=False)
    loading = next(s for s, c in zip(plan.segments, plan.contacts) if c is not None)
    result = fp.simulate(None, plan=plan, duration=loading.t_end + 0.8)
    # simulate's own step for a stiff die: 1 ms / 7, the surface plate 4 k dt^2 = 8 kg
    assert result.settings.physics_dt == pytest.approx(1e-3 / 7)
    assert result.cell_options.surface_frequency_hz == pytest.approx(1.0 / (4.0 * math.pi * 1e-3 / 7))
    log = result.log
    assert result.metrics.get("protective_stop") is None
    share = log["force_share"]
    scheduled = np.flatnonzero(np.diff(share) != 0) + 1
    last = scheduled[-1]
    m_eff = effective_mass(plan.robot, log["q"][last], plan.surfaces["workpiece"].normal, np.zeros(PAYLOAD_SIZE))
    assert share[-1] == pytest.approx(m_eff * default_force_bandwidth_max() ** 2 / k, rel=0.02)
    t, f, ref = log["t"], log["force_n"], log["force_n_ref"]
    steady = log["contact_ref"] & (t >= loading.t_end + 0.3)
    assert steady.sum() > 400 and np.all(f[steady] > 0.0)
    assert np.sqrt(np.mean((f - ref)[steady] ** 2)) < 0.02 * 150.0
    # the impact and the ramp stay below the contact's max_force (the start of the tangential
    # motion, an acceleration step in this plan without jerk limits, spikes for 2 steps)
    assert f[t <= loading.t_end].max() < 225.0


def test_the_guarded_approach_arrives_at_the_speed_the_stiffness_allows():
    # the workpiece 3 mm lower than planned, at 1e6 N/m: the guarded approach looks for it at
    # approach_impact_force / sqrt(k_e m_eff) (30 N: 3.3 mm/s at 84 kg), not the 10 mm/s a
    # soft casting allows, so the impact stays near that force
    import forgepath as fp
    from forgepath.control import faults as F
    from forgepath.planning.timing.impact_speed import effective_mass
    from forgepath.robots.payload import PAYLOAD_SIZE

    k = 1e6
    plan = deburr_plan_with(k, jerk_limited=False)
    loading = next(s for s, c in zip(plan.segments, plan.contacts) if c is not None)
    lower = F.SurfaceMoved(surface="workpiece", offset=(0.0, 0.0, -3e-3))
    result = fp.simulate(None, plan=plan, duration=loading.t_start + 1.6, faults=[lower])
    log = result.log
    phase, t = log.controller_info["phase"], log["t"]
    ramp = np.flatnonzero((phase == 1) & (t > loading.t_start + 0.3))  # the ramp's steady part
    assert ramp.size > 100
    normal = plan.surfaces["workpiece"].normal
    speed = -np.gradient(log["tool_pos"] @ normal, t)[ramp]
    m_eff = effective_mass(plan.robot, log["q"][ramp[-1]], normal, np.zeros(PAYLOAD_SIZE))
    assert np.median(speed) == pytest.approx(30.0 / np.sqrt(k * m_eff), rel=0.05)
    touched = np.flatnonzero(log["force_n"] > 0)
    # the impact's peak, before the handover raises the force to the plan's (150 N by then)
    assert touched.size and log["force_n"][touched[0] : touched[0] + 5].max() < 45.0


@pytest.mark.parametrize("k, noise", [(1e7, None), (1e8, (2.0, 0.1)), (1e9, None)])
def test_a_stiff_die_is_touched_within_the_impact_budget(k, noise):
    # the stiffness table's figures (bench_faults.py --stiffness, impact_force 25 N), each
    # within the 20 % budget: 1e7 N/m is where the observer's friction of the slow approach
    # pressed longest after the touch (56 % before it was released at the touch); at 1e8 N/m,
    # with the sweeps' 2 N F/T noise (believing a touch at once must not believe the noise);
    # at 1e9 N/m the touch comes early and is held until the plan's contact (faded to the
    # ramp's 0 N it was struck again: 35 %), with the observer not winding up the friction of
    # the joints at rest (their breakaway slipped the tool into the die: 23 %)
    import math

    import forgepath as fp

    plan = deburr_plan_with(k, impact_force=25.0)
    index = next(i for i, c in enumerate(plan.contacts) if c is not None)
    loading, approach = plan.segments[index], plan.segments[index - 1]
    extra = {} if noise is None else {"noise_wrench": noise}
    result = fp.simulate(None, plan=plan, duration=loading.t_end + 0.8, **extra)  # its step: a plate below 10 kg
    assert result.settings.physics_dt == pytest.approx(1e-3 / math.ceil(math.sqrt(4.0 * k * 1e-6 / 10.0)))
    log = result.log
    assert result.metrics.get("protective_stop") is None
    t, f, ref = log["t"], log["force_n"], log["force_n_ref"]
    load = (t >= approach.t_start) & (t <= loading.t_end)  # an early touch counts
    assert np.max((f - ref)[load]) <= 0.2 * 150.0
    steady = log["contact_ref"] & (t >= loading.t_end + 0.3)
    assert steady.sum() > 400 and np.all(f[steady] > 0.0)
    assert np.sqrt(np.mean((f - ref)[steady] ** 2)) <= 0.02 * 150.0


def test_the_loading_ramp_on_a_stiff_die_ends_without_the_integral_overshooting():
    # issue 15's campaign case (1e7 N/m, 1 N / 0.05 N m F/T noise, the default impact budget):
    # the joints' stiction holds the 300 N/s ramp back, and the applied force's integral makes
    # up for it. At 20 /s it lagged 18.6 N and overshot the end of the ramp by 33.6 N (22 %,
    # above the campaign's 20 %); following the contact (34 /s here) 14.3 N and 20.1 N.
    import forgepath as fp

    plan = deburr_plan_with(1e7)
    index = next(i for i, c in enumerate(plan.contacts) if c is not None)
    loading = plan.segments[index]
    result = fp.simulate(None, plan=plan, duration=loading.t_end + 0.8, noise_wrench=[1.0, 0.05])
    log = result.log
    assert result.metrics.get("protective_stop") is None
    t, f, ref = log["t"], log["force_n"], log["force_n_ref"]
    after = (t > loading.t_end) & (t <= loading.t_end + 0.5)
    assert after.sum() > 400 and np.max((f - ref)[after]) <= 0.15 * 150.0


def test_a_stiff_die_is_pressed_along_the_whole_path_with_the_tool_on_it():
    # the user case: only the stiffness changed, to 1e9 N/m (the default impact
    # force). Along the path the joints reverse; keeping the observer's estimate of a joint
    # passing through rest there (rather than of one that is to stay at rest) stuck it, and
    # the tool lagged up to 5 mm with the force at 282 N
    import forgepath as fp

    plan = deburr_plan_with(1e9)
    result = fp.simulate(None, plan=plan)
    log, m = result.log, result.metrics
    assert result.metrics.get("protective_stop") is None
    assert m["rms_position_error_mm"] <= 0.5 and m["max_position_error_mm"] <= 1.5
    pressed = log["contact_ref"]
    limit = max(c.max_force for c in plan.contacts if c is not None)
    assert np.max(log["force_n"][pressed]) < limit
    assert np.sqrt(np.mean((log["force_n"] - log["force_n_ref"])[pressed] ** 2)) <= 0.03 * 150.0
