"""Regenerate the dynamics shipped with forgepath for its built-in robots.

Usage::

    python -m forgepath.robots.codegen.ship        # rewrite robots/data/generated/ in the source tree

or ``regenerate_shipped()`` from Python. Run it (and commit the result) whenever the generator's
C++ sources, a built-in robot's parameter file (``robots/data/<name>.yaml``), or the casadi
version forgepath is tested with changes; tests/test_shipped_dynamics.py fails until then.

For every built-in robot (``forgepath.robots.builtin_names()``) it writes one folder
``<model hash>/`` (``codegen.model_hash`` of the model text, see ``codegen.shipped_directory``)
holding:

* ``model.txt``: the generator's input, the arm with its tool frame at its parent joint (so one
  folder serves every TCP offset: ``Robot.with_tool`` placements are composed in CasADi when
  loading, see ``forgepath.robots.dynamics``);
* ``<function>.casadi`` for each of ``codegen.FUNCTION_NAMES``, as the generator saved them;
* ``manifest.json``: robot, tool frame, model hash, the casadi and pin versions used, and the
  function names (nothing time- or machine-dependent, so regenerating is reproducible).

Folders of models that are no longer built in are removed. The generator is compiled first if
this machine has none cached yet (minutes, once).
"""

from __future__ import annotations

import json
import shutil
import tempfile
from importlib import metadata
from pathlib import Path

from . import (
    FUNCTION_NAMES,
    MANIFEST_FILE,
    SHIPPED_DIR,
    generator_executable,
    log,
    model_hash,
    model_text,
    run_generator,
    tool_at_joint,
)


def shipped_models() -> dict[str, tuple[str, str]]:
    """Model text and tool frame to ship, by built-in robot name."""
    from ..loader import builtin_names, load

    models = {}
    for name in builtin_names():
        robot = load(name)
        base, _ = tool_at_joint(robot.model, robot.tool_frame)
        models[name] = (model_text(base, robot.tool_frame), robot.tool_frame)
    return models


def manifest(robot: str, tool_frame: str, text: str) -> dict:
    return {
        "robot": robot,
        "tool_frame": tool_frame,
        "tool_placement": "identity in the parent joint's frame; composed when loading",
        "model_hash": model_hash(text),
        "casadi": metadata.version("casadi"),
        "pin": metadata.version("pin"),
        "functions": list(FUNCTION_NAMES),
    }


def write_folder(robot: str, tool_frame: str, text: str, folder: Path, exe: Path | None = None) -> Path:
    """Generate one robot's shipped folder at `folder` (replaced if it exists)."""
    exe = generator_executable() if exe is None else exe
    folder.parent.mkdir(parents=True, exist_ok=True)
    work = Path(tempfile.mkdtemp(prefix=f".{folder.name}-", dir=folder.parent))
    try:
        run_generator(exe, text, work)
        (work / MANIFEST_FILE).write_text(json.dumps(manifest(robot, tool_frame, text), indent=2) + "\n")
        work.chmod(0o755)  # mkdtemp's 0700 would keep the installed data from other users
        if folder.exists():
            shutil.rmtree(folder)
        work.rename(folder)
    finally:
        if work.exists():
            shutil.rmtree(work, ignore_errors=True)
    return folder


def regenerate_shipped(root: Path | None = None) -> list[Path]:
    """Regenerate the shipped folders under `root` (default: the package's robots/data/generated)
    with the real generator; returns them. Stale folders under `root` are removed."""
    root = SHIPPED_DIR if root is None else Path(root)
    exe = generator_executable()
    written = []
    for robot, (text, tool_frame) in shipped_models().items():
        folder = write_folder(robot, tool_frame, text, root / model_hash(text), exe)
        log.info("wrote the shipped dynamics of %s to %s", robot, folder)
        written.append(folder)
    for stale in root.iterdir():
        if stale.is_dir() and stale not in written:
            shutil.rmtree(stale)
    return written


if __name__ == "__main__":
    import logging

    logging.basicConfig(level=logging.INFO, format="%(name)s: %(message)s")
    for path in regenerate_shipped():
        size = sum(p.stat().st_size for p in path.iterdir())
        log.info("%s: %.2f MB", path, size / 1e6)
