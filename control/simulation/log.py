"""SimulationLog: what a closed-loop run recorded, one row per control step.

Arrays (numpy, first axis = control step; world frame, SI units):

    t               (N,)      s, time of the control step
    q, qd           (N, n)    true joint positions (rad) and velocities (rad/s)
    q_meas, qd_meas (N, n)    what the controller received (noise, delay)
    tau             (N, n)    joint torque the motors applied (after saturation), N m
    tau_cmd         (N, n)    joint torque the controller commanded, N m (NaN kept as sent)
    saturated       (N, n)    bool, the command exceeded the motor's Table 1 max torque
    nan_hold        (N,)      bool, the command was not finite and a damped hold was applied
    tool_pos        (N, 3)    TCP position from MuJoCo (the ``tool`` site), m
    tool_rot        (N, 3, 3) TCP orientation from MuJoCo
    tool_pos_ref    (N, 3)    reference TCP position, m
    tool_rot_ref    (N, 3, 3) reference TCP orientation
    force_n         (N,)      true normal contact force between tool tip and surfaces, N (>= 0)
    force_n_ref     (N,)      desired normal force, N (0 without a contact reference)
    contact_ref     (N,)      bool, the reference asks for contact
    contact_normal_ref (N, 3) the reference contact's surface normal (zeros without contact)
    in_contact      (N,)      bool, the tip touches a surface
    contact_surface (N,)      index into ``surface_names`` of the surface touched, -1 for none
    wrench          (N, 6)    F/T reading as the controller received it (sensor frame)
    wrench_true     (N, 6)    F/T reading without noise and delay
    payload_mass    (N,)      kg carried by the simulated payload body
    segment         (N,)      scenario segment index of the reference
    step_us         (N,)      wall time of controller.compute (or of the C step, for steps run in C), us
    fault_active    (N, F)    bool, fault i of ``faults`` acts at the step (its window holds t;
                              a regional stiffness change: the tip is also over its region)
    obstacle_force_n (N,)     with unplanned obstacles only: total normal contact force on them, N
    unplanned_contact_force_n (N,)  total normal force of the unplanned contacts (anything the arm,
                              the tip, the tool's or the carried payload's solids touch but the
                              tip on a surface the plan presses on then, Cell.unplanned_contacts), N
    unplanned_contact_geoms (N, K, 2)  MuJoCo geom ids of the K = 4 hardest such contacts, -1: none;
                              ``geom_bodies[id]`` names the body of a geom
    unplanned_contact_pair_force_n (N, K)  normal force of each of those pairs, N

``controller_info`` holds the numeric entries of ``controller.last_info`` as arrays (N, ...), NaN
where the controller did not report the entry. ``log[key]`` finds both; where an info entry
has the name of a logged array (e.g. a controller's own ``step_us``), ``log[key]`` is the
logged array and the controller's value is in ``log.controller_info[key]``.
"""

from __future__ import annotations

import os
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

# Entries whose values are wall-clock measurements: they differ between identical runs.
WALL_CLOCK_SUFFIXES = ("_us", "_ms", "_wall_s")


@dataclass(frozen=True)
class SimulationLog:
    """Recorded arrays of a run (see the module docstring for the keys).

    Attributes:
        arrays: logged arrays by key.
        controller_info: numeric entries of the controller's ``last_info`` by key.
        surface_names: names of the cell's surfaces (``contact_surface`` indexes them).
        control_dt: s between rows.
        realtime_factor: simulated time / wall time of the run.
        wall_time_s: wall time of the run, s.
        diverged_at: time (s) at which MuJoCo reported a diverging simulation (bad
            acceleration, position or velocity) and the run stopped; None if it did not.
        faults: the faults injected (``forgepath.control.faults`` values), the columns of
            ``fault_active``.
        geom_bodies: the body name of each MuJoCo geom of the cell, by geom id (names the
            ``unplanned_contact_geoms``).
        steps_in_c: how many of the rows the controller's C step took from C, without Python
            (control/simulation/loop.py); 0 for a controller written in Python.
        program_halted_at: time (s) of the first pick, place or pour of the plan the cell did
            not make because a protective stop had halted its program; None if none was skipped.
    """

    arrays: Mapping[str, np.ndarray]
    controller_info: Mapping[str, np.ndarray] = field(default_factory=dict)
    surface_names: tuple[str, ...] = ()
    control_dt: float = 0.001
    realtime_factor: float = float("nan")
    wall_time_s: float = float("nan")
    diverged_at: float | None = None
    faults: tuple = ()
    geom_bodies: tuple[str, ...] = ()
    steps_in_c: int = 0
    program_halted_at: float | None = None

    def __getitem__(self, key: str) -> np.ndarray:
        if key in self.arrays:
            return self.arrays[key]
        if key in self.controller_info:
            return self.controller_info[key]
        raise KeyError(f"no logged array '{key}' (logged: {', '.join(self.keys())})")

    def __contains__(self, key: str) -> bool:
        return key in self.arrays or key in self.controller_info

    def keys(self) -> list[str]:
        """Keys of the logged arrays, then of the controller's info entries not named like a
        logged array (those stay reachable through ``controller_info``)."""
        return [*self.arrays, *(key for key in self.controller_info if key not in self.arrays)]

    def __len__(self) -> int:
        return len(self.arrays["t"])

    @property
    def duration(self) -> float:
        """Simulated time covered, s."""
        return len(self) * self.control_dt

    @property
    def wall_clock_keys(self) -> list[str]:
        """Keys holding wall-clock timings (differ between otherwise identical runs)."""
        return [key for key in self.keys() if key.endswith(WALL_CLOCK_SUFFIXES)]

    def save(self, path: str | Path) -> Path:
        """Write all arrays to a compressed ``.npz`` (controller info keys prefixed ``info.``),
        its folder made if missing; written whole beside it, then renamed into place, so that an
        interrupted save leaves no half-written file under `path`."""
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        arrays = dict(self.arrays)
        arrays.update({f"info.{key}": value for key, value in self.controller_info.items()})
        arrays["surface_names"] = np.array(self.surface_names, dtype=str)
        arrays["realtime_factor"] = np.array(self.realtime_factor)
        arrays["fault_kinds"] = np.array([fault.kind for fault in self.faults], dtype=str)
        arrays["geom_bodies"] = np.array(self.geom_bodies, dtype=str)
        partial = path.with_name(f".{path.name}.partial")
        try:
            with open(partial, "wb") as file:  # a file object: numpy adds no ".npz" to its name
                np.savez_compressed(file, **arrays)
            os.replace(partial, path)
        finally:
            partial.unlink(missing_ok=True)
        return path
