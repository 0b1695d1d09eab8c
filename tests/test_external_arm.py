"""An external arm simulates as smec6 does: the UR10 of example-robot-data (its URDF, through a
package:// URI) gets torque motors with its effort limits, its joint ranges and its STL collision
meshes in MuJoCo, and its scenario goes through plan, simulate (hybrid, pid), compare and the
C export (built with make). Real MuJoCo, no mocks."""

from __future__ import annotations

import shutil
import subprocess
import xml.etree.ElementTree as ET

import mujoco
import numpy as np
import pinocchio as pin
import pytest

import forgepath as fp
import forgepath.robots as fr
from forgepath.cli import _metrics_table
from forgepath.robots.loader import resolve_package_uri
from forgepath.robots.mjcf import COLLISION_GROUP, ROBOT_COLLISION_BIT
from forgepath.simulate import safety_problems

UR10_URI = "package://example-robot-data/robots/ur_description/urdf/ur10_robot.urdf"
SCENARIO = __import__("pathlib").Path(__file__).parent.parent / "scenarios" / "ur10_deburr.yaml"


@pytest.fixture(scope="module")
def ur10() -> fr.Robot:
    return fr.load(UR10_URI, tool_frame="tool0")


@pytest.fixture(scope="module")
def plan():
    # The dense collision check of the UR10's meshes takes minutes (its forearm and wrist 2 stay
    # ~2 cm apart, so conservative advancement takes small steps): skipped here; the scenario is
    # collision-free with it (forgepath plan scenarios/ur10_deburr.yaml).
    return fp.plan(SCENARIO, check_collisions=False)


def test_the_ur10_cell_has_motors_with_the_urdfs_effort_limits_ranges_and_collision_meshes(ur10):
    urdf = ET.parse(resolve_package_uri(UR10_URI)).getroot()
    joints = [j for j in urdf.iter("joint") if j.get("type") in ("revolute", "continuous")]
    assert [j.get("name") for j in joints] == ur10.joint_names
    effort = np.array([float(j.find("limit").get("effort")) for j in joints])
    lower = np.array([float(j.find("limit").get("lower")) for j in joints])
    upper = np.array([float(j.find("limit").get("upper")) for j in joints])

    m = ur10.mujoco_model()
    assert m.nu == 6
    for i, name in enumerate(ur10.joint_names):
        motor = m.actuator(f"{name}_motor")
        joint = m.joint(name)
        assert motor.trntype[0] == mujoco.mjtTrn.mjTRN_JOINT and motor.trnid[0] == joint.id
        assert motor.gear[0] == 1.0 and m.actuator_ctrllimited[motor.id]
        np.testing.assert_allclose(motor.ctrlrange, [-effort[i], effort[i]])
        assert m.jnt_limited[joint.id]
        np.testing.assert_allclose(m.jnt_range[joint.id], [lower[i], upper[i]])
    np.testing.assert_allclose(ur10.limits.torque_max, effort)

    # collision geometry: one mesh geom per link with an STL <collision>, in the arm's scheme
    meshes = [g for g in range(m.ngeom) if m.geom_type[g] == mujoco.mjtGeom.mjGEOM_MESH]
    assert len(meshes) == 7 and m.nmesh == 7
    for g in range(m.ngeom):
        assert m.geom_contype[g] == ROBOT_COLLISION_BIT and m.geom_conaffinity[g] == 0
        assert m.geom_group[g] == COLLISION_GROUP
    # MuJoCo places each collision mesh where Pinocchio (coal) does
    geometry = ur10.collision_model()
    q = np.array([0.3, -1.2, 1.5, -1.0, -1.4, 0.5])
    data = mujoco.MjData(m)
    data.qpos[:] = q
    mujoco.mj_forward(m, data)
    pdata = ur10.model.createData()
    gdata = pin.GeometryData(geometry)
    pin.updateGeometryPlacements(ur10.model, pdata, geometry, gdata, q)
    for obj, placement in zip(geometry.geometryObjects, gdata.oMg):
        if not obj.meshPath.lower().endswith(".stl"):
            continue
        body = obj.name.rsplit("_", 1)[0]
        g = m.geom(f"{body}_collision0").id
        # MuJoCo recentres a mesh at its centroid: compare the meshes' world bounding boxes
        mesh = m.geom_dataid[g]
        local = m.mesh_vert[m.mesh_vertadr[mesh] : m.mesh_vertadr[mesh] + m.mesh_vertnum[mesh]]
        in_mujoco = data.geom_xpos[g] + local @ data.geom_xmat[g].reshape(3, 3).T
        in_coal = placement.translation + np.asarray(obj.geometry.vertices()) @ placement.rotation.T
        np.testing.assert_allclose(in_mujoco.min(axis=0), in_coal.min(axis=0), atol=1e-5)
        np.testing.assert_allclose(in_mujoco.max(axis=0), in_coal.max(axis=0), atol=1e-5)


def test_the_ur10_cell_has_the_tool_and_the_scenarios_solids(plan):
    from forgepath.control.cell.cell import build_cell

    cell = build_cell(plan.robot, plan.surfaces, task=plan.task)
    m = cell.model
    assert len(cell.actuator_ids) == 6
    assert m.geom("obstacle_stand_geom").size == pytest.approx([0.2, 0.15, 0.125])
    assert m.geom("surface_plate_geom").size[2] == pytest.approx(0.025)
    assert m.geom("tool_shape0").size[:2] == pytest.approx([0.035, 0.055])


def _until_deburring(plan) -> float:
    """s: the approach (gentle: 100 mm/s), the descent and the loading, then 1 s of deburring."""
    return next(s for s in plan.segments if s.name == "deburr").t_start + 1.0


@pytest.fixture(scope="module")
def runs(plan):
    duration = _until_deburring(plan)
    return {c: fp.simulate(None, controller=c, plan=plan, duration=duration) for c in ("hybrid", "pid", "ctc")}


def test_the_ur10_scenario_simulates_with_the_hybrid_controller(runs):
    m, log = runs["hybrid"].metrics, runs["hybrid"].log
    assert m["diverged"] == 0 and m["nan_hold_s"] == 0.0
    assert log.duration == pytest.approx(_until_deburring(runs["hybrid"].plan), abs=1e-3)
    assert log["in_contact"][log["contact_ref"]].mean() > 0.95  # pressing the plate from load_force on
    assert m["rms_force_error_N"] < 5.0 and m["rms_position_error_mm"] < 2.0
    assert m["unplanned_contact_peak_force_N"] == 0.0 and "unplanned_contacts" not in m


def test_the_ur10_with_its_links_model_20_percent_heavy_presses_the_plate_without_a_stop(plan):
    # The UR10 has no joint friction: what its observer learned before the touch is the model's
    # error, which stays when the tool is pressed on (fp_force_gains.c, release_normal_disturbance).
    # Dropped, the arm lifted off the plate by the weight no longer compensated and stopped on
    # tracking at 4.775 s (0.02 m).
    assert not np.any(plan.robot.friction_coulomb)
    result = fp.simulate(None, plan=plan, duration=_until_deburring(plan), model_mass_scale=1.2)
    m, log = result.metrics, result.log
    assert safety_problems(result) == [] and not np.any(log["stopping"])
    assert log["in_contact"][log["contact_ref"]].mean() > 0.95
    assert m["rms_force_error_N"] < 5.0 and m["max_position_error_mm"] < 5.0


@pytest.mark.parametrize("rate", [20.0, -20.0])
def test_a_reading_drifting_along_the_plates_normal_is_named_before_the_ur10_presses_past_or_lifts_off(plan, rate):
    """A bias drifting along the plate's normal (sensor y) from 5.0 s, while deburring. Read low
    (+20 N/s), the tool presses harder than read: implied_force above, at force_limit (75 N).
    Read high (-20 N/s), it presses less: implied_force below (2 x 50 - 75 = 25 N), before the
    lift-off, after which the dynamics would go on compensating 50 N that is not there: the
    UR10's wrist swung the tool 23 mm in 70 ms, and its stop struck the plate with 333 N."""
    from forgepath.control import faults as F
    from forgepath.control.hybrid.step_status import EVENT_KINDS

    drift = F.FTBiasDrift(rate=(0.0, rate, 0.0, 0.0, 0.0, 0.0), at=5.0)
    result = fp.simulate(plan, duration=7.6, faults=[drift])
    log = result.log
    k = np.flatnonzero(log["event"] > 0)[0]
    assert EVENT_KINDS[int(log["event"][k])] == "implied_force"
    assert log["event_index"][k] == (-1 if rate > 0 else 0)
    assert log["event_threshold"][k] == (75.0 if rate > 0 else 25.0)
    assert 5.5 < log["t"][k] < 6.6
    true_force = log["force_n"][k]
    assert (75.0 <= true_force < 80.0) if rate > 0 else (20.0 < true_force <= 25.0)
    assert np.max(log["force_n"][k:]) <= max(true_force, 51.0)  # the stop lifts the tool off, no strike
    (problem,) = safety_problems(result)  # what the CLI prints, and exits 4 with
    side = (
        "beyond the force limit (75 N)" if rate > 0 else "as far below the plan's force as the limit is above it (25 N)"
    )
    assert problem.startswith("protective stop (implied_force) at t = ") and side in problem


def test_the_ur10_scenario_simulates_with_pid_and_ctc_and_compares(runs):
    for name in ("pid", "ctc"):
        m = runs[name].metrics
        assert m["diverged"] == 0 and np.isfinite(m["rms_position_error_mm"])
        for contact in m.get("unplanned_contacts", ()):  # pid sags under gravity at the start
            assert contact["peak_force_N"] > 0 and len(contact["bodies"]) == 2
    table = _metrics_table(runs)
    assert "unplanned contact peak [N]" in table and all(name in table for name in runs)
    assert runs["hybrid"].metrics["rms_force_error_N"] < runs["pid"].metrics["rms_force_error_N"]


def test_the_ur10_scenario_exports_to_c_that_builds_with_make(plan, tmp_path):
    if shutil.which("make") is None:
        pytest.skip("make is not installed")
    exported = fp.export_c(None, tmp_path / "ur10_c", plan=plan)
    assert exported is not None
    made = subprocess.run(["make", "-j2"], cwd=tmp_path / "ur10_c", capture_output=True, text=True, timeout=600)
    assert made.returncode == 0, made.stdout + made.stderr
