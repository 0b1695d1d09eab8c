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
"""

from importlib import metadata

from . import robots
from .export import export_c
from .plan_output import write_plan
from .planner import Plan, plan
from .scenario import Scenario, ScenarioError, load_scenario
from .simulate import SimulationResult, simulate

try:
    __version__ = metadata.version("forgepath")
except metadata.PackageNotFoundError:  # running from a source tree that is not installed
    __version__ = "0+unknown"

__all__ = [
    "Plan",
    "Scenario",
    "ScenarioError",
    "SimulationResult",
    "__version__",
    "export_c",
    "load_scenario",
    "plan",
    "robots",
    "simulate",
    "write_plan",
]
