"""The dynamics generator: cache, concurrency, missing compiler, CasADi C code generation."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import textwrap
from pathlib import Path

import casadi
import numpy as np
import pytest

import forgepath.robots as fr
from forgepath.robots import codegen


def test_c_code_generated_from_the_functions_compiles_and_agrees(tmp_path, smec6):
    dyn = smec6.dynamics()
    gen = casadi.CodeGenerator("smec6_dyn.c", {"with_header": True})
    for f in (dyn.rnea, dyn.fk, dyn.jacobian):
        gen.add(f)
    gen.generate(str(tmp_path) + os.sep)
    lib = tmp_path / "smec6_dyn.so"
    subprocess.run(["gcc", "-O1", "-fPIC", "-shared", str(tmp_path / "smec6_dyn.c"), "-o", str(lib)], check=True)
    rng = np.random.default_rng(0)
    pi = fr.Payload(mass=12.0, com=(0.0, 0.01, 0.1)).dynamic_parameters()
    for name in ("rnea", "fk", "jacobian"):
        compiled = casadi.external(name, str(lib))
        for _ in range(10):
            q, v, a = rng.normal(size=(3, 6))
            args = {"rnea": (q, v, a, pi), "fk": (q,), "jacobian": (q,)}[name]
            np.testing.assert_allclose(
                np.array(compiled(*args)), np.array(getattr(dyn, name)(*args)), rtol=1e-12, atol=1e-12
            )


def _isolated_cache(tmp_path: Path) -> Path:
    """A cache dir that shares the (expensive) compiled generator but no robot functions."""
    exe = codegen.generator_executable()
    cache = tmp_path / "cache"
    (cache / exe.parent.name).mkdir(parents=True)
    shutil.copy2(exe, cache / exe.parent.name / exe.name)
    shutil.copytree(exe.parent.parent / "objects", cache / "objects")
    return cache


def test_functions_are_cached_by_model_hash(tmp_path, smec6, monkeypatch):
    monkeypatch.setenv("FORGEPATH_CACHE_DIR", str(_isolated_cache(tmp_path)))
    first = codegen.generate(smec6.model, smec6.tool_frame)
    assert codegen.generate(smec6.model, smec6.tool_frame) == first
    heavier = smec6.model.copy()
    heavier.inertias[3].mass = heavier.inertias[3].mass * 1.2
    other = codegen.generate(heavier, smec6.tool_frame)
    assert other != first
    assert sorted(p.name for p in other.glob("*.casadi")) == sorted(f"{n}.casadi" for n in codegen.FUNCTION_NAMES)


def test_two_processes_generating_at_once_do_not_corrupt_the_cache(tmp_path, smec6):
    cache = _isolated_cache(tmp_path)
    script = textwrap.dedent(
        """
        import numpy as np, forgepath.robots as fr
        from forgepath.robots import codegen
        from forgepath.robots.dynamics import load_dynamics
        robot = fr.load("smec6")
        model = robot.model.copy()
        model.inertias[2].mass = 51.5  # a model no cache has yet
        path = codegen.generate(model, robot.tool_frame)
        dyn = load_dynamics(path, robot.friction_coulomb, robot.friction_viscous)
        print(float(dyn.rnea(np.ones(6), np.ones(6), np.ones(6), np.zeros(10))[1]))
        """
    )
    env = {**os.environ, "FORGEPATH_CACHE_DIR": str(cache)}
    procs = [
        subprocess.Popen([sys.executable, "-c", script], env=env, stdout=subprocess.PIPE, text=True) for _ in range(2)
    ]
    outputs = [p.communicate(timeout=300)[0].strip() for p in procs]
    assert all(p.returncode == 0 for p in procs)
    assert outputs[0] == outputs[1] and outputs[0]
    robots = [p for p in (cache / "robots").iterdir() if p.is_dir()]
    assert len(robots) == 1, "one complete entry, no leftover temporary directories"
    assert (robots[0] / "complete").exists()


def test_missing_compiler_gives_a_clear_error(tmp_path, monkeypatch):
    monkeypatch.delenv("CXX", raising=False)
    monkeypatch.setenv("PATH", str(tmp_path))
    with pytest.raises(fr.DynamicsBuildError, match="apt-get install g\\+\\+"):
        codegen.find_compiler()


def test_unsupported_joint_type_is_a_robot_error(tmp_path):
    path = tmp_path / "ball.xml"
    path.write_text(
        "<mujoco><worldbody><body name='b'><joint name='j' type='ball'/><geom size='0.1'/></body></worldbody></mujoco>"
    )
    robot = fr.load(path)
    with pytest.raises(fr.RobotError, match="joint 'j'.*revolute and prismatic"):
        codegen.model_text(robot.model, robot.tool_frame)


def test_first_build_names_each_unit_and_warns_once(tmp_path, caplog, capsys):
    """_build logs every unit as it starts and finishes (INFO) and the start of the compile
    (the one WARNING); nothing goes to stdout. A fake compiler stands in for g++."""
    cxx = tmp_path / "fake-cxx"
    cxx.write_text('#!/bin/sh\nwhile [ $# -gt 0 ]; do if [ "$1" = -o ]; then echo obj > "$2"; fi; shift; done\n')
    cxx.chmod(0o755)
    objects = tmp_path / "objects"
    objects.mkdir()
    units = {src: f"k{i}" for i, src in enumerate(codegen.SOURCES)}
    (objects / "crba-k3.o").write_text("obj")  # one unit already compiled
    with caplog.at_level("INFO", logger="forgepath.robots.codegen"):
        codegen._build(str(cxx), units, objects, tmp_path / "gen" / codegen.EXECUTABLE)
    assert (tmp_path / "gen" / codegen.EXECUTABLE).exists()
    records = [r for r in caplog.records if r.name == "forgepath.robots.codegen"]
    warnings = [r.getMessage() for r in records if r.levelname == "WARNING"]
    assert len(warnings) == 1 and "5 units (1 already compiled)" in warnings[0] and "few minutes" in warnings[0]
    infos = [r.getMessage() for r in records if r.levelname == "INFO"]
    for k, src in enumerate([s for s in codegen.SOURCES if s != "crba.cpp"], 1):
        assert f"compiling the dynamics generator: unit {k}/5 {src} ..." in infos
        assert any(m.startswith(f"compiling the dynamics generator: unit {k}/5 {src} done") for m in infos)
    assert capsys.readouterr().out == ""
