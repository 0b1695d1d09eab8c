"""The dynamics shipped for the built-in robots (robots/data/generated): up to date, loaded
without a compiler, and correct for every TCP offset the shipped scenarios use."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap
from importlib import metadata
from pathlib import Path

import casadi
import numpy as np
import pinocchio as pin
import pytest
from conftest import random_payload, random_state, rel_err

import forgepath.robots as fr
from forgepath.robots import codegen
from forgepath.robots.codegen import ship
from forgepath.robots.dynamics import parameter_transform
from forgepath.scenario import load_scenario

SCENARIOS = sorted((Path(__file__).parent.parent / "scenarios").glob("*.yaml"))
RTOL = 1e-9


def _tcp_robot(path: Path) -> fr.Robot:
    """The robot of a scenario with its TCP, as forgepath.planner builds it."""
    scenario = load_scenario(path)
    robot = scenario.load_robot()
    if scenario.tool.offset is not None:
        robot = robot.with_tool(scenario.tool.offset.se3())
    return robot


def _shipped(name: str) -> Path:
    text, _ = ship.shipped_models()[name]
    folder = codegen.shipped_directory(text)
    assert folder is not None, f"no shipped dynamics for {name}: run python -m forgepath.robots.codegen.ship"
    return folder


@pytest.mark.parametrize("name", fr.builtin_names())
def test_every_builtin_robot_has_its_dynamics_shipped(name):
    folder = _shipped(name)
    manifest = json.loads((folder / codegen.MANIFEST_FILE).read_text())
    assert manifest["model_hash"] == folder.name
    assert manifest["functions"] == list(codegen.FUNCTION_NAMES)
    assert sum(p.stat().st_size for p in folder.iterdir()) < 5e6


# Scenarios of built-in robots; an external arm's (ur10_deburr: a URDF) are generated on first use.
BUILTIN_SCENARIOS = [p for p in SCENARIOS if load_scenario(p).robot.name is not None]


@pytest.mark.parametrize("path", BUILTIN_SCENARIOS, ids=[p.stem for p in BUILTIN_SCENARIOS])
def test_every_shipped_scenario_finds_the_shipped_functions(path):
    robot = _tcp_robot(path)
    base, _ = codegen.tool_at_joint(robot.model, robot.tool_frame)
    assert codegen.shipped_directory(codegen.model_text(base, robot.tool_frame)) is not None


def _signature(f: casadi.Function):
    return (
        f.name(),
        f.name_in(),
        f.name_out(),
        [f.sparsity_in(i).serialize() for i in range(f.n_in())],
        [f.sparsity_out(i).serialize() for i in range(f.n_out())],
    )


def test_regenerating_reproduces_the_shipped_files(tmp_path):
    """The real generator, run now, writes what is shipped: byte-equal when generated with the
    installed casadi and pin (the serialization is deterministic), else equal signatures and
    values at random points."""
    folders = ship.regenerate_shipped(tmp_path)
    assert sorted(p.name for p in folders) == sorted(p.name for p in codegen.SHIPPED_DIR.iterdir() if p.is_dir())
    rng = np.random.default_rng(11)
    for fresh in folders:
        shipped = codegen.SHIPPED_DIR / fresh.name
        assert sorted(p.name for p in fresh.iterdir()) == sorted(p.name for p in shipped.iterdir())
        assert (fresh / codegen.MODEL_FILE).read_text() == (shipped / codegen.MODEL_FILE).read_text()
        manifest = json.loads((shipped / codegen.MANIFEST_FILE).read_text())
        same_versions = (manifest["casadi"], manifest["pin"]) == (metadata.version("casadi"), metadata.version("pin"))
        for name in codegen.FUNCTION_NAMES:
            a, b = (casadi.Function.load(str(d / f"{name}.casadi")) for d in (fresh, shipped))
            assert _signature(a) == _signature(b)
            for _ in range(20):
                args = [rng.normal(size=a.size_in(i)) for i in range(a.n_in())]
                np.testing.assert_allclose(np.array(a(*args)), np.array(b(*args)), rtol=1e-12, atol=1e-12)
            if same_versions:
                assert (fresh / f"{name}.casadi").read_bytes() == (shipped / f"{name}.casadi").read_bytes(), name
        if same_versions:
            assert (fresh / codegen.MANIFEST_FILE).read_text() == (shipped / codegen.MANIFEST_FILE).read_text()


def test_shipped_dynamics_load_without_a_compiler(tmp_path):
    """A fresh process with an empty cache and no C++ compiler on PATH gets smec6's dynamics
    (default TCP and the default scenario's) and they agree with numeric Pinocchio."""
    cache = tmp_path / "cache"
    script = textwrap.dedent(
        """
        import numpy as np, pinocchio as pin, forgepath.robots as fr
        from forgepath.robots import codegen
        def refuse(*args, **kwargs):
            raise AssertionError("the generator was asked for")
        codegen.generator_executable = refuse
        codegen.find_compiler = refuse
        smec6 = fr.load("smec6")
        tcp = smec6.with_tool(pin.SE3(np.eye(3), np.array([0.0, 0.0, 0.25])))
        rng = np.random.default_rng(1)
        worst = 0.0
        for robot in (smec6, tcp):
            dyn = robot.dynamics()
            pi = fr.Payload(mass=8.0, com=(0.02, 0.0, 0.1)).dynamic_parameters()
            model = robot.model_with_payload(fr.Payload(mass=8.0, com=(0.02, 0.0, 0.1)))
            data = model.createData()
            for _ in range(50):
                q, v, a = rng.uniform(-2, 2, size=(3, 6))
                tau = np.array(dyn.rnea(q, v, a, pi)).ravel()
                ref = pin.rnea(model, data, q, v, a)
                worst = max(worst, np.max(np.abs(tau - ref)) / max(np.max(np.abs(ref)), 1.0))
        print(worst)
        """
    )
    env = {k: v for k, v in os.environ.items() if k != "CXX"}
    env.update(FORGEPATH_CACHE_DIR=str(cache), PATH=str(tmp_path / "empty-bin"))
    result = subprocess.run([sys.executable, "-c", script], env=env, capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, result.stderr
    assert float(result.stdout) < RTOL
    assert not list(cache.glob("generator-*")) and not (cache / "objects").exists() and not (cache / "robots").exists()


@pytest.mark.parametrize("path", SCENARIOS, ids=[p.stem for p in SCENARIOS])
def test_composed_tool_functions_match_numeric_pinocchio(path):
    """Each scenario's TCP composed onto the shipped (tool-at-joint) functions: every function
    against numeric Pinocchio on the model with that tool frame and a random payload."""
    _assert_matches_pinocchio(_tcp_robot(path), np.random.default_rng(len(path.stem)))


def test_composed_rotated_tools_match_numeric_pinocchio(smec6, ur5):
    """A TCP offset with a rotation, on smec6 (shipped functions) and on UR5 (generated, not
    shipped: its tool frame as loaded, then moved)."""
    rng = np.random.default_rng(4)
    offset = pin.SE3(pin.rpy.rpyToMatrix(0.3, -0.5, 1.1), np.array([0.05, -0.02, 0.15]))
    _assert_matches_pinocchio(smec6.with_tool(offset), rng)
    _assert_matches_pinocchio(ur5, rng)
    _assert_matches_pinocchio(ur5.with_tool(offset), rng)


def _assert_matches_pinocchio(robot: fr.Robot, rng: np.random.Generator) -> None:
    dyn = robot.dynamics()
    payload = random_payload(rng)
    pi = payload.dynamic_parameters()
    model = robot.model_with_payload(payload)
    data = model.createData()
    bare = robot.model.createData()
    fid = robot.tool_frame_id
    worst: dict[str, float] = {}

    def record(name, actual, expected):
        worst[name] = max(worst.get(name, 0.0), rel_err(actual, expected))

    for _ in range(40):
        q, v, a, tau = random_state(robot, rng)
        record("rnea", dyn.rnea(q, v, a, pi), pin.rnea(model, data, q, v, a))
        record("aba", dyn.aba(q, v, tau, pi), pin.aba(model, data, q, v, tau))
        M = pin.crba(model, data, q)
        record("mass_matrix", dyn.mass_matrix(q, pi), np.triu(M) + np.triu(M, 1).T)
        record("gravity", dyn.gravity(q, pi), pin.computeGeneralizedGravity(model, data, q))
        record("nle", dyn.nonlinear_effects(q, v, pi), pin.nonLinearEffects(model, data, q, v))
        tau0 = np.array(dyn.rnea(q, v, a, np.zeros(10))).ravel()
        record(
            "payload_regressor", tau0 + np.array(dyn.payload_regressor(q, v, a)) @ pi, pin.rnea(model, data, q, v, a)
        )
        pin.forwardKinematics(robot.model, bare, q, v, np.zeros(robot.nq))
        pin.updateFramePlacements(robot.model, bare)
        pose = bare.oMf[fid]
        record("fk", dyn.fk(q), pose.homogeneous)
        acc = pin.getFrameClassicalAcceleration(robot.model, bare, fid, pin.LOCAL_WORLD_ALIGNED)
        record("jacobian_dot_v", dyn.jacobian_dot_v(q, v), acc.vector)
        J = pin.computeFrameJacobian(robot.model, bare, q, fid, pin.LOCAL_WORLD_ALIGNED)
        record("jacobian", dyn.jacobian(q), J)
        rpy = np.array(dyn.tool_rpy(q)).ravel()
        record("tool_rpy", pin.rpy.rpyToMatrix(rpy), pose.rotation)
        record("rpy_rate_map", dyn.rpy_rate_map(q), pin.rpy.computeRpyJacobianInverse(rpy, pin.WORLD))
    failing = {k: e for k, e in worst.items() if e > RTOL}
    assert not failing, f"relative errors above {RTOL}: {failing}"


def test_parameter_transform_moves_a_body_like_pinocchio():
    for _ in range(20):
        placement = pin.SE3.Random()
        inertia = pin.Inertia.Random()
        expected = placement.act(inertia).toDynamicParameters()
        np.testing.assert_allclose(parameter_transform(placement) @ inertia.toDynamicParameters(), expected, atol=1e-12)
    np.testing.assert_array_equal(parameter_transform(pin.SE3.Identity()), np.eye(10))
