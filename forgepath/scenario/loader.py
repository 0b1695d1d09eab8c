"""``load_scenario``: a scenario YAML file -> a checked, typed, SI :class:`Scenario`.

Every problem becomes one :class:`ScenarioError` naming the file, the line and the key path,
whichever stage finds it: YAML syntax, the schema (pydantic's error ``loc`` mapped back to the
line through the line index of :mod:`.yaml_source`), or the whole-task checks.
"""

from __future__ import annotations

import re
from pathlib import Path
from typing import Any

from pydantic import ValidationError

from .checks import check_scenario
from .errors import ScenarioError
from .kinematics import boundary_frames
from .schema import Scenario
from .yaml_source import YamlDocument, read_text_file, read_yaml

# Tags of the tagged unions in error locations (see schema._tagged_union): not document keys.
_UNION_TAG = re.compile(r"^(type|mode|profile|goal):")

# Why a key is needed, added to "missing key" messages.
_MISSING_HINTS = {
    "surface": "a contact segment must name the surface it presses on",
    "segments": "the task, an ordered list of move/line/arc/via/dwell segments",
    "start": "the joint positions at t = 0, e.g. start: {joints: [0 deg, 10 deg, -20 deg, 0 deg, 60 deg, 0 deg]}",
    "blend_radius": "e.g. blend_radius: 20 mm (0 mm for sharp corners)",
}

_TOO_SHORT_HINTS = {
    "points": "a via segment needs at least 2 points (use a line for one)",
    "segments": "a scenario needs at least one segment",
}


def load_scenario(path: str | Path) -> Scenario:
    """Read, validate and check the scenario file `path`.

    Returns:
        the Scenario, all values SI; ``scenario.location_of(i)`` gives the YAML line of
        segment i.

    Raises:
        ScenarioError: naming the file, the line, the key path and the reason.
    """
    path = Path(path)
    return parse_scenario(read_text_file(path, "scenario"), source=path)


def parse_scenario(text: str, source: str | Path | None = None) -> Scenario:
    """Like :func:`load_scenario` for YAML `text`; `source` names it in errors and is the
    folder against which relative robot files are resolved (default: the working directory)."""
    source = None if source is None else Path(source)
    return scenario_from_document(read_yaml(text, source), source)


def scenario_from_document(document: YamlDocument, source: Path | None = None) -> Scenario:
    """Like :func:`parse_scenario` for a read YAML document (its data and line index), e.g.
    one whose values were changed after reading (``forgepath.overrides``)."""
    if not isinstance(document.data, dict):
        found = "an empty file" if document.data is None else f"a {type(document.data).__name__}"
        raise ScenarioError(
            source,
            "",
            document.line_of(()) or 1,
            f"a scenario is a mapping (name, robot, start, segments, ...), not {found}",
        )
    base_dir = source.parent if source is not None else Path.cwd()
    try:
        scenario = Scenario.model_validate(document.data, context={"base_dir": base_dir})
    except ValidationError as exc:
        raise _scenario_error(exc, document, source) from None
    scenario._source = source
    scenario._lines = dict(document.lines)
    robot = _load_robot(scenario)
    check_scenario(scenario, robot)
    scenario._boundaries = boundary_frames(scenario, robot)  # cached: planning asks for them next
    return scenario


def _load_robot(scenario: Scenario):
    from ..robots import RobotError

    try:
        return scenario.load_robot()
    except RobotError as exc:
        key = ("robot", "file") if scenario.robot.file is not None else ("robot",)
        raise scenario.error_at_key(key, str(exc)) from None


def _document_path(loc: tuple) -> tuple:
    """pydantic's error location -> the key path in the YAML document (union tags dropped)."""
    path = []
    for part in loc:
        if isinstance(part, str) and (_UNION_TAG.match(part) or part == "[key]"):
            continue
        path.append(part)
    return tuple(path)


def _value_at(data: Any, path: tuple) -> Any:
    for part in path:
        try:
            data = data[part]
        except (KeyError, IndexError, TypeError):
            return None
    return data


def _reason(error: dict, data: Any, path: tuple) -> tuple[tuple, str]:
    """(key path, reason) for one pydantic error, in the words of the scenario format."""
    kind = error["type"]
    ctx = error.get("ctx") or {}
    if kind == "unknown_key":
        return (*path, ctx["key"]), error["msg"]
    if kind == "missing":
        key = path[-1] if path else "?"
        hint = _MISSING_HINTS.get(str(key))
        return path, f"missing key '{key}'" + (f" ({hint})" if hint else "")
    if kind == "unknown_choice":
        key, choices = ctx["key"], ctx["choices"]
        found = _value_at(data, (*path, key)) if isinstance(_value_at(data, path), dict) else None
        if not isinstance(_value_at(data, path), dict):
            return path, f"expected a mapping with '{key}: one of {choices}', got {_value_at(data, path)!r}"
        if found is None:
            return (*path, key), f"missing key '{key}' (one of: {choices})"
        return (*path, key), f"unknown {key} '{found}' (expected one of: {choices})"
    if kind in ("model_type", "dict_type", "model_attributes_type"):
        return path, f"expected a mapping of keys, got {error.get('input')!r}"
    if kind == "string_pattern_mismatch":  # only names are pattern-checked
        return path, f"{error.get('input')!r} is not a valid name (letters, digits and _, not starting with a digit)"
    if kind == "too_short" and path and path[-1] in _TOO_SHORT_HINTS:
        return path, _TOO_SHORT_HINTS[path[-1]]
    message = error["msg"]
    return path, message[:1].lower() + message[1:]


def _scenario_error(exc: ValidationError, document: YamlDocument, source: Path | None) -> ScenarioError:
    """Every problem of the file, in one error: the first, and the others in ``more``."""
    found = [_reason(error, document.data, _document_path(error["loc"])) for error in exc.errors(include_url=False)]
    found = list(dict.fromkeys(found))  # a union's alternatives can say the same thing twice
    # a list's own complaint (too short once its bad item is dropped, say) follows from the
    # problem inside it, which says more: only the innermost is kept
    problems = [(path, reason) for path, reason in found
                if not any(len(inner) > len(path) and tuple(inner[: len(path)]) == tuple(path) for inner, _ in found)]  # fmt: skip
    return ScenarioError.all_of(
        [ScenarioError(source, path, document.line_of(path), reason) for path, reason in problems]
    )
