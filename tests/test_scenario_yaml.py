"""Scenario files are plain YAML checked by the shipped JSON Schema (issue 12).

Real ``yaml.safe_load`` and a real ``jsonschema`` validator, no mocks: every shipped scenario
and every YAML example of the docs is plain YAML valid against the schema; the shipped schema
file is ``forgepath schema``; and the validator and the loader agree on good and bad documents
wherever the JSON Schema can say what is wrong.
"""

from __future__ import annotations

import json
import pickle
import re
import subprocess
import sys
from pathlib import Path

import jsonschema
import pytest
import yaml

import forgepath as fp
from forgepath.exit_codes import ExitCode
from forgepath.scenario import parse_scenario, scenario_json_schema

REPO = Path(__file__).resolve().parent.parent
SCENARIOS = sorted((REPO / "scenarios").glob("*.yaml"))
SCHEMA_FILE = REPO / "scenarios" / "scenario.schema.json"
MODELINE = "# yaml-language-server: $schema=./scenario.schema.json"


def run_cli(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "forgepath", *args], capture_output=True, text=True, timeout=300)


@pytest.fixture(scope="module")
def validator() -> jsonschema.protocols.Validator:
    schema = scenario_json_schema()
    cls = jsonschema.validators.validator_for(schema)  # the draft the schema declares
    assert cls is jsonschema.Draft202012Validator
    cls.check_schema(schema)
    return cls(schema)


def schema_errors(validator, data) -> list[str]:
    return [f"{'/'.join(map(str, e.absolute_path))}: {e.message}" for e in validator.iter_errors(data)]


def docs_yaml_blocks() -> list[tuple[str, str]]:
    blocks = []
    for doc in sorted((REPO / "docs").glob("*.md")):
        for k, match in enumerate(re.finditer(r"^```yaml\n(.*?)^```", doc.read_text(), re.S | re.M)):
            blocks.append((f"{doc.name}#{k}", match.group(1)))
    return blocks


# ---------------------------------------------------------------------------------------------
# What is shipped is plain YAML and valid


def test_there_are_scenarios_and_doc_examples_to_check():
    assert len(SCENARIOS) >= 4
    assert any(name.startswith("scenario-format.md") for name, _ in docs_yaml_blocks())
    assert len(docs_yaml_blocks()) == len(SCENARIO_DOCS) + len(SWEEP_DOCS)


@pytest.mark.parametrize("path", SCENARIOS, ids=lambda p: p.stem)
def test_shipped_scenario_is_plain_yaml_valid_against_the_schema(path, validator):
    text = path.read_text(encoding="utf-8")
    assert text.splitlines()[0] == MODELINE
    data = yaml.safe_load(text)
    assert schema_errors(validator, data) == []
    # And the loader reads the same data: what yaml.safe_load sees is what forgepath uses.
    assert fp.load_scenario(path) == fp.Scenario.model_validate(data, context={"base_dir": path.parent})


SCENARIO_DOCS = [(n, t) for n, t in docs_yaml_blocks() if not n.startswith("sweeps.md")]
SWEEP_DOCS = [(n, t) for n, t in docs_yaml_blocks() if n.startswith("sweeps.md")]


def _complete_scenario(text: str) -> dict:
    """A doc block as a whole scenario: a fragment (some top-level sections, e.g. obstacles:
    or faults:) replaces those sections of the format's annotated example (block #0)."""
    data = yaml.safe_load(text)
    if "segments" in data:
        return data
    example = yaml.safe_load(dict(docs_yaml_blocks())["scenario-format.md#0"])
    return {**example, **data}


@pytest.mark.parametrize("name, text", SCENARIO_DOCS, ids=[name for name, _ in SCENARIO_DOCS])
def test_docs_yaml_examples_are_plain_yaml_valid_against_the_schema(name, text, validator):
    data = _complete_scenario(text)
    assert schema_errors(validator, data) == []
    if "segments" in yaml.safe_load(text):  # whole scenarios also load (fragments may name mesh files)
        parse_scenario(text, source=REPO / "docs" / name.partition("#")[0])


@pytest.mark.parametrize("name, text", SWEEP_DOCS, ids=[name for name, _ in SWEEP_DOCS])
def test_docs_sweep_examples_are_plain_yaml_valid_sweep_files(name, text):
    from forgepath.sweep.spec import SweepFile

    SweepFile.model_validate(yaml.safe_load(text))


@pytest.mark.parametrize("path", SCENARIOS, ids=lambda p: p.stem)
def test_a_dumped_scenario_is_valid_again(path, validator):
    scenario = fp.load_scenario(path)
    dumped = json.loads(scenario.model_dump_json(by_alias=True, exclude_none=True))
    assert dumped["surfaces"] and all(
        isinstance(c, str) and c.endswith(" m") for s in dumped["surfaces"].values() for c in s["position"]
    )
    assert schema_errors(validator, dumped) == []
    assert parse_scenario(yaml.safe_dump(dumped, sort_keys=False)) == scenario


def test_the_shipped_schema_file_is_forgepath_schema():
    result = run_cli("schema")
    assert result.returncode == 0, result.stderr
    assert SCHEMA_FILE.read_text(encoding="utf-8") == result.stdout, (
        "scenarios/scenario.schema.json is out of date: run `forgepath schema > scenarios/scenario.schema.json`"
    )
    assert json.loads(result.stdout) == scenario_json_schema()


def test_the_schema_describes_vectors_as_lists_of_quantities():
    defs = scenario_json_schema()["$defs"]
    position = defs["Surface"]["properties"]["position"]
    assert (position["type"], position["minItems"], position["maxItems"]) == ("array", 3, 3)
    assert position["items"]["type"] == "string" and "pattern" in position["items"]
    joints = defs["StartState"]["properties"]["joints"]
    assert joints["type"] == "array" and "minItems" not in joints  # one per joint of whichever robot
    points = defs["Via"]["properties"]["points"]
    assert (points["type"], points["minItems"], points["items"]["maxItems"]) == ("array", 2, 3)
    inertia = defs["PayloadSpec"]["properties"]["inertia"]["anyOf"][0]["anyOf"]
    assert [(s["minItems"], s["items"]["type"]) for s in inertia] == [(3, "string"), (3, "array")]
    # No string form of a list is left anywhere.
    text = json.dumps(scenario_json_schema())
    assert r"\\[.*\\]" not in text and "after the brackets" not in text


# ---------------------------------------------------------------------------------------------
# The validator and the loader agree

GOOD = """\
name: cell
start:
  joints: [0 deg, 0 deg, 0 deg, 0 deg, 90 deg, 0 deg]
payloads:
  billet: {mass: 20 kg, com: [0 mm, 0 mm, 60 mm], inertia: [0.025 kg m^2, 0.183 kg m^2, 0.183 kg m^2]}
surfaces:
  die: {position: [1.1 m, 0 m, 500 mm], normal: [0, 0, 1], stiffness: 1e5 N/m, size: [0.4 m, 0.4 m]}
segments:
  - type: move
    to: {pose: {position: [1.1 m, 0 m, 0.8 m], rpy: [180 deg, 0 deg, 180 deg]}}
  - type: line
    to: [1.1 m, 0 m, 0.6 m]
    attach: billet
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

# (case, old text, new text): documents both the validator and the loader accept.
GOOD_VARIANTS = [
    ("as written", "", ""),
    ("mixed units in a list", "[1.1 m, 0 m, 0.6 m]", "[1100 mm, 0 cm, 0.6 m]"),
    (
        "points in one flow list",
        "    points:\n      - [1.2 m, 0 m, 0.6 m]\n      - [1.2 m, 0.1 m, 0.6 m]\n",
        "    points: [[1.2 m, 0 m, 0.6 m], [1.2 m, 0.1 m, 0.6 m]]\n",
    ),
    (
        "a 3x3 inertia",
        "[0.025 kg m^2, 0.183 kg m^2, 0.183 kg m^2]",
        "[[0.025 kg m^2, 0 kg m^2, 0 kg m^2], [0 kg m^2, 0.183 kg m^2, 0 kg m^2], [0 kg m^2, 0 kg m^2, 0.183 kg m^2]]",
    ),
    (
        "other spellings of units",
        "[0.025 kg m^2, 0.183 kg m^2, 0.183 kg m^2]",
        "[0.025 kg*m^2, 0.183 kg·m², 0.183 kg*m2]",
    ),
    (
        "degree sign and block style",
        "  joints: [0 deg, 0 deg, 0 deg, 0 deg, 90 deg, 0 deg]\n",
        "  joints:\n    - 0°\n    - 0 deg\n    - 0 deg\n    - 0 deg\n    - 1.5707963 rad\n    - 0 deg\n",
    ),
    ("exponents and signs", "stiffness: 1e5 N/m", "stiffness: +1.0E+2 N/mm"),
    (
        "grams and millimetres",
        "[0.025 kg m^2, 0.183 kg m^2, 0.183 kg m^2]",
        "[2.5e7 g*mm^2, 1.83e8 g mm^2, 0.183 kg m^2]",
    ),
]

# (case, old text, new text, key path, reason): the error is on the first changed line, or on
# the key named when that is above it (a whole list refused). Every one of these is something
# the JSON Schema can say, so both must reject it.
BAD = [
    ("missing unit on a scalar", "blend_radius: 20 mm", "blend_radius: 20", "segments[2].blend_radius", "missing unit"),
    (
        "missing unit on a vector",
        "to: [1.1 m, 0 m, 0.6 m]",
        "to: [1.1, 0, 0.6]",
        "segments[1].to",
        "missing unit: [1.1, 0, 0.6] needs a unit on each component, e.g. [1.1 m, 0 m, 0.6 m]",
    ),
    (
        "missing unit on one component",
        "to: [1.1 m, 0 m, 0.6 m]",
        "to: [1.1 m, 0, 0.6 m]",
        "segments[1].to",
        "e.g. [1.1 m, 0 m, 0.6 m]",
    ),
    (
        "missing unit on joints",
        "[0 deg, 0 deg, 0 deg, 0 deg, 90 deg, 0 deg]",
        "[0, 0, 0, 0, 90, 0]",
        "start.joints",
        "e.g. [0 deg, 0 deg, 0 deg, 0 deg, 90 deg, 0 deg]",
    ),
    (
        "wrong unit kind on a scalar",
        "duration: 1 s",
        "duration: 1 m",
        "segments[4].duration",
        "'m' is a unit of length, expected a time",
    ),
    (
        "wrong unit kind in a vector",
        "rpy: [180 deg, 0 deg, 180 deg]",
        "rpy: [180 deg, 0 m, 180 deg]",
        "segments[0].to.pose.rpy",
        "'m' is a unit of length, expected an angle",
    ),
    ("unknown unit", "stiffness: 1e5 N/m", "stiffness: 1e5 N/cm", "surfaces.die.stiffness", "unknown unit 'N/cm'"),
    (
        "unknown key",
        "    blend_radius: 20 mm\n",
        "    blend_radius: 20 mm\n    blend_radious: 20 mm\n",
        "segments[2].blend_radious",
        "unknown key 'blend_radious'",
    ),
    ("unknown top-level key", "name: cell\n", "name: cell\nsurface: {}\n", "surface", "did you mean 'surfaces'"),
    (
        "wrong vector size",
        "to: [1.1 m, 0 m, 0.6 m]",
        "to: [1.1 m, 0.6 m]",
        "segments[1].to",
        "expected 3 components, got 2",
    ),
    (
        "wrong size of a size",
        "size: [0.4 m, 0.4 m]",
        "size: [0.4 m, 0.4 m, 0.4 m]",
        "surfaces.die.size",
        "expected 2 components, got 3",
    ),
    (
        "wrong size of a point",
        "      - [1.2 m, 0.1 m, 0.6 m]\n",
        "      - [1.2 m, 0.1 m]\n",
        "segments[2].points",
        "point 1 is 2 components",
    ),
    ("one via point", "      - [1.2 m, 0.1 m, 0.6 m]\n", "", "segments[2].points", "at least 2 points"),
    (
        "two moments of inertia",
        "[0.025 kg m^2, 0.183 kg m^2, 0.183 kg m^2]",
        "[0.025 kg m^2, 0.183 kg m^2]",
        "payloads.billet.inertia",
        "inertia is 3 principal moments",
    ),
    (
        "a unit on a direction",
        "normal: [0, 0, 1]",
        "normal: [0 m, 0 m, 1 m]",
        "surfaces.die.normal",
        "a direction is a list of 3 finite numbers",
    ),
    (
        "the old form, quoted",
        "to: [1.1 m, 0 m, 0.6 m]",
        "to: '[1.1, 0, 0.6] m'",
        "segments[1].to",
        "is text, not a list: write each component with its unit, e.g. [1.1 m, 0 m, 0.6 m]",
    ),
    ("unknown segment type", "  - type: arc\n", "  - type: circle\n", "segments[3].type", "unknown type 'circle'"),
]

# Wrong in ways a JSON Schema cannot say (they need numbers in SI, the robot or the whole
# task): the schema accepts them, the loader does not.
BEYOND_THE_SCHEMA = [
    ("negative mass", "mass: 20 kg", "mass: -20 kg", "payloads.billet.mass", "must be at least 0.0 kg"),
    (
        "joint out of range",
        "90 deg, 0 deg]\npayloads",
        "190 deg, 0 deg]\npayloads",
        "start.joints",
        "outside its range",
    ),
    (
        "blend radius too large",
        "blend_radius: 20 mm",
        "blend_radius: 80 mm",
        "segments[2].blend_radius",
        "larger than half the shorter leg",
    ),
]


def variant(old: str, new: str) -> tuple[str, int]:
    """GOOD with `old` replaced by `new`, and the (1-based) first line that differs."""
    assert old in GOOD, old
    text = GOOD.replace(old, new, 1)
    pairs = zip(text.splitlines(), GOOD.splitlines())
    return text, next(n for n, (a, b) in enumerate(pairs, start=1) if a != b)


def write(tmp_path: Path, text: str, name: str = "cell.yaml") -> Path:
    path = tmp_path / name
    path.write_text(text, encoding="utf-8")
    return path


@pytest.mark.parametrize("case, old, new", GOOD_VARIANTS, ids=[c[0] for c in GOOD_VARIANTS])
def test_both_accept_good_documents(tmp_path, validator, case, old, new):
    text, _ = variant(old, new) if old else (GOOD, 0)
    assert schema_errors(validator, yaml.safe_load(text)) == []
    fp.load_scenario(write(tmp_path, text))


def test_good_variants_mean_what_they_say(tmp_path):
    base = parse_scenario(GOOD)
    assert parse_scenario(variant(*GOOD_VARIANTS[1][1:])[0]).segments[1].to == pytest.approx(base.segments[1].to)
    for case, old, new in GOOD_VARIANTS[2:5]:
        assert parse_scenario(variant(old, new)[0]) == base, case


@pytest.mark.parametrize("case, old, new, key_path, reason", BAD, ids=[c[0] for c in BAD])
def test_both_reject_bad_documents(tmp_path, validator, case, old, new, key_path, reason):
    text, line = variant(old, new)
    assert schema_errors(validator, yaml.safe_load(text)) != []
    path = write(tmp_path, text, "bad.yaml")
    with pytest.raises(fp.ScenarioError) as caught:
        fp.load_scenario(path)
    error = caught.value
    assert (error.path, error.key_path) == (path, key_path), str(error)
    assert reason in error.reason, str(error)
    if key_path.endswith(".points"):  # the whole list is refused: the error is at its key
        line = max(n for n, text_line in enumerate(text.splitlines()[:line], start=1) if "points:" in text_line)
    assert error.line == line, str(error)
    assert str(error).startswith(f"{path}:{error.line}: {key_path}: ") and "\n" not in str(error)


@pytest.mark.parametrize("case, old, new, key_path, reason", BEYOND_THE_SCHEMA, ids=[c[0] for c in BEYOND_THE_SCHEMA])
def test_the_loader_also_rejects_what_the_schema_cannot_say(tmp_path, validator, case, old, new, key_path, reason):
    text, line = variant(old, new)
    assert schema_errors(validator, yaml.safe_load(text)) == []
    with pytest.raises(fp.ScenarioError) as caught:
        fp.load_scenario(write(tmp_path, text, "bad.yaml"))
    assert (caught.value.key_path, caught.value.line) == (key_path, line) and reason in caught.value.reason


# ---------------------------------------------------------------------------------------------
# The old bracket form: not YAML, and a one-line error that says what to write

OLD_FORM = [
    ("to: [1.1 m, 0 m, 0.6 m]", "to: [1.1, 0, 0.6] m", "segments[1].to", "[1.1 m, 0 m, 0.6 m]"),
    ("com: [0 mm, 0 mm, 60 mm]", "com: [0, 0, 60] mm", "payloads.billet.com", "[0 mm, 0 mm, 60 mm]"),
    (
        "[0.025 kg m^2, 0.183 kg m^2, 0.183 kg m^2]",
        "[0.025, 0.183, 0.183] kg m^2",
        "payloads.billet.inertia",
        "[0.025 kg m^2, 0.183 kg m^2, 0.183 kg m^2]",
    ),
    (
        "rpy: [180 deg, 0 deg, 180 deg]",
        "rpy: [180, 0, 180] deg",
        "segments[0].to.pose.rpy",
        "[180 deg, 0 deg, 180 deg]",
    ),
    (
        "      - [1.2 m, 0.1 m, 0.6 m]\n",
        "      - [1.2, 0.1, 0.6] m   # a comment\n",
        "segments[2].points[1]",
        "[1.2 m, 0.1 m, 0.6 m]",
    ),
    (
        "    points:\n      - [1.2 m, 0 m, 0.6 m]\n      - [1.2 m, 0.1 m, 0.6 m]\n",
        "    points: [[1.2, 0, 0.6], [1.2, 0.1, 0.6]] m\n",
        "segments[2].points",
        "[[1.2 m, 0 m, 0.6 m], [1.2 m, 0.1 m, 0.6 m]]",
    ),
    (
        "joints: [0 deg, 0 deg, 0 deg, 0 deg, 90 deg, 0 deg]",
        "joints: [0, 0, 0, 0, 90, 0] deg",
        "start.joints",
        "[0 deg, 0 deg, 0 deg, 0 deg, 90 deg, 0 deg]",
    ),
]


@pytest.mark.parametrize("old, new, key_path, suggestion", OLD_FORM, ids=[c[1].strip() for c in OLD_FORM])
def test_the_old_bracket_form_is_not_yaml_and_the_error_says_what_to_write(tmp_path, old, new, key_path, suggestion):
    text, line = variant(old, new)
    with pytest.raises(yaml.YAMLError):
        yaml.safe_load(text)  # so no JSON Schema validator ever sees it either
    path = write(tmp_path, text, "old.yaml")
    with pytest.raises(fp.ScenarioError) as caught:
        fp.load_scenario(path)
    assert str(caught.value) == (
        f"{path}:{line}: {key_path}: a unit after the brackets is not YAML: write each component with its unit, "
        f"e.g. {suggestion}"
    )
    # The suggestion, put in place, is a good document.
    fixed = text.replace(new.split(": ", 1)[-1].split("   #")[0].strip("- \n"), suggestion, 1)
    assert parse_scenario(fixed) == parse_scenario(GOOD)


def test_several_old_lists_on_a_line_are_all_rewritten(tmp_path):
    text, line = variant(
        "to: {pose: {position: [1.1 m, 0 m, 0.8 m], rpy: [180 deg, 0 deg, 180 deg]}}",
        "to: {pose: {position: [1.1, 0, 0.8] m, rpy: [180, 0, 180] deg}}",
    )
    with pytest.raises(fp.ScenarioError) as caught:
        fp.load_scenario(write(tmp_path, text))
    assert (caught.value.key_path, caught.value.line) == ("segments[0].to.pose.position", line)
    assert caught.value.reason.endswith("e.g. [1.1 m, 0 m, 0.8 m] and [180 deg, 0 deg, 180 deg]")


def test_the_cli_agrees_and_reports_the_old_form_in_one_line(tmp_path):
    good = [
        write(tmp_path, variant(old, new)[0] if old else GOOD, f"good_{k}.yaml")
        for k, (_, old, new) in enumerate(GOOD_VARIANTS)
    ]
    result = run_cli("schema", "--check", *map(str, good))
    assert result.returncode == 0, result.stderr
    assert result.stdout.count(": ok (") == len(good)

    text, line = variant("to: [1.1 m, 0 m, 0.6 m]", "to: [1.1, 0, 0.6] m")
    bad = write(tmp_path, text, "old_form.yaml")
    result = run_cli("schema", "--check", str(bad))
    assert result.returncode == ExitCode.BAD_INPUT
    assert "Traceback" not in result.stderr
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1
    assert f"old_form.yaml:{line}: segments[1].to: a unit after the brackets is not YAML" in lines[0]
    assert lines[0].endswith("e.g. [1.1 m, 0 m, 0.6 m]")


def test_every_default_in_the_schema_is_valid_where_it_stands():
    """An editor offers a schema default as a completion: it must validate there (a default
    of a quantity is written with its unit, '0.25 m/s', not as the SI float)."""
    from jsonschema import validators

    schema = scenario_json_schema()
    resolver_schema = validators.validator_for(schema)(schema)
    checked = 0

    def walk(node):
        nonlocal checked
        if isinstance(node, dict):
            if "default" in node and node["default"] is not None:
                sub = {k: v for k, v in node.items() if k != "default"}
                sub["$defs"] = schema.get("$defs", {})
                errors = list(validators.validator_for(schema)(sub).iter_errors(node["default"]))
                assert not errors, (node, errors[0].message)
                checked += 1
            for value in node.values():
                walk(value)
        elif isinstance(node, list):
            for value in node:
                walk(value)

    assert resolver_schema is not None
    walk(schema)
    assert checked >= 3


def test_every_problem_of_a_file_is_reported_at_once_each_at_its_line(tmp_path):
    """Three problems in three places: the error is the first, its `more` the other two, and the
    command line prints one line per problem (a user fixes them all in one edit)."""
    text = GOOD
    for old, new in [("[0 deg, 0 deg, 0 deg, 0 deg, 90 deg, 0 deg]", "[0, 0, 0, 0, 90, 0]"),
                     ("to: [1.1 m, 0 m, 0.6 m]", "to: [1.1, 0, 0.6]"), ("duration: 1 s", "duration: 1 m")]:  # fmt: skip
        assert old in text
        text = text.replace(old, new, 1)
    lines = {key: next(n for n, line in enumerate(text.splitlines(), 1) if marker in line)
             for key, marker in [("start.joints", "[0, 0, 0, 0, 90, 0]"), ("segments[1].to", "[1.1, 0, 0.6]"),
                                 ("segments[4].duration", "duration: 1 m")]}  # fmt: skip
    path = write(tmp_path, text, "three.yaml")
    with pytest.raises(fp.ScenarioError) as caught:
        fp.load_scenario(path)
    problems = [caught.value, *caught.value.more]
    assert {(p.key_path, p.line) for p in problems} == set(lines.items())
    assert str(caught.value).splitlines() == [p.problem_text() for p in problems]
    assert str(pickle.loads(pickle.dumps(caught.value))) == str(caught.value)  # sweep workers send it

    result = run_cli("plan", str(path), "-o", str(tmp_path / "plan"))
    assert result.returncode == ExitCode.BAD_INPUT
    printed = result.stderr.strip().splitlines()
    assert len(printed) == 3, result.stderr
    for key, line in lines.items():
        assert any(f"three.yaml:{line}: {key}: " in p and p.startswith("forgepath: error: ") for p in printed), key
    assert not (tmp_path / "plan").exists()


def test_a_list_made_empty_by_its_bad_item_reports_the_item_alone(tmp_path):
    """pydantic also says the segment list is too short once its only item fails: that follows
    from the item's problem and is not listed beside it."""
    path = write(tmp_path, "name: x\nrobot: smec6\nstart: {joints: [0 deg, 0 deg, 0 deg, 0 deg, 90 deg, 0 deg]}\n"
                           "segments:\n  - line: {to: [1 m, 0 m, 1 m]}\n", "one_item.yaml")  # fmt: skip
    with pytest.raises(fp.ScenarioError) as caught:
        fp.load_scenario(path)
    assert caught.value.key_path == "segments[0].type" and caught.value.line == 5 and caught.value.more == ()


def test_schema_check_lists_every_bad_file_and_exits_bad_input(tmp_path):
    good = write(tmp_path, GOOD, "good.yaml")
    one = write(tmp_path, variant("duration: 1 s", "duration: 1 m")[0], "one.yaml")
    two = write(tmp_path, variant("blend_radius: 20 mm", "blend_radius: 20")[0], "two.yaml")
    result = run_cli("schema", "--check", str(one), str(good), str(two))
    assert result.returncode == ExitCode.BAD_INPUT
    assert result.stdout.strip() == f"{good}: ok (5 segments)"
    errors = result.stderr.strip().splitlines()
    assert [line.split(": ")[2] for line in errors[:2]] == [f"{one}:{variant('duration: 1 s', 'x')[1]}",
                                                            f"{two}:{variant('blend_radius: 20 mm', 'x')[1]}"]  # fmt: skip
    assert errors[2] == "2 of 3 scenario files have problems"
