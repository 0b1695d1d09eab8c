"""Test doubles for closed-loop runs: a plan-following reference and a joint PD controller.

They are deliberately simple and independent of forgepath.control's own reference generator and
controllers, so that the cell and the loop are tested on their own.
"""

from __future__ import annotations

import functools
import tempfile
from pathlib import Path

import numpy as np
import pinocchio as pin

import forgepath as fp
import forgepath.robots as fr
from forgepath.control.cell.signals import ContactReference, Measurement, Reference


class PlanJointReference:
    """reference(t) from a Plan: the joint trajectory, its forward kinematics, and the contact
    the scenario asks for on the segment being executed."""

    def __init__(self, plan):
        self.plan = plan
        self.model = plan.robot.model
        self.data = self.model.createData()
        self.frame = plan.robot.tool_frame_id

    def segment_at(self, t: float) -> int:
        for timing in self.plan.segments:
            if t < timing.t_end:
                return timing.index
        return self.plan.segments[-1].index

    def __call__(self, t: float) -> Reference:
        q, qd, qdd = (x[0] for x in self.plan.trajectory.sample(np.array([t])))
        pin.framesForwardKinematics(self.model, self.data, q)
        pose = pin.SE3(self.data.oMf[self.frame])
        J = pin.computeFrameJacobian(self.model, self.data, q, self.frame, pin.LOCAL_WORLD_ALIGNED)
        index = self.segment_at(t)
        segment = self.plan.scenario.segments[index]
        contact = None
        if getattr(segment, "contact", None) is not None:
            surface = self.plan.scenario.surfaces[segment.contact.surface]
            t_local = t - self.plan.segments[index].t_start
            contact = ContactReference(
                np.array(surface.normal),
                np.array(surface.position),
                float(surface.stiffness),
                float(segment.contact.force.at(t_local)),
            )
        payload = self.plan.trajectory.payload(np.array([t]))[0]
        return Reference(
            t, q, qd, qdd, pose.translation.copy(), pose.rotation.copy(), J @ qd, np.zeros(6), contact, payload, index
        )


class JointPDGravity:
    """tau = g(q; payload) + Kp (q_ref - q) + Kd (qd_ref - qd), gravity from numeric Pinocchio
    on the robot model with the reference's payload."""

    def __init__(self, robot: fr.Robot, kp=(4e4, 4e4, 4e4, 2e3, 2e3, 1e3), kd=(2e3, 2e3, 2e3, 60.0, 60.0, 30.0)):
        self.robot = robot
        self.kp = np.asarray(kp, dtype=float)
        self.kd = np.asarray(kd, dtype=float)
        self._payload = None
        self.seen: list[Measurement] = []

    def compute(self, t: float, measurement: Measurement, reference: Reference) -> np.ndarray:
        self.seen.append(measurement)
        if self._payload is None or not np.array_equal(self._payload, reference.payload):
            self._payload = reference.payload.copy()
            self.model = self.robot.model_with_payload(fr.Payload.from_dynamic_parameters(reference.payload))
            self.data = self.model.createData()
        g = pin.computeGeneralizedGravity(self.model, self.data, measurement.q)
        return g + self.kp * (reference.q - measurement.q) + self.kd * (reference.qd - measurement.qd)


DEBURR_RAMP = "force: {profile: ramp, from: 0 N, to: 150 N, duration: 0.5 s}"  # the first pressed edge's


DEBURR_SPINDLE = "mass: 6 kg"  # the spindle's, the payload the arm carries


def deburr_text(stiffness: float, impact_force: float | None = None, spindle_mass: float | None = None) -> str:
    """The deburring scenario's YAML with the workpiece's stiffness (N/m) changed and, if
    given, the first contact's ``impact_force`` (N) and the spindle's mass (kg)."""
    text = Path("scenarios/deburr_casting.yaml").read_text()
    assert text.count("stiffness: 1e5 N/m") == 1 and text.count(DEBURR_RAMP) == 1
    assert text.count(DEBURR_SPINDLE) == 1
    if impact_force is not None:
        text = text.replace(DEBURR_RAMP, DEBURR_RAMP + f"\n      impact_force: {impact_force:g} N")
    if spindle_mass is not None:
        text = text.replace(DEBURR_SPINDLE, f"mass: {spindle_mass:g} kg")
    return text.replace("stiffness: 1e5 N/m", f"stiffness: {stiffness:g} N/m")


def swing_text(end_deg: float = 90.0, speed: str | None = None, obstacles: str = "", name: str = "swing") -> str:
    """smec6 at home, one move turning J1 from 0 to `end_deg`: at full speed, or within `speed`
    (a YAML mapping, ``"{linear: 0.5 m/s, angular: 30 deg/s}"``); `obstacles`, the YAML of the
    ``obstacles:`` section's entries (each on one line, indented by two)."""
    cell = f"obstacles:\n{obstacles}\n" if obstacles else ""
    caps = "" if speed is None else f", speed: {speed}"
    return f"""
version: 1
name: {name}
robot: smec6
start:
  joints: [0 deg, 0 deg, 0 deg, 0 deg, 90 deg, 0 deg]
{cell}segments:
  - {{type: move, name: swing, to: {{joints: [{end_deg} deg, 0 deg, 0 deg, 0 deg, 90 deg, 0 deg]}}{caps}}}
"""


def deburr_plan_with(stiffness: float, impact_force: float | None = None, jerk_limited: bool = True,
                     spindle_mass: float | None = None):  # fmt: skip
    """The plan of ``deburr_text(stiffness, impact_force, spindle_mass)``."""
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "deburr.yaml"
        path.write_text(deburr_text(stiffness, impact_force, spindle_mass))
        return fp.plan(path, jerk_limited=jerk_limited)


@functools.lru_cache(maxsize=None)
def deburr_plan():
    """The deburring scenario planned without jerk re-timing (~3 s; shared by the test modules)."""
    return fp.plan("scenarios/deburr_casting.yaml", jerk_limited=False)


def tcp_pose(robot: fr.Robot, q: np.ndarray) -> pin.SE3:
    """TCP pose (world) from numeric Pinocchio forward kinematics."""
    data = robot.model.createData()
    pin.framesForwardKinematics(robot.model, data, q)
    return pin.SE3(data.oMf[robot.tool_frame_id])


def solve_tcp_pose(robot: fr.Robot, target: pin.SE3, q0: np.ndarray, iterations: int = 30) -> np.ndarray:
    """Joint positions putting the TCP at `target` (Newton steps from `q0`, away from singularities)."""
    model, data, frame = robot.model, robot.model.createData(), robot.tool_frame_id
    q = np.array(q0, dtype=float)
    for _ in range(iterations):
        pin.framesForwardKinematics(model, data, q)
        error = pin.log6(data.oMf[frame].actInv(target)).vector
        J = pin.computeFrameJacobian(model, data, q, frame, pin.LOCAL)
        q = q + np.linalg.solve(J, error)
    return q


def tip_surface_force(cell) -> float:
    """Normal force between the tool tip and the cell's surfaces in MuJoCo's data now, N: its
    contact forces summed here, on their own (what the loop logs as ``force_n``)."""
    import mujoco

    from forgepath.control.cell.scene import SURFACE_PREFIX, TIP_GEOM

    m, d = cell.model, cell.data
    tip = m.geom(TIP_GEOM).id
    surfaces = {m.geom(f"{SURFACE_PREFIX}{name}_geom").id for name in cell.surfaces}
    force, total = np.zeros(6), 0.0
    for i in range(d.ncon):
        pair = {int(d.contact[i].geom1), int(d.contact[i].geom2)}
        if tip in pair and pair - {tip} <= surfaces and len(pair) == 2:
            mujoco.mj_contactForce(m, d, i, force)
            total += max(force[0], 0.0)
    return total
