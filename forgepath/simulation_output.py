"""Write a simulation to a folder: metrics JSON, logs (NPZ, CSV) and plots like the paper's.

The plots mirror the paper's figures: joints 1 and 2 position and velocity tracking with their
errors (Figs. 6-9, panels a-d), the torques of joints 1-3 (Figs. 10-12), the Cartesian path
desired against actual (Fig. 13), and the normal force desired against actual. They are drawn
on ``matplotlib.figure.Figure`` objects saved to files: no pyplot state, the backend untouched.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

from forgepath.control.simulation.metrics import pose_steps, position_errors

from .plan_output import atomic_directory
from .simulate import SimulationResult


def _json_ready(metrics: dict) -> dict:
    out = {}
    for key, value in metrics.items():
        value = float(value) if isinstance(value, (int, float, np.floating, np.integer)) else value
        out[key] = None if isinstance(value, float) and not np.isfinite(value) else value
    return out


def joint_reference(result: SimulationResult) -> tuple[np.ndarray, np.ndarray]:
    """The planned q and qd at the logged times."""
    q_ref, qd_ref, _ = result.plan.trajectory.sample(result.log["t"])
    return q_ref, qd_ref


def plot_joint_tracking(path: Path, result: SimulationResult, joint: int, label: str) -> None:
    """Paper Figs. 6-9: (a) position, (b) position error, (c) velocity, (d) velocity error."""
    log = result.log
    t = log["t"]
    q_ref, qd_ref = joint_reference(result)
    q, qd = log["q"][:, joint], log["qd"][:, joint]
    fig = Figure(figsize=(11, 6), layout="constrained")
    axes = fig.subplots(2, 2, sharex=True)
    (a, b), (c, d) = axes
    a.plot(t, np.rad2deg(q_ref[:, joint]), "k--", lw=1, label="desired")
    a.plot(t, np.rad2deg(q), "C0", lw=1, label="actual")
    a.set_ylabel("position [deg]")
    a.legend(fontsize=8)
    b.plot(t, np.rad2deg(q - q_ref[:, joint]), "C3", lw=1)
    b.set_ylabel("position error [deg]")
    c.plot(t, np.rad2deg(qd_ref[:, joint]), "k--", lw=1, label="desired")
    c.plot(t, np.rad2deg(qd), "C0", lw=1, label="actual")
    c.set_ylabel("velocity [deg/s]")
    d.plot(t, np.rad2deg(qd - qd_ref[:, joint]), "C3", lw=1)
    d.set_ylabel("velocity error [deg/s]")
    for ax, tag in zip((a, b, c, d), "abcd"):
        ax.grid(alpha=0.3)
        ax.set_title(f"({tag})", loc="left", fontsize=9)
    c.set_xlabel("time [s]")
    d.set_xlabel("time [s]")
    fig.suptitle(f"{label}: joint {joint + 1} position and velocity tracking")
    fig.savefig(path, dpi=110)


def plot_torques(path: Path, result: SimulationResult, label: str, joints=(0, 1, 2)) -> None:
    """Paper Figs. 10-12: torque of joints 1-3 against the Table 1 limits."""
    log = result.log
    lim = result.robot.limits.torque_max
    fig = Figure(figsize=(10, 2.2 * len(joints)), layout="constrained")
    axes = fig.subplots(len(joints), 1, sharex=True)
    for ax, j in zip(np.atleast_1d(axes), joints):
        ax.plot(log["t"], log["tau"][:, j], "C0", lw=1, label="applied")
        ax.axhline(lim[j], color="C3", ls="--", lw=0.8)
        ax.axhline(-lim[j], color="C3", ls="--", lw=0.8, label="Table 1 max")
        ax.set_ylabel(f"joint {j + 1} [N m]")
        ax.grid(alpha=0.3)
    np.atleast_1d(axes)[0].legend(fontsize=8, loc="upper right")
    np.atleast_1d(axes)[-1].set_xlabel("time [s]")
    fig.suptitle(f"{label}: joint torques")
    fig.savefig(path, dpi=110)


def plot_cartesian_path(path: Path, result: SimulationResult, label: str) -> None:
    cartesian_path_figure(result, label).savefig(path, dpi=110)


def cartesian_path_figure(result: SimulationResult, label: str) -> Figure:
    """Paper Fig. 13: desired against actual tool path (3D, m), and the tracking error (mm) in
    three lines: the error the metrics count, the joint moves they leave out, the press along
    the contact normal."""
    log = result.log
    fig = Figure(figsize=(12, 5), layout="constrained")
    ax = fig.add_subplot(1, 2, 1, projection="3d")
    ax.plot(*log["tool_pos_ref"].T, "k--", lw=1, label="desired")
    ax.plot(*log["tool_pos"].T, "C0", lw=1, label="actual")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_zlabel("z [m]")
    ax.legend(fontsize=8)
    err = fig.add_subplot(1, 2, 2)
    # the error the metrics report (tangential in contact, on the segments that prescribe the tool
    # pose), then what they leave out: joint moves, whose Cartesian path is not prescribed, and the
    # part along the contact normal, which force control sets (the press, F / k_e), not position
    counted = pose_steps(log, result.plan.segments)
    tangential = 1e3 * position_errors(log)
    along_normal = 1e3 * np.abs(np.sum((log["tool_pos"] - log["tool_pos_ref"]) * log["contact_normal_ref"], axis=1))
    err.plot(log["t"], np.where(counted, tangential, np.nan), "C3", lw=1, label="position-controlled (the metrics')")
    err.plot(
        log["t"], np.where(counted, np.nan, tangential), "C3", lw=0.8, alpha=0.35, label="joint moves (not counted)"
    )
    if np.any(along_normal):
        err.plot(log["t"], along_normal, color="0.6", lw=0.8, label="along the contact normal (force-controlled)")
    err.legend(fontsize=8)
    err.set_xlabel("time [s]")
    err.set_ylabel("tool position error [mm]")
    err.grid(alpha=0.3)
    fig.suptitle(f"{label}: working path, desired vs actual")
    return fig


def normal_force_figure(result: SimulationResult, label: str) -> Figure:
    """The normal contact force, N: desired and actual (the surface's, MuJoCo's); for a
    controller that reports them, the F/T reading it pressed with and the force the joint
    torques imply (the implied_force rule's), and its protective stop."""
    log, info = result.log, result.log.controller_info
    fig = Figure(figsize=(10, 3.5), layout="constrained")
    ax = fig.subplots()
    ax.plot(log["t"], log["force_n_ref"], "k--", lw=1, label="desired")
    ax.plot(log["t"], log["force_n"], "C0", lw=1, label="actual")
    if "implied_force" in info and "phase" in info:
        read = np.where(np.asarray(info["phase"]) == 2, info["normal_force"], np.nan)
        ax.plot(log["t"], read, "C1", lw=0.8, label="read (F/T, payload removed)")
        ax.plot(log["t"], info["implied_force"], "C2", lw=0.8, label="implied by the joint torques")
    if (stop := result.metrics.get("protective_stop")) is not None:
        ax.axvline(stop["t"], color="C3", lw=0.8, ls=":", label=f"protective stop ({stop['kind']})")
    ax.set_xlabel("time [s]")
    ax.set_ylabel("normal force [N]")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.suptitle(f"{label}: normal contact force")
    return fig


def plot_normal_force(path: Path, result: SimulationResult, label: str) -> None:
    normal_force_figure(result, label).savefig(path, dpi=110)


LOG_CSV_KEYS = ("q", "qd", "tau", "tool_pos", "tool_pos_ref", "force_n", "force_n_ref", "in_contact")


def write_log_csv(path: Path, result: SimulationResult) -> None:
    log = result.log
    columns, blocks = ["t[s]"], [log["t"][:, None]]
    for key in LOG_CSV_KEYS:
        values = np.asarray(log[key], dtype=float)
        values = values.reshape(len(values), -1)
        columns += [key] if values.shape[1] == 1 else [f"{key}_{i + 1}" for i in range(values.shape[1])]
        blocks.append(values)
    np.savetxt(path, np.hstack(blocks), delimiter=",", header=",".join(columns), comments="", fmt="%.9g")


def write_simulation_files(out: Path, result: SimulationResult, label: str) -> None:
    """Everything of one run into an existing folder `out`."""
    (out / "metrics.json").write_text(json.dumps(_json_ready(result.metrics), indent=2) + "\n")
    result.log.save(out / "log.npz")
    write_log_csv(out / "log.csv", result)
    plot_joint_tracking(out / "joint1_tracking.png", result, 0, label)
    plot_joint_tracking(out / "joint2_tracking.png", result, 1, label)
    plot_torques(out / "torques_joints_1_3.png", result, label)
    plot_cartesian_path(out / "cartesian_path.png", result, label)
    plot_normal_force(out / "normal_force.png", result, label)


def write_simulation(result: SimulationResult, directory: Path, label: str = "") -> Path:
    """Write metrics.json, log.npz, log.csv and the plots into `directory` (atomically)."""
    with atomic_directory(Path(directory)) as out:
        write_simulation_files(out, result, label or result.plan.scenario.name)
    return Path(directory)
