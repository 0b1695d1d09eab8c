"""forgepath: trajectory planning and hybrid position/force control for forging and casting cells.

Public API::

    import forgepath as fp
    robot = fp.robots.load("smec6", payload=fp.robots.Payload(mass=20.0, com=(0, 0, 0.12)))
    dyn = robot.dynamics()          # casadi.Functions generated from Pinocchio's algorithms
    sc = fp.load_scenario("scenarios/deburr_casting.yaml")   # typed Scenario, SI values
    plan = fp.plan(sc)              # plan.trajectory, plan.robot, plan.summary()
    fp.write_plan(plan, "out/deburr")   # CSV, NPZ, JSON summary, PNG plots
    res = fp.simulate(sc, controller="hybrid", plan=plan)   # MuJoCo closed loop: res.log, res.metrics
    fp.export_c(sc, "build/controller", plan=plan)          # self-contained C99 controller
    changed = fp.with_values("scenarios/deburr_casting.yaml", {"payloads.spindle.mass": "25 kg"})
    fp.simulate(changed.scenario, **changed.simulate_keywords())  # as the CLI's --set KEY=VALUE

``import forgepath`` is light: each name above is imported on first use (PEP 562), so that
``import forgepath.robots`` does not load the planner, the controllers, MuJoCo, OSQP or
matplotlib.
"""

from __future__ import annotations

import importlib
import sys
import types
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:  # what the lazy names below resolve to, for type checkers and IDEs
    from . import robots  # noqa: F401
    from .export import export_c  # noqa: F401
    from .overrides import ChangedScenario, with_values  # noqa: F401
    from .plan_output import write_plan  # noqa: F401
    from .planner import Plan, plan  # noqa: F401
    from .scenario import Scenario, ScenarioError, load_scenario  # noqa: F401
    from .simulate import SimulationResult, simulate  # noqa: F401

# public name -> (module, attribute in it; None for the module itself)
_LAZY: dict[str, tuple[str, str | None]] = {
    "ChangedScenario": ("forgepath.overrides", "ChangedScenario"),
    "Plan": ("forgepath.planner", "Plan"),
    "Scenario": ("forgepath.scenario", "Scenario"),
    "ScenarioError": ("forgepath.scenario", "ScenarioError"),
    "SimulationResult": ("forgepath.simulate", "SimulationResult"),
    "export_c": ("forgepath.export", "export_c"),
    "load_scenario": ("forgepath.scenario", "load_scenario"),
    "plan": ("forgepath.planner", "plan"),
    "robots": ("forgepath.robots", None),
    "simulate": ("forgepath.simulate", "simulate"),
    "with_values": ("forgepath.overrides", "with_values"),
    "write_plan": ("forgepath.plan_output", "write_plan"),
}

__all__ = sorted([*_LAZY, "__version__"])


def _version() -> str:
    from importlib import metadata

    try:
        return metadata.version("forgepath")
    except metadata.PackageNotFoundError:  # running from a source tree that is not installed
        return "0+unknown"


def __getattr__(name: str) -> Any:
    if name == "__version__":
        value: Any = _version()
    elif name in _LAZY:
        module_name, attribute = _LAZY[name]
        module = importlib.import_module(module_name)
        value = module if attribute is None else getattr(module, attribute)
    else:
        raise AttributeError(f"module 'forgepath' has no attribute '{name}'")
    globals()[name] = value  # resolved once: later lookups do not come here
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))


# Public functions named like the submodule they live in (``forgepath.simulate``).
_SHADOWED = frozenset(n for n, (module, attribute) in _LAZY.items() if attribute == n and module == f"{__name__}.{n}")


class _Package(types.ModuleType):
    """The module type of ``forgepath``: importing the submodule ``forgepath.simulate`` (which
    the import system then sets as the package's attribute ``simulate``) leaves
    ``forgepath.simulate`` the function, as an eager ``from .simulate import simulate`` did."""

    def __setattr__(self, name: str, value: Any) -> None:
        if name in _SHADOWED and isinstance(value, types.ModuleType) and value.__name__ == f"{__name__}.{name}":
            value = getattr(value, name)
        super().__setattr__(name, value)


sys.modules[__name__].__class__ = _Package
