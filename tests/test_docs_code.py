"""The Python in the README and docs/ runs as written: each file's blocks in order, as one
script in a fresh interpreter, from a folder holding the shipped scenarios and sweeps (so that
the relative paths the docs use resolve and their outputs land in a temporary folder)."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).parent.parent
DOCUMENTS = sorted([ROOT / "README.md", *(ROOT / "docs").glob("*.md")])
# Blocks that need what this machine has not: said here, and held to exactly these below.
NOT_RUN = {"SLURMCluster(": "needs a SLURM cluster and dask_jobqueue (docs/sweeps.md)"}


def python_blocks(document: Path) -> list[str]:
    return re.findall(r"^```python\n(.*?)^```", document.read_text(encoding="utf-8"), re.S | re.M)


def runnable(document: Path) -> list[str]:
    return [block for block in python_blocks(document) if not any(marker in block for marker in NOT_RUN)]


WITH_CODE = [d for d in DOCUMENTS if runnable(d)]


def test_the_docs_have_code_and_only_the_named_blocks_are_left_out():
    assert {d.name for d in WITH_CODE} >= {"README.md", "controllers.md", "simulation.md", "sweeps.md"}
    left_out = [block for d in DOCUMENTS for block in python_blocks(d) if block not in runnable(d)]
    assert len(left_out) == len(NOT_RUN)


@pytest.mark.parametrize("document", WITH_CODE, ids=[str(d.relative_to(ROOT)) for d in WITH_CODE])
def test_the_python_of_a_document_runs(document, tmp_path):
    for folder in ("scenarios", "sweeps"):
        (tmp_path / folder).symlink_to(ROOT / folder, target_is_directory=True)
    script = tmp_path / f"{document.stem}_code.py"
    script.write_text("\n".join(runnable(document)), encoding="utf-8")
    done = subprocess.run([sys.executable, str(script)], capture_output=True, text=True, timeout=900, cwd=tmp_path)
    assert done.returncode == 0, done.stdout[-2000:] + done.stderr[-4000:]
