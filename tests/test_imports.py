"""One-way imports: robots <- planning <- control <- the face (scenario, API, CLI), and a light
``import forgepath``.

Each check runs in a fresh interpreter and reads ``sys.modules`` there: what an import loads,
not what this test process happens to have loaded already.
"""

from __future__ import annotations

import json
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

ROOT = Path(__file__).parent.parent
LAYERS = ("forgepath.robots", "forgepath.planning", "forgepath.control")
HEAVY = ("mujoco", "osqp", "matplotlib")


def _fresh(code: str, timeout: float = 600) -> dict:
    """Run `code` in a new interpreter; it prints one JSON value on its last line."""
    done = subprocess.run([sys.executable, "-c", textwrap.dedent(code)], capture_output=True, text=True,
                          timeout=timeout, cwd=ROOT)  # fmt: skip
    assert done.returncode == 0, done.stderr
    return json.loads(done.stdout.strip().splitlines()[-1])


def _loaded_after(statement: str) -> list[str]:
    """Names of the modules in sys.modules after `statement` in a fresh interpreter."""
    return _fresh(f"import json, sys\n{statement}\nprint(json.dumps(sorted(sys.modules)))\n")


def _in(module: str, package: str) -> bool:
    return module == package or module.startswith(package + ".")


def _face(module: str) -> bool:
    """A forgepath module above the layers: forgepath.scenario, .planner, .cli, ... (not the
    package itself, which every import of a layer loads first)."""
    return _in(module, "forgepath") and module != "forgepath" and not any(_in(module, p) for p in LAYERS)


def _modules_of(package: str) -> tuple[list[str], dict[str, list[str]]]:
    """In a fresh interpreter: each module of `package` (a walk of its folders) imported in
    turn. Returns the modules walked and, by importer, the forgepath modules loaded: each
    under the module whose import statement loaded it (the one to fix)."""
    return _fresh(f"""
        import builtins, importlib, json, os, pkgutil, sys

        def walk(path, prefix):  # pkgutil.iter_modules reads the folders and imports nothing
            for info in pkgutil.iter_modules(path, prefix):
                yield info.name
                if info.ispkg:
                    yield from walk([os.path.join(p, info.name.rpartition(".")[2]) for p in path], info.name + ".")

        importers = []  # the modules whose import statements are running, innermost last
        found = {{}}

        class Tracer:  # first on sys.meta_path: notes who asks for a new module, finds nothing
            @staticmethod
            def find_spec(name, path=None, target=None):
                if name.startswith("forgepath") and name not in sys.modules and importers:
                    found.setdefault(name, importers[-1])
                return None

        plain_import = builtins.__import__

        def tracing_import(name, globals=None, *args, **kwargs):
            importers.append((globals or {{}}).get("__name__", "?"))
            try:
                return plain_import(name, globals, *args, **kwargs)
            finally:
                importers.pop()

        def load(name):
            importers.append(name)
            try:
                return importlib.import_module(name)
            finally:
                importers.pop()

        sys.meta_path.insert(0, Tracer)
        builtins.__import__ = tracing_import
        package = load({package!r})
        walked = [package.__name__]
        for name in walk(package.__path__, package.__name__ + "."):
            load(name)
            walked.append(name)
        loaded = {{}}
        for name, importer in found.items():
            if name in sys.modules:
                loaded.setdefault(importer, []).append(name)
        print(json.dumps([walked, loaded]))
        """)  # fmt: skip


def _culprits(loaded: dict[str, list[str]], forbidden) -> dict[str, list[str]]:
    """importer -> the forbidden modules it loads, for importers not forbidden themselves (a
    face module may import the rest of the face: the edge to fix is the one into it)."""
    return {importer: bad for importer, modules in loaded.items()
            if not forbidden(importer) and (bad := [m for m in modules if forbidden(m)])}  # fmt: skip


def test_robots_knows_nothing_of_planning_control_or_the_face():
    loaded = _loaded_after("import forgepath.robots")
    assert [m for m in loaded if _in(m, "forgepath.planning") or _in(m, "forgepath.control") or _face(m)] == []
    # nor does any module of it (the generator, the shipped dynamics, ...)
    forbidden = lambda m: _in(m, "forgepath.planning") or _in(m, "forgepath.control") or _face(m)  # noqa: E731
    walked, loaded = _modules_of("forgepath.robots")
    assert "forgepath.robots.codegen" in walked and _culprits(loaded, forbidden) == {}


def test_planning_uses_robots_only():
    loaded = _loaded_after("import forgepath.planning")
    assert [m for m in loaded if _in(m, "forgepath.control") or _face(m)] == []
    forbidden = lambda m: _in(m, "forgepath.control") or _face(m)  # noqa: E731
    walked, loaded = _modules_of("forgepath.planning")
    assert "forgepath.planning.task.cell_task" in walked and _culprits(loaded, forbidden) == {}


def test_no_control_module_imports_the_face():
    """Every module file of forgepath.control (export_c included), imported in turn: none loads
    the scenario schema, the planner or any other face module."""
    walked, loaded = _modules_of("forgepath.control")
    assert {"forgepath.control.simulation.reference", "forgepath.control.export_c.reference_table"} <= set(walked)
    assert _culprits(loaded, _face) == {}


LIGHT_IMPORTS = {"forgepath": "import forgepath", "forgepath.robots": "import forgepath.robots",
                 "fp.robots": "import forgepath as fp; fp.robots"}  # fmt: skip


@pytest.mark.parametrize("statement", LIGHT_IMPORTS.values(), ids=LIGHT_IMPORTS.keys())
def test_importing_forgepath_or_its_robots_loads_no_simulator_solver_or_plotting(statement):
    loaded = _loaded_after(statement)
    assert [m for m in loaded if any(_in(m, heavy) for heavy in HEAVY)] == []


def test_import_forgepath_is_lazy_and_resolves_each_public_name_on_first_use():
    result = _fresh("""
        import json, sys
        import forgepath as fp
        out = {"loaded": sorted(m for m in sys.modules if m.startswith("forgepath.")), "dir": dir(fp),
               "all": fp.__all__}
        import forgepath.planner, forgepath.scenario, forgepath.simulate, forgepath.export, forgepath.plan_output
        import forgepath.overrides
        out["same"] = {
            "plan": fp.plan is forgepath.planner.plan, "Plan": fp.Plan is forgepath.planner.Plan,
            "load_scenario": fp.load_scenario is forgepath.scenario.load_scenario,
            "simulate": fp.simulate is sys.modules["forgepath.simulate"].simulate,
            "export_c": fp.export_c is forgepath.export.export_c,
            "write_plan": fp.write_plan is forgepath.plan_output.write_plan,
            "with_values": fp.with_values is forgepath.overrides.with_values,
            "robots": fp.robots is sys.modules["forgepath.robots"],
        }
        out["resolved"] = all(getattr(fp, name) is not None for name in fp.__all__)
        out["version"] = fp.__version__
        try:
            fp.no_such_name
        except AttributeError as exc:
            out["missing"] = str(exc)
        print(json.dumps(out))
        """)  # fmt: skip
    assert result["loaded"] == []
    assert set(result["all"]) == {"ChangedScenario", "Plan", "Scenario", "ScenarioError", "SimulationResult",
                                  "__version__", "export_c", "load_scenario", "plan", "robots", "simulate",
                                  "with_values", "write_plan"}  # fmt: skip
    assert set(result["all"]) <= set(result["dir"])
    # importing the module forgepath.simulate leaves fp.simulate the function
    assert result["same"] == dict.fromkeys(result["same"], True)
    assert result["resolved"] and result["version"]
    assert "no_such_name" in result["missing"]


def test_importing_and_writing_plots_keeps_the_matplotlib_backend_and_opens_no_pyplot_figure(tmp_path):
    """A Jupyter user's backend stays theirs: plots are drawn on Figure objects, not pyplot."""
    result = _fresh(f"""
        import json
        import matplotlib
        matplotlib.use("pdf")  # anything but Agg: what a user chose before importing forgepath
        import forgepath as fp
        from forgepath.simulation_output import write_simulation
        plan = fp.plan("scenarios/billet_transfer.yaml", jerk_limited=False)
        fp.write_plan(plan, {str(tmp_path / "plan")!r})
        run = fp.simulate(None, controller="pid", plan=plan, duration=0.05)
        write_simulation(run, {str(tmp_path / "run")!r})
        import matplotlib.pyplot as plt  # only to ask it what is open
        print(json.dumps({{"backend": matplotlib.get_backend(), "figures": plt.get_fignums()}}))
        """)  # fmt: skip
    assert result == {"backend": "pdf", "figures": []}
    plan_plots = {"joint_position", "joint_velocity", "joint_torque", "tool_path", "tool_speed", "clearance"}
    assert {p.stem for p in (tmp_path / "plan").glob("*.png")} == plan_plots
    assert len(list((tmp_path / "run").glob("*.png"))) == 5
