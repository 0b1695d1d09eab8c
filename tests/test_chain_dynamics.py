"""The batched Newton-Euler recursions of forgepath.planning.timing.chain_dynamics against numeric
Pinocchio, sample by sample: torques (pin.rnea, armature and payload included) and tool speeds
(pin.getFrameVelocity), on smec6, the UR5 (rotated joint placements) and a chain with
prismatic and unaligned joints."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
from conftest import random_payload

from forgepath.planning.timing.chain_dynamics import SerialChain
from forgepath.planning.timing.constraints import tool_speeds
from forgepath.planning.timing.inverse_dynamics import InverseDynamics

SAMPLES = 3000  # more than one chunk of the batched recursion


def random_samples(robot_nq: int, seed: int):
    rng = np.random.default_rng(seed)
    shape = (SAMPLES, robot_nq)
    return rng.uniform(-3, 3, shape), rng.normal(0, 2, shape), rng.normal(0, 20, shape)


def pinocchio_rnea(model: pin.Model, q, qd, qdd) -> np.ndarray:
    data = model.createData()
    return np.array([pin.rnea(model, data, a, b, c) for a, b, c in zip(q, qd, qdd)])


@pytest.mark.parametrize("robot_name", ["smec6", "ur5"])
def test_batched_rnea_is_pinocchio_rnea(robot_name, request):
    robot = request.getfixturevalue(robot_name)
    model = robot.model_with_payload(random_payload(np.random.default_rng(3)))
    q, qd, qdd = random_samples(robot.nq, 4)
    expected = pinocchio_rnea(model, q, qd, qdd)
    tau = SerialChain.from_model(model).rnea(q, qd, qdd)
    np.testing.assert_allclose(tau, expected, rtol=0, atol=1e-10 * np.max(np.abs(expected)))


def prismatic_and_unaligned_model() -> pin.Model:
    """R(z) - P(x) - R(unaligned) - P(unaligned), rotated placements, offset inertias."""
    model = pin.Model()
    rng = np.random.default_rng(5)
    joints = [pin.JointModelRZ(), pin.JointModelPX(), pin.JointModelRevoluteUnaligned(np.array([1.0, 2.0, 2.0]) / 3),
              pin.JointModelPrismaticUnaligned(np.array([0.0, 0.6, 0.8]))]  # fmt: skip
    parent = 0
    for k, joint in enumerate(joints):
        placement = pin.SE3(pin.exp3(rng.normal(size=3)), rng.normal(scale=0.3, size=3))
        parent = model.addJoint(parent, joint, placement, f"j{k}")
        model.appendBodyToJoint(parent, pin.Inertia.Random(), pin.SE3.Identity())
    model.armature = rng.uniform(0, 1, model.nv)
    model.addFrame(pin.Frame("tip", parent, 0, pin.SE3(np.eye(3), np.array([0.1, 0.2, 0.3])), pin.FrameType.OP_FRAME))
    return model


def test_batched_rnea_handles_prismatic_and_unaligned_joints():
    model = prismatic_and_unaligned_model()
    q, qd, qdd = random_samples(model.nq, 6)
    expected = pinocchio_rnea(model, q, qd, qdd)
    tau = SerialChain.from_model(model).rnea(q, qd, qdd)
    np.testing.assert_allclose(tau, expected, atol=1e-10 * np.abs(expected).max())


def test_unsupported_joints_give_no_chain():
    model = pin.Model()
    model.addJoint(0, pin.JointModelSpherical(), pin.SE3.Identity(), "ball")
    assert SerialChain.from_model(model) is None


def test_point_speeds_are_pinocchio_frame_velocities():
    model = prismatic_and_unaligned_model()
    data = model.createData()
    frame_id = model.getFrameId("tip")
    frame = model.frames[frame_id]
    q, qd, _ = random_samples(model.nq, 7)
    chain = SerialChain.from_model(model)
    linear, angular = chain.point_speeds(frame.parentJoint - 1, frame.placement.translation, q, qd)
    for k in range(0, SAMPLES, 97):
        pin.forwardKinematics(model, data, q[k], qd[k])
        twist = pin.getFrameVelocity(model, data, frame_id, pin.LOCAL_WORLD_ALIGNED)
        assert linear[k] == pytest.approx(np.linalg.norm(twist.linear), abs=1e-12)
        assert angular[k] == pytest.approx(np.linalg.norm(twist.angular), abs=1e-12)


def test_tool_speeds_of_a_tcp_offset_match_the_jacobian(ur5):
    tcp = ("tool0", pin.SE3(pin.exp3(np.array([0.1, -0.2, 0.3])), np.array([0.05, 0.0, 0.3])))
    q, qd, _ = random_samples(ur5.nq, 8)
    linear, angular = tool_speeds(ur5, q, qd, tcp)
    from forgepath.planning.timing.constraints import tool_twist  # per-sample Jacobian J(q) qd

    twist = tool_twist(ur5, q[:200], qd[:200], tcp)
    np.testing.assert_allclose(linear[:200], np.linalg.norm(twist[:, :3], axis=1), atol=1e-12)
    np.testing.assert_allclose(angular[:200], np.linalg.norm(twist[:, 3:], axis=1), atol=1e-12)


def test_inverse_dynamics_agrees_for_one_sample_and_many(smec6):
    dynamics = InverseDynamics(smec6)
    payload = random_payload(np.random.default_rng(9)).dynamic_parameters()
    q, qd, qdd = random_samples(smec6.nq, 10)
    many = dynamics.torque(q, qd, qdd, payload)
    one = np.array([dynamics.torque(a[None], b[None], c[None], payload)[0]
                    for a, b, c in zip(q[:50], qd[:50], qdd[:50])])  # fmt: skip
    np.testing.assert_allclose(many[:50], one, atol=1e-10 * np.abs(one).max())


@pytest.mark.parametrize("robot_name", ["smec6", "ur5"])
def test_the_torque_that_holds_a_contact_force_is_minus_the_jacobian_transpose(robot_name, request):
    """InverseDynamics.contact_torque (the batched recursion's gravity torque of a unit point
    mass at the TCP) against -J^T f with numeric Pinocchio's TCP Jacobian, in the chain and in
    the per-sample fallback."""
    robot = request.getfixturevalue(robot_name)
    q, _, _ = random_samples(robot.nq, 8)
    force = np.array([40.0, -120.0, 3000.0])  # N, world axes, on the tool at the TCP
    model, data = robot.model, robot.model.createData()
    expected = np.array([
        -pin.computeFrameJacobian(model, data, x, robot.tool_frame_id, pin.LOCAL_WORLD_ALIGNED)[:3].T @ force
        for x in q
    ])  # fmt: skip
    dynamics = InverseDynamics(robot)
    tolerance = 1e-10 * np.abs(expected).max()
    np.testing.assert_allclose(dynamics.contact_torque(q, force), expected, rtol=0, atol=tolerance)
    point_mass_model, point_mass_data, _ = dynamics._point_mass
    dynamics._point_mass = (point_mass_model, point_mass_data, None)  # as for a model the chain does not handle
    np.testing.assert_allclose(dynamics.contact_torque(q[:50], force), expected[:50], rtol=0, atol=tolerance)
