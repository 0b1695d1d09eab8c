"""Generated casadi.Functions against numeric Pinocchio on the same model (1e-9 relative)."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
from conftest import dynamics_cases, random_payload, random_state, rel_err

import forgepath.robots as fr

N_STATES = 100
RTOL = 1e-9


CASES = list(dynamics_cases(seed=7))


@pytest.mark.parametrize("robot_name,label,payload", CASES, ids=[f"{r}-{l}" for r, l, _ in CASES])
def test_generated_functions_match_numeric_pinocchio(request, robot_name, label, payload):
    robot: fr.Robot = request.getfixturevalue(robot_name)
    dyn = robot.dynamics()
    pi = payload.dynamic_parameters()
    model = robot.model_with_payload(payload)
    data = model.createData()
    fid = robot.tool_frame_id
    rng = np.random.default_rng(hash(label) % 2**32)
    worst: dict[str, float] = {}

    def record(name, actual, expected):
        worst[name] = max(worst.get(name, 0.0), rel_err(actual, expected))

    for _ in range(N_STATES):
        q, v, a, tau = random_state(robot, rng)
        record("rnea", dyn.rnea(q, v, a, pi), pin.rnea(model, data, q, v, a))
        record("aba", dyn.aba(q, v, tau, pi), pin.aba(model, data, q, v, tau))
        M = pin.crba(model, data, q)
        M = np.triu(M) + np.triu(M, 1).T
        record("crba", dyn.mass_matrix(q, pi), M)
        record("gravity", dyn.gravity(q, pi), pin.computeGeneralizedGravity(model, data, q))
        record("nle", dyn.nonlinear_effects(q, v, pi), pin.nonLinearEffects(model, data, q, v))
        pin.forwardKinematics(model, data, q, v, np.zeros(robot.nq))
        pin.updateFramePlacements(model, data)
        record("placement", dyn.fk(q), data.oMf[fid].homogeneous)
        acc = pin.getFrameClassicalAcceleration(model, data, fid, pin.LOCAL_WORLD_ALIGNED)
        record("classical_acc", dyn.jacobian_dot_v(q, v), acc.vector)
        J = pin.computeFrameJacobian(model, data, q, fid, pin.LOCAL_WORLD_ALIGNED)
        record("jacobian", dyn.jacobian(q), J)
    failing = {k: e for k, e in worst.items() if e > RTOL}
    assert not failing, f"relative errors above {RTOL}: {failing}"


def test_payload_regressor_reproduces_rnea_with_payload(smec6):
    dyn = smec6.dynamics()
    rng = np.random.default_rng(3)
    for _ in range(50):
        payload = random_payload(rng)
        pi = payload.dynamic_parameters()
        q, v, a, _ = random_state(smec6, rng)
        Y = np.array(dyn.payload_regressor(q, v, a))
        tau0 = np.array(dyn.rnea(q, v, a, np.zeros(10))).ravel()
        model = smec6.model_with_payload(payload)
        expected = pin.rnea(model, model.createData(), q, v, a)
        assert rel_err(tau0 + Y @ pi, expected) < RTOL


def test_jacobian_dot_v_matches_finite_differences(smec6, ur5):
    rng = np.random.default_rng(5)
    for robot in (smec6, ur5):
        dyn = robot.dynamics()
        for _ in range(20):
            q, v, _, _ = random_state(robot, rng)
            h = 1e-6
            dJ = (np.array(dyn.jacobian(q + h * v)) - np.array(dyn.jacobian(q - h * v))) / (2 * h)
            np.testing.assert_allclose(np.array(dyn.jacobian_dot_v(q, v)).ravel(), dJ @ v, atol=1e-6, rtol=1e-6)


def test_rpy_rate_map_turns_angular_velocity_into_rpy_rates(smec6):
    """T of the paper's eq. 5: d(rpy)/dt = T(q) omega, checked by finite differences."""
    dyn = smec6.dynamics()
    rng = np.random.default_rng(11)
    checked = 0
    while checked < 20:
        q, v, _, _ = random_state(smec6, rng)
        rpy = np.array(dyn.tool_rpy(q)).ravel()
        if abs(abs(rpy[1]) - np.pi / 2) < 0.2 or np.any(np.abs(np.abs(rpy) - np.pi) < 0.05):
            continue  # near the RPY singularity or the +-pi wrap the finite difference is meaningless
        h = 1e-6
        rates = (np.array(dyn.tool_rpy(q + h * v)) - np.array(dyn.tool_rpy(q - h * v))).ravel() / (2 * h)
        omega = np.array(dyn.jacobian(q))[3:] @ v
        np.testing.assert_allclose(np.array(dyn.rpy_rate_map(q)) @ omega, rates, atol=1e-6, rtol=1e-6)
        # tool_rpy is the rotation of fk, in pinocchio's convention
        R = np.array(dyn.fk(q))[:3, :3]
        np.testing.assert_allclose(pin.rpy.rpyToMatrix(rpy), R, atol=1e-12)
        checked += 1


def test_friction_is_viscous_plus_smoothed_coulomb(smec6):
    dyn = smec6.dynamics()
    v = np.array([1.0, -1.0, 0.5, -0.5, 2.0, 0.0])
    tau = np.array(dyn.friction(v)).ravel()
    expected = smec6.friction_viscous * v + smec6.friction_coulomb * np.sign(v)
    np.testing.assert_allclose(tau, expected, rtol=1e-6, atol=1e-9)
