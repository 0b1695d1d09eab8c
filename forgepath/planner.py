"""`plan`: a scenario's task turned into one joint trajectory within the Table 1 limits.

This is where scenario, robots and planning meet: each segment of the scenario becomes a
Cartesian path (``PathBuilder``), a joint path (``solve_path_ik``) and a time scaling
(``parametrize_path``, then ``jerk_limited_piece``), or a Ruckig move, or a dwell; the pieces
are joined into one ``Trajectory``. Every segment starts and ends at rest (exact stops, as a
robot program with fine zones), which is what contact and pick/place segments need.

The scenario's surfaces and contacts become the planning layer's plain values here
(``cell_task``: ``SurfacePatch``, ``SegmentContact``, ``ForceRamp``/``ForceHold``), carried
as ``plan.task``; the control layer reads those and never the scenario.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import pinocchio as pin

import forgepath.robots as fr
from forgepath.planning import IKError, PathBuilder, solve_path_ik, solve_pose_ik
from forgepath.planning.collision import AttachedSolid, CheckWindow, ClearanceReport, Obstacle, flange_to_tcp_solid
from forgepath.planning.collision.task import task_checker
from forgepath.planning.collision.trajectory_check import SegmentClearance, check_trajectory
from forgepath.planning.task.cell_task import CellTask
from forgepath.planning.task.force_profile import ForceHold, ForceProfile, ForceRamp
from forgepath.planning.task.segment_contact import SegmentContact, force_extremes
from forgepath.planning.task.surface_patch import SurfacePatch
from forgepath.planning.timing.constraints import ToolSpeedCap, tool_speeds
from forgepath.planning.timing.impact_speed import (
    ApproachReport,
    approach_pieces,
    arrival_speed,
    effective_mass,
    impact_speed_limit,
    peak_impact_force,
)
from forgepath.planning.timing.inverse_dynamics import InverseDynamics
from forgepath.planning.timing.jerk import JerkRetimingError, jerk_limited_piece
from forgepath.planning.timing.motion_limits import (
    PayloadTooHeavyError,
    default_motion_limits,
    torque_based_acceleration_max,
)
from forgepath.planning.timing.report import ACTIVE_THRESHOLD, TrajectoryReport, trajectory_report
from forgepath.planning.timing.ruckig_moves import MotionError, move
from forgepath.planning.timing.segment_timing import SegmentTiming
from forgepath.planning.timing.topp import TimeParametrizationError, check_holdable, parametrize_path
from forgepath.planning.timing.trajectory import Dwell, Trajectory

from .scenario import Scenario, ScenarioError, load_scenario
from .scenario import schema as sc

if TYPE_CHECKING:  # loaded when a plan is checked: importing forgepath loads no controller
    from forgepath.control.hybrid.stop_envelope import StopEnvelope

_log = logging.getLogger(__name__)

VERIFY_SAMPLES = 20_000  # dense re-sampling of the whole trajectory for the summary
# Usage ratios are |value| / limit in floating point; phases that ride a limit exactly (Ruckig's
# cruise at top speed) come out as 1 + 1e-11. Anything beyond this is a real violation.
RATIO_ROUNDING = 1e-9


STOP_SLOWDOWN = 0.8  # each slow-down for the stops: the segment's peak tool speeds times this
MAX_STOP_SLOWDOWNS = 8  # then refused (0.8^8: a sixth of the speed)


@dataclass(frozen=True)
class StopSlowdown:
    """A segment slowed down for its protective stops (``plan(..., slow_for_stops=True)``).

    Attributes:
        index, name: the segment (its place in ``scenario.segments``).
        linear, angular: the tool speed caps it got, m/s and rad/s: STOP_SLOWDOWN times the
            peak tool speeds of the plan whose stops broke the clearance or a joint range there.
        problem: what those stops did, in words.
    """

    index: int
    name: str
    linear: float
    angular: float
    problem: str

    @property
    def caps(self) -> str:
        """The caps in words: ``"2.1 m/s and 96 deg/s"``."""
        return f"{self.linear:.3g} m/s and {np.degrees(self.angular):.3g} deg/s"

    def summary(self) -> dict:
        return {"segment": self.name, "index": self.index, "linear_m_s": self.linear,
                "angular_deg_s": float(np.degrees(self.angular)), "problem": self.problem}  # fmt: skip


@dataclass(frozen=True)
class Plan:
    """A planned scenario.

    Attributes:
        scenario: the scenario planned.
        task: what the controllers need of it, as plain values of the planning layer
            (``forgepath.planning.CellTask``): robot, trajectory, segment timings, contacts
            and surfaces. ``robot``, ``trajectory``, ``segments``, ``contacts`` and
            ``surfaces`` read it.
        report: limit usage of the trajectory re-sampled at ``VERIFY_SAMPLES`` points.
        approaches: how each approach to a contact was planned (``ApproachReport``: impact
            speed limit, effective mass, arrival speed, expected peak force, time added).
        stage_seconds: planning time per stage (ik, toppra, jerk, ruckig, verify, collision), s.
        clearance: the dense collision check (``planning.collision.ClearanceReport``: minimum
            clearance and closest pair per segment), None when planned without checking.
        stops: where a protective stop from the free motion takes the arm
            (``control.hybrid.stop_envelope.StopEnvelope``: the least clearance while braking,
            the joint range margin, the braking distances), None when planned without checking.
        collisions_allowed: planned with ``allow_collisions`` (for inspection): ``simulate``
            then runs stops that a controller's own stop limits would break, too.
        slowed: the segments ``slow_for_stops`` slowed down so that their protective stops
            keep their room, in the order it did (``StopSlowdown``: the tool speed caps set).
    """

    scenario: Scenario
    task: CellTask
    report: TrajectoryReport
    stage_seconds: dict[str, float] = field(default_factory=dict)
    clearance: ClearanceReport | None = None
    approaches: tuple[ApproachReport, ...] = ()
    stops: StopEnvelope | None = None  # built here, by the face: planning knows no stop
    collisions_allowed: bool = False
    slowed: tuple[StopSlowdown, ...] = ()

    @property
    def robot(self) -> fr.Robot:
        """The robot, its tool frame moved to the scenario's TCP."""
        return self.task.robot

    @property
    def trajectory(self) -> Trajectory:
        """The joint trajectory (``duration``, ``sample(t)``, ``payload(t)``)."""
        return self.task.trajectory

    @property
    def segments(self) -> tuple[SegmentTiming, ...]:
        """The timing of each scenario segment (``index`` is its place in ``scenario.segments``)."""
        return self.task.segments

    @property
    def contacts(self) -> tuple[SegmentContact | None, ...]:
        """Per entry of ``segments``: the contact it asks for, or None in free motion."""
        return self.task.contacts

    @property
    def surfaces(self) -> dict[str, SurfacePatch]:
        """The scenario's surfaces as ``SurfacePatch`` values, by name."""
        return self.task.surfaces  # type: ignore[return-value]

    def summary(self) -> dict:
        """JSON-ready summary: duration, per-joint peaks as % of limit, active constraints."""
        r = self.report
        joints = self.robot.joint_names
        return {
            "scenario": self.scenario.name,
            "robot": self.robot.name,
            "duration_s": self.trajectory.duration,
            "peak_percent_of_limit": {
                "velocity": dict(zip(joints, (100 * x for x in r.peak_velocity_ratio))),
                "acceleration": dict(zip(joints, (100 * x for x in r.peak_acceleration_ratio))),
                "torque": dict(zip(joints, (100 * x for x in r.peak_torque_ratio))),
                "jerk": dict(zip(joints, (None if x is None else 100 * x for x in (r.peak_jerk_ratio or ())))),
                "tool_linear_speed": 100 * r.peak_tool_linear_speed_ratio,
                "tool_angular_speed": 100 * r.peak_tool_angular_speed_ratio,
            },
            "within_limits": bool(r.max_ratio <= 1.0 + RATIO_ROUNDING),
            "segments": [self._segment_summary(s) for s in self.segments],
            "collision": self._collision_summary(),
            "protective_stops": None if self.stops is None else self.stops.summary(),
            "slowed_for_stops": [s.summary() for s in self.slowed],
            "approaches": [a.summary() for a in self.approaches],
            "planning_seconds": self.stage_seconds,
        }

    def _collision_summary(self) -> dict | None:
        """The clearance asked for, whether the plan keeps it, the closest pair overall."""
        if self.clearance is None:
            return None
        closest = self.clearance.closest
        return {
            "clearance_required_m": self.clearance.required,
            "collision_free": self.clearance.collision_free,
            "min_clearance_m": None if closest is None else _finite(closest.min_clearance),
            "closest_pair": None if closest is None or closest.body_a is None else [closest.body_a, closest.body_b],
            "t_s": None if closest is None else closest.time,
            "segment": None if closest is None else closest.name,
            "violations": [s.name for s in self.clearance.violations()],
            "check_seconds": self.clearance.seconds,
        }

    def _segment_summary(self, seg: SegmentTiming) -> dict:
        spans = []
        for k in seg.pieces:
            piece_start = float(self.trajectory.start_times[k])
            for span in self.report.pieces[k].active_spans:
                spans.append(
                    {
                        "constraint": span.constraint,
                        "s_start_m": span.s_start,
                        "s_end_m": span.s_end,
                        "t_start_s": piece_start + span.t_start,
                        "t_end_s": piece_start + span.t_end,
                    }
                )
        return {
            "limits_reached": self._limits_reached(seg),
            "index": seg.index,
            "name": seg.name,
            "type": seg.kind,
            "t_start_s": seg.t_start,
            "t_end_s": seg.t_end,
            "duration_s": seg.t_end - seg.t_start,
            "toppra_duration_s": seg.toppra_duration,
            "path_length_m": seg.path_length,
            "active_constraints": spans,
            "clearance": self._segment_clearance(seg),
        }

    def _segment_clearance(self, seg: SegmentTiming) -> dict | None:
        if self.clearance is None:
            return None
        for entry in self.clearance.segments:
            if entry.index == seg.index:
                return {"min_clearance_m": _finite(entry.min_clearance), "t_s": entry.time,
                        "closest_pair": None if entry.body_a is None else [entry.body_a, entry.body_b]}  # fmt: skip
        return None

    def _limits_reached(self, seg: SegmentTiming) -> dict[str, list[str]]:
        """Per limit family, the joints (or "tool") that use >= ACTIVE_THRESHOLD of it somewhere
        in the segment: which constraint bounds the motion, for Ruckig moves as for paths."""
        joints = self.robot.joint_names
        reached: dict[str, set[str]] = {}
        for k in seg.pieces:
            piece = self.report.pieces[k]
            for family in ("velocity", "acceleration", "torque", "jerk"):
                ratios = getattr(piece, f"peak_{family}_ratio") or ()  # None: not limited (jerk)
                hit = {joints[j] for j, r in enumerate(ratios) if r is not None and r >= ACTIVE_THRESHOLD}
                if hit:
                    reached.setdefault(family, set()).update(hit)
            for family in ("tool_linear_speed", "tool_angular_speed"):
                ratio = getattr(piece, f"peak_{family}_ratio")
                if ratio is not None and ratio >= ACTIVE_THRESHOLD:
                    reached.setdefault(family, set()).add("tool")
        return {family: sorted(names) for family, names in reached.items()}


def _finite(value: float) -> float | None:
    return float(value) if np.isfinite(value) else None


def surface_patch(name: str, surface: sc.Surface) -> SurfacePatch:
    """The scenario surface `name` as a planning-layer ``SurfacePatch`` (same frame, SI values)."""
    x_axis = surface.rotation()[:, 0]
    return SurfacePatch(name, surface.position, surface.normal, tuple(float(v) for v in x_axis),
                        float(surface.stiffness), surface.size, float(surface.thickness))  # fmt: skip


def _solid(cls, name: str, spec) -> Obstacle | AttachedSolid:
    """A scenario solid (box, cylinder, capsule, sphere, mesh) as a planning-layer one."""
    pose = spec.pose
    position = (0.0, 0.0, 0.0) if pose is None else pose.position
    rotation = np.eye(3) if pose is None else pose.rotation()
    mesh = getattr(spec, "file", None)
    scale = getattr(spec, "scale", (1.0, 1.0, 1.0))
    return cls(name, spec.type, spec.dims(), position, rotation, mesh, scale)


def tool_shapes(scenario: Scenario, robot: fr.Robot) -> tuple[AttachedSolid, ...]:
    """The tool's solid (TCP frame): the scenario's ``tool.shape``, else a cylinder of
    ``DEFAULT_TOOL_RADIUS`` from the flange to the TCP (none if the TCP is at the flange)."""
    if scenario.tool.shape is not None:
        return (_solid(AttachedSolid, "tool", scenario.tool.shape),)
    model = robot.model
    if not model.existFrame("flange"):
        return ()
    flange, tcp = model.frames[model.getFrameId("flange")], model.frames[robot.tool_frame_id]
    if flange.parentJoint != tcp.parentJoint:
        return ()
    flange_in_tcp = (tcp.placement.inverse() * flange.placement).translation
    if np.linalg.norm(flange_in_tcp) < 1e-3:
        return ()
    return (flange_to_tcp_solid(flange_in_tcp, sc.DEFAULT_TOOL_RADIUS),)


def force_profile(force) -> ForceProfile:
    """A scenario force profile (ramp or hold) as a planning-layer one."""
    if isinstance(force, sc.ForceRamp):
        return ForceRamp(float(force.initial), float(force.final), float(force.duration))
    if isinstance(force, sc.ForceHold):
        return ForceHold(float(force.value))
    raise TypeError(f"unknown force profile {force!r}")


def segment_contact(segment) -> SegmentContact | None:
    """The contact a scenario segment asks for, or None in free motion."""
    contact = getattr(segment, "contact", None)
    if contact is None:
        return None
    return SegmentContact(contact.surface, force_profile(contact.force), float(contact.force_limit),
                          float(contact.approach_distance))  # fmt: skip


def cell_task(scenario: Scenario, robot: fr.Robot, trajectory: Trajectory,
              timings: tuple[SegmentTiming, ...]) -> CellTask:  # fmt: skip
    """The plain values of a planned scenario: its contacts and surfaces with the trajectory."""
    contacts = tuple(segment_contact(scenario.segments[t.index]) for t in timings)
    surfaces = {name: surface_patch(name, surface) for name, surface in scenario.surfaces.items()}
    obstacles = {name: _solid(Obstacle, name, spec) for name, spec in scenario.obstacles.items()}
    payload_shapes = {name: (_solid(AttachedSolid, name, spec.shape),)
                      for name, spec in scenario.payloads.items() if spec.shape is not None}  # fmt: skip
    carried = tuple(
        None if scenario.payload_on(t.index) is None else scenario.payload_on(t.index).name for t in timings
    )
    return CellTask(robot, trajectory, tuple(timings), contacts, surfaces, obstacles, tool_shapes(scenario, robot),
                    payload_shapes, carried, float(scenario.clearance))  # fmt: skip


def _tcp_robot(scenario: Scenario) -> fr.Robot:
    robot = scenario.load_robot()
    if scenario.tool.offset is not None:
        robot = robot.with_tool(scenario.tool.offset.se3())
    return robot


def _tcp_pose(robot: fr.Robot, q: np.ndarray) -> pin.SE3:
    data = robot.model.createData()
    pin.framesForwardKinematics(robot.model, data, q)
    return pin.SE3(data.oMf[robot.tool_frame_id])


def _orientation_kwargs(orientation) -> dict:
    if isinstance(orientation, sc.SlerpOrientation):
        return {"rotate_to": orientation.rotation()}
    if isinstance(orientation, sc.TiltOrientation):
        return {"tilt_axis": np.array(orientation.axis), "tilt_angle": float(orientation.angle)}
    return {}


def cartesian_path(segment, start: pin.SE3):
    """The Cartesian path of a line, arc or via segment starting at `start` (TCP, world)."""
    builder = PathBuilder(start)
    kwargs = _orientation_kwargs(segment.orientation)
    if isinstance(segment, sc.Line):
        builder.line_to(np.array(segment.to), **kwargs)
    elif isinstance(segment, sc.Arc):
        if segment.via is not None:
            builder.arc_through(np.array(segment.via), np.array(segment.to), **kwargs)
        else:
            builder.arc_about(np.array(segment.center), np.array(segment.axis), float(segment.angle), **kwargs)
    elif isinstance(segment, sc.Via):
        builder.polyline([np.array(p) for p in segment.points], float(segment.blend_radius), **kwargs)
    else:
        raise TypeError(f"not a path segment: {segment!r}")
    return builder.build()


def approach_targets(scenario: Scenario) -> dict[int, int]:
    """The approaches of a scenario: index of the free-motion path segment that enters a contact
    -> index of the contact segment (a dwell or path with ``contact``) it enters. Free dwells in
    between are skipped (the tool stands still); a contact that follows a contact, or that the
    task starts in, has no approach.

    Raises:
        ScenarioError: at a joint move that enters a contact: its tool speed at the surface is
            not shaped, so the impact is not bounded (end it above the surface, add a line).
    """
    targets: dict[int, int] = {}
    for k, segment in enumerate(scenario.segments):
        if getattr(segment, "contact", None) is None:
            continue
        j = k - 1
        while j >= 0 and isinstance(scenario.segments[j], sc.Dwell) and scenario.segments[j].contact is None:
            j -= 1
        if j < 0 or getattr(scenario.segments[j], "contact", None) is not None:
            continue
        if isinstance(scenario.segments[j], sc.Move):
            name = segment.name or f"segment {k}"
            raise scenario.error_at(j, f"a joint move enters the contact '{name}' on '{segment.contact.surface}': its "
                                       f"tool speed at the surface is not controlled; end the move above the surface "
                                       f"and approach with a line (slowed over its last approach_distance to the "
                                       f"impact speed the surface allows)")  # fmt: skip
        targets[j] = k
    return targets


class _Planner:
    """Walks the segments, keeping the current joint position and the pieces so far."""

    def __init__(self, scenario: Scenario, jerk_limited: bool, check_collisions: bool = True,
                 allow_collisions: bool = False):  # fmt: skip
        self.scenario = scenario
        self.robot = _tcp_robot(scenario)
        self.dynamics = InverseDynamics(self.robot)
        self.jerk_limited = jerk_limited
        self.q = np.array(scenario.start.joints, dtype=float)
        self.pieces: list = []
        self.timings: list[SegmentTiming] = []
        self.seconds = {"ik": 0.0, "toppra": 0.0, "jerk": 0.0, "ruckig": 0.0, "verify": 0.0}
        self.approach_to = approach_targets(scenario)
        self.approach_reports: list[ApproachReport] = []
        self.allow_collisions = allow_collisions
        self.checker = None
        self.clearances: list[SegmentClearance] = []
        self.clearance_samples: dict[int, tuple[np.ndarray, np.ndarray]] = {}  # per segment: (t, clearance)
        self.replanned: list[int] = []  # moves re-planned around obstacles
        if check_collisions:
            tic = time.perf_counter()
            empty = Trajectory((Dwell(self.q.copy(), 0.0, np.zeros(10), np.zeros(10)),))
            self.checker = task_checker(cell_task(scenario, self.robot, empty, ()))
            self.seconds["collision"] = time.perf_counter() - tic

    def payloads(self, i: int, fraction_start: float = 0.0, fraction_end: float = 1.0):
        carried = self.scenario.payload_on(i)
        if carried is None:
            return np.zeros(10), np.zeros(10)
        return carried.at(fraction_start).dynamic_parameters(), carried.at(fraction_end).dynamic_parameters()

    def contact_forces(self, i: int) -> tuple[np.ndarray, ...]:
        """The force segment i's surface pushes the tool back with (N, world axes, along its
        normal) at the extremes of the force profile: the torque limits are kept holding it.
        () in free motion."""
        contact = segment_contact(self.scenario.segments[i])
        if contact is None:
            return ()
        normal = np.asarray(self.scenario.surfaces[contact.surface].normal, dtype=float)
        normal = normal / np.linalg.norm(normal)
        return tuple(force * normal for force in force_extremes(contact.force))

    def plan_segment(self, i: int, segment) -> None:
        first = len(self.pieces)
        t_start = sum(p.duration for p in self.pieces)
        extra = {}
        try:
            if isinstance(segment, sc.Move):
                self._move(i, segment)
            elif isinstance(segment, sc.Dwell):
                p0, p1 = self.payloads(i)
                forces = self.contact_forces(i)
                check_holdable(self.robot, self.q, [p0, p1], forces, self.dynamics)
                self.pieces.append(Dwell(self.q.copy(), float(segment.duration), p0, p1, contact_forces=forces))
            else:
                extra = self._path(i, segment)
        except (IKError, TimeParametrizationError, MotionError) as exc:
            raise self.scenario.error_at(i, str(exc)) from None
        if self.checker is not None:
            self._check_collisions(i, segment, first, t_start)
        t_end = sum(p.duration for p in self.pieces)
        self.timings.append(
            SegmentTiming(
                i,
                segment.name or f"segment {i}",
                segment.type,
                t_start,
                t_end,
                tuple(range(first, len(self.pieces))),
                **extra,
            )  # fmt: skip
        )

    def _segment_clearance(self, i: int, segment, first: int, t_start: float) -> SegmentClearance:
        pieces = Trajectory(tuple(self.pieces[first:]))
        carried = self.scenario.payload_on(i)
        contact = getattr(segment, "contact", None)
        window = CheckWindow(i, segment.name or f"segment {i}", 0.0, pieces.duration,
                             None if carried is None else carried.name, None if contact is None else contact.surface)  # fmt: skip
        report = check_trajectory(self.checker, pieces, [window])
        found = report.segments[0]
        self.clearance_samples[i] = (t_start + report.times, report.clearances)
        return SegmentClearance(found.index, found.name, t_start, t_start + found.t_end, found.min_clearance,
                                t_start + found.time, found.body_a, found.body_b, found.checks)  # fmt: skip

    def _check_collisions(self, i: int, segment, first: int, t_start: float) -> None:
        """Check segment i densely; a colliding joint move is re-planned around the obstacles
        when the re-planner (planning/collision/free_move.py) exists, else (or if it still
        collides) a ScenarioError unless collisions are allowed."""
        tic = time.perf_counter()
        found = self._segment_clearance(i, segment, first, t_start)
        if found.min_clearance < self.checker.required_clearance and isinstance(segment, sc.Move):
            replanned = self._replan_move(i, first)
            if replanned:
                found = self._segment_clearance(i, segment, first, t_start)
        self.seconds["collision"] = self.seconds.get("collision", 0.0) + time.perf_counter() - tic
        self.clearances.append(found)
        if found.min_clearance < self.checker.required_clearance and not self.allow_collisions:
            raise self.scenario.error_at(i, collision_reason(found, self.checker.required_clearance))

    def _replan_move(self, i: int, first: int) -> bool:
        """Replace the move's pieces by a collision-free move (OMPL, planning/collision_free_move)
        whose validity is this checker's ``is_valid`` (the scenario's clearance, the payload
        carried); False when there is no re-planner or it finds no path (the error stands)."""
        try:
            from forgepath.planning.collision.free_move import collision_free_move
        except ImportError:
            return False
        q_start = np.asarray(self.pieces[first].sample(np.array([0.0]))[0][0])
        p0, p1 = self.payloads(i)
        carried = self.scenario.payload_on(i)
        self.checker.carry(None if carried is None else carried.name)
        tic = time.perf_counter()
        try:
            _, pieces = collision_free_move(self.robot, q_start, self.q.copy(), self.checker.is_valid, p0, p1,
                                            jerk_limited=self.jerk_limited, tool_speed_cap=_move_cap(self.scenario.segments[i]),
                                            reach=self.checker.model.reach,
                                            clearance_margin=self.checker.required_clearance)  # fmt: skip
        except (MotionError, TimeParametrizationError) as exc:
            _log.info("%s: segment %d: no collision-free re-plan (%s)", self.scenario.name, i, exc)
            return False
        finally:
            self.seconds["replan"] = self.seconds.get("replan", 0.0) + time.perf_counter() - tic
        del self.pieces[first:]
        self.pieces.extend(pieces)
        self.replanned.append(i)
        return True

    def _move(self, i: int, segment) -> None:
        tic = time.perf_counter()
        if isinstance(segment.to, sc.JointGoal):
            goal = np.array(segment.to.joints, dtype=float)
        else:
            # A move is joint-space: any arm configuration will do, the nearest one is taken.
            goal = solve_pose_ik(self.robot, segment.to.pose.se3(), self.q, search="global")
        self.seconds["ik"] += time.perf_counter() - tic
        tic = time.perf_counter()
        p0, p1 = self.payloads(i)
        piece = move(self.robot, self.q, goal, p0, p1, tool_speed_cap=_move_cap(segment))
        self.seconds["ruckig"] += time.perf_counter() - tic
        self.pieces.append(piece)
        self.q = goal

    def _path(self, i: int, segment) -> dict:
        tic = time.perf_counter()
        path = cartesian_path(segment, _tcp_pose(self.robot, self.q))
        joint_path = solve_path_ik(self.robot, path, self.q)
        self.seconds["ik"] += time.perf_counter() - tic
        cap = ToolSpeedCap(float(segment.speed.linear), float(segment.speed.angular))
        if i in self.approach_to:
            timed = self._approach(i, joint_path.runs(), path.length, cap)
        else:
            timed = [self._time_run(i, run, cap, path.length) for run in joint_path.runs()]
        self.pieces.extend(piece for piece, _ in timed)
        # Continue from where the last piece ends (the IK solution at the path end).
        self.q = np.asarray(self.pieces[-1].sample(np.array([self.pieces[-1].duration]))[0][0])
        return {"toppra_duration": sum(d for _, d in timed), "path_length": float(path.length)}

    def _time_run(self, i: int, run, cap: ToolSpeedCap, length: float):
        """(piece, TOPP-RA duration) of one run of segment i's joint path: TOPP-RA, then the
        jerk-limited re-timing."""
        s0, s1 = float(run.s_grid[0]), float(run.s_grid[-1])
        p0, p1 = self.payloads(i, s0 / length, s1 / length)
        toppra_path = run.as_toppra_path()
        tic = time.perf_counter()
        forces = self.contact_forces(i)
        piece = parametrize_path(toppra_path, self.robot, p0, p1, tool_speed_cap=cap, contact_forces=forces)
        self.seconds["toppra"] += time.perf_counter() - tic
        toppra_duration = piece.duration
        if self.jerk_limited:
            tic = time.perf_counter()
            try:
                piece = jerk_limited_piece(toppra_path, self.robot, payload_start=p0, payload_end=p1,
                                           tool_speed_cap=cap, warm_start=piece, contact_forces=forces)  # fmt: skip
            except JerkRetimingError as exc:
                raise TimeParametrizationError(f"jerk-limited re-timing failed: {exc}") from None
            self.seconds["jerk"] += time.perf_counter() - tic
        return piece, toppra_duration

    def _approach(self, i: int, runs: list, length: float, cap: ToolSpeedCap) -> list:
        """Segment i enters a contact: its last approach_distance is timed with the linear cap
        lowered to the impact speed the surface allows, when that is below the segment's cap
        (the path is cut there; each part starts and ends at rest). Records an ApproachReport."""
        k = self.approach_to[i]
        target = self.scenario.segments[k]
        contact = target.contact
        surface = self.scenario.surfaces[contact.surface]
        distance, max_force, f0 = float(contact.approach_distance), float(contact.force_limit), contact.force.at(0.0)
        if not max_force > f0:
            raise self.scenario.error_at(k, f"max_force {max_force:g} N leaves no room for an impact above the "
                                            f"{f0:g} N asked for at first touch", key="contact")  # fmt: skip
        if contact.impact_force is not None:
            if f0 + contact.impact_force > max_force:
                raise self.scenario.error_at(k, f"impact_force {contact.impact_force:g} N above the {f0:g} N at first "
                                                f"touch exceeds max_force {max_force:g} N", key="contact")  # fmt: skip
        # the peak the arrival speed is planned for: the whole margin up to max_force by default
        planned_peak = max_force if contact.impact_force is None else f0 + float(contact.impact_force)
        q_touch = runs[-1].q(float(runs[-1].s_grid[-1]))
        _, payload = self.payloads(i)
        m_eff = effective_mass(self.robot, q_touch, surface.normal, payload)
        limit = impact_speed_limit(self.robot, q_touch, surface.normal, float(surface.stiffness), planned_peak,
                                   payload, f0)  # fmt: skip
        unslowed = [self._time_run(i, run, cap, length) for run in runs]
        s_from = float(runs[-1].s_grid[-1]) - distance
        timed = unslowed
        if limit < cap.linear:
            slow = ToolSpeedCap(limit, cap.angular, cap.tcp)
            timed = [self._time_run(i, run, slow if slowed else cap, length)
                     for run, slowed in approach_pieces(runs, distance)]  # fmt: skip
        arrival = arrival_speed(self.robot, [p for p, _ in timed], s_from)
        unslowed_arrival = arrival_speed(self.robot, [p for p, _ in unslowed], s_from)
        k_e = float(surface.stiffness)
        self.approach_reports.append(ApproachReport(
            segment=self.scenario.segments[i].name or f"segment {i}", contact_segment=target.name or f"segment {k}",
            surface=contact.surface, stiffness=k_e, effective_mass=m_eff, max_force=max_force,
            force_at_contact=f0, approach_distance=distance, speed_cap=cap.linear, impact_speed_limit=limit,
            slowed=limit < cap.linear, arrival_speed=arrival, peak_impact_force=peak_impact_force(arrival, k_e, m_eff, f0),
            unslowed_arrival_speed=unslowed_arrival,
            unslowed_peak_impact_force=peak_impact_force(unslowed_arrival, k_e, m_eff, f0),
            duration=sum(p.duration for p, _ in timed), unslowed_duration=sum(p.duration for p, _ in unslowed),
        ))  # fmt: skip
        return timed


def collision_reason(found: SegmentClearance, required: float) -> str:
    """The words of a collision error: segment, time, the two bodies, depth or clearance."""
    where = f"segment '{found.name}' at t = {found.time:.3f} s"
    hint = " (forgepath plan --allow-collisions writes the plan for inspection)"
    if found.min_clearance < 0.0:
        return (
            f"{where}: {found.body_a} and {found.body_b} collide, penetration {-found.min_clearance * 1e3:.1f} mm{hint}"
        )
    return (f"{where}: {found.body_a} and {found.body_b} are {found.min_clearance * 1e3:.1f} mm apart, less than the "
            f"clearance {required * 1e3:g} mm{hint}")  # fmt: skip


Progress = Callable[[int, int, str], None]
"""progress(done, total, what): called as planning advances (segments done of total)."""


def _check_payloads_holdable(planner: "_Planner") -> None:
    """Every payload the task carries can be held against gravity: a clear error before any work.

    Raises:
        ScenarioError: at the payload's mass, naming the payload, the joint and by how much.
    """
    checked: set[tuple[str, float]] = set()
    for i in range(len(planner.scenario.segments)):
        carried = planner.scenario.payload_on(i)
        if carried is None:
            continue
        for fraction in (0.0, 1.0):
            payload = carried.at(fraction)
            key = (carried.name, round(float(payload.mass), 9))
            if key in checked:
                continue
            checked.add(key)
            try:
                torque_based_acceleration_max(planner.robot, payload)
            except PayloadTooHeavyError as exc:
                raise planner.scenario.error_at_key(
                    ("payloads", carried.name, "mass"), f"payload '{carried.name}' ({payload.mass:g} kg): {exc}"
                ) from None


def plan(
    scenario: Scenario | str | Path,
    jerk_limited: bool = True,
    progress: Progress | None = None,
    check_collisions: bool = True,
    allow_collisions: bool = False,
    slow_for_stops: bool = False,
) -> Plan:
    """Plan a scenario: one joint trajectory through all its segments within the limits.

    Quiet: it logs each segment at INFO on the ``forgepath.planner`` logger and prints nothing.

    Args:
        scenario: a Scenario or the path of a scenario file.
        jerk_limited: re-time path segments with joint jerk limits (after TOPP-RA); moves are
            always jerk-limited (Ruckig).
        progress: optional ``progress(done, total, what)`` callback, called before each
            segment and once at the end (the CLI draws its progress bar with it).
        check_collisions: check every segment densely against the cell's obstacles, the
            surfaces' bodies and the arm itself (docs/cell-geometry.md), and the braking of a
            protective stop from every 10 ms of the free motion against the cell and the joint
            ranges (``plan.stops``); False skips both (``plan.clearance`` and ``plan.stops``
            are then None).
        allow_collisions: return the plan even when a segment collides or comes closer than
            the scenario's clearance (``plan.clearance.violations()`` says where), or a stop
            would (``plan.stops.problems()``), for inspection.
        slow_for_stops: where a protective stop would break the clearance or a joint range,
            cap that segment's tool speeds at STOP_SLOWDOWN of its peak ones and plan again,
            up to MAX_STOP_SLOWDOWNS times (``plan.slowed`` says which and to what; the
            scenario file is not changed).

    Raises:
        ScenarioError: naming the file, the segment's YAML line and the reason when a segment
            cannot be followed (unreachable pose, joint limit, singularity, no feasible timing)
            or a payload is too heavy to hold; or when a segment collides or comes closer than
            the scenario's ``clearance`` (naming the segment, the time, the two bodies and the
            penetration or the clearance), or a protective stop there would, or would brake a
            joint past its range, unless `allow_collisions` (or, for the stops, unless
            `slow_for_stops` finds speeds at which they do not).
    """
    if not isinstance(scenario, Scenario):
        scenario = load_scenario(scenario)
    slowed: list[StopSlowdown] = []
    while True:
        planned = _plan_once(scenario, jerk_limited, _pass_progress(progress, slowed), check_collisions,
                             allow_collisions)  # fmt: skip
        stops = planned.stops
        if stops is None or allow_collisions or not stops.problems():
            return replace(planned, slowed=tuple(slowed))
        slowdown = _stop_slowdown(planned) if slow_for_stops and len(slowed) < MAX_STOP_SLOWDOWNS else None
        if slowdown is None:
            if slowed:
                hint = f"(slowed {len(slowed)} times for its stops, to {slowed[-1].caps}, and still)"
            else:
                hint = ("(forgepath plan --allow-collisions writes the plan for inspection; --slow-for-stops slows "
                        "the segment until its stops keep their room)")  # fmt: skip
            raise stop_refusal(scenario, planned.task, stops, hint)
        _log.warning("%s: segment %d (%s) slowed to %s: %s", scenario.name, slowdown.index, slowdown.name,
                     slowdown.caps, slowdown.problem)  # fmt: skip
        slowed.append(slowdown)
        scenario = _with_speed_caps(scenario, slowdown)


def plan_given(
    scenario: Scenario | Plan | str | Path | None, plan_: Plan | None = None, progress: Progress | None = None
) -> Plan:
    """The plan an API call runs: `plan_` itself, a Plan given as `scenario`
    (``fp.simulate(plan)``), or `scenario` planned with the defaults.

    Raises:
        ValueError: neither is given, the plan is given twice, or `plan_` is of another
            scenario than `scenario`.
        TypeError: `scenario` is no Scenario, Plan or path.
    """
    if isinstance(scenario, Plan):
        if plan_ is not None:
            raise ValueError("give the plan once: as the first argument or as plan=, not both")
        return scenario
    if scenario is not None and not isinstance(scenario, (Scenario, str, Path)):
        raise TypeError(f"scenario: a Scenario, a Plan or a scenario file's path, not {type(scenario).__name__}")
    if plan_ is None:
        if scenario is None:
            raise ValueError("give a scenario or a plan")
        return plan(scenario, progress=progress)
    if scenario is not None:
        name = scenario.name if isinstance(scenario, Scenario) else load_scenario(scenario).name
        if name != plan_.scenario.name:
            raise ValueError(f"plan is of scenario '{plan_.scenario.name}', not '{name}'")
    return plan_


def _pass_progress(progress: Progress | None, slowed: list[StopSlowdown]) -> Progress | None:
    """`progress` of a pass after a slow-down: its label says which pass and what was slowed."""
    if progress is None or not slowed:
        return progress
    note = f"pass {len(slowed) + 1}, {slowed[-1].name} slowed for its stops"
    return lambda done, total, what: progress(done, total, f"{what} ({note})")


def _plan_once(scenario: Scenario, jerk_limited: bool, progress: Progress | None, check_collisions: bool,
               allow_collisions: bool) -> Plan:  # fmt: skip
    """One planning pass (``plan``); its stops' problems are left to the caller."""
    planner = _Planner(scenario, jerk_limited, check_collisions, allow_collisions)
    _check_payloads_holdable(planner)
    total = len(scenario.segments) + 1  # + the dense verification at the end
    for i, segment in enumerate(scenario.segments):
        name = segment.name or f"segment {i}"
        if progress is not None:
            progress(i, total, f"planning {name}")
        tic = time.perf_counter()
        planner.plan_segment(i, segment)
        _log.info("%s: segment %d (%s, %s) planned in %.2f s", scenario.name, i, name, segment.type,
                  time.perf_counter() - tic)  # fmt: skip
    if progress is not None:
        progress(total - 1, total, "verifying limits")
    trajectory = Trajectory(tuple(planner.pieces))
    tic = time.perf_counter()
    jerk_max = default_motion_limits(planner.robot).jerk_max
    report = trajectory_report(planner.robot, trajectory, samples=VERIFY_SAMPLES, jerk_max=jerk_max)
    planner.seconds["verify"] = time.perf_counter() - tic
    if progress is not None:
        progress(total - 1, total, "checking protective stops")
    task = cell_task(scenario, planner.robot, trajectory, tuple(planner.timings))
    clearance = None
    if planner.checker is not None:
        samples = [planner.clearance_samples[k] for k in sorted(planner.clearance_samples)]
        times = np.concatenate([t for t, _ in samples]) if samples else np.zeros(0)
        values = np.concatenate([d for _, d in samples]) if samples else np.zeros(0)
        clearance = ClearanceReport(tuple(planner.clearances), planner.checker.required_clearance, times, values,
                                    planner.seconds["collision"])  # fmt: skip
    stops = None if planner.checker is None else _check_stops(scenario, task, planner)
    if progress is not None:
        progress(total, total, "planned")
    return Plan(scenario, task, report, planner.seconds, clearance, approaches=tuple(planner.approach_reports),
                stops=stops, collisions_allowed=allow_collisions)  # fmt: skip


def _move_cap(segment: sc.Move) -> ToolSpeedCap | None:
    """A move's tool speed caps (m/s, rad/s), None without: only the joint limits bound it."""
    return None if segment.speed is None else ToolSpeedCap(float(segment.speed.linear), float(segment.speed.angular))


def _check_stops(scenario: Scenario, task: CellTask, planner: "_Planner"):
    """The protective stops from the plan's free motion (control/hybrid/stop_envelope.py); None,
    with a warning, without the C compiler the braking needs."""
    from forgepath.control.hybrid.controller_library import NoCompilerError
    from forgepath.control.hybrid.stop_envelope import check_stop_envelope

    try:
        stops = check_stop_envelope(task, planner.checker)
    except NoCompilerError as exc:  # the braking is the C step's: without it, said and left out
        _log.warning("%s: protective stops not checked: %s", scenario.name, exc)
        return None
    planner.seconds["stops"] = stops.seconds
    return stops


def _worst_stop_segment(task: CellTask, stops: "StopEnvelope") -> SegmentTiming:
    """The segment where the stop that breaks the clearance (else a joint range) starts."""
    at = stops.time if stops.min_clearance < stops.required else stops.overrun_time
    return next((s for s in task.segments if s.t_start <= at <= s.t_end), task.segments[-1])


def _stop_slowdown(planned: Plan) -> StopSlowdown | None:
    """STOP_SLOWDOWN of the peak tool speeds of the segment whose stops break the clearance or a
    joint range; None for a segment without speed caps to lower, or one already at rest."""
    timing = _worst_stop_segment(planned.task, planned.stops)
    segment = planned.scenario.segments[timing.index]
    if "speed" not in type(segment).model_fields:
        return None
    t = np.linspace(timing.t_start, timing.t_end, max(2, int(np.ceil((timing.t_end - timing.t_start) / 1e-3)) + 1))
    q, qd, _ = planned.trajectory.sample(t)
    linear, angular = (float(v.max()) for v in tool_speeds(planned.robot, q, qd))
    if linear <= 0.0 and angular <= 0.0:
        return None
    return StopSlowdown(timing.index, timing.name, STOP_SLOWDOWN * linear, STOP_SLOWDOWN * angular,
                        "; ".join(planned.stops.problems()))  # fmt: skip


def _with_speed_caps(scenario: Scenario, slowdown: StopSlowdown) -> Scenario:
    """The scenario with segment `slowdown.index`'s tool speed caps set to the slowdown's (its
    file, lines and every other value kept)."""
    caps = sc.SpeedLimits(linear=f"{slowdown.linear!r} m/s", angular=f"{slowdown.angular!r} rad/s")
    segments = list(scenario.segments)
    segments[slowdown.index] = segments[slowdown.index].model_copy(update={"speed": caps})
    return scenario.model_copy(update={"segments": tuple(segments)})


def stop_refusal(scenario: Scenario, task: CellTask, stops: "StopEnvelope", hint: str) -> ScenarioError:
    """The ScenarioError for `stops` that break the clearance or a joint range, at the segment
    where the worst one starts, with what to do and `hint`."""
    segment = _worst_stop_segment(task, stops)
    advice = f"; slow the segment down (its speed) or give the arm more room {hint}"
    return scenario.error_at(segment.index, "; ".join(stops.problems()) + advice)


__all__ = ["Plan", "SegmentTiming", "ScenarioError", "plan", "cartesian_path", "cell_task"]
