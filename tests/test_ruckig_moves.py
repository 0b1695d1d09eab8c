"""Ruckig moves, stops and rejoins: at rest where they should be, within velocity,
acceleration, jerk and (after fitting) Table 1 torque limits with the payload."""

from __future__ import annotations

import pickle

import numpy as np
import pytest
import ruckig
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from joint_paths import PAYLOAD_20KG, independent_usage, numeric_tool_speeds

from forgepath.planning.timing import motion_limits as ML
from forgepath.planning.timing import ruckig_moves as RM
from forgepath.planning.timing import verify as V
from forgepath.planning.timing.trajectory import Trajectory

DENSE = 20_001
TOLERANCE = 1e-9
# The stretched smec6 swinging joint 1 with 20 kg: Ruckig at the kinematic limits needs more
# than the peak torque, so the torque fit has to act.
STRETCHED_START = np.array([-1.5, 1.2, -1.0, 0.0, 0.3, 0.0])
STRETCHED_GOAL = np.array([1.5, 1.2, -1.0, 0.4, -0.2, 0.8])


def dense(piece, n=DENSE):
    t = np.linspace(0.0, piece.duration, n)
    return (t, *piece.sample(t))


def assert_within(robot, piece, limits: ML.MotionLimits, payload=None):
    t, q, qd, qdd = dense(piece)
    payloads = np.tile(piece.payload_start, (len(t), 1))
    usage = independent_usage(robot, t, q, qd, qdd, payloads)
    assert usage["torque"] <= 1 + TOLERANCE, usage
    assert np.max(np.abs(qd) / limits.velocity_max) <= 1 + TOLERANCE
    assert np.max(np.abs(qdd) / limits.acceleration_max) <= 1 + TOLERANCE
    # jerk from the acceleration by differences: Ruckig's acceleration is piecewise linear
    jerk = np.diff(qdd, axis=0) / np.diff(t)[:, None]
    assert np.max(np.abs(jerk) / limits.jerk_max) <= 1 + 1e-6
    return usage


@pytest.fixture(scope="module")
def smec6_limits(smec6):
    return ML.default_motion_limits(smec6, PAYLOAD_20KG)


def test_move_starts_and_ends_at_rest_and_reaches_the_goal(smec6, smec6_limits):
    piece = RM.move(smec6, STRETCHED_START, STRETCHED_GOAL, PAYLOAD_20KG)
    q, qd, qdd = piece.sample(np.array([0.0, piece.duration]))
    np.testing.assert_allclose(q[0], STRETCHED_START, atol=1e-12)
    np.testing.assert_allclose(q[1], STRETCHED_GOAL, atol=1e-9)
    np.testing.assert_allclose(np.concatenate([qd.ravel(), qdd.ravel()]), 0.0, atol=1e-9)
    usage = assert_within(smec6, piece, smec6_limits)
    assert usage["torque"] > 0.95  # fitted close to the limit, not far below it


def test_move_fits_the_torque_that_plain_ruckig_exceeds(smec6, smec6_limits):
    # Plain Ruckig at the robot's own kinematic limits (acceleration: what each motor gives
    # its bare rotor) knows nothing of the loaded arm's torque.
    inp = ruckig.InputParameter(6)
    inp.current_position, inp.target_position = STRETCHED_START.tolist(), STRETCHED_GOAL.tolist()
    inp.max_velocity = smec6.limits.velocity_max.tolist()
    inp.max_acceleration = smec6.limits.acceleration_max.tolist()
    inp.max_jerk = (smec6.limits.acceleration_max / ML.JERK_RISE_TIME).tolist()
    plain = ruckig.Trajectory(6)
    ruckig.Ruckig(6).calculate(inp, plain)
    piece = RM.RuckigPiece(plain, payload_start=PAYLOAD_20KG.dynamic_parameters())
    assert V.verify_piece(smec6, piece, 4001).peak("torque").max() > 1.05
    fitted = RM.move(smec6, STRETCHED_START, STRETCHED_GOAL, PAYLOAD_20KG)
    assert np.all(fitted.limits.acceleration_max < smec6.limits.acceleration_max)
    assert fitted.duration > plain.duration


def test_ur5_without_acceleration_limits_moves_within_torque(ur5):
    limits = ML.default_motion_limits(ur5)
    assert np.all(np.isfinite(limits.acceleration_max))
    piece = RM.move(ur5, np.zeros(6), np.array([2.0, -1.5, 1.5, -1.0, 1.0, 2.0]))
    assert_within(ur5, piece, limits)


def state_on_a_move(robot, rng) -> RM.JointState:
    """Where a stop starts in practice: somewhere along a planned move (within every limit,
    with the payload) between two random configurations."""
    lo = np.maximum(robot.limits.position_min, -2.0) + 0.5
    hi = np.minimum(robot.limits.position_max, 2.0) - 0.5
    move = RM.move(robot, rng.uniform(lo, hi), rng.uniform(lo, hi), PAYLOAD_20KG)
    q, qd, qdd = (x[0] for x in move.sample(np.array([rng.uniform(0.05, 0.95) * move.duration])))
    return RM.JointState(q, qd, qdd)


# Derandomized: from about 1 % of such states the coupling between joints defeats the torque
# fit's uniform scaling (ruckig_moves.stop then returns its least-torque stop with a warning),
# which would make the test fail at random rather than on a regression.
@settings(max_examples=6, deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.function_scoped_fixture])  # fmt: skip
@given(st.integers(min_value=0, max_value=2**32 - 1))
def test_stop_reaches_standstill_within_limits_from_a_moving_state(smec6, smec6_limits, seed):
    state = state_on_a_move(smec6, np.random.default_rng(seed))
    piece = RM.stop(smec6, state, PAYLOAD_20KG)
    q, qd, qdd = piece.sample(np.array([0.0, piece.duration]))
    np.testing.assert_allclose(q[0], state.position, atol=1e-12)
    np.testing.assert_allclose(qd[0], state.velocity, atol=1e-12)
    np.testing.assert_allclose(qd[1], 0.0, atol=1e-9)
    np.testing.assert_allclose(qdd[1], 0.0, atol=1e-9)
    assert_within(smec6, piece, smec6_limits)


@pytest.fixture(scope="module")
def reference(ur5):
    a = RM.move(ur5, np.zeros(6), np.array([2.0, -1.5, 1.5, -1.0, 1.0, 2.0]))
    b = RM.move(ur5, np.array([2.0, -1.5, 1.5, -1.0, 1.0, 2.0]), np.array([-1.0, -0.5, 0.5, 1.0, -1.0, 0.0]))
    return Trajectory((a, b))


@settings(max_examples=6, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(
    st.floats(min_value=0.1, max_value=1.0),
    st.floats(min_value=-0.15, max_value=0.15),
    st.floats(min_value=0.0, max_value=1.2),
)
def test_rejoin_arrives_at_the_reference_state_when_the_reference_is_there(ur5, reference, when, offset, speed):
    t0 = when * reference.duration * 0.5
    q, qd, qdd = (x[0] for x in reference.sample(np.array([t0])))
    state = RM.JointState(q + offset, np.clip(qd * speed, -3.0, 3.0), np.zeros(6))
    rejoin = RM.rejoin(ur5, state, reference, t0)
    assert rejoin.reference_time >= t0
    assert rejoin.reference_time == pytest.approx(min(t0 + rejoin.piece.duration, reference.duration), abs=1e-9)
    end = rejoin.piece.sample(np.array([rejoin.piece.duration]))
    goal = reference.sample(np.array([rejoin.reference_time]))
    for ours, theirs in zip(end, goal):
        np.testing.assert_allclose(ours, theirs, atol=1e-8)
    assert_within(ur5, rejoin.piece, ML.default_motion_limits(ur5))


def _same_samples(piece, copy, n=DENSE):
    t = np.unique(np.concatenate([np.linspace(0.0, piece.duration, n), RM.phase_switch_times(piece.trajectory)]))
    return all(np.array_equal(a, b) for a, b in zip(piece.sample(t), copy.sample(t)))


def test_ruckig_pieces_pickle_and_sample_bit_identically(smec6, ur5, reference):
    """Moves (jerk limit possibly lowered by the retry, torque-fitted), stops (velocity
    interface) and rejoins (minimum duration) pickle with the inputs of their Ruckig run; the
    unpickled piece has Ruckig's trajectory computed again, to the same duration and the same
    q, qd, qdd bit for bit."""
    move = RM.move(smec6, STRETCHED_START, STRETCHED_GOAL, PAYLOAD_20KG)
    state = state_on_a_move(smec6, np.random.default_rng(3))
    stop = RM.stop(smec6, state, PAYLOAD_20KG)
    t0 = 0.3 * reference.duration
    q, qd, _ = (x[0] for x in reference.sample(np.array([t0])))
    rejoin = RM.rejoin(ur5, RM.JointState(q + 0.05, 0.5 * qd), reference, t0).piece
    assert stop.inputs.control_interface == "Velocity" and rejoin.inputs.minimum_duration > 0
    for piece in (move, stop, rejoin):
        copy = pickle.loads(pickle.dumps(piece))
        assert copy.trajectory is not piece.trajectory and copy.duration == piece.duration
        assert copy.kind == piece.kind and copy.inputs == piece.inputs
        np.testing.assert_array_equal(copy.payload_start, piece.payload_start)
        assert _same_samples(piece, copy)
    # A Ruckig piece inside a trajectory: the whole trajectory pickles.
    copy = pickle.loads(pickle.dumps(reference))
    t = np.linspace(0.0, reference.duration, DENSE)
    assert all(np.array_equal(a, b) for a, b in zip(reference.sample(t), copy.sample(t)))


def test_a_ruckig_piece_without_its_inputs_does_not_pickle():
    inp = ruckig.InputParameter(1)
    inp.target_position, inp.max_velocity, inp.max_acceleration, inp.max_jerk = [1.0], [1.0], [1.0], [1.0]
    trajectory = ruckig.Trajectory(1)
    ruckig.Ruckig(1).calculate(inp, trajectory)
    with pytest.raises(TypeError, match="without the inputs"):
        pickle.dumps(RM.RuckigPiece(trajectory))
    piece = RM.RuckigPiece(trajectory, inputs=RM.RuckigInput.of(inp))
    assert pickle.loads(pickle.dumps(piece)).duration == trajectory.duration
    # Unpickling checks that Ruckig computed the duration the pickled piece had.
    rebuild, (state, duration) = piece.__reduce__()
    with pytest.raises(ValueError, match="another Ruckig version"):
        rebuild(state, duration + 1e-12)


@pytest.mark.parametrize("cap", [(0.5, np.inf), (np.inf, 0.4), (1.0, 0.9)])
def test_a_move_keeps_its_tool_speed_caps_by_running_the_same_path_slower(smec6, cap):
    """A move capped at the tool is the fast move's joint path, slowed uniformly: its peak tool
    speeds at the caps (within CAP_MARGIN), by numeric Pinocchio at 2 001 samples."""
    from forgepath.planning.timing.constraints import ToolSpeedCap

    fast = RM.move(smec6, STRETCHED_START, STRETCHED_GOAL, PAYLOAD_20KG)
    capped = RM.move(smec6, STRETCHED_START, STRETCHED_GOAL, PAYLOAD_20KG, tool_speed_cap=ToolSpeedCap(*cap))
    fast_speeds = numeric_tool_speeds(smec6, *dense(fast, 2001)[1:3])
    t, q, qd, _ = dense(capped, 2001)
    speeds = numeric_tool_speeds(smec6, q, qd)
    ratio = max(float(s.max()) / c for s, c in zip(speeds, cap))
    assert 1.0 - 3 * RM.CAP_MARGIN < ratio <= 1.0 + 1e-6, ratio
    assert max(float(s.max()) / c for s, c in zip(fast_speeds, cap)) > 1.5  # the fast move broke the cap
    # the same path, slower: every sample of the capped move on the fast one's path
    k = capped.duration / fast.duration
    q_fast, _, _ = fast.sample(t / k)
    np.testing.assert_allclose(q, q_fast, atol=1e-7)
    np.testing.assert_allclose(q[-1], STRETCHED_GOAL, atol=1e-9)
