"""Checks that need the whole task: where each segment starts, what is carried, which robot.

The schema checks each value alone; these walk the segments in order, following the TCP from
the start configuration (forward kinematics) through every segment, so that a zero-length
line or a blend radius too large for its legs is reported at load time with its line, not
minutes later by the planner. Reachability is left to IK (planning), which reports through
``Scenario.error_at``.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np

from .geometry import MIN_ANGLE, MIN_LENGTH, ArcError, Frame, distance, rotation_angle
from .kinematics import segment_end_frame, tcp_frame
from .schema import Arc, Dwell, ForceRamp, JointGoal, Line, Move, Via

if TYPE_CHECKING:
    from ..robots import Robot
    from .schema import Scenario


def _mm(length_m: float) -> str:
    return f"{length_m * 1e3:.4g} mm"


def _check_joints(scenario: "Scenario", robot: "Robot", joints: tuple[float, ...], where: tuple) -> None:
    if len(joints) != robot.nq:
        raise scenario.error_at_key(
            where, f"{len(joints)} joint values given, robot '{robot.name}' has {robot.nq} joints"
        )
    lower, upper = robot.limits.position_min, robot.limits.position_max
    for i, (q, lo, hi) in enumerate(zip(joints, lower, upper)):
        if (np.isfinite(lo) and q < lo - 1e-9) or (np.isfinite(hi) and q > hi + 1e-9):
            raise scenario.error_at_key(
                where,
                f"joint {i + 1} ({robot.joint_names[i]}) at {math.degrees(q):.1f} deg is outside its range "
                f"{math.degrees(lo):.0f} .. {math.degrees(hi):.0f} deg",
            )


def _check_names(scenario: "Scenario") -> None:
    seen: dict[str, int] = {}
    for i, segment in enumerate(scenario.segments):
        if segment.name is not None:
            if segment.name in seen:
                raise scenario.error_at(
                    i, f"segment name '{segment.name}' is already used by segments[{seen[segment.name]}]", "name"
                )
            seen[segment.name] = i
        contact = getattr(segment, "contact", None)
        if contact is not None and contact.surface not in scenario.surfaces:
            defined = ", ".join(scenario.surfaces) or "none defined"
            raise scenario.error_at_key(
                ("segments", i, "contact", "surface"), f"unknown surface '{contact.surface}' (surfaces: {defined})"
            )


def _check_contact_timing(scenario: "Scenario", i: int, segment: Dwell) -> None:
    if segment.contact is not None and isinstance(segment.contact.force, ForceRamp):
        ramp = segment.contact.force
        if ramp.duration > segment.duration + 1e-12:
            raise scenario.error_at_key(
                ("segments", i, "contact", "force", "duration"),
                f"the force ramp ({ramp.duration:g} s) is longer than the dwell ({segment.duration:g} s)",
            )


def _check_line(scenario: "Scenario", i: int, segment: Line, start: Frame, end: Frame) -> None:
    turn = rotation_angle(start.rotation_matrix(), end.rotation_matrix())
    if distance(start.position, end.position) < MIN_LENGTH and turn < MIN_ANGLE:
        raise scenario.error_at(
            i, f"zero-length line: it ends where it starts ({_position(start)}) and does not turn the tool", "to"
        )


def _check_arc(scenario: "Scenario", i: int, segment: Arc, start: Frame) -> None:
    try:
        segment.geometry(start.position)
    except ArcError as exc:
        key = "via" if segment.via is not None else "center"
        raise scenario.error_at(i, f"{exc} (the arc starts at {_position(start)})", key) from None


def _check_via(scenario: "Scenario", i: int, segment: Via, start: Frame) -> None:
    corners = (start.position, *segment.points)
    legs = [distance(a, b) for a, b in zip(corners, corners[1:])]
    for k, leg in enumerate(legs):
        if leg < MIN_LENGTH:
            what = "the segment start" if k == 0 else f"points[{k - 1}]"
            raise scenario.error_at_key(
                ("segments", i, "points", k), f"zero-length leg: points[{k}] coincides with {what}"
            )
    radius = segment.blend_radius
    for k in range(len(segment.points) - 1):  # interior corners: every point but the last
        incoming = np.subtract(corners[k + 1], corners[k]) / legs[k]
        outgoing = np.subtract(corners[k + 2], corners[k + 1]) / legs[k + 1]
        if radius > 0.0 and incoming @ outgoing < -1.0 + 1e-9:
            # No arc is tangent to two legs that point back along each other.
            raise scenario.error_at_key(
                ("segments", i, "points", k),
                f"the path turns back on itself at points[{k}]: a blend cannot round it "
                "(use blend_radius: 0 mm or add a point beside the corner)",
            )
        shorter = min(legs[k], legs[k + 1])
        if radius > 0.5 * shorter + 1e-12:
            raise scenario.error_at(
                i,
                f"blend radius {_mm(radius)} is larger than half the shorter leg at points[{k}] "
                f"({_mm(shorter)} long, so at most {_mm(0.5 * shorter)})",
                "blend_radius",
            )


def _position(frame: Frame) -> str:
    return "[" + ", ".join(f"{c:.4g} m" for c in frame.position) + "]"


def check_scenario(scenario: "Scenario", robot: "Robot") -> None:
    """Raise ScenarioError (with key path and line) at the first problem found.

    Checked: joint counts and ranges of the start and of joint goals; unique segment names;
    known surfaces; the payload sequence (unknown names, detaching what is not carried,
    attaching while carrying); zero-length lines, arcs, via legs and moves; collinear
    three-point arcs and degenerate centre arcs; blend radii larger than half the shorter
    adjacent leg, and blends at corners where the path turns straight back; force ramps
    longer than their dwell.
    """
    _check_joints(scenario, robot, scenario.start.joints, ("start", "joints"))
    for i, segment in enumerate(scenario.segments):
        if isinstance(segment, Move) and isinstance(segment.to, JointGoal):
            _check_joints(scenario, robot, segment.to.joints, ("segments", i, "to", "joints"))
    _check_names(scenario)
    scenario.payloads_per_segment()  # raises on an inconsistent payload sequence

    start = tcp_frame(robot, scenario.tool, scenario.start.joints)
    joints: tuple[float, ...] | None = scenario.start.joints  # known while only joint moves/dwells ran
    for i, segment in enumerate(scenario.segments):
        if isinstance(segment, Line):
            end = segment_end_frame(segment, start, robot, scenario.tool)
            _check_line(scenario, i, segment, start, end)
        elif isinstance(segment, Arc):
            _check_arc(scenario, i, segment, start)
        elif isinstance(segment, Via):
            _check_via(scenario, i, segment, start)
        elif isinstance(segment, Dwell):
            _check_contact_timing(scenario, i, segment)
        elif isinstance(segment, Move):
            end = segment_end_frame(segment, start, robot, scenario.tool)
            if isinstance(segment.to, JointGoal):
                if joints is not None and np.allclose(joints, segment.to.joints, atol=1e-6):
                    raise scenario.error_at(i, "zero-length move: the goal is the joint position it starts from", "to")
            elif distance(start.position, end.position) < MIN_LENGTH and (
                rotation_angle(start.rotation_matrix(), end.rotation_matrix()) < MIN_ANGLE
            ):
                raise scenario.error_at(
                    i, f"zero-length move: the goal is the pose it starts from ({_position(start)})", "to"
                )
        if isinstance(segment, Move):
            joints = segment.to.joints if isinstance(segment.to, JointGoal) else None
        elif not isinstance(segment, Dwell):
            joints = None
        start = segment_end_frame(segment, start, robot, scenario.tool)
