"""The scenario file format: shipped scenarios, units, error locations, schema and CLI."""

from __future__ import annotations

import json
import math
import pickle
import re
import shutil
import subprocess
import sys
from pathlib import Path, PosixPath

import jsonschema
import numpy as np
import pinocchio as pin
import pytest
import yaml
from conftest import ur5_urdf_path
from hypothesis import given, settings
from hypothesis import strategies as st
from pydantic import BaseModel

import forgepath as fp
from forgepath.scenario import (
    Arc,
    Dwell,
    ForceHold,
    ForceRamp,
    Line,
    Move,
    TiltOrientation,
    Via,
    parse_scenario,
    scenario_json_schema,
)
from forgepath.scenario.geometry import arc_around_center, arc_through_points
from forgepath.scenario.units import (
    ANGLE,
    LENGTH,
    STIFFNESS,
    UnitError,
    format_list,
    format_scalar,
    parse_list,
    parse_scalar,
    parse_vector,
)
from forgepath.scenario.yaml_source import read_yaml

REPO = Path(__file__).resolve().parent.parent
SCENARIOS = sorted((REPO / "scenarios").glob("*.yaml"))
DOCS = REPO / "docs" / "scenario-format.md"


def by_name(name: str) -> fp.Scenario:
    return fp.load_scenario(REPO / "scenarios" / f"{name}.yaml")


# ---------------------------------------------------------------------------------------------
# Shipped scenarios


def test_at_least_four_scenarios_are_shipped():
    names = {p.stem for p in SCENARIOS}
    assert len(names) >= 4
    assert "deburr_casting" in names
    assert {"billet_transfer", "press_tending", "ladle_pouring"} <= names


@pytest.mark.parametrize("path", SCENARIOS, ids=lambda p: p.stem)
def test_shipped_scenario_loads_and_round_trips(path):
    scenario = fp.load_scenario(path)
    assert isinstance(scenario, fp.Scenario)
    assert scenario.source == path
    # A dump is a valid scenario again (values written back in SI with units).
    assert fp.Scenario.model_validate(scenario.model_dump(by_alias=True)) == scenario
    text = json.dumps(json.loads(scenario.model_dump_json(by_alias=True, exclude_none=True)))
    assert parse_scenario(text) == scenario  # JSON is YAML


@pytest.mark.parametrize("path", SCENARIOS, ids=lambda p: p.stem)
def test_shipped_scenario_values_are_plain_floats_and_tuples(path):
    def check(value):
        if isinstance(value, BaseModel):
            for name in type(value).model_fields:
                check(getattr(value, name))
        elif isinstance(value, dict):
            for v in value.values():
                check(v)
        elif isinstance(value, tuple):
            for v in value:
                check(v)
        else:
            assert value is None or type(value) in (float, int, str, PosixPath), (path.stem, value)
            if isinstance(value, str):  # names and labels only: every quantity became a float
                assert not re.search(r"\d\s*(m|mm|deg|s|N|kg)\b", value) or value.count(" ") > 3, value

    check(fp.load_scenario(path))


def test_deburr_follows_a_parting_line_under_constant_force():
    sc = by_name("deburr_casting")
    pressing = [s for s in sc.segments if isinstance(s, (Line, Arc)) and s.contact is not None]
    assert 3 <= sum(isinstance(s, Line) for s in pressing) <= 5
    assert 1 <= sum(isinstance(s, Arc) for s in pressing) <= 2
    for segment in pressing:
        assert isinstance(segment.contact.force, ForceHold)
        assert 100.0 <= segment.contact.force.value <= 200.0
        assert 0.05 <= segment.speed.linear <= 0.1
        surface = sc.surfaces[segment.contact.surface]
        assert 5e4 <= surface.stiffness <= 2e5
    # The whole contact path lies on the surface it presses on.
    frames = sc.boundary_frames()
    for i, segment in enumerate(sc.segments):
        if getattr(segment, "contact", None) is not None:
            surface = sc.surfaces[segment.contact.surface]
            assert abs(surface.signed_distance(frames[i].position)) < 1e-9
            assert abs(surface.signed_distance(frames[i + 1].position)) < 1e-9


def test_billet_transfer_picks_carries_20_kg_and_places():
    sc = by_name("billet_transfer")
    carried = sc.payloads_per_segment()
    attach = next(i for i, s in enumerate(sc.segments) if s.attach == "billet")
    detach = next(i for i, s in enumerate(sc.segments) if s.detach == "billet")
    assert attach < detach
    assert all(c is None for c in carried[:attach] + carried[detach:])
    assert all(c.name == "billet" and c.mass_start == c.mass_end == 20.0 for c in carried[attach:detach])
    # Speed caps above what a heavy handler does: the robot's limits must bind, not the caps.
    assert max(s.speed.linear for s in sc.segments if isinstance(s, (Line, Via))) >= 2.0


def test_press_tending_holds_the_part_under_a_force_ramp():
    sc = by_name("press_tending")
    ramps = [s for s in sc.segments if isinstance(s, Dwell) and s.contact and isinstance(s.contact.force, ForceRamp)]
    assert ramps[0].contact.force.initial == 0.0 and ramps[0].contact.force.final > 0.0
    assert ramps[0].contact.force.at(0.0) == 0.0
    assert ramps[0].contact.force.at(ramps[0].contact.force.duration / 2) == pytest.approx(
        ramps[0].contact.force.final / 2
    )
    assert ramps[0].contact.force.at(ramps[0].duration) == ramps[0].contact.force.final
    assert sc.payload_on(sc.segments.index(ramps[0])) is not None  # the part is held


def test_ladle_tilts_while_its_mass_decreases():
    sc = by_name("ladle_pouring")
    pour = next(i for i, s in enumerate(sc.segments) if isinstance(getattr(s, "orientation", None), TiltOrientation))
    segment = sc.segments[pour]
    assert math.radians(90) <= segment.orientation.angle <= math.radians(100)
    payload = sc.payload_on(pour)
    assert payload.mass_start == pytest.approx(25.0) and payload.mass_end == pytest.approx(8.0)
    assert payload.at(0.5).mass == pytest.approx(16.5)
    np.testing.assert_allclose(payload.inertia_at(1.0), np.array(payload.inertia) * 8.0 / 25.0)
    # The tilt rotates about the world axis: end orientation = R(axis, angle) R_start.
    frames = sc.boundary_frames()
    expected = pin.exp3(np.array(segment.orientation.axis) * segment.orientation.angle) @ frames[pour].rotation_matrix()
    np.testing.assert_allclose(frames[pour + 1].rotation_matrix(), expected, atol=1e-12)


def _tool_path_samples(sc: fp.Scenario):
    """TCP frames at the boundaries and along arcs and via points."""
    frames = sc.boundary_frames()
    for i, segment in enumerate(sc.segments):
        yield frames[i]
        if isinstance(segment, Arc):
            geometry = segment.geometry(frames[i].position)
            for s in np.linspace(0, 1, 7):
                yield frames[i].with_position(geometry.point(s))
        if isinstance(segment, Via):
            for point in segment.points:
                yield frames[i].with_position(point)
        if isinstance(getattr(segment, "orientation", None), TiltOrientation):
            o = segment.orientation
            for s in np.linspace(0, 1, 7):
                rotation = pin.exp3(np.array(o.axis) * s * o.angle) @ frames[i].rotation_matrix()
                yield frames[i].with_rotation(rotation)
    yield frames[-1]


@pytest.mark.parametrize("path", SCENARIOS, ids=lambda p: p.stem)
def test_shipped_points_are_comfortably_within_smec6_reach(path, smec6):
    """Wrist centre (where J4-J6 axes meet) 0.5-1.45 m from the shoulder, at every point."""
    sc = fp.load_scenario(path)
    model, data = smec6.model, smec6.model.createData()
    pin.framesForwardKinematics(model, data, np.zeros(6))
    flange = data.oMf[model.getFrameId("flange")]
    wrist_in_flange = flange.actInv(data.oMi[5].translation)  # fixed: it lies on the J6 axis
    offset = sc.tool.offset.se3() if sc.tool.offset else flange.actInv(data.oMf[smec6.tool_frame_id])
    for frame in _tool_path_samples(sc):
        wrist = (frame.se3() * offset.inverse()).act(wrist_in_flange)
        azimuth = math.atan2(wrist[1], wrist[0])
        shoulder = np.array([0.15 * math.cos(azimuth), 0.15 * math.sin(azimuth), 0.75])
        assert 0.5 < np.linalg.norm(wrist - shoulder) < 1.45, (path.stem, frame.position)


@pytest.mark.parametrize("name", ["deburr_casting", "press_tending", "billet_transfer"])
def test_die_and_deburr_work_points_the_tool_down(name):
    sc = by_name(name)
    frames = sc.boundary_frames()
    for i, segment in enumerate(sc.segments):
        if isinstance(segment, (Line, Arc, Via, Dwell)):
            assert frames[i + 1].rotation_matrix()[:, 2] @ [0, 0, -1] > 0.9


@pytest.mark.parametrize("path", SCENARIOS, ids=lambda p: p.stem)
def test_cell_surfaces_are_where_the_robot_works(path):
    for surface in fp.load_scenario(path).surfaces.values():
        x, y, z = surface.position
        assert 0.3 <= z <= 0.9
        assert 0.8 <= math.hypot(x, y) <= 1.4


def test_the_documented_example_loads():
    example = re.search(r"```yaml\n(.*?)```", DOCS.read_text(), re.S).group(1)
    sc = parse_scenario(example, source=DOCS)
    assert [s.type for s in sc.segments][:3] == ["move", "line", "dwell"]


# ---------------------------------------------------------------------------------------------
# Units


def write(tmp_path: Path, text: str, name: str = "cell.yaml") -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


MINIMAL = """\
name: minimal
start: {joints: [0 deg, 0 deg, 0 deg, 0 deg, 90 deg, 0 deg]}
segments:
  - type: dwell
    duration: 1 s
"""


def test_units_convert_to_si_at_load(tmp_path):
    text = """\
name: units
tool: {offset: {position: [0 mm, 0 mm, 250 mm], rpy: [0 deg, 0 deg, 90 deg]}}
start: {joints: [0 deg, 0 deg, 0 deg, 0 deg, 90 deg, 0 deg]}
payloads:
  part: {mass: 2500 g, com: [10 mm, 0 m, 2 cm]}
surfaces:
  die: {position: [1100 mm, 0 mm, 500 mm], normal: [0, 0, 5], stiffness: 100 N/mm, size: [40 cm, 40 cm]}
segments:
  - type: line
    to: [1200 mm, 0 mm, 800 mm]
    speed: {linear: 250 mm/s, angular: 45 deg/s}
    attach: part
  - type: dwell
    duration: 500 ms
    contact: {surface: die, force: {profile: ramp, from: 0 N, to: 0.2 kN, duration: 200 ms}}
"""
    sc = fp.load_scenario(write(tmp_path, text))
    assert sc.tool.offset.position == pytest.approx((0, 0, 0.25))
    assert sc.tool.offset.rpy == pytest.approx((0, 0, math.pi / 2))
    assert sc.start.joints == pytest.approx((0, 0, 0, 0, math.pi / 2, 0))
    assert sc.payloads["part"].mass == pytest.approx(2.5)
    assert sc.payloads["part"].com == pytest.approx((0.01, 0.0, 0.02))
    die = sc.surfaces["die"]
    assert die.position == pytest.approx((1.1, 0, 0.5)) and die.normal == (0.0, 0.0, 1.0)
    assert die.stiffness == pytest.approx(1e5) and die.size == pytest.approx((0.4, 0.4))
    line = sc.segments[0]
    assert line.to == pytest.approx((1.2, 0, 0.8))
    assert line.speed.linear == pytest.approx(0.25) and line.speed.angular == pytest.approx(math.pi / 4)
    dwell = sc.segments[1]
    assert dwell.duration == pytest.approx(0.5)
    assert dwell.contact.force.final == pytest.approx(200.0) and dwell.contact.force.duration == pytest.approx(0.2)
    # Defaults: fixed orientation, 0.25 m/s and 90 deg/s.
    sc = parse_scenario(
        MINIMAL.replace("  - type: dwell\n    duration: 1 s", "  - type: line\n    to: [1 m, 0 m, 1 m]")
    )
    assert sc.segments[0].orientation.mode == "fixed"
    assert (sc.segments[0].speed.linear, sc.segments[0].speed.angular) == pytest.approx((0.25, math.pi / 2))


finite = st.floats(min_value=-1e6, max_value=1e6, allow_nan=False, allow_infinity=False)


@given(finite)
def test_millimetres_and_degrees_convert(x):
    assert parse_scalar(f"{x!r} mm", LENGTH) == pytest.approx(x * 1e-3, rel=1e-15, abs=0)
    assert parse_scalar(f"{x!r} deg", ANGLE) == pytest.approx(math.radians(x), rel=1e-15, abs=0)
    assert parse_scalar(f"{x!r} N/mm", STIFFNESS) == pytest.approx(x * 1e3, rel=1e-15, abs=0)


@given(finite)
def test_written_si_reads_back_exactly(x):
    assert parse_scalar(format_scalar(x, LENGTH), LENGTH) == x


def _flow(items: list[str]) -> str:
    return "[" + ", ".join(items) + "]"


@given(st.lists(finite, min_size=1, max_size=6))
def test_vectors_through_the_yaml_reader_read_back_exactly(values):
    angles, lengths = format_list(values, ANGLE), format_list(values, LENGTH)
    assert all(isinstance(item, str) and item.endswith((" rad", " m")) for item in angles + lengths)
    document = read_yaml(f"a: {_flow(angles)}\nb: {{c: {_flow(lengths)}}}\n")
    assert document.data == yaml.safe_load(f"a: {_flow(angles)}\nb: {{c: {_flow(lengths)}}}\n")
    assert parse_vector(document.data["a"], ANGLE) == tuple(values)
    assert parse_vector(document.data["b"]["c"], LENGTH) == tuple(values)
    assert document.lines[("b", "c")] == 2


def test_the_yaml_reader_reads_what_safe_load_reads_and_remembers_lines():
    text = """\
name: robot's cell [1, 2] m
points: [[1 m, 2 m, 3 m],
         [4 mm, 5 mm, 6 mm]]   # a comment [7] m
block: |
  text [1, 2] m
plain: [1, 2, 3]
quoted: '[1, 2] m'
items:
  - [1 m, 2 m, 3 m]
  - {position: [0 mm, 0 mm, 200 mm], rpy: [0 deg, 0 deg, 90 deg]}
inertia: [0.03 kg m^2, 0.18 kg*m^2, 180 g*mm^2]
"""
    document = read_yaml(text)
    assert document.data == yaml.safe_load(text)
    assert document.data["points"] == [["1 m", "2 m", "3 m"], ["4 mm", "5 mm", "6 mm"]]
    assert document.data["items"][1] == {"position": ["0 mm", "0 mm", "200 mm"], "rpy": ["0 deg", "0 deg", "90 deg"]}
    assert document.lines[("block",)] == 4 and document.lines[("plain",)] == 6
    assert document.lines[("items", 1, "rpy")] == 10 and document.lines[("points", 1)] == 3


@pytest.mark.parametrize(
    "line, key_path, suggestion",
    [
        (
            "tool: {offset: {position: [0, 0, 250] mm, rpy: [0, 0, 90] deg}}",
            "tool.offset.position",
            "[0 mm, 0 mm, 250 mm] and [0 deg, 0 deg, 90 deg]",
        ),
        (
            "start: {joints: [0, 0, 0, 0, 90, 0] deg}   # home",
            "start.joints",
            "[0 deg, 0 deg, 0 deg, 0 deg, 90 deg, 0 deg]",
        ),
        (
            "payloads: {p: {mass: 2 kg, inertia: [0.025, 0.183, 0.183] kg m^2}}",
            "payloads.p.inertia",
            "[0.025 kg m^2, 0.183 kg m^2, 0.183 kg m^2]",
        ),
    ],
)
def test_a_unit_after_the_brackets_is_refused_with_the_list_to_write(tmp_path, line, key_path, suggestion):
    text = f"name: old\n{line}\nsegments: [{{type: dwell, duration: 1 s}}]\n"
    path = write(tmp_path, text, "old.yaml")
    with pytest.raises(fp.ScenarioError) as caught:
        fp.load_scenario(path)
    assert str(caught.value) == (
        f"{path}:2: {key_path}: a unit after the brackets is not YAML: write each component with its unit, "
        f"e.g. {suggestion}"
    )


def test_a_unit_after_the_brackets_of_a_block_list_item_or_a_multi_line_list(tmp_path):
    text = BASE.replace("      - [1.2 m, 0.1 m, 0.6 m]\n", "      - [1.2, 0.1,\n         0.6] m\n")
    with pytest.raises(fp.ScenarioError) as caught:
        fp.load_scenario(write(tmp_path, text))
    assert (caught.value.key_path, caught.value.line) == ("segments[3].points[1]", 19)
    assert caught.value.reason.endswith("e.g. [1.2 m, 0.1 m, 0.6 m]")


@pytest.mark.parametrize("value", [0.45, 450, "0.45", "1e5", [1.2, 0, 0.8], [1.2, "0 m", "0.8 m"], [[1, 2, 3]]])
def test_a_bare_number_is_a_missing_unit(value):
    with pytest.raises(UnitError, match="missing unit"):
        (parse_list if isinstance(value, list) else parse_scalar)(value, LENGTH)


def test_a_bare_number_list_is_shown_with_a_unit_on_each_component():
    with pytest.raises(
        UnitError, match=re.escape("[0, 0, 250] needs a unit on each component, e.g. [0 m, 0 m, 250 m]")
    ):
        parse_vector([0, 0, 250], LENGTH)
    with pytest.raises(UnitError, match=re.escape("e.g. [0 mm, 0 mm, 250 mm]")):
        parse_vector([0, 0, "250 mm"], LENGTH)
    with pytest.raises(UnitError, match=re.escape("e.g. [0 deg, 90 deg]")):
        parse_vector([0, 90], ANGLE)


@pytest.mark.parametrize(
    "text, suggestion",
    [
        ("[1.2, 0.0, 0.8] m", "[1.2 m, 0.0 m, 0.8 m]"),
        ("[[1, 2, 3], [4, 5, 6]] mm", "[[1 mm, 2 mm, 3 mm], [4 mm, 5 mm, 6 mm]]"),
        ("[1.2, 0, 0.8]", "[1.2 m, 0 m, 0.8 m]"),
    ],
)
def test_a_list_in_a_string_is_not_a_list(text, suggestion):
    with pytest.raises(
        UnitError, match=re.escape(f"is text, not a list: write each component with its unit, e.g. {suggestion}")
    ):
        parse_list(text, LENGTH)


def test_a_unit_of_the_wrong_kind_is_named():
    with pytest.raises(UnitError, match="'deg' is a unit of angle, expected a length"):
        parse_scalar("30 deg", LENGTH)


# ---------------------------------------------------------------------------------------------
# Bad input: ScenarioError names the file, the line and the key path

BASE = """\
name: cell
start: {joints: [0 deg, 0 deg, 0 deg, 0 deg, 90 deg, 0 deg]}
payloads:
  billet: {mass: 20 kg, com: [0 mm, 0 mm, 60 mm]}
  tongs: {mass: 3 kg}
surfaces:
  die: {position: [1.1 m, 0 m, 0.5 m], normal: [0, 0, 1], stiffness: 1e5 N/m}
segments:
  - type: move
    to: {pose: {position: [1.1 m, 0 m, 0.8 m], rpy: [180 deg, 0 deg, 180 deg]}}
  - type: line
    to: [1.1 m, 0 m, 0.6 m]
  - type: dwell
    duration: 1 s
  - type: via
    points:
      - [1.2 m, 0 m, 0.6 m]
      - [1.2 m, 0.1 m, 0.6 m]
    blend_radius: 20 mm
  - type: arc
    via: [1.25 m, 0.15 m, 0.6 m]
    to: [1.2 m, 0.2 m, 0.6 m]
  - type: dwell
    duration: 1 s
    contact: {surface: die, force: {profile: hold, value: 100 N}}
"""

# (case, old text, new text; the offending line carries '#!', expected key path, reason)
BAD_CASES = [
    (
        "unknown key",
        "    blend_radius: 20 mm\n",
        "    blend_radius: 20 mm\n    blend_radious: 20 mm  #!\n",
        "segments[3].blend_radious",
        "unknown key 'blend_radious'",
    ),
    ("unknown top-level key", "name: cell\n", "name: cell\nsurface: {}  #!\n", "surface", "did you mean 'surfaces'"),
    (
        "missing unit in a list",
        "    to: [1.1 m, 0 m, 0.6 m]\n",
        "    to: [1.1, 0, 0.6]  #!\n",
        "segments[1].to",
        "missing unit",
    ),
    (
        "missing unit in a scalar",
        "    blend_radius: 20 mm\n",
        "    blend_radius: 20  #!\n",
        "segments[3].blend_radius",
        "missing unit",
    ),
    (
        "missing unit in joints",
        "start: {joints: [0 deg, 0 deg, 0 deg, 0 deg, 90 deg, 0 deg]}\n",
        "start: {joints: [0, 0, 0, 0, 90, 0]}  #!\n",
        "start.joints",
        "missing unit",
    ),
    (
        "wrong unit",
        "    duration: 1 s\n    contact",
        "    duration: 1 m  #!\n    contact",
        "segments[5].duration",
        "unit of length, expected a time",
    ),
    (
        "zero-length line",
        "    to: [1.1 m, 0 m, 0.6 m]\n",
        "    to: [1.1 m, 0 m, 0.8 m]  #!\n",
        "segments[1].to",
        "zero-length line",
    ),
    (
        "zero-length via leg",
        "      - [1.2 m, 0.1 m, 0.6 m]\n",
        "      - [1.2 m, 0 m, 0.6 m]  #!\n",
        "segments[3].points[1]",
        "zero-length leg",
    ),
    (
        "zero-length arc",
        "    via: [1.25 m, 0.15 m, 0.6 m]\n",
        "    via: [1.2 m, 0.1 m, 0.6 m]  #!\n",
        "segments[4].via",
        "coincide",
    ),
    (
        "collinear arc",
        "    via: [1.25 m, 0.15 m, 0.6 m]\n",
        "    via: [1.2 m, 0.15 m, 0.6 m]  #!\n",
        "segments[4].via",
        "collinear",
    ),
    (
        "blend radius larger than its legs",
        "    blend_radius: 20 mm\n",
        "    blend_radius: 80 mm  #!\n",
        "segments[3].blend_radius",
        "larger than half the shorter leg",
    ),
    (
        "via turning back",
        "      - [1.2 m, 0 m, 0.6 m]\n      - [1.2 m, 0.1 m, 0.6 m]\n",
        "      - [1.2 m, 0 m, 0.6 m]  #!\n      - [1.1 m, 0 m, 0.6 m]\n      - [1.1 m, 0.1 m, 0.6 m]\n",
        "segments[3].points[0]",
        "turns back on itself",
    ),
    (
        "contact without surface",
        "    contact: {surface: die, force:",
        "    contact: {force:",
        "segments[5].contact.surface",
        "missing key 'surface'",
    ),
    (
        "unknown surface",
        "    contact: {surface: die,",
        "    contact: {surface: dye,",
        "segments[5].contact.surface",
        "unknown surface 'dye'",
    ),
    (
        "unknown payload",
        "  - type: dwell\n    duration: 1 s\n  - type: via",
        "  - type: dwell\n    attach: bilet  #!\n    duration: 1 s\n  - type: via",
        "segments[2].attach",
        "unknown payload 'bilet'",
    ),
    (
        "detach not carried",
        "  - type: dwell\n    duration: 1 s\n  - type: via",
        "  - type: dwell\n    detach: billet  #!\n    duration: 1 s\n  - type: via",
        "segments[2].detach",
        "not carried",
    ),
    (
        "attach while carrying",
        "  - type: dwell\n    duration: 1 s\n  - type: via",
        "  - type: dwell\n    attach: tongs\n    duration: 1 s\n  - type: via\n    attach: billet  #!",
        "segments[3].attach",
        "while carrying 'tongs'",
    ),
    (
        "payload change not carried",
        "  - type: dwell\n    duration: 1 s\n  - type: via",
        "  - type: dwell\n    payload_change: {payload: billet, mass_to: 2 kg}  #!\n    duration: 1 s\n  - type: via",
        "segments[2].payload_change",
        "not carried",
    ),
    ("unknown segment type", "  - type: arc\n", "  - type: circle  #!\n", "segments[4].type", "unknown type 'circle'"),
    (
        "unknown orientation mode",
        "    to: [1.1 m, 0 m, 0.6 m]\n",
        "    to: [1.1 m, 0 m, 0.6 m]\n    orientation: {mode: spin}  #!\n",
        "segments[1].orientation.mode",
        "unknown mode 'spin'",
    ),
    ("unknown robot", "name: cell\n", "name: cell\nrobot: smec7  #!\n", "robot", "unknown robot 'smec7'"),
    ("joint count", "0 deg, 0 deg, 90 deg, 0 deg]}", "0 deg, 90 deg, 0 deg]}  #!", "start.joints", "5 joint values"),
    (
        "joint out of range",
        "0 deg, 0 deg, 90 deg, 0 deg]}",
        "0 deg, 0 deg, 190 deg, 0 deg]}  #!",
        "start.joints",
        "outside its range",
    ),
    ("zero normal", "normal: [0, 0, 1]", "normal: [0, 0, 0]", "surfaces.die.normal", "cannot be zero"),
    (
        "ramp longer than dwell",
        "force: {profile: hold, value: 100 N}",
        "force: {profile: ramp, from: 0 N, to: 100 N, duration: 2 s}",
        "segments[5].contact.force.duration",
        "longer than the dwell",
    ),
    (
        "duplicate key",
        "    duration: 1 s\n  - type: via",
        "    duration: 1 s\n    duration: 2 s  #!\n  - type: via",
        "segments[2].duration",
        "duplicate key",
    ),
]


def _offending_line(text: str) -> int:
    for number, line in enumerate(text.splitlines(), start=1):
        if "#!" in line:
            return number
    raise AssertionError("no marked line")  # pragma: no cover


@pytest.mark.parametrize("case, old, new, key_path, reason", BAD_CASES, ids=[c[0] for c in BAD_CASES])
def test_bad_input_names_file_line_and_key(tmp_path, case, old, new, key_path, reason):
    assert old in BASE
    text = BASE.replace(old, new, 1)
    if "#!" not in text:  # the offending line is the replaced one
        first = text.index(new.splitlines()[0])
        text = text[:first] + text[first:].replace("\n", "  #!\n", 1)
    path = write(tmp_path, text, "bad_cell.yaml")
    with pytest.raises(fp.ScenarioError) as caught:
        fp.load_scenario(path)
    error = caught.value
    message = str(error)
    line = _offending_line(text)
    assert "bad_cell.yaml" in message
    assert f":{line}:" in message, message
    assert key_path in message, message
    assert reason in message, message
    assert (error.path, error.key_path, error.line) == (path, key_path, line)


def test_the_base_of_the_bad_cases_is_good(tmp_path):
    fp.load_scenario(write(tmp_path, BASE))


def test_invalid_yaml_gives_the_line(tmp_path):
    path = write(tmp_path, BASE.replace("name: cell", "name: [cell"))
    with pytest.raises(
        fp.ScenarioError, match=r"cell\.yaml:2: invalid YAML: while parsing a flow sequence started on line 1"
    ):
        fp.load_scenario(path)


@pytest.mark.parametrize("text, reason", [("", "not an empty file"), ("- a\n", "not a list")])
def test_a_scenario_is_a_mapping(tmp_path, text, reason):
    with pytest.raises(fp.ScenarioError, match=reason):
        fp.load_scenario(write(tmp_path, text))


def test_missing_file():
    with pytest.raises(fp.ScenarioError, match="nowhere.yaml: no such scenario file"):
        fp.load_scenario("nowhere.yaml")


def test_scenario_error_carries_its_location_and_pickles():
    error = fp.ScenarioError("cell.yaml", ("segments", 3, "to"), 42, "pose unreachable")
    assert str(error) == "cell.yaml:42: segments[3].to: pose unreachable"
    assert (error.key_path, error.line, error.reason) == ("segments[3].to", 42, "pose unreachable")
    copy = pickle.loads(pickle.dumps(error))
    assert str(copy) == str(error) and copy.line == 42
    assert isinstance(error, ValueError)


def test_location_of_every_segment_is_its_yaml_line():
    path = REPO / "scenarios" / "deburr_casting.yaml"
    sc = fp.load_scenario(path)
    lines = [n for n, line in enumerate(path.read_text().splitlines(), start=1) if line.startswith("  - type:")]
    assert [sc.location_of(i) for i in range(len(sc.segments))] == [(f"segments[{i}]", n) for i, n in enumerate(lines)]
    # IK (later) points at a segment the same way the loader does.
    text = path.read_text().splitlines()
    center_line = next(n for n in range(lines[4], len(text) + 1) if text[n - 1].strip().startswith("center:"))
    error = sc.error_at(4, "pose unreachable", key="center")
    assert str(error) == f"{path}:{center_line}: segments[4].center: pose unreachable"


# ---------------------------------------------------------------------------------------------
# Geometry and kinematics, against independent constructions


def test_boundary_frames_follow_forward_kinematics(smec6):
    sc = by_name("deburr_casting")
    frames = sc.boundary_frames()
    # Independent: the robot's own tool frame is 200 mm along the flange z; the scenario's TCP is 250 mm.
    data = smec6.model.createData()
    pin.framesForwardKinematics(smec6.model, data, np.array(sc.start.joints))
    tool = data.oMf[smec6.tool_frame_id]
    np.testing.assert_allclose(frames[0].position, tool.act(np.array([0, 0, 0.05])), atol=1e-12)
    np.testing.assert_allclose(frames[0].rotation_matrix(), tool.rotation, atol=1e-12)
    for i, segment in enumerate(sc.segments):
        if isinstance(segment, Line):
            assert frames[i + 1].position == pytest.approx(segment.to)
        if isinstance(segment, Move) and hasattr(segment.to, "pose"):
            np.testing.assert_allclose(frames[i + 1].rotation_matrix(), segment.to.pose.rotation(), atol=1e-12)


def test_a_urdf_robot_file_is_resolved_against_the_scenario_folder(tmp_path, ur5):
    shutil.copy(ur5_urdf_path(), tmp_path / "ur5.urdf")
    tool = "tool: {offset: {position: [0 mm, 0 mm, 100 mm], rpy: [0 deg, 0 deg, 0 deg]}}\n"
    text = MINIMAL.replace("name: minimal\n", f"name: ur5\nrobot: {{file: ur5.urdf}}\n{tool}")
    text = text.replace("[0 deg, 0 deg, 0 deg, 0 deg, 90 deg, 0 deg]", "[0 deg, -90 deg, 90 deg, 0 deg, 90 deg, 0 deg]")
    sc = fp.load_scenario(write(tmp_path, text))
    assert sc.robot.file == tmp_path / "ur5.urdf"
    # No 'flange' frame on the UR5: the offset is from its tool frame (tool0).
    data = ur5.model.createData()
    pin.framesForwardKinematics(ur5.model, data, np.array(sc.start.joints))
    expected = data.oMf[ur5.tool_frame_id].act(np.array([0, 0, 0.1]))
    np.testing.assert_allclose(sc.boundary_frames()[0].position, expected, atol=1e-12)


@settings(max_examples=50, deadline=None)
@given(
    center=st.tuples(*[st.floats(-2, 2)] * 3),
    axis=st.tuples(*[st.floats(-1, 1)] * 3).filter(lambda a: np.linalg.norm(a) > 0.1),
    radius=st.floats(0.01, 1.0),
    phase=st.floats(0, 2 * math.pi),
    angle=st.floats(0.05, 2 * math.pi - 0.05),
)
def test_three_point_arcs_recover_the_circle_they_were_sampled_from(center, axis, radius, phase, angle):
    axis = np.array(axis) / np.linalg.norm(axis)
    u = np.cross(axis, [1.0, 0, 0] if abs(axis[0]) < 0.9 else [0, 1.0, 0])
    u /= np.linalg.norm(u)
    v = np.cross(axis, u)

    def on_circle(t):
        return tuple(np.array(center) + radius * (math.cos(phase + t) * u + math.sin(phase + t) * v))

    arc = arc_through_points(on_circle(0.0), on_circle(angle / 2), on_circle(angle))
    np.testing.assert_allclose(arc.center, center, atol=1e-8)
    assert arc.radius == pytest.approx(radius, rel=1e-8)
    assert arc.angle == pytest.approx(angle, rel=1e-7)
    np.testing.assert_allclose(arc.axis, axis, atol=1e-7)
    # The centre form of the same arc ends at the same point.
    same = arc_around_center(on_circle(0.0), center, tuple(axis), angle)
    np.testing.assert_allclose(same.end, on_circle(angle), atol=1e-9)
    np.testing.assert_allclose(arc.point(0.5), on_circle(angle / 2), atol=1e-8)


# ---------------------------------------------------------------------------------------------
# JSON Schema and CLI


def run_cli(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "forgepath", *args], capture_output=True, text=True, timeout=120)


def test_schema_command_prints_json_schema_with_the_segment_types():
    result = run_cli("schema")
    assert result.returncode == 0, result.stderr
    schema = json.loads(result.stdout)
    assert schema["$schema"].startswith("https://json-schema.org/")
    defs = schema["$defs"]
    types = {defs[name]["properties"]["type"]["const"] for name in ("Move", "Line", "Arc", "Via", "Dwell")}
    assert types == {"move", "line", "arc", "via", "dwell"}
    assert set(schema["required"]) == {"name", "start", "segments"}
    assert defs["Via"]["additionalProperties"] is False


@pytest.mark.parametrize("path", SCENARIOS, ids=lambda p: p.stem)
def test_shipped_scenarios_validate_against_the_json_schema(path):
    validator = jsonschema.Draft202012Validator(scenario_json_schema())
    data = yaml.safe_load(path.read_text())
    assert [e.message for e in validator.iter_errors(data)] == []
    bad = yaml.safe_load(path.read_text().replace(" N/m", "", 1))  # a stiffness without unit
    assert list(validator.iter_errors(bad))


def test_cli_reports_a_bad_scenario_in_one_line_without_traceback(tmp_path):
    path = write(tmp_path, BASE.replace("    blend_radius: 20 mm\n", "    blend_radius: 80 mm\n"), "bad_cell.yaml")
    result = run_cli("schema", "--check", str(path))
    assert result.returncode == 3  # ExitCode.BAD_INPUT
    assert "Traceback" not in result.stderr
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1
    assert "bad_cell.yaml:19: segments[3].blend_radius: blend radius 80 mm" in lines[0]


def test_cli_checks_good_scenarios():
    result = run_cli("schema", "--check", *map(str, SCENARIOS))
    assert result.returncode == 0, result.stderr
    assert result.stdout.count(": ok (") == len(SCENARIOS)
