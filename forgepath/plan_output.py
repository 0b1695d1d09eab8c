"""Write a Plan to a folder: trajectory (CSV, NPZ), JSON summary and PNG plots.

The folder is assembled under a temporary name next to the destination and renamed into
place at the end, so an interrupted or failed run never leaves a half-written output folder.
"""

from __future__ import annotations

import json
import os
import shutil
from contextlib import contextmanager
from pathlib import Path

import numpy as np

from forgepath.control.new_directory import replace_directory, staging_directory
from forgepath.planning.collision.task import task_obstacles
from forgepath.planning.ik.tool_kinematics import ToolKinematics
from forgepath.planning.timing.constraints import tool_speeds
from forgepath.planning.timing.inverse_dynamics import InverseDynamics

from . import plots
from .planner import Plan

SAMPLE_PERIOD = 0.001  # s: the output is sampled at the 1 kHz control rate


@contextmanager
def atomic_directory(destination: Path):
    """Yield a temporary folder that replaces `destination` only if the block succeeds."""
    destination = Path(destination)
    work = staging_directory(destination)
    try:
        yield work
        if destination.exists():
            replace_directory(work, destination)
        else:
            os.replace(work, destination)
    finally:
        if work.exists():
            shutil.rmtree(work, ignore_errors=True)


def write_text_atomically(path: Path, text: str) -> None:
    """Write `text` to `path` through a temporary file in the same folder and a rename, so the
    file is either complete or not there (or still the old one)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    try:
        tmp.write_text(text, encoding="utf-8")
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)


def sampled(plan: Plan, period: float = SAMPLE_PERIOD) -> dict[str, np.ndarray]:
    """The trajectory at a fixed period: t, q, qd, qdd, tau (joint side, with payload and
    friction), payload (10 parameters), tool position (m) and tool linear/angular speed."""
    traj = plan.trajectory
    t = np.arange(0.0, traj.duration + 0.5 * period, period)
    t[-1] = min(t[-1], traj.duration)
    q, qd, qdd = traj.sample(t)
    payload = traj.payload(t)
    dynamics = InverseDynamics(plan.robot)
    tau = np.zeros_like(q)
    index = traj.piece_index(t)
    for k in np.unique(index):
        mask = index == k
        piece = traj.pieces[k]
        tau[mask] = dynamics.torque_varying_payload(
            q[mask], qd[mask], qdd[mask], piece.payload_start, piece.payload_end,
            _fraction(piece, t[mask] - traj.start_times[k]),
        )  # fmt: skip
    # The same tool kinematics the planner's dense check uses (speeds batched over all samples).
    tool_pos, _ = ToolKinematics.for_robot(plan.robot).poses(q)
    linear_speed, angular_speed = tool_speeds(plan.robot, q, qd)
    return {
        "t": t, "q": q, "qd": qd, "qdd": qdd, "tau": tau, "payload": payload, "tool_pos": tool_pos,
        "tool_linear_speed": linear_speed, "tool_angular_speed": angular_speed,
    }  # fmt: skip


def _fraction(piece, local_t: np.ndarray) -> np.ndarray:
    return np.clip(local_t / piece.duration, 0.0, 1.0) if piece.duration > 0 else np.zeros_like(local_t)


def _speed_caps(plan: Plan, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The tool speed cap in force at each time (inf where none)."""
    linear = np.full(len(t), np.inf)
    angular = np.full(len(t), np.inf)
    index = plan.trajectory.piece_index(t)
    for k, piece in enumerate(plan.trajectory.pieces):
        cap = piece.tool_speed_cap
        if cap is not None:
            linear[index == k] = cap.linear
            angular[index == k] = cap.angular
    return linear, angular


def write_csv(path: Path, data: dict[str, np.ndarray], joints: list[str]) -> None:
    columns = ["t"]
    blocks = [data["t"][:, None]]
    for key, unit in (("q", "rad"), ("qd", "rad/s"), ("qdd", "rad/s2"), ("tau", "Nm")):
        columns += [f"{key}_{j}[{unit}]" for j in joints]
        blocks.append(data[key])
    columns += ["payload_mass[kg]", "tool_x[m]", "tool_y[m]", "tool_z[m]"]
    blocks += [data["payload"][:, :1], data["tool_pos"]]
    np.savetxt(path, np.hstack(blocks), delimiter=",", header=",".join(columns), comments="", fmt="%.9g")


def write_plan(plan: Plan, directory: Path) -> Path:
    """Write trajectory.csv, trajectory.npz, summary.json and the plots into `directory`
    (atomically: the folder appears, or is replaced, only when everything is written)."""
    with atomic_directory(Path(directory)) as out:
        write_plan_files(plan, out)
    return Path(directory)


def write_plan_files(plan: Plan, out: Path) -> None:
    """The plan's files into an existing folder `out`."""
    joints = plan.robot.joint_names
    lim = plan.robot.limits
    data = sampled(plan)
    write_csv(out / "trajectory.csv", data, joints)
    np.savez_compressed(out / "trajectory.npz", joint_names=np.array(joints), **data)
    (out / "summary.json").write_text(json.dumps(plan.summary(), indent=2) + "\n")
    t = data["t"]
    plots.plot_joint_quantity(out / "joint_position.png", t, data["q"], lim.position_min, lim.position_max,
                              "joint position against the joint range", "deg", joints, scale=180 / np.pi)  # fmt: skip
    plots.plot_joint_quantity(out / "joint_velocity.png", t, data["qd"], -lim.velocity_max, lim.velocity_max,
                              "joint velocity against Table 1 max speed", "deg/s", joints, scale=180 / np.pi)  # fmt: skip
    plots.plot_joint_quantity(out / "joint_torque.png", t, data["tau"], -lim.torque_max, lim.torque_max,
                              "joint torque (payload, friction) against Table 1 max torque", "N m", joints)  # fmt: skip
    plots.plot_tool_path(out / "tool_path.png", data["tool_pos"], solids=task_obstacles(plan.task))
    if plan.clearance is not None and len(plan.clearance.times):
        segments = [(s.name, s.t_start, s.t_end) for s in plan.segments]
        stops = None if plan.stops is None else (plan.stops.start_times, plan.stops.clearances)
        plots.plot_clearance(out / "clearance.png", plan.clearance.times, plan.clearance.clearances,
                             plan.clearance.required, segments, stops)  # fmt: skip
    linear_cap, angular_cap = _speed_caps(plan, t)
    plots.plot_tool_speed(out / "tool_speed.png", t, data["tool_linear_speed"], data["tool_angular_speed"],
                          np.where(np.isfinite(linear_cap), linear_cap, np.nan),
                          np.where(np.isfinite(angular_cap), angular_cap, np.nan))  # fmt: skip
