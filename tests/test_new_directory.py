"""Folders written as a whole (control/new_directory.py): what a killed process leaves."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time

from forgepath.control.new_directory import ORPHAN_AGE_S, _host, new_directory, remove_orphaned_staging

KILLED = """
import os, pathlib, signal
from forgepath.control.new_directory import staging_directory
staging = staging_directory(pathlib.Path({destination!r}))
(staging / "trajectory.csv").write_text("t,q1\\n0.000,")  # half-written
os.kill(os.getpid(), signal.SIGKILL)
"""


def _age(folder, seconds: float) -> None:
    old = time.time() - seconds
    for path in [folder, *folder.rglob("*")]:
        os.utime(path, (old, old))


def test_the_staging_a_killed_process_left_is_removed_by_the_next_writer_once_it_is_stale(tmp_path):
    destination = tmp_path / "out"
    done = subprocess.run([sys.executable, "-c", KILLED.format(destination=str(destination))])
    assert done.returncode == -signal.SIGKILL
    (orphan,) = tmp_path.iterdir()
    assert orphan.name.startswith(f".out.{_host()}-") and (orphan / "trajectory.csv").exists()
    assert remove_orphaned_staging(destination) == [] and orphan.exists()  # written lately: left alone
    _age(orphan, ORPHAN_AGE_S + 60)
    with new_directory(destination) as staging:
        (staging / "trajectory.csv").write_text("t,q1\n0.000,0.0\n")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out"]


def test_a_live_process_or_another_hosts_staging_is_left_alone(tmp_path):
    destination = tmp_path / "out"
    mine = tmp_path / f".out.{_host()}-{os.getpid()}.abc"  # this very process: alive
    other_host = tmp_path / ".out.another_host-1.abc"  # pid 1 means nothing on another host
    for folder in (mine, other_host):
        folder.mkdir()
        _age(folder, ORPHAN_AGE_S + 60)
    assert remove_orphaned_staging(destination) == []
    assert mine.exists() and other_host.exists()
