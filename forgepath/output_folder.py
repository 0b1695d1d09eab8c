"""What ``-o FOLDER`` means for every command: a new folder, or ``--force`` to replace one.

A non-empty folder is never overwritten by accident: it is refused before any work starts,
unless the user passes ``--force``. Either way the folder is written under a temporary name
next to it and renamed into place only when everything is written (``atomic_directory``), so
an interrupted run leaves the old folder, or nothing, never half of a new one.
"""

from __future__ import annotations

from pathlib import Path


class OutputExistsError(FileExistsError):
    """The output folder exists, is not empty, and replacing it was not asked for."""


def check_output_folder(folder: str | Path, force: bool = False) -> Path:
    """`folder` as a Path, after checking it may be written.

    Raises:
        OutputExistsError: `folder` exists and is not an empty folder, and `force` is False.
    """
    folder = Path(folder)
    if force or not folder.exists():
        return folder
    if not folder.is_dir():
        raise OutputExistsError(f"{folder} exists and is not a folder: choose another output folder")
    if any(folder.iterdir()):
        raise OutputExistsError(f"{folder} exists and is not empty: choose a new folder, or pass --force to replace it")
    return folder
