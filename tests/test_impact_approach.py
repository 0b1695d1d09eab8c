"""Impact-aware approach (issue 14): the effective mass, the impact speed limit, the planned
slow-down over the last approach_distance, and the contact keys.

Real Pinocchio, toppra and Ipopt; no mocks. The two plans of the deburring scenario (k_e = 1e9
and the shipped 1e5 N/m) are jerk-limited, as `forgepath plan` plans: about a minute in all.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
from scipy.integrate import solve_ivp
from sim_helpers import deburr_plan_with, deburr_text

import forgepath as fp
import forgepath.robots as fr
from forgepath.planner import segment_contact
from forgepath.planning.task.force_profile import ForceHold, ForceRamp
from forgepath.planning.task.segment_contact import SegmentContact, default_max_force
from forgepath.planning.timing.constraints import tool_speeds
from forgepath.planning.timing.impact_speed import (
    effective_mass,
    impact_speed_limit,
    operational_inverse_inertia,
    peak_impact_force,
)
from forgepath.scenario import schema as sc

ROOT = Path(__file__).parent.parent
DEBURR = ROOT / "scenarios" / "deburr_casting.yaml"


@pytest.fixture(scope="module")
def stiff_plan():
    """The deburring scenario with its surface stiffness alone changed to 1e9 N/m (issue 14)."""
    return deburr_plan_with(1e9)


@pytest.fixture(scope="module")
def soft_plan():
    return fp.plan(DEBURR)


# ---------------------------------------------------------------------------------------------
# Effective mass and the impact speed


def _random_poses(robot: fr.Robot, count: int, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    lo = np.maximum(robot.limits.position_min, -np.pi)
    hi = np.minimum(robot.limits.position_max, np.pi)
    poses = []
    while len(poses) < count:
        q = rng.uniform(lo, hi)
        if abs(q[4]) > 0.2:  # keep away from the wrist singularity (J rank-deficient)
            poses.append(q)
    return np.array(poses)


def test_effective_mass_matches_crba_with_a_direct_solve_and_aba_force_response():
    """m_eff = 1 / (n^T J M^-1 J^T n) at random smec6 poses, against two other computations:
    CRBA's M with np.linalg.solve (instead of Pinocchio's M^-1), and the acceleration response
    of the tool point to a force along n, by ABA (forward dynamics, at rest, gravity removed)."""
    robot = fr.load("smec6").with_tool(pin.SE3(np.eye(3), np.array([0.0, 0.0, 0.25])))
    payload = fr.Payload(mass=6.0, com=(0.0, 0.0, -0.13), inertia=np.diag([0.045, 0.045, 0.008]))
    model = robot.model_with_payload(payload)
    data = model.createData()
    rng = np.random.default_rng(7)
    for q in _random_poses(robot, 12, seed=3):
        n = rng.normal(size=3)
        n /= np.linalg.norm(n)
        m_eff = effective_mass(robot, q, n, payload)
        J = pin.computeFrameJacobian(model, data, q, robot.tool_frame_id, pin.LOCAL_WORLD_ALIGNED)[:3]
        M = pin.crba(model, data, q)
        M = np.triu(M) + np.triu(M, 1).T
        lambda_inv = J @ np.linalg.solve(M, J.T)
        assert m_eff == pytest.approx(1.0 / (n @ lambda_inv @ n), rel=1e-9)
        np.testing.assert_allclose(operational_inverse_inertia(robot, q, payload), lambda_inv, rtol=1e-9, atol=1e-12)
        # A force F along n at the tool point, from rest: tool acceleration n^T J qdd = F / m_eff.
        force = 10.0
        zero = np.zeros(robot.nq)
        qdd = pin.aba(model, data, q, zero, J.T @ n * force) - pin.aba(model, data, q, zero, zero)
        assert force / (n @ J @ qdd) == pytest.approx(m_eff, rel=1e-8)
    # The armature and the payload both add to the mass the impact sees.
    q = np.radians([0.0, 10.0, 20.0, 0.0, 60.0, 0.0])
    bare = robot.model.copy()
    bare.armature[:] = 0.0
    without = fr.Robot(**{**robot.__dict__, "model": bare})
    down = (0.0, 0.0, 1.0)
    assert effective_mass(robot, q, down, payload) > effective_mass(robot, q, down) > effective_mass(without, q, down)


def test_the_limit_is_the_speed_whose_undamped_impact_peaks_at_max_force():
    """Integrate m x'' = -k x from x = 0, x' = v0 (the tool on the surface spring): the peak
    force k x_max is v0 sqrt(k m), and at impact_speed_limit it is max_force - F_0."""
    robot = fr.load("smec6")
    q = np.radians([0.0, 10.0, 20.0, 0.0, 60.0, 0.0])
    normal = (0.0, 0.0, 1.0)

    def peak(v0: float, k: float, m: float) -> float:
        """k x at the deepest point, where the tool stops (x' = 0): an event of the integration."""
        period = 2 * math.pi * math.sqrt(m / k)

        def stops(t, y):
            return y[1]

        stops.terminal, stops.direction = True, -1
        sol = solve_ivp(lambda t, y: [y[1], -k / m * y[0]], (0.0, period), [0.0, v0], events=stops,
                        rtol=1e-12, atol=1e-15 * v0 * period, max_step=period / 50)  # fmt: skip
        assert sol.status == 1  # it stopped, a quarter period in
        assert sol.t_events[0][0] == pytest.approx(period / 4, rel=1e-6)
        return float(k * sol.y_events[0][0][0])

    for k in (1e4, 1e6, 1e9):
        for m in (2.0, 20.0, 84.0):
            assert peak(0.05, k, m) == pytest.approx(0.05 * math.sqrt(k * m), rel=1e-6)
            assert peak_impact_force(0.05, k, m) == pytest.approx(peak(0.05, k, m), rel=1e-6)
        m_eff = effective_mass(robot, q, normal)
        v = impact_speed_limit(robot, q, normal, k, max_force=225.0)
        assert peak(v, k, m_eff) == pytest.approx(225.0, rel=1e-6)
        # A force asked for at first touch is what the impact rides on.
        v0 = impact_speed_limit(robot, q, normal, k, max_force=225.0, force_at_contact=100.0)
        assert 100.0 + peak(v0, k, m_eff) == pytest.approx(225.0, rel=1e-6)
    with pytest.raises(ValueError, match="must exceed the force at contact"):
        impact_speed_limit(robot, q, normal, 1e5, max_force=100.0, force_at_contact=100.0)


# ---------------------------------------------------------------------------------------------
# The plan


def _tool_track(plan, segment_name: str, samples: int = 30_000):
    """Tool positions (m, 3), linear speeds (m,) and times over one segment of the plan."""
    seg = next(s for s in plan.segments if s.name == segment_name)
    t = np.linspace(seg.t_start, seg.t_end, samples)
    q, qd, _ = plan.trajectory.sample(t)
    model, data = plan.robot.model, plan.robot.model.createData()
    positions = np.empty((len(t), 3))
    for k, qk in enumerate(q):
        pin.framesForwardKinematics(model, data, qk)
        positions[k] = data.oMf[plan.robot.tool_frame_id].translation
    return t, positions, tool_speeds(plan.robot, q, qd)[0]


def test_a_stiff_surface_slows_the_last_approach_distance_to_the_impact_speed(stiff_plan):
    (approach,) = stiff_plan.approaches
    assert (approach.segment, approach.contact_segment, approach.surface) == ("descend", "load_force", "workpiece")
    assert approach.stiffness == 1e9 and approach.max_force == 225.0 and approach.force_at_contact == 0.0
    assert approach.approach_distance == pytest.approx(0.002)
    assert approach.slowed and approach.impact_speed_limit < 0.05 * 0.1
    # The limit from the touch pose, with the spindle carried.
    surface = stiff_plan.surfaces["workpiece"]
    seg = next(s for s in stiff_plan.segments if s.name == "descend")
    q_touch = stiff_plan.trajectory.sample(np.array([seg.t_end]))[0][0]
    payload = stiff_plan.trajectory.payload(np.array([seg.t_end]))[0]
    m_eff = effective_mass(stiff_plan.robot, q_touch, surface.normal, payload)
    assert approach.effective_mass == pytest.approx(m_eff, rel=1e-6)
    limit = 225.0 / math.sqrt(1e9 * m_eff)
    assert approach.impact_speed_limit == pytest.approx(limit, rel=1e-6)

    # Sampled from the trajectory: within approach_distance of the surface the tool is at most
    # at the limit (and close to it: the slow part is not slower than it needs to be); further
    # out it reaches the segment's 50 mm/s.
    t, positions, speeds = _tool_track(stiff_plan, "descend")
    distance = (positions - np.array(surface.position)) @ np.array(surface.normal)
    assert distance[-1] == pytest.approx(0.0, abs=1e-6)
    near = distance <= 0.002 + 1e-9
    assert speeds[near].max() <= limit * (1 + 1e-6)
    assert speeds[near].max() >= 0.9 * limit
    assert speeds[distance > 0.0025].max() >= 0.9 * 0.05
    # The slowed part is a piece of its own that starts approach_distance before the surface.
    assert len(seg.pieces) == 2
    t_cut = stiff_plan.trajectory.start_times[seg.pieces[1]]
    k = np.searchsorted(t, t_cut)
    assert distance[k] == pytest.approx(0.002, abs=2e-6)
    assert speeds[t >= t_cut].max() <= limit * (1 + 1e-6)
    assert approach.arrival_speed == pytest.approx(speeds[near].max(), rel=1e-3)
    assert approach.peak_impact_force == pytest.approx(approach.arrival_speed * math.sqrt(1e9 * m_eff), rel=1e-9)
    assert approach.peak_impact_force <= 225.0 * (1 + 1e-6)
    # Unslowed, the tool would still be at nearly 50 mm/s 2 mm above the surface: 14 kN.
    assert approach.unslowed_arrival_speed > 0.9 * 0.05 and approach.unslowed_peak_impact_force > 10_000.0
    # 2 mm at 0.8 mm/s: the slow-down costs seconds, and the summary says how many.
    assert approach.time_added > 0.002 / limit * 0.9
    assert approach.duration == pytest.approx(seg.t_end - seg.t_start, rel=1e-9)
    assert stiff_plan.summary()["within_limits"]
    (entry,) = stiff_plan.summary()["approaches"]
    assert entry["impact_speed_limit_m_s"] == approach.impact_speed_limit
    assert entry["effective_mass_kg"] == approach.effective_mass
    assert entry["approach_time_added_s"] == pytest.approx(approach.time_added)
    assert entry["expected_peak_impact_force_N"] == approach.peak_impact_force
    # The controller reads the bound and the distance with the contact.
    contact = stiff_plan.contacts[[s.name for s in stiff_plan.segments].index("load_force")]
    assert (contact.max_force, contact.approach_distance) == (225.0, 0.002)


def test_a_soft_surface_changes_nothing(soft_plan, stiff_plan):
    (approach,) = soft_plan.approaches
    assert approach.impact_speed_limit > 0.05 and not approach.slowed
    assert approach.time_added == 0.0
    seg = next(s for s in soft_plan.segments if s.name == "descend")
    assert len(seg.pieces) == 1
    _, _, speeds = _tool_track(soft_plan, "descend")
    assert speeds.max() <= 0.05 * (1 + 1e-6)
    assert approach.peak_impact_force == pytest.approx(
        approach.arrival_speed * math.sqrt(1e5 * approach.effective_mass)
    )
    # Only the approach differs between the stiff and the soft plan.
    for soft, stiff in zip(soft_plan.segments, stiff_plan.segments):
        if soft.name != "descend":
            assert soft.t_end - soft.t_start == pytest.approx(stiff.t_end - stiff.t_start, abs=1e-9), soft.name


# ---------------------------------------------------------------------------------------------
# The contact keys

CELL = """\
name: cell
start: {joints: [0 deg, 0 deg, 0 deg, 0 deg, 90 deg, 0 deg]}
surfaces:
  die: {position: [1.1 m, 0 m, 0.5 m], normal: [0, 0, 1], stiffness: 1e9 N/m}
segments:
  - type: move
    to: {pose: {position: [1.1 m, 0 m, 0.6 m], rpy: [180 deg, 0 deg, 180 deg]}}
  - type: line
    to: [1.1 m, 0 m, 0.5 m]
  - type: dwell
    duration: 1 s
    contact:
      surface: die
      force: {profile: ramp, from: 0 N, to: 200 N, duration: 0.5 s}
      EXTRA
"""


def _cell(tmp_path, extra: str) -> Path:
    path = tmp_path / "cell.yaml"
    path.write_text(CELL.replace("EXTRA", extra) if extra else CELL.replace("      EXTRA\n", ""))
    return path


def test_contact_keys_validate_with_units_and_defaults(tmp_path):
    default = fp.load_scenario(_cell(tmp_path, "")).segments[2].contact
    assert default.max_force is None and default.force_limit == 300.0 and default.approach_distance == 0.002
    assert segment_contact(fp.load_scenario(_cell(tmp_path, "")).segments[2]) == SegmentContact(
        "die", ForceRamp(0.0, 200.0, 0.5), 300.0, 0.002
    )
    written = fp.load_scenario(_cell(tmp_path, "max_force: 0.25 kN\n      approach_distance: 5 mm")).segments[2]
    assert (written.contact.force_limit, written.contact.approach_distance) == (250.0, 0.005)
    assert segment_contact(written) == SegmentContact("die", ForceRamp(0.0, 200.0, 0.5), 250.0, 0.005)
    # The defaults: 1.5 x the largest force, at least that + 20 N; the same in both layers.
    for force in (ForceHold(10.0), ForceHold(150.0), ForceRamp(150.0, 0.0, 0.3), ForceRamp(0.0, 0.0, 0.3)):
        expected = max(1.5 * max(getattr(force, "value", 0.0), getattr(force, "initial", 0.0),
                                 getattr(force, "final", 0.0)),
                       max(getattr(force, "value", 0.0), getattr(force, "initial", 0.0),
                           getattr(force, "final", 0.0)) + 20.0)  # fmt: skip
        assert default_max_force(force) == expected == SegmentContact("die", force).max_force
    assert (sc.MAX_FORCE_FACTOR, sc.MAX_FORCE_MARGIN, sc.DEFAULT_APPROACH_DISTANCE) == (1.5, 20.0, 0.002)
    assert (
        sc.Contact.model_validate({"surface": "die", "force": {"profile": "hold", "value": "10 N"}}).force_limit == 30.0
    )


@pytest.mark.parametrize(
    "extra, key, reason",
    [
        ("max_force: 150 N", "contact.max_force", "max_force 150 N is below the force the profile asks for (200 N)"),
        ("max_force: 300", "contact.max_force", "missing unit"),
        ("max_force: 300 mm", "contact.max_force", "expected a force"),
        ("approach_distance: 0 mm", "contact.approach_distance", "greater than"),
        ("approach_distance: 2 s", "contact.approach_distance", "expected a length"),
        ("approach_distanse: 2 mm", "contact.approach_distanse", "did you mean 'approach_distance'"),
        ("impact_force: 0 N", "contact.impact_force", "impact_force must be > 0 N"),
        ("impact_force: 30 mm", "contact.impact_force", "expected a force"),
    ],
)
def test_bad_contact_keys_are_one_line_errors_naming_file_and_line(tmp_path, extra, key, reason):
    path = _cell(tmp_path, extra)
    with pytest.raises(fp.ScenarioError) as caught:
        fp.load_scenario(path)
    message = str(caught.value)
    line = CELL.splitlines().index("      EXTRA") + 1
    assert "\n" not in message
    assert message.startswith(f"{path}:{line}: segments[2].{key}"), message
    assert reason in message, message


def test_a_joint_move_into_contact_is_an_error_at_the_move(tmp_path):
    text = (
        CELL.replace("      EXTRA\n", "")
        .replace("  - type: line\n    to: [1.1 m, 0 m, 0.5 m]\n", "")
        .replace("position: [1.1 m, 0 m, 0.6 m]", "position: [1.1 m, 0 m, 0.5 m]")
    )
    path = tmp_path / "moved.yaml"
    path.write_text(text)
    with pytest.raises(fp.ScenarioError) as caught:
        fp.plan(path)
    message = str(caught.value)
    assert message.startswith(f"{path}:6: segments[0]: a joint move enters the contact 'segment 1' on 'die'"), message
    assert "approach with a line" in message


def test_impact_force_plans_the_arrival_for_a_smaller_impact(tmp_path, stiff_plan):
    # the 1e9 N/m workpiece with impact_force 30 N: arrival impact_force / sqrt(k_e m_eff),
    # slower than the default (the whole margin, 225 N), and the planned peak 30 N
    text = deburr_text(1e9, impact_force=30.0)
    path = tmp_path / "deburr.yaml"
    path.write_text(text)
    (a,) = fp.plan(path, jerk_limited=False).approaches
    (default,) = stiff_plan.approaches
    assert a.impact_speed_limit == pytest.approx(30.0 / math.sqrt(1e9 * a.effective_mass), rel=1e-12)
    assert a.impact_speed_limit == pytest.approx(default.impact_speed_limit * 30.0 / 225.0, rel=1e-9)
    assert a.arrival_speed <= a.impact_speed_limit * (1 + 1e-3) and a.peak_impact_force <= 30.0 * (1 + 1e-3)
    assert a.max_force == 225.0  # the limit the supervision keeps is still max_force
    too_much = tmp_path / "too_much.yaml"
    too_much.write_text(text.replace("impact_force: 30 N", "impact_force: 300 N"))
    with pytest.raises(
        fp.ScenarioError, match="impact_force 300 N above the 0 N at first touch exceeds max_force 225 N"
    ):
        fp.plan(too_much, jerk_limited=False)
