"""The hybrid controller as a self-contained C99 library (docs/export-c.md).

    from forgepath.control.export_c import export_controller, build_shared_library, CController
    exported = export_controller(controller, plan, "build/controller")   # sources, Makefile, ...
    controller_c = CController(build_shared_library(exported), exported.nq, exported.constants)  # ctypes

``forgepath.export_c(scenario, directory)`` plans a scenario and does the first line.
"""

from forgepath.control.export_c.export import ExportedController, export_controller
from forgepath.control.export_c.library import CController, build_shared_library

__all__ = ["CController", "ExportedController", "build_shared_library", "export_controller"]
