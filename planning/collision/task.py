"""The collision check of a planned CellTask: its bodies, its windows, its report.

checker = task_checker(task)              # arm + tool + payloads + obstacles + surface bodies
report = check_task(task)                 # ClearanceReport, one SegmentClearance per segment
"""

from __future__ import annotations

from forgepath.planning.collision.checker import CollisionChecker
from forgepath.planning.collision.model import CollisionModel
from forgepath.planning.collision.shapes import surface_solid
from forgepath.planning.collision.trajectory_check import CheckWindow, ClearanceReport, check_trajectory


def task_obstacles(task) -> list:
    """The task's obstacles and the bodies behind its surfaces (world frame)."""
    return [*task.obstacles.values(), *(surface_solid(p) for p in task.surfaces.values())]


def task_checker(task) -> CollisionChecker:
    """A CollisionChecker of the task's robot, tool, payloads, obstacles and surfaces, with the
    task's clearance; nothing carried."""
    attached = [*task.tool_shapes, *(s for shapes in task.payload_shapes.values() for s in shapes)]
    return CollisionChecker(CollisionModel.build(task.robot, task_obstacles(task), attached), task.clearance)


def task_windows(task) -> list[CheckWindow]:
    """One CheckWindow per segment: its time span, payload carried and surface pressed on."""
    return [
        CheckWindow(t.index, t.name, t.t_start, t.t_end, carried, None if contact is None else contact.surface)
        for t, contact, carried in zip(task.segments, task.contacts, task.carried)
    ]


def check_task(task, checker: CollisionChecker | None = None) -> ClearanceReport:
    """The dense collision check of the task's trajectory, segment by segment."""
    checker = checker or task_checker(task)
    return check_trajectory(checker, task.trajectory, task_windows(task))


__all__ = ["check_task", "task_checker", "task_obstacles", "task_windows"]
