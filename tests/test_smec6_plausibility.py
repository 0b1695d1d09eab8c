"""smec6 is a plausible forging handler for which Table 1 really limits motion."""

from __future__ import annotations

import itertools

import numpy as np
import pinocchio as pin
import pytest

import forgepath.robots as fr

PAYLOAD_20KG = fr.Payload(mass=20.0, com=(0.0, 0.0, 0.10))


def worst_gravity_torque(robot: fr.Robot, payload: fr.Payload) -> np.ndarray:
    """Max |g_i(q)| per joint over a grid of the joints that gravity acts through (J2, J3, J5)."""
    model = robot.model_with_payload(payload)
    data = model.createData()
    lim = robot.limits
    grids = [np.linspace(lim.position_min[i], lim.position_max[i], 37) for i in (1, 2, 4)]
    worst = np.zeros(robot.nq)
    q = robot.neutral.copy()
    for q2, q3, q5 in itertools.product(*grids):
        q[1], q[2], q[4] = q2, q3, q5
        worst = np.maximum(worst, np.abs(pin.computeGeneralizedGravity(model, data, q)))
    return worst


def test_gravity_with_20kg_at_worst_pose_is_below_rated_torque_of_joints_2_and_3(smec6):
    worst = worst_gravity_torque(smec6, PAYLOAD_20KG)
    rated = smec6.limits.torque_rated
    assert worst[1] < rated[1], (worst[1], rated[1])
    assert worst[2] < rated[2], (worst[2], rated[2])
    # ...and it is a real load, not a toy: more than a fifth of the rated torque.
    assert worst[1] > 0.2 * rated[1]


def test_the_loaded_arm_is_torque_limited_not_acceleration_limited(smec6):
    """Accelerating the loaded arm at the joint acceleration limit needs more than torque_max.

    acceleration_max is what each motor gives its own rotor; with the links and a 20 kg payload
    the Table 1 torque limit binds first on every joint, in every sampled pose, so planning
    within the limits is planning within the torque limit (and the speed limit).
    """
    from forgepath.planning.timing.motion_limits import torque_based_acceleration_max

    reachable = torque_based_acceleration_max(smec6, PAYLOAD_20KG)
    assert np.all(reachable < smec6.limits.acceleration_max), reachable / smec6.limits.acceleration_max
    model = smec6.model_with_payload(PAYLOAD_20KG)
    q = np.array([0.0, np.pi / 2, -np.pi / 2 + 0.2, 0.0, 0.0, 0.0])  # arm stretched horizontally
    for j in range(smec6.nq):
        a = np.zeros(6)
        a[j] = smec6.limits.acceleration_max[j]
        tau = pin.rnea(model, model.createData(), q, np.zeros(6), a)
        assert abs(tau[j]) > smec6.limits.torque_max[j], (j, tau[j] / smec6.limits.torque_max[j])


def test_limits_follow_from_table1_and_the_gears(smec6):
    lim = smec6.limits
    rpm = 2 * np.pi / 60
    gear = np.array([d.gear_ratio for d in smec6.drives])
    eta = np.array([d.efficiency for d in smec6.drives])
    np.testing.assert_allclose(lim.velocity_max, np.array([3000, 3000, 3000, 6000, 6000, 6000]) * rpm / gear)
    np.testing.assert_allclose(lim.torque_max, np.array([54.0, 119, 54.0, 7.16, 7.16, 7.16]) * gear * eta)
    np.testing.assert_allclose(lim.torque_rated, np.array([18.6, 48.0, 18.6, 2.39, 2.39, 2.39]) * gear * eta)
    rotor = np.array([46.0, 133, 53.9, 2.10, 2.10, 2.10]) * 1e-4  # J2, J3 braked
    np.testing.assert_allclose(smec6.model.armature, gear**2 * rotor)
    assert np.all(lim.acceleration_max > 0) and np.all(np.isfinite(lim.acceleration_max))
    assert np.all(lim.position_min < lim.position_max)


def test_motor_side_conversions(smec6):
    qd = smec6.limits.velocity_max
    np.testing.assert_allclose(smec6.motor_speed(qd), [d.motor.max_speed for d in smec6.drives])
    tau = smec6.limits.torque_max
    np.testing.assert_allclose(
        smec6.motor_current(tau), [d.motor.max_torque / d.motor.torque_constant for d in smec6.drives]
    )


def test_link_inertias_are_physically_consistent(smec6):
    for j in range(1, smec6.model.njoints):
        inertia = smec6.model.inertias[j]
        assert inertia.mass > 0
        moments = np.linalg.eigvalsh(inertia.inertia)
        assert moments[0] > 0
        assert moments[2] <= moments[0] + moments[1]


def test_payload_inertia_is_expressed_in_the_tool_frame(smec6):
    """A payload's weight acts at its com in the tool frame: compare with a point-mass lever."""
    payload = fr.Payload(mass=10.0, com=(0.0, 0.0, 0.3), inertia=np.zeros((3, 3)))
    model = smec6.model_with_payload(payload)
    data = model.createData()
    q = np.array([0.0, 0.3, 0.2, 0.0, 0.4, 0.0])
    extra = pin.computeGeneralizedGravity(model, data, q) - pin.computeGeneralizedGravity(
        smec6.model, smec6.model.createData(), q
    )
    pin.framesForwardKinematics(smec6.model, smec6.model.createData(), q)
    d0 = smec6.model.createData()
    pin.framesForwardKinematics(smec6.model, d0, q)
    com_world = d0.oMf[smec6.tool_frame_id].act(np.array(payload.com))
    J = pin.computeFrameJacobian(smec6.model, d0, q, smec6.tool_frame_id, pin.LOCAL_WORLD_ALIGNED)
    # J of the com point = J_v + omega x r  ->  v_com = J_v - [r]x J_w
    r = com_world - d0.oMf[smec6.tool_frame_id].translation
    J_com = J[:3] - pin.skew(r) @ J[3:]
    np.testing.assert_allclose(extra, -J_com.T @ (payload.mass * np.array([0, 0, -9.81])), atol=1e-9)


@pytest.mark.parametrize(
    "inertia,condition",
    [
        (np.diag([1.0, 1.0, 3.0]), "triangle inequality"),
        (np.diag([-1.0, 1.0, 1.0]), "positive semi-definite"),
        (np.array([[1.0, 0.5, 0], [0.0, 1.0, 0], [0, 0, 1.0]]), "not symmetric"),
    ],
)
def test_non_physical_payload_names_the_violated_condition(inertia, condition):
    with pytest.raises(fr.RobotError, match=condition):
        fr.Payload(mass=5.0, inertia=inertia)


def test_negative_payload_mass_is_rejected():
    with pytest.raises(fr.RobotError, match="mass"):
        fr.Payload(mass=-1.0)
