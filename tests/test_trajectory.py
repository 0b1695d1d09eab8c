"""A whole task as one Trajectory: Ruckig approach, TOPP-RA path, a pouring dwell, a jerk-limited
path back, a Ruckig retreat; continuous at the joins, payload(t) right, report JSON-ready."""

from __future__ import annotations

import json

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from joint_paths import PAYLOAD_20KG, SMEC6_SWEEP, independent_usage, spline_path

import forgepath.robots as fr
from forgepath.planning.timing import jerk as J
from forgepath.planning.timing import motion_limits as ML
from forgepath.planning.timing import report as R
from forgepath.planning.timing import ruckig_moves as RM
from forgepath.planning.timing import topp as T
from forgepath.planning.timing import verify as V
from forgepath.planning.timing.trajectory import Dwell, Trajectory, piece_payload

FULL = PAYLOAD_20KG.dynamic_parameters()
HALF = fr.Payload(mass=10.0, com=(0.0, 0.0, 0.1)).dynamic_parameters()
HOME = np.array([0.0, 0.6, -0.3, 0.0, 0.5, 0.0])


@pytest.fixture(scope="module")
def task(smec6):
    """Approach with the full ladle, carry it along a path, pour half of it while standing, take
    the rest back along the reversed path (jerk-limited), retreat home."""
    out_path = spline_path(SMEC6_SWEEP)
    back_path = spline_path(SMEC6_SWEEP[::-1])
    start, end = np.array(SMEC6_SWEEP[0]), np.array(SMEC6_SWEEP[-1])
    approach = RM.move(smec6, HOME, start, FULL)
    carry = T.parametrize_path(out_path, smec6, FULL, gridpoints=150)
    pour = Dwell(end, 1.5, FULL, HALF)
    warm = T.parametrize_path(back_path, smec6, HALF, gridpoints=150)
    jerk_max = ML.default_motion_limits(smec6, HALF).jerk_max
    settings = J.JerkSettings(intervals=50)
    back = J.jerk_limited_piece(back_path, smec6, jerk_max, HALF, warm_start=warm, settings=settings)
    retreat = RM.move(smec6, start, HOME, HALF)
    return Trajectory((approach, carry, pour, back, retreat)), jerk_max


def test_sample_is_continuous_in_q_and_qd_at_every_piece_boundary(task):
    trajectory, _ = task
    eps = 1e-7
    for t in trajectory.start_times[1:-1]:
        q, qd, _ = trajectory.sample(np.array([t - eps, t + eps]))
        np.testing.assert_allclose(q[0], q[1], atol=1e-5)
        np.testing.assert_allclose(qd[0], qd[1], atol=1e-4)


def test_sample_accepts_arrays_and_matches_each_piece(task):
    trajectory, _ = task
    t = np.linspace(0.0, trajectory.duration, 2001)
    q, qd, qdd = trajectory.sample(t)
    assert q.shape == qd.shape == qdd.shape == (2001, 6)
    index = trajectory.piece_index(t)
    k = 3
    local = t[index == k] - trajectory.start_times[k]
    np.testing.assert_array_equal(q[index == k], trajectory.pieces[k].sample(local)[0])


def test_payload_follows_the_pieces_and_changes_linearly_while_pouring(task):
    trajectory, _ = task
    starts = trajectory.start_times
    pour_start, pour_end = starts[2], starts[3]
    mid = 0.5 * (pour_start + pour_end)
    quarter = pour_start + 0.25 * (pour_end - pour_start)
    p = trajectory.payload(np.array([0.0, starts[1] + 0.1, mid, quarter, starts[3] + 0.01, trajectory.duration]))
    np.testing.assert_allclose(p[0], FULL)
    np.testing.assert_allclose(p[1], FULL)
    np.testing.assert_allclose(p[2], 0.5 * (FULL + HALF))
    np.testing.assert_allclose(p[3], 0.75 * FULL + 0.25 * HALF)
    np.testing.assert_allclose(p[4], HALF)
    np.testing.assert_allclose(p[5], HALF)
    assert p[2][0] == pytest.approx(15.0)  # kg


@settings(max_examples=25, deadline=None)
@given(st.floats(min_value=0.0, max_value=1.0), st.floats(min_value=0.1, max_value=30.0))
def test_piece_payload_is_linear_in_time(fraction, mass):
    start = fr.Payload(mass=mass, com=(0.0, 0.01, 0.2)).dynamic_parameters()
    end = fr.Payload(mass=mass / 3, com=(0.0, 0.0, 0.1)).dynamic_parameters()
    dwell = Dwell(np.zeros(6), 2.0, start, end)
    np.testing.assert_allclose(piece_payload(dwell, np.array([2.0 * fraction]))[0], start + fraction * (end - start))


def test_whole_task_keeps_every_limit_when_resampled(task, smec6):
    trajectory, jerk_max = task
    t = np.linspace(0.0, trajectory.duration, 20_001)
    q, qd, qdd = trajectory.sample(t)
    # the independent check needs one model per distinct payload: the pour is checked below
    pouring = trajectory.piece_index(t) == 2
    keep = ~pouring
    usage = independent_usage(smec6, t[keep], q[keep], qd[keep], qdd[keep], trajectory.payload(t[keep]))
    assert max(usage["velocity"], usage["acceleration"], usage["torque"]) <= 1 + 1e-9, usage
    verified = V.verify_trajectory(smec6, trajectory, 20_001, jerk_max=jerk_max)
    assert verified.max_ratio <= 1 + 1e-9, verified.worst()


def test_pieces_that_do_not_join_are_refused(smec6):
    a = RM.move(smec6, HOME, np.array(SMEC6_SWEEP[0]))
    elsewhere = Dwell(np.array(SMEC6_SWEEP[1]), 1.0)
    with pytest.raises(ValueError, match="does not continue"):
        Trajectory((a, elsewhere))


def test_report_says_what_limits_what_and_dumps_to_json(task, smec6):
    trajectory, jerk_max = task
    report = R.trajectory_report(smec6, trajectory, 20_001, jerk_max=jerk_max)
    assert [p.kind for p in report.pieces] == ["move", "path", "dwell", "jerk-limited", "move"]
    assert report.duration == pytest.approx(trajectory.duration)
    carry = report.pieces[1]
    assert {"torque", "velocity"} <= carry.active_constraints()
    assert carry.duration <= 1.02 * carry.stats.reference_duration
    assert "jerk" in report.pieces[3].active_constraints()
    assert carry.peak_jerk_ratio is None  # TOPP-RA does not limit jerk
    assert max(report.pieces[3].peak_jerk_ratio) <= 1.0 and max(report.pieces[0].peak_jerk_ratio) <= 1.0
    limited = [p.peak_jerk_ratio for p in report.pieces if p.peak_jerk_ratio is not None]
    assert report.peak_jerk_ratio == tuple(np.max(limited, axis=0))
    assert max(report.peak_torque_ratio) <= 1.0
    assert report.peak_torque_ratio == tuple(np.max([p.peak_torque_ratio for p in report.pieces], axis=0))
    text = json.dumps(report.to_dict())
    assert json.loads(text)["pieces"][1]["active_spans"][0]["constraint"] in {"torque", "acceleration", "none"}
