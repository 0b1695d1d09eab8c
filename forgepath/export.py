"""`export_c`: a scenario's hybrid controller as a self-contained C99 library.

    import forgepath as fp
    exported = fp.export_c("scenarios/deburr_casting.yaml", "build/controller")
    # build/controller: forgepath_controller.h + sources, Makefile, CMakeLists.txt, demo.c

The scenario is planned as ``simulate`` plans it (so the exported controller tracks the same
reference), the hybrid controller is built by its registry factory with the given options
(gains, ``model_mass_scale``, ...), and forgepath.control.export_c writes it out.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from forgepath.control.export_c.export import ExportedController, export_controller

from .controllers import build_controller
from .planner import Plan, Progress, plan_given
from .scenario import Scenario


def export_c(
    scenario: Scenario | Plan | str | Path | None,
    directory: str | Path,
    plan: Plan | None = None,
    control_dt: float = 0.001,
    progress: "Progress | None" = None,
    **controller_options: Any,
) -> ExportedController:
    """Plan `scenario` (unless `plan` is given) and write its hybrid controller as C99 sources.

    Args:
        scenario: a Scenario, a scenario file, a Plan (the same as ``plan=``), or None when
            `plan` is given.
        directory: the folder to create (must not exist or be empty); written atomically.
        plan: a plan of the scenario, to skip planning.
        control_dt: s, the control period the embedded reference is sampled at.
        progress: the planner's ``progress(done, total, what)`` callback, if any.
        **controller_options: options of the hybrid controller's factory
            (``forgepath.control.hybrid.controller.make_hybrid``).

    Raises:
        FileExistsError: `directory` exists and is not empty.
        ValueError, TypeError: no plan, two, or a `scenario` of none of the types above.
        ScenarioError: the scenario file is invalid, or presses deeper than the controller's
            ``approach.max_depth`` (option ``approach={"max_depth": ...}``, m).
    """
    plan = plan_given(scenario, plan, progress)
    controller = build_controller(plan, "hybrid", controller_options)
    return export_controller(controller, plan.task, directory, control_period=control_dt)


__all__ = ["ExportedController", "export_c"]
