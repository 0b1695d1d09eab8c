"""forgepath.scenario: the scenario file format (``scenarios/*.yaml``).

    sc = forgepath.load_scenario("scenarios/deburr_casting.yaml")
    sc.segments[3]                 # typed segment (Move, Line, Arc, Via, Dwell), SI values
    sc.payload_on(3)               # CarriedPayload(name, mass_start, mass_end, com, inertia) or None
    sc.boundary_frames()           # TCP pose at every segment start (and the end of the last)
    raise sc.error_at(3, "pose unreachable")   # ScenarioError pointing at the segment's line

The format is documented in docs/scenario-format.md; ``forgepath schema`` prints its JSON Schema.
"""

from .carried import CarriedPayload
from .errors import ScenarioError
from .geometry import ArcGeometry, Frame
from .loader import load_scenario, parse_scenario
from .schema import (
    SEGMENT_TYPES,
    Arc,
    Contact,
    Dwell,
    FixedOrientation,
    ForceHold,
    ForceRamp,
    JointGoal,
    Line,
    Move,
    PayloadChange,
    PayloadSpec,
    Pose,
    PoseGoal,
    RobotSource,
    Scenario,
    SlerpOrientation,
    SpeedLimits,
    StartState,
    Surface,
    TiltOrientation,
    Tool,
    ToolPathSegment,
    Via,
    scenario_json_schema,
)

__all__ = [
    "SEGMENT_TYPES",
    "Arc",
    "ArcGeometry",
    "CarriedPayload",
    "Contact",
    "Dwell",
    "FixedOrientation",
    "ForceHold",
    "ForceRamp",
    "Frame",
    "JointGoal",
    "Line",
    "Move",
    "PayloadChange",
    "PayloadSpec",
    "Pose",
    "PoseGoal",
    "RobotSource",
    "Scenario",
    "ScenarioError",
    "SlerpOrientation",
    "SpeedLimits",
    "StartState",
    "Surface",
    "TiltOrientation",
    "Tool",
    "ToolPathSegment",
    "Via",
    "load_scenario",
    "parse_scenario",
    "scenario_json_schema",
]
