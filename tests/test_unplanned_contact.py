"""Collisions the planner missed show in simulation: the cell has the plan's obstacles (static
bodies), the surfaces' solids and the tool's and payloads' shapes; a contact of the arm or the
tool with anything but an intended contact is logged per step, listed in the metrics (bodies,
time, force) and makes `forgepath simulate` exit with LIMITS_OR_SAFETY (real MuJoCo, no mocks)."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from blocked_descent import BLOB, BLOCK, SCENARIO

import forgepath as fp
from forgepath.control.cell.cell import build_cell
from forgepath.control.cell.scene import SOLID_AFFINITY, SURFACE_AFFINITY, TIP_GEOM, TOOL_SHAPE_BIT
from forgepath.exit_codes import ExitCode
from forgepath.robots.mjcf import ROBOT_COLLISION_BIT

ROOT = Path(__file__).parent.parent


def _scenario(tmp_path: Path, name: str, extra: str) -> Path:
    path = tmp_path / f"{name}.yaml"
    path.write_text(SCENARIO.format(name=name, extra=extra))
    return path


def test_the_cell_has_the_plans_obstacles_surface_solids_and_tool_shapes():
    plan = fp.plan(ROOT / "scenarios" / "deburr_casting.yaml", jerk_limited=False, check_collisions=False)
    cell = build_cell(plan.robot, plan.surfaces, task=plan.task)
    m = cell.model
    for name, obstacle in plan.task.obstacles.items():
        g = m.geom(f"obstacle_{name}_geom").id
        assert m.geom_contype[g] == 0 and m.geom_conaffinity[g] == SOLID_AFFINITY
        np.testing.assert_allclose(m.body(f"obstacle_{name}").pos, 0.0)  # static, posed by the geom
        np.testing.assert_allclose(cell.data.geom_xpos[g], obstacle.position, atol=1e-12)
    stand = m.geom("obstacle_fixture_stand_geom")
    np.testing.assert_allclose(stand.size, [0.4, 0.4, 0.2])
    boss = m.geom("obstacle_casting_boss_geom")
    np.testing.assert_allclose(boss.size[:2], [0.08, 0.05])
    # the surface plates are the solids behind the patches, their thickness deep
    for name, patch in plan.surfaces.items():
        geom = m.geom(f"surface_{name}_geom")
        assert geom.size[2] == pytest.approx(patch.thickness / 2)
        assert m.geom_conaffinity[geom.id] == SURFACE_AFFINITY
    tool = m.geom("tool_shape0")
    assert m.geom_contype[tool.id] == TOOL_SHAPE_BIT and m.geom_conaffinity[tool.id] == 0
    spindle = m.geom("payload_shape_spindle_0")
    cell.set_segment(plan.segments[0].index)  # carried from the start: its solid collides
    assert m.geom_contype[spindle.id] == TOOL_SHAPE_BIT
    # what collides with what: obstacles with tip, arm and tool solids; plates with tip and arm
    tip = m.geom(TIP_GEOM).id
    assert m.geom_contype[tip] & SOLID_AFFINITY and m.geom_contype[tip] & SURFACE_AFFINITY
    assert ROBOT_COLLISION_BIT & SOLID_AFFINITY and ROBOT_COLLISION_BIT & SURFACE_AFFINITY
    assert not TOOL_SHAPE_BIT & SURFACE_AFFINITY


def test_a_planned_obstacle_the_planner_was_told_to_ignore_is_an_unplanned_contact(tmp_path):
    path = _scenario(tmp_path, "blocked", BLOCK)
    with pytest.raises(fp.ScenarioError, match="block"):
        fp.plan(path, jerk_limited=False)
    plan = fp.plan(path, jerk_limited=False, allow_collisions=True)
    result = fp.simulate(None, controller="pid", plan=plan)
    log, m = result.log, result.metrics
    contacts = m["unplanned_contacts"]
    first = contacts[0]
    assert "obstacle_block" in first["bodies"] and "tool_body" in first["bodies"]
    # the TCP (the tip's far point) reaches the block's top face (z = 1.025 m) after ~1.15 s
    assert 0.9 < first["t_first"] < 1.4 and first["t_last"] >= first["t_first"]
    assert first["peak_force_N"] > 10.0
    assert m["unplanned_contact_peak_force_N"] >= first["peak_force_N"] - 1e-9
    hit = np.flatnonzero(log["unplanned_contact_force_n"] > 0)
    assert log["t"][hit[0]] == pytest.approx(first["t_first"])
    g1, g2 = log["unplanned_contact_geoms"][hit[0], 0]
    assert {log.geom_bodies[g1], log.geom_bodies[g2]} == set(first["bodies"])
    assert not log["in_contact"][hit].any()  # not counted as a surface contact


def test_the_intended_contact_is_not_an_unplanned_one():
    plan = fp.plan(ROOT / "scenarios" / "deburr_casting.yaml", jerk_limited=False, check_collisions=False)
    result = fp.simulate(None, controller="hybrid", plan=plan, duration=5.0)
    assert result.log["in_contact"].any()
    assert result.metrics["unplanned_contact_peak_force_N"] == 0.0
    assert "unplanned_contacts" not in result.metrics


def test_forgepath_simulate_exits_4_on_an_unplanned_fault_obstacle(tmp_path):
    path = _scenario(tmp_path, "blob", BLOB)
    script = "import sys\nfrom forgepath.cli import main\nsys.exit(main(sys.argv[1:]))\n"
    done = subprocess.run([sys.executable, "-c", script, "simulate", str(path), "--controller", "pid", "--duration",
                           "2", "-o", str(tmp_path / "out"), "-q"], capture_output=True, text=True, timeout=900,
                          cwd=ROOT)  # fmt: skip
    assert done.returncode == ExitCode.LIMITS_OR_SAFETY, done.stderr
    lines = [line for line in done.stderr.splitlines() if "unplanned contact" in line]
    assert len(lines) == 1, done.stderr
    assert "unplanned_blob" in lines[0] and "tool_body" in lines[0] and " N" in lines[0] and "t = " in lines[0]
    assert "unplanned contact peak" in done.stdout
    import json

    metrics = json.loads((tmp_path / "out" / "metrics.json").read_text())
    assert metrics["unplanned_contacts"][0]["peak_force_N"] > 0
    assert metrics["unplanned_contact_peak_force_N"] > 0
