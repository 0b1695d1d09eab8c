"""Write a hybrid controller and its plan as a self-contained C99 library.

    exported = export_controller(controller, plan, "build/controller")
    # build/controller/: forgepath_controller.h/.c (the law), fp_casadi.c (CasADi terms),
    # fp_reference_table.c (the plan), osqp/ (OSQP embedded), Makefile, CMakeLists.txt, demo.c

Pieces and where they come from:

- the controller law: ``templates/forgepath_controller.c``, a C port of control/hybrid.py
  and the files it uses, reading every constant from the generated ``fp_config.h``;
- the model terms, tasks, limits and QP data: the controller's own CasADi functions, written
  by casadi.CodeGenerator (casadi_code.py);
- the QP solver: OSQP's embedded code generation from the controller's initial QP with its
  OSQP settings, its workspace moved into the controller struct (osqp_embedded.py);
- the reference: the plan sampled at the control period (reference_table.py).

The folder is written next to its destination and renamed into place, so a failed export
leaves nothing behind.
"""

from __future__ import annotations

from dataclasses import dataclass
from importlib import resources
from pathlib import Path

from forgepath.control.hybrid import HybridController

from forgepath.control.tool_motion import reference_tool_motion_function

from .casadi_code import CasadiCode, write_casadi_code
from .headers import write_config, write_memory, write_sizes
from ..new_directory import new_directory
from ..osqp_embedded import EmbeddedQp, generate_embedded_qp
from .reference_table import ReferenceTable, sample_plan, write_reference_table

TEMPLATES = ("forgepath_controller.h", "forgepath_controller.c", "demo.c", "README.md")
LIBRARY_SOURCES = ("forgepath_controller.c", "fp_casadi.c", "fp_reference_table.c")


@dataclass(frozen=True)
class ExportedController:
    """An exported controller folder.

    Attributes:
        directory: the folder.
        sources: the library's .c files, relative to `directory`.
        include_dirs: folders for -I, relative to `directory`.
        reference: the embedded reference table.
        casadi: the CasADi part (function names and work sizes).
        qp: the OSQP part.
    """

    directory: Path
    sources: tuple[str, ...]
    include_dirs: tuple[str, ...]
    reference: ReferenceTable
    casadi: CasadiCode
    qp: EmbeddedQp

    @property
    def header(self) -> Path:
        return self.directory / "forgepath_controller.h"

    def compiler_inputs(self) -> list[str]:
        """The -I options and the library's source files (absolute) for a compiler command."""
        root = self.directory
        return [*(f"-I{root / d}" for d in self.include_dirs), *(str(root / s) for s in self.sources)]

    def source_bytes(self) -> dict[str, int]:
        """Size of the generated sources (.c and .h) by part, bytes."""
        parts = {"controller law": 0, "CasADi terms": 0, "reference table": 0, "OSQP": 0, "headers": 0}
        for path in self.directory.rglob("*"):
            if path.suffix not in (".c", ".h") or path.name == "demo.c":
                continue
            size = path.stat().st_size
            relative = path.relative_to(self.directory)
            if relative.parts[0] == "osqp":
                parts["OSQP"] += size
            elif path.name.startswith("fp_casadi"):
                parts["CasADi terms"] += size
            elif path.name.startswith("fp_reference_table"):
                parts["reference table"] += size
            elif path.name == "forgepath_controller.c":
                parts["controller law"] += size
            else:
                parts["headers"] += size
        return parts


def _template(name: str) -> str:
    return resources.files("forgepath.control.export_c").joinpath("templates", name).read_text()


def _write_build_files(root: Path, sources: tuple[str, ...], include_dirs: tuple[str, ...]) -> None:
    make = _template("Makefile.in")
    make = make.replace("@SOURCES@", " \\\n\t".join(sources))
    make = make.replace("@INCLUDES@", " ".join(f"-I{d}" for d in include_dirs))
    (root / "Makefile").write_text(make)
    cmake = _template("CMakeLists.txt.in")
    cmake = cmake.replace("@SOURCES@", "\n".join(f"  {s}" for s in sources))
    cmake = cmake.replace("@INCLUDES@", "\n".join(f"  ${{CMAKE_CURRENT_SOURCE_DIR}}/{d}" for d in include_dirs))
    (root / "CMakeLists.txt").write_text(cmake)


def export_controller(
    controller: HybridController, plan, directory: str | Path, control_period: float = 0.001
) -> ExportedController:
    """Write `controller` (its settings, model and QP) with `plan`'s reference as C99 sources.

    Args:
        controller: the hybrid controller to export (as ``make_hybrid`` builds it for `plan`).
        plan: the plan it tracks (``forgepath.plan``).
        directory: the folder to create; must not exist or be empty.
        control_period: s, the period the reference is sampled at (the controller's rate).

    Raises:
        FileExistsError: `directory` exists and is not empty.
        ValueError: the controller cannot be exported (its limits contradict each other at
            the neutral pose, so there is no QP to generate the solver from).
    """
    if not isinstance(controller, HybridController):
        raise TypeError(f"only the hybrid controller can be exported, not {type(controller).__name__}")
    if controller.initial_qp is None:
        raise ValueError("the controller's QP is not valid at the robot's neutral pose: nothing to generate OSQP from")
    directory = Path(directory).absolute()
    with new_directory(directory) as staging:
        exported = _write(controller, plan, staging, float(control_period))
    return ExportedController(directory, exported.sources, exported.include_dirs, exported.reference,
                              exported.casadi, _moved(exported.qp, staging, directory))  # fmt: skip


def _moved(qp: EmbeddedQp, old: Path, new: Path) -> EmbeddedQp:
    def move(path: Path) -> Path:
        return new / path.relative_to(old)

    return EmbeddedQp(move(qp.directory), tuple(move(p) for p in qp.sources), tuple(move(p) for p in qp.include_dirs),
                      qp.prefix, qp.n, qp.m, qp.P_nnz, qp.A_nnz)  # fmt: skip


def _write(controller: HybridController, plan, root: Path, control_period: float) -> ExportedController:
    functions = [
        controller.qp_data.symbolic,
        controller.readout.measurement_function,
        controller.readout.observer_function,
        controller.estimator.symbolic,
        controller.model.symbolic,
        reference_tool_motion_function(plan.robot),
    ]
    casadi = write_casadi_code(functions, root)

    initial = controller.initial_qp
    P, A = controller.qp.setup_matrices(controller.qp_data, initial)
    qp = generate_embedded_qp(P, initial.q, A, initial.l, initial.u, controller.qp.setup_settings(), root / "osqp")

    table = sample_plan(plan, control_period)
    write_reference_table(table, root)
    write_sizes(root, controller, qp)
    write_memory(root, controller, casadi, qp)
    write_config(root, controller)
    for name in TEMPLATES:
        (root / name).write_text(_template(name))

    sources = LIBRARY_SOURCES + tuple(str(p.relative_to(root)) for p in qp.sources)
    include_dirs = (".",) + tuple(str(p.relative_to(root)) or "." for p in qp.include_dirs if p != root)
    _write_build_files(root, sources, include_dirs)
    return ExportedController(root, sources, include_dirs, table, casadi, qp)

