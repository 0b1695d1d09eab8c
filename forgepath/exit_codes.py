"""The exit codes of the ``forgepath`` command, one per kind of outcome.

Scripts and cell controllers branch on them, so they are stable and documented (README,
``forgepath --help``).
"""

from __future__ import annotations

from enum import IntEnum


class ExitCode(IntEnum):
    """What a ``forgepath`` command's exit status means (see MEANING)."""

    OK = 0
    INTERNAL_ERROR = 1
    USAGE = 2
    BAD_INPUT = 3
    LIMITS_OR_SAFETY = 4
    ENVIRONMENT = 5


MEANING = {
    ExitCode.OK: "done, and every limit and safety check held",
    ExitCode.INTERNAL_ERROR: "a bug or unexpected failure in forgepath (-v shows the traceback)",
    ExitCode.USAGE: "the command line is wrong (unknown command, option or choice); nothing was run",
    ExitCode.BAD_INPUT: "a scenario, robot file or output folder cannot be used as given",
    ExitCode.LIMITS_OR_SAFETY: "the job ran but breaks a limit or safety check (plan beyond the limits, "
    "diverged or unsafe simulation); its outputs are written for inspection",
    ExitCode.ENVIRONMENT: "this machine lacks something the command needs (C++ compiler, display, offscreen rendering)",
}


def exit_code_of(exc: BaseException) -> ExitCode | None:
    """The exit code of an expected error (a bad input, a missing part of this machine), or
    None for a bug (INTERNAL_ERROR). The command line's, and a sweep run's (its rows)."""
    from .control.registry import ControllerOptionError
    from .output_folder import OutputExistsError
    from .robots import RobotError
    from .robots.errors import DynamicsBuildError
    from .scenario import ScenarioError

    if isinstance(exc, (ScenarioError, RobotError, OutputExistsError, FileNotFoundError, ControllerOptionError)):
        return ExitCode.BAD_INPUT
    if isinstance(exc, DynamicsBuildError):
        return ExitCode.ENVIRONMENT
    try:
        from .video import RenderingUnavailableError
        from .viewer import NoDisplayError
    except ImportError:  # pragma: no cover - the optional modules are part of the package
        return None
    if isinstance(exc, (NoDisplayError, RenderingUnavailableError)):
        return ExitCode.ENVIRONMENT
    return None


def describe() -> str:
    """One line per code, for ``--help``; then the signals' (forgepath/termination.py)."""
    lines = [f"  {int(code)}  {MEANING[code]}" for code in ExitCode]
    from .termination import INTERRUPTED, TERMINATING_SIGNALS

    others = ", ".join(f"{128 + int(s)} on {s.name}" for s in TERMINATING_SIGNALS)
    lines.append(
        f"  {INTERRUPTED}  interrupted (Ctrl-C); {others}: no output folder written (a sweep keeps its finished runs)"
    )
    return "\n".join(lines)
