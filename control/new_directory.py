"""A folder written as a whole: staged next to its destination, renamed into place.

    with new_directory("build/controller") as staging:
        ...write into staging...
    # build/controller now holds it all; on an error nothing is left behind

The destination must not exist or be an empty folder (rename(2) replaces an empty one), so
nothing a user has is overwritten; other processes see all of the folder or nothing.

A staging folder is named ``.<destination>.<host>-<pid>.<random>``. A process killed outright
(SIGKILL, the OOM killer) cannot remove its own; the next staging beside the same destination
removes those of this host whose process no longer runs and that nothing has written to for
ORPHAN_AGE_S (a folder of another host on a shared file system, of a live process, or of a
process in another pid namespace that wrote to it lately is left alone).
"""

from __future__ import annotations

import ctypes
import errno
import logging
import os
import re
import shutil
import socket
import tempfile
import time
from contextlib import contextmanager
from pathlib import Path
from typing import Iterator

_log = logging.getLogger(__name__)

ORPHAN_AGE_S = 600.0  # s without a write before a dead process's staging folder is removed


def check_new_directory(directory: str | Path) -> Path:
    """`directory` as an absolute path; FileExistsError unless it is missing or empty."""
    directory = Path(directory).absolute()
    if directory.exists() and (not directory.is_dir() or any(directory.iterdir())):
        raise FileExistsError(f"{directory} exists and is not empty: choose a new folder")
    return directory


def _host() -> str:
    return re.sub(r"[^A-Za-z0-9_-]", "_", socket.gethostname()) or "host"


def _running(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # another user's process
        return True
    return True


def _last_write(folder: Path) -> float:
    """The latest modification time of `folder` and of anything in it (s since the epoch)."""
    try:
        latest = folder.stat().st_mtime
    except OSError:  # removed meanwhile
        return time.time()
    for root, dirs, files in os.walk(folder):
        for name in dirs + files:
            try:
                latest = max(latest, os.stat(os.path.join(root, name)).st_mtime)
            except OSError:  # removed meanwhile
                pass
    return latest


def remove_orphaned_staging(destination: Path) -> list[Path]:
    """Remove the staging folders beside `destination` that a process of this host left when it
    was killed (its pid no longer runs, nothing written for ORPHAN_AGE_S); return them."""
    pattern = re.compile(rf"\.{re.escape(destination.name)}\.{re.escape(_host())}-(\d+)\.")
    removed = []
    for entry in destination.parent.iterdir() if destination.parent.is_dir() else ():
        found = pattern.match(entry.name)
        if not (found and entry.is_dir()) or int(found.group(1)) == os.getpid() or _running(int(found.group(1))):
            continue
        if time.time() - _last_write(entry) > ORPHAN_AGE_S:
            shutil.rmtree(entry, ignore_errors=True)
            removed.append(entry)
            _log.info("removed %s, left by process %s when it was killed", entry, found.group(1))
    return removed


def staging_directory(destination: Path) -> Path:
    """A new, empty folder next to `destination` (created with its parents) under a hidden
    temporary name, with an ordinary folder's permissions, to be renamed into place; the ones
    killed processes left beside it are removed first."""
    destination.parent.mkdir(parents=True, exist_ok=True)
    remove_orphaned_staging(destination)
    prefix = f".{destination.name}.{_host()}-{os.getpid()}."
    staging = Path(tempfile.mkdtemp(prefix=prefix, dir=destination.parent))
    umask = os.umask(0)
    os.umask(umask)
    staging.chmod(0o777 & ~umask)  # mkdtemp makes it private; the result is an ordinary folder
    return staging


_AT_FDCWD = -100  # <fcntl.h>: paths relative to the working directory
_RENAME_EXCHANGE = 2  # <linux/fs.h>: swap the two names atomically (Linux 3.15+, glibc 2.28+)


def _exchange(a: Path, b: Path) -> bool:
    """Swap the names `a` and `b` in one step (renameat2 RENAME_EXCHANGE); False where the C
    library or the file system cannot (then nothing was done)."""
    try:
        renameat2 = ctypes.CDLL(None, use_errno=True).renameat2
    except (AttributeError, OSError):
        return False
    if renameat2(_AT_FDCWD, os.fsencode(a), _AT_FDCWD, os.fsencode(b), _RENAME_EXCHANGE) == 0:
        return True
    code = ctypes.get_errno()
    if code in (errno.EINVAL, errno.ENOSYS, errno.EOPNOTSUPP):
        return False
    raise OSError(code, os.strerror(code), str(a), None, str(b))


def replace_directory(staging: Path, destination: Path) -> None:
    """Put the complete folder `staging` in the place of the folder `destination` and remove the
    old one. Where the file system can, the two are exchanged in one step, so `destination` is
    always whole, the old or the new; the old then waits under the staging name, where a kill
    during its removal leaves it to the orphan rule. Elsewhere (some network file systems) the
    old is first renamed aside to a staging name of its own, microseconds before the new takes
    its place."""
    if _exchange(staging, destination):
        shutil.rmtree(staging, ignore_errors=True)
        return
    aside = staging_directory(destination)
    os.replace(destination, aside)  # onto the empty folder
    os.replace(staging, destination)
    shutil.rmtree(aside, ignore_errors=True)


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
