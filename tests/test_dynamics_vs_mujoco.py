"""Generated casadi.Functions against MuJoCo's own computation on the generated MJCF (1e-6).

Pinocchio reads the URDF and MuJoCo the MJCF, both generated independently from the
parameter file (smec6) or imported by each library's own parser (UR5), so agreement here
also cross-checks the two generators.
"""

from __future__ import annotations

import mujoco
import numpy as np
import pytest
from conftest import dynamics_cases, random_state, rel_err

import forgepath.robots as fr

N_STATES = 100
RTOL = 1e-6


CASES = list(dynamics_cases(seed=17))


@pytest.mark.parametrize("robot_name,label,payload", CASES, ids=[f"{r}-{l}" for r, l, _ in CASES])
def test_generated_functions_match_mujoco(request, robot_name, label, payload):
    robot: fr.Robot = request.getfixturevalue(robot_name)
    dyn = robot.dynamics()
    pi = payload.dynamic_parameters()
    m = robot.mujoco_model(payload)
    d = mujoco.MjData(m)
    assert m.nv == robot.nq
    names = [mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_JOINT, j) for j in range(m.njnt)]
    assert names == robot.joint_names, "MuJoCo and Pinocchio must order the joints alike"
    site = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, "tool")
    armature = np.asarray(robot.model.armature)
    np.testing.assert_allclose(m.dof_armature, armature, rtol=1e-12)
    rng = np.random.default_rng(abs(hash(label)) % 2**32)
    worst: dict[str, float] = {}

    def record(name, actual, expected):
        worst[name] = max(worst.get(name, 0.0), rel_err(actual, expected))

    for _ in range(N_STATES):
        q, v, a, _ = random_state(robot, rng)
        d.qpos[:] = q
        d.qvel[:] = v
        d.qacc[:] = a
        mujoco.mj_forward(m, d)
        M = np.zeros((m.nv, m.nv))
        mujoco.mj_fullM(m, d, M)  # MuJoCo >= 3.5 signature
        record("mj_fullM", dyn.mass_matrix(q, pi), M)
        record("qfrc_bias", dyn.nonlinear_effects(q, v, pi), d.qfrc_bias)
        d.qacc[:] = a
        rne = np.zeros(m.nv)
        mujoco.mj_rne(m, d, 1, rne)
        # mj_rne works on the bodies only; MuJoCo adds the armature in its mass matrix (qM).
        record("mj_rne", dyn.rnea(q, v, a, pi), rne + armature * a)
        jacp = np.zeros((3, m.nv))
        jacr = np.zeros((3, m.nv))
        mujoco.mj_jacSite(m, d, jacp, jacr, site)
        record("site_jacobian", dyn.jacobian(q), np.vstack([jacp, jacr]))
        T = np.array(dyn.fk(q))
        record("site_pos", T[:3, 3], d.site_xpos[site])
        record("site_rot", T[:3, :3], d.site_xmat[site].reshape(3, 3))
    failing = {k: e for k, e in worst.items() if e > RTOL}
    assert not failing, f"relative errors above {RTOL}: {failing}"


def test_actuators_are_geared_torque_motors_limited_by_table1(smec6):
    m = smec6.mujoco_model()
    for i, drive in enumerate(smec6.drives):
        assert m.actuator_gear[i, 0] == pytest.approx(drive.gear_ratio * drive.efficiency)
        np.testing.assert_allclose(m.actuator_ctrlrange[i], [-drive.motor.max_torque, drive.motor.max_torque])
        assert m.actuator_ctrllimited[i]
        # joint-side torque at full motor torque is the Table 1 limit
        assert m.actuator_gear[i, 0] * drive.motor.max_torque == pytest.approx(smec6.limits.torque_max[i])
    np.testing.assert_allclose(m.dof_damping, smec6.friction_viscous)
    np.testing.assert_allclose(m.dof_frictionloss, smec6.friction_coulomb)
