"""The simulated cell: scene structure, the stiffness the tool sees, the wrist F/T sensor and the
run-time payload, each checked against an independent model (numeric Pinocchio, statics)."""

from __future__ import annotations

import mujoco
import numpy as np
import pinocchio as pin
import pytest
from sim_helpers import JointPDGravity, PlanJointReference, deburr_plan, solve_tcp_pose, tcp_pose, tip_surface_force

import forgepath.robots as fr
from forgepath.control.cell.cell import Cell, build_cell
from forgepath.control.cell.scene import (
    FT_SITE,
    PAYLOAD_BODY,
    TIP_GEOM,
    TOOL_BODY,
    TOOL_SITE,
    CellOptions,
    scene_spec,
)
from forgepath.control.simulation.loop import run
from forgepath.planning import SurfacePatch

GRAVITY = np.array([0.0, 0.0, -9.81])


@pytest.fixture(scope="module")
def plan():
    return deburr_plan()


@pytest.fixture(scope="module")
def contact_start(plan):
    """Joint positions where the deburring tool first touches the workpiece (TCP on it)."""
    load_force = next(s for s in plan.segments if s.name == "load_force")
    return plan.trajectory.sample(np.array([load_force.t_start]))[0][0]


def test_tool_body_holds_sensor_tool_and_payload_at_the_flange(plan):
    cell = build_cell(plan.robot, plan.surfaces)
    m, d = cell.model, cell.data
    tool_body = m.body(TOOL_BODY)
    assert m.body(int(tool_body.parentid[0])).name == "link6"
    assert m.site(FT_SITE).bodyid[0] == tool_body.id and np.allclose(m.site(FT_SITE).pos, 0.0)
    assert m.site(TOOL_SITE).bodyid[0] == tool_body.id
    assert m.body(PAYLOAD_BODY).parentid[0] == tool_body.id
    assert m.geom(TIP_GEOM).bodyid[0] == tool_body.id
    kinds = {int(t) for t in m.sensor_type}
    assert {mujoco.mjtSensor.mjSENS_FORCE, mujoco.mjtSensor.mjSENS_TORQUE} <= kinds
    # The sensor sits at Pinocchio's flange frame and the tool site at its tool frame.
    rng = np.random.default_rng(3)
    data = plan.robot.model.createData()
    for _ in range(5):
        q = rng.uniform(-1.5, 1.5, 6)
        cell.reset(q)
        pin.framesForwardKinematics(plan.robot.model, data, q)
        flange = data.oMf[plan.robot.model.getFrameId("flange")]
        tool = data.oMf[plan.robot.tool_frame_id]
        np.testing.assert_allclose(d.site_xpos[cell.ft_site_id], flange.translation, atol=1e-9)
        np.testing.assert_allclose(d.site_xmat[cell.ft_site_id].reshape(3, 3), flange.rotation, atol=1e-9)
        position, rotation = cell.tool_pose()
        np.testing.assert_allclose(position, tool.translation, atol=1e-9)
        np.testing.assert_allclose(rotation, tool.rotation, atol=1e-9)


def test_the_tip_and_the_arm_collide_with_surfaces_only_never_with_each_other(plan):
    """Without planned obstacles: the tip and the arm's collision geoms touch the surface plates,
    nothing else collides (tests/test_unplanned_contact.py checks the obstacles' scheme)."""
    m = build_cell(plan.robot, plan.surfaces).model
    tip = m.geom(TIP_GEOM).id
    surfaces = {m.geom(f"surface_{name}_geom").id for name in plan.surfaces}
    arm = {g for g in range(m.ngeom) if m.geom(g).name.startswith(("link", "base_link")) and m.geom_contype[g]}
    assert len(arm) >= 7

    def collide(a: int, b: int) -> bool:
        return bool((m.geom_contype[a] & m.geom_conaffinity[b]) or (m.geom_contype[b] & m.geom_conaffinity[a]))

    for a in range(m.ngeom):
        for b in range(a + 1, m.ngeom):
            expected = bool({a, b} & surfaces) and bool({a, b} & (arm | {tip}))
            assert collide(a, b) == expected, (m.geom(a).name, m.geom(b).name)


def test_actuators_are_table1_torque_motors(plan):
    cell = build_cell(plan.robot, plan.surfaces)
    np.testing.assert_allclose(cell.gear * cell.ctrl_range[:, 1], plan.robot.limits.torque_max)
    armature = cell.model.dof_armature[cell.dof_adr]
    np.testing.assert_allclose(armature, plan.robot.model.armature)
    assert np.all(cell.model.dof_frictionloss[cell.dof_adr] > 0)


def _press(cell, robot, q_touch, normal, depths, payload, steps=700):
    """Hold the TCP at `depths` (m) below its touching pose with a stiff joint PD + gravity
    compensation; return the settled (penetration of the TCP, true normal force) pairs."""
    model = robot.model_with_payload(fr.Payload.from_dynamic_parameters(payload))
    data = model.createData()
    touch = tcp_pose(robot, q_touch)
    kp = np.array([2e5, 2e5, 2e5, 2e4, 2e4, 2e4])
    kd = np.array([4e3, 4e3, 4e3, 200.0, 200.0, 200.0])
    cell.set_payload(payload)
    cell.reset(q_touch)
    samples = []
    for depth in depths:
        target = pin.SE3(touch.rotation, touch.translation - depth * normal)
        q_target = solve_tcp_pose(robot, target, q_touch)
        for _ in range(steps):
            q, qd = cell.encoders()
            tau = pin.computeGeneralizedGravity(model, data, q) + kp * (q_target - q) - kd * qd
            cell.command_torque(tau)
            cell.step()
        cell.forward()
        assert np.max(np.abs(cell.encoders()[1])) < 1e-3, "not settled"
        position, _ = cell.tool_pose()
        samples.append((float((touch.translation - position) @ normal), tip_surface_force(cell)))
    return np.array(samples)


@pytest.mark.parametrize(
    "case, depths",
    [("workpiece", [0.5e-3, 1.0e-3, 1.5e-3, 2.0e-3, 2.5e-3]), ("stiff_die", [0.5e-3, 1.0e-3, 1.5e-3, 2.0e-3])],
)
def test_tool_sees_the_scenario_stiffness(plan, contact_start, case, depths, capsys):
    """Press the real tool into the surface by known amounts; the slope of the true contact
    force over the TCP's penetration is the stiffness the tool sees."""
    robot = plan.robot
    touch = tcp_pose(robot, contact_start)
    if case == "workpiece":
        surfaces = plan.surfaces
        surface = surfaces["workpiece"]
    else:  # a 2e6 N/m die (billet_transfer's) right under the same tool pose
        x, y, z = touch.translation
        surface = SurfacePatch("die", (x, y, z), normal=(0, 0, 1), x_axis=(1, 0, 0), stiffness=2e6, size=(0.3, 0.3))
        surfaces = {"die": surface}
    assert abs(surface.signed_distance(touch.translation)) < 1e-9
    cell = build_cell(robot, surfaces)
    payload = plan.trajectory.payload(np.array([0.0]))[0]  # the 6 kg spindle
    samples = _press(cell, robot, contact_start, np.array(surface.normal), depths, payload)
    stiffness, offset = np.polyfit(samples[:, 0], samples[:, 1], 1)
    with capsys.disabled():
        print(f"\n{case}: k_e = {surface.stiffness:.4e} N/m, tool sees {stiffness:.5e} N/m "
              f"({100 * (stiffness / surface.stiffness - 1):+.4f} %), force {samples[-1, 1]:.1f} N")  # fmt: skip
    assert stiffness == pytest.approx(surface.stiffness, rel=0.01)
    assert abs(offset) < 0.01 * samples[-1, 1]  # force starts at the surface (x_e) itself


def test_static_wrench_is_the_payload_weight(plan):
    """Held still, the F/T sensor reads the payload's weight acting at its centre of mass."""
    cell = build_cell(plan.robot, {})  # no surfaces: random poses would put the arm's links into them
    rng = np.random.default_rng(7)
    payload = fr.Payload(mass=17.0, com=(0.05, 0.12, -0.03), inertia=np.diag([0.09, 0.1, 0.12]))
    cell.set_payload(payload.dynamic_parameters())
    for _ in range(4):
        q = rng.uniform(-1.2, 1.2, 6)
        cell.reset(q)  # the motors hold the arm: at rest, no acceleration
        sensor_pos, sensor_rot = cell.sensor_pose()
        tool = tcp_pose(plan.robot, q)
        com = tool.act(np.array(payload.com))
        weight = payload.mass * GRAVITY
        expected = np.concatenate([sensor_rot.T @ weight, sensor_rot.T @ np.cross(com - sensor_pos, weight)])
        np.testing.assert_allclose(cell.wrist_wrench(), expected, atol=1e-6)
    cell.set_payload(np.zeros(10))  # detached: nothing left on the sensor
    cell.reset(q)
    np.testing.assert_allclose(cell.wrist_wrench(), 0.0, atol=1e-9)


def _set_spec_payload(spec: mujoco.MjSpec, payload: fr.Payload) -> None:
    body = spec.body(PAYLOAD_BODY)
    body.mass = payload.mass
    body.ipos = payload.com
    body.fullinertia = [*np.diag(payload.inertia), payload.inertia[0, 1], payload.inertia[0, 2], payload.inertia[1, 2]]


def _scene_with_payload_compiled(plan, payload: fr.Payload) -> tuple[mujoco.MjModel, mujoco.MjData]:
    spec = scene_spec(plan.robot, plan.surfaces, CellOptions())
    _set_spec_payload(spec, payload)
    model = spec.compile()
    return model, mujoco.MjData(model)


def test_payload_changed_at_run_time_gives_the_dynamics_of_a_compiled_one(plan):
    """Setting body mass, com and inertia at run time (no mj_setConst) gives the mass matrix,
    bias forces and sensor readings of a model compiled with that payload, and both agree with
    numeric Pinocchio's model with the payload appended."""
    cell = build_cell(plan.robot, plan.surfaces)
    rng = np.random.default_rng(11)
    inertia = np.array([[0.2, 0.03, -0.01], [0.03, 0.15, 0.02], [-0.01, 0.02, 0.1]])
    payload = fr.Payload(mass=25.0, com=(0.05, 0.12, -0.02), inertia=inertia)
    cell.set_payload(payload.dynamic_parameters())
    compiled, compiled_data = _scene_with_payload_compiled(plan, payload)
    robot_model = plan.robot.model_with_payload(payload)
    robot_data = robot_model.createData()
    nv = cell.model.nv
    for _ in range(3):
        q, qd = rng.uniform(-1.2, 1.2, 6), rng.normal(size=6)
        cell.reset(q, qd)
        compiled_data.qpos[cell.qpos_adr], compiled_data.qvel[cell.dof_adr] = q, qd
        compiled_data.ctrl[:] = cell.data.ctrl
        mujoco.mj_forward(compiled, compiled_data)
        mass_runtime, mass_compiled = np.zeros((nv, nv)), np.zeros((nv, nv))
        mujoco.mj_fullM(cell.model, cell.data, mass_runtime)
        mujoco.mj_fullM(compiled, compiled_data, mass_compiled)
        dofs = np.ix_(cell.dof_adr, cell.dof_adr)
        np.testing.assert_allclose(mass_runtime, mass_compiled, atol=1e-10)
        np.testing.assert_allclose(cell.data.qfrc_bias, compiled_data.qfrc_bias, atol=1e-9)
        np.testing.assert_allclose(cell.data.sensordata, compiled_data.sensordata, atol=1e-6)
        pin_mass = pin.crba(robot_model, robot_data, q)  # armature included
        np.testing.assert_allclose(mass_runtime[dofs], np.triu(pin_mass) + np.triu(pin_mass, 1).T, atol=1e-9)
        np.testing.assert_allclose(cell.data.qfrc_bias[cell.dof_adr],
                                   pin.rnea(robot_model, robot_data, q, qd, np.zeros(6)), atol=1e-8)  # fmt: skip
    cell.set_payload(np.zeros(10))  # detach: back to the arm alone
    cell.reset(q, qd)
    bare = plan.robot.model.createData()
    np.testing.assert_allclose(cell.data.qfrc_bias[cell.dof_adr], pin.rnea(plan.robot.model, bare, q, qd, np.zeros(6)),
                               atol=1e-8)  # fmt: skip


def test_closed_loop_with_a_run_time_payload_is_that_with_the_payload_compiled_in(plan):
    """Beyond the rigid-body terms: friction, limit and contact regularisation use constants the
    compiler derives from the masses (dof_invweight0, ...); the cell recomputes them, so the
    whole run is the same as with a model compiled with the payload."""
    spindle = plan.trajectory.payload(np.array([0.0]))[0]
    spec = scene_spec(plan.robot, plan.surfaces, CellOptions())
    _set_spec_payload(spec, fr.Payload.from_dynamic_parameters(spindle))
    compiled = Cell(plan.robot, plan.surfaces, CellOptions(), spec)
    compiled._payload = spindle.copy()  # already carried: the run must not touch the model
    at_run_time = build_cell(plan.robot, plan.surfaces)
    schedule = plan.trajectory.payload
    logs = [run(cell, JointPDGravity(plan.robot), PlanJointReference(plan), 1.0, payload_schedule=schedule)
            for cell in (compiled, at_run_time)]  # fmt: skip
    # Equal to rounding (the inertia's principal axes are computed differently); without
    # mj_setConst they differ by 4e-5 rad after this 1 s (2e-4 rad after 4 s).
    np.testing.assert_allclose(logs[0]["q"], logs[1]["q"], rtol=0, atol=1e-12)
    np.testing.assert_allclose(logs[0]["wrench_true"], logs[1]["wrench_true"], rtol=0, atol=1e-9)


def test_a_non_finite_torque_is_refused_before_it_reaches_mujoco(plan):
    cell = build_cell(plan.robot, plan.surfaces)
    ctrl = cell.data.ctrl.copy()
    with pytest.raises(ValueError, match="non-finite"):
        cell.command_torque(np.array([0, np.nan, 0, 0, 0, 0]))
    np.testing.assert_array_equal(cell.data.ctrl, ctrl)


def test_a_pressed_surface_follows_a_retracting_tool_without_losing_contact(plan, contact_start):
    """Withdraw the pressed tool slowly: the plate must follow it, the force falling with the
    penetration at every step (a contact dropped for a step lets the plate spring back and
    strike the tip: force spikes far above k_e * penetration)."""
    robot = plan.robot
    surface = plan.surfaces["workpiece"]
    cell = build_cell(robot, plan.surfaces)
    payload = plan.trajectory.payload(np.array([0.0]))[0]
    model = robot.model_with_payload(fr.Payload.from_dynamic_parameters(payload))
    data = model.createData()
    touch = tcp_pose(robot, contact_start)
    normal = np.array(surface.normal)
    deep = solve_tcp_pose(robot, pin.SE3(touch.rotation, touch.translation - 2.0e-3 * normal), contact_start)
    shallow = solve_tcp_pose(robot, pin.SE3(touch.rotation, touch.translation - 0.5e-3 * normal), contact_start)
    kp = np.array([2e5, 2e5, 2e5, 2e4, 2e4, 2e4])
    kd = np.array([4e3, 4e3, 4e3, 200.0, 200.0, 200.0])
    cell.set_payload(payload)
    cell.reset(contact_start)
    forces, springs = [], []
    for k in range(1500):
        s = np.clip((k - 500) / 500, 0.0, 1.0)  # press for 0.5 s, withdraw 1.5 mm in 0.5 s, hold
        target = (1 - s) * deep + s * shallow
        q, qd = cell.encoders()
        cell.command_torque(pin.computeGeneralizedGravity(model, data, q) + kp * (target - q) - kd * qd)
        cell.step()
        cell.forward()
        forces.append(tip_surface_force(cell))
        springs.append(surface.stiffness * cell.surface_displacement("workpiece"))
    forces, springs = np.array(forces)[300:], np.array(springs)[300:]
    assert np.min(springs) > 20.0  # always pressed
    assert np.max(np.abs(forces - springs)) < 0.02 * np.max(springs)


def test_the_cell_is_built_from_the_plans_surface_patches(plan):
    """plan.surfaces are the scenario's surfaces as planning-layer values, in the same frame."""
    assert set(plan.surfaces) == set(plan.scenario.surfaces)
    for name, surface in plan.scenario.surfaces.items():
        patch = plan.surfaces[name]
        assert isinstance(patch, SurfacePatch) and patch.name == name
        assert patch.position == surface.position and patch.normal == surface.normal
        assert patch.stiffness == surface.stiffness and patch.size == surface.size
        assert np.array_equal(patch.rotation(), surface.rotation())
    assert build_cell(plan.robot, plan.surfaces).xml == build_cell(plan.robot, plan.scenario.surfaces).xml


def test_a_surface_patch_needs_a_unit_normal_an_in_plane_axis_and_a_stiffness():
    with pytest.raises(ValueError, match="unit"):
        SurfacePatch("s", (0, 0, 0), normal=(0, 0, 2), x_axis=(1, 0, 0), stiffness=1e5)
    with pytest.raises(ValueError, match="in the plane"):
        SurfacePatch("s", (0, 0, 0), normal=(0, 0, 1), x_axis=(0, 1, 0.1) / np.linalg.norm((0, 1, 0.1)), stiffness=1e5)
    with pytest.raises(ValueError, match="stiffness"):
        SurfacePatch("s", (0, 0, 0), normal=(0, 0, 1), x_axis=(1, 0, 0), stiffness=0.0)
    patch = SurfacePatch("s", (0, 0, 1), normal=(0, 0, 1), x_axis=(1, 0, 0), stiffness=1e5)
    assert patch.y_axis == (0.0, 1.0, 0.0) and patch.signed_distance((3, 4, 1.5)) == pytest.approx(0.5)


def test_the_contacts_time_constant_follows_the_physics_step_unless_set(plan):
    # MuJoCo's contact penetration settles at 1 / timeconst whatever presses it: a stiff plate
    # simulated at a small step would otherwise sit behind a 2 ms (about 2e6 N/m) series spring
    cell = build_cell(plan.robot, plan.surfaces)
    contacts = [cell.tip_geom_id, cell.model.geom("surface_workpiece_geom").id]
    np.testing.assert_allclose(cell.model.geom_solref[contacts, 0], 0.002)  # 2 steps of 1 ms
    cell.set_physics_step(1e-4)
    assert cell.model.opt.timestep == 1e-4
    np.testing.assert_allclose(cell.model.geom_solref[contacts, 0], 2e-4)
    robot_geoms = [g for g in range(cell.model.ngeom) if cell.model.geom_bodyid[g] != cell.model.geom_bodyid[contacts[0]]
                   and g not in contacts and cell.model.geom_conaffinity[g] == 0]  # fmt: skip
    assert robot_geoms and not np.allclose(cell.model.geom_solref[robot_geoms, 0], 2e-4)  # only the tip's contacts
    fixed = build_cell(plan.robot, plan.surfaces, CellOptions(contact_timeconst=0.004))
    fixed.set_physics_step(1e-4)
    np.testing.assert_allclose(fixed.model.geom_solref[contacts, 0], 0.004)


def test_a_joint_below_its_breakaway_torque_sticks_at_the_default_friction_time_constant(plan):
    # MuJoCo's default joint friction (solreffriction 20 ms) lets a joint at rest creep under a
    # torque below its Coulomb friction; at 2 physics steps it creeps about 10x less (MuJoCo's
    # soft constraint leaves some: 13 urad in 0.2 s at 80 % of breakaway)
    def creep(options: CellOptions) -> float:
        cell = build_cell(plan.robot, plan.surfaces, options)
        q0 = plan.trajectory.sample(np.array([0.0]))[0][0]
        cell.reset(q0)
        friction = cell.model.dof_frictionloss[cell.dof_adr]
        assert friction[0] > 0.0
        push = np.zeros(cell.nq)
        push[0] = 0.8 * friction[0]  # the base joint turns about the vertical: no gravity on it
        for _ in range(200):  # 0.2 s
            cell.forward()
            cell.command_torque(cell.data.qfrc_bias[cell.dof_adr] + push)
            cell.step()
        return abs(float(cell.encoders()[0][0] - q0[0]))

    np.testing.assert_allclose(build_cell(plan.robot, plan.surfaces).model.dof_solref[:6, 0], 0.002)
    stuck, creeping = creep(CellOptions()), creep(CellOptions(joint_friction_timeconst=0.02))
    assert stuck < 3e-5 and creeping > 5.0 * stuck, (stuck, creeping)
