"""A folder written as a whole: staged next to its destination, renamed into place.

    with new_directory("build/controller") as staging:
        ...write into staging...
    # build/controller now holds it all; on an error nothing is left behind

The destination must not exist or be an empty folder (rename(2) replaces an empty one), so
nothing a user has is overwritten; other processes see all of the folder or nothing.
"""

from __future__ import annotations

import os
import shutil
import tempfile
from contextlib import contextmanager
from pathlib import Path
from typing import Iterator


def check_new_directory(directory: str | Path) -> Path:
    """`directory` as an absolute path; FileExistsError unless it is missing or empty."""
    directory = Path(directory).absolute()
    if directory.exists() and (not directory.is_dir() or any(directory.iterdir())):
        raise FileExistsError(f"{directory} exists and is not empty: choose a new folder")
    return directory


def staging_directory(destination: Path) -> Path:
    """A new, empty folder next to `destination` (created with its parents) under a hidden
    temporary name, with an ordinary folder's permissions, to be renamed into place."""
    destination.parent.mkdir(parents=True, exist_ok=True)
    staging = Path(tempfile.mkdtemp(prefix=f".{destination.name}.", dir=destination.parent))
    umask = os.umask(0)
    os.umask(umask)
    staging.chmod(0o777 & ~umask)  # mkdtemp makes it private; the result is an ordinary folder
    return staging


@contextmanager
def new_directory(directory: str | Path) -> Iterator[Path]:
    """Yield a staging folder next to `directory` that becomes `directory` when the block
    succeeds, and is removed when it fails.

    Raises:
        FileExistsError: `directory` exists and is not empty, before or after the block
            (another writer got there first).
    """
    directory = check_new_directory(directory)
    staging = staging_directory(directory)
    try:
        yield staging
        try:
            os.rename(staging, directory)
        except OSError as exc:  # ENOTEMPTY / EEXIST
            raise FileExistsError(f"{directory} appeared while it was being written") from exc
    except BaseException:
        shutil.rmtree(staging, ignore_errors=True)
        raise
