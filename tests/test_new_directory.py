"""Folders written as a whole (control/new_directory.py): what a killed process leaves."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time

import pytest

from forgepath.control import new_directory as nd
from forgepath.control.new_directory import (
    ORPHAN_AGE_S,
    _host,
    new_directory,
    remove_orphaned_staging,
    replace_directory,
    staging_directory,
)

KILLED = """
import os, pathlib, signal
from forgepath.control.new_directory import staging_directory
staging = staging_directory(pathlib.Path({destination!r}))
(staging / "trajectory.csv").write_text("t,q1\\n0.000,")  # half-written
os.kill(os.getpid(), signal.SIGKILL)
"""


KILLED_WHILE_REMOVING_THE_OLD = """
import os, pathlib, signal
from forgepath.control.new_directory import _exchange, staging_directory
destination = pathlib.Path({destination!r})
staging = staging_directory(destination)
(staging / "summary.json").write_text("new")
assert _exchange(staging, destination)
os.kill(os.getpid(), signal.SIGKILL)  # before the old folder is removed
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


def _folder_with(path, text: str):
    path.mkdir()
    (path / "summary.json").write_text(text)
    (path / "plots").mkdir()
    (path / "plots" / "joints.png").write_bytes(b"png")
    return path


@pytest.mark.parametrize("exchange", [True, False], ids=["exchanged", "renamed aside"])
def test_a_replaced_folder_holds_the_new_content_and_nothing_is_left_beside_it(tmp_path, monkeypatch, exchange):
    if not exchange:  # a file system without RENAME_EXCHANGE (some network ones)
        monkeypatch.setattr(nd, "_exchange", lambda a, b: False)
    destination = _folder_with(tmp_path / "out", "old")
    staging = staging_directory(destination)
    (staging / "summary.json").write_text("new")
    replace_directory(staging, destination)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out"]
    assert sorted(p.name for p in destination.iterdir()) == ["summary.json"]
    assert (destination / "summary.json").read_text() == "new"


def test_a_kill_after_the_exchange_leaves_the_new_folder_whole_and_the_old_to_the_orphan_rule(tmp_path):
    destination = _folder_with(tmp_path / "out", "old")
    done = subprocess.run([sys.executable, "-c", KILLED_WHILE_REMOVING_THE_OLD.format(destination=str(destination))])
    assert done.returncode == -signal.SIGKILL
    assert (destination / "summary.json").read_text() == "new"
    (old,) = (p for p in tmp_path.iterdir() if p.name != "out")
    assert (old / "summary.json").read_text() == "old" and (old / "plots" / "joints.png").exists()
    _age(old, ORPHAN_AGE_S + 60)
    assert remove_orphaned_staging(destination) == [old]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out"]
