"""Reading scenario YAML while remembering the line of every key and list item.

Scenario files are plain YAML (what ``yaml.safe_load``, yamllint, yq and editors read): a
quantity is a string ``450 mm``, a vector a list of quantities ``[1.2 m, 0 m, 800 mm]``. This
reader parses exactly as SafeLoader does, and adds two things:

* Line numbers. Errors found long after parsing (by the schema, the geometric checks, or IK
  finding a pose unreachable) must point at the line in the file. We compose the YAML node
  tree, construct the data from it as SafeLoader does, and walk the same nodes to record
  ``key path -> line`` (``('segments', 3, 'to') -> 42``).
* A helpful error for a unit after the brackets, ``position: [1.2, 0.0, 0.8] m``: that is not
  YAML (a flow sequence cannot be followed by text), so parsing stops on that line; the error
  then shows the list to write instead, ``[1.2 m, 0.0 m, 0.8 m]``, and names the key.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from . import units
from .errors import ScenarioError

KeyPath = tuple["str | int", ...]

# A unit after a closing bracket: one or more space-separated tokens ('m', 'deg/s', 'kg m^2'),
# then the end of the value (a comma or bracket in flow context, a comment, or the line end).
_UNIT_AFTER_LIST = re.compile(
    r"\][ \t]*([^\s,\[\]{}#'\"]+(?:[ \t]+[^\s,\[\]{}#'\"]+)*?)(?=[ \t]*(?:[,\]}]|\n|\r|$|[ \t]#))"
)


@dataclass(frozen=True)
class YamlDocument:
    """Parsed YAML data and the 1-based line of every key and list item in it."""

    data: Any
    lines: dict[KeyPath, int] = field(default_factory=dict)

    def line_of(self, key_path: KeyPath) -> int | None:
        """Line of `key_path`, or of its nearest recorded ancestor (a missing key's mapping)."""
        path = tuple(key_path)
        while path:
            if path in self.lines:
                return self.lines[path]
            path = path[:-1]
        return self.lines.get((), None)


def _blank_comments(text: str) -> str:
    """`text` with every comment replaced by spaces (same length: offsets stay valid)."""
    out = []
    for line in text.split("\n"):
        quote = None
        for i, c in enumerate(line):
            if quote:
                quote = None if c == quote else quote
            elif c in "'\"" and (i == 0 or line[i - 1] in " \t[{,:-"):
                quote = c
            elif c == "#" and (i == 0 or line[i - 1] in " \t"):
                line = line[:i] + " " * (len(line) - i)
                break
        out.append(line)
    return "\n".join(out)


def _opening_bracket(code: str, close: int) -> int | None:
    """Offset of the '[' matching the ']' at `close` (searching backwards), if any."""
    depth = 0
    for i in range(close, -1, -1):
        if code[i] == "]":
            depth += 1
        elif code[i] == "[":
            depth -= 1
            if depth == 0:
                return i
    return None


@dataclass(frozen=True)
class _UnitAfterList:
    """A list written ``[0, 0, 250] mm``: where it opens, where it ends, and its rewrite."""

    start: int
    end: int
    rewritten: str


def _units_after_lists(code: str, begin: int = 0, end: int | None = None) -> list[_UnitAfterList]:
    """Every ``[numbers] unit`` whose unit lies in code[begin:end] (comments blanked)."""
    found = []
    for match in _UNIT_AFTER_LIST.finditer(code, begin, len(code) if end is None else end):
        unit = match.group(1)
        start = _opening_bracket(code, match.start())
        if start is None or units.unit_of(unit) is None:
            continue
        rewritten = units.with_unit_on_each(code[start : match.start() + 1], unit)
        if rewritten is not None:
            found.append(_UnitAfterList(start, match.end(1), rewritten))
    return found


def _key_path_at(node: yaml.Node, line: int, column: int, path: KeyPath = ()) -> KeyPath | None:
    """Key path of the node starting at (0-based) `line`, `column`, if any."""
    if (node.start_mark.line, node.start_mark.column) == (line, column) and path:
        return path
    if isinstance(node, yaml.MappingNode):
        children = [(key.value, value) for key, value in node.value if isinstance(key, yaml.ScalarNode)]
    elif isinstance(node, yaml.SequenceNode):
        children = list(enumerate(node.value))
    else:
        return None
    for key, child in children:
        found = _key_path_at(child, line, column, (*path, key))
        if found is not None:
            return found
    return None


def _unit_after_list_error(text: str, line: int, source: Path | None) -> ScenarioError | None:
    """The error for YAML that stopped at `line` (1-based) on a unit after the brackets."""
    code = _blank_comments(text)
    line_start = 0
    for _ in range(line - 1):
        line_start = code.index("\n", line_start) + 1
    line_end = code.find("\n", line_start)
    here = _units_after_lists(code, line_start, None if line_end < 0 else line_end)
    if not here:
        return None
    # The key: parse the file with every such list rewritten (the rewrites start where the
    # lists start, so the first list of this line still starts at the same line and column).
    fixed, last = [], 0
    for old in _units_after_lists(code):
        fixed += [text[last : old.start], old.rewritten]
        last = old.end
    fixed.append(text[last:])
    key_path: KeyPath = ()
    try:
        node = yaml.compose("".join(fixed), Loader=yaml.SafeLoader)
    except yaml.YAMLError:
        node = None
    if node is not None:
        first_line = code.count("\n", 0, here[0].start)
        column = here[0].start - (code.rfind("\n", 0, here[0].start) + 1)
        key_path = _key_path_at(node, first_line, column) or ()
    lists = " and ".join(found.rewritten for found in here)
    return ScenarioError(
        source,
        key_path,
        line,
        f"a unit after the brackets is not YAML: write each component with its unit, e.g. {lists}",
    )


def _record_lines(
    node: yaml.Node, path: KeyPath, lines: dict[KeyPath, int], source: Path | None, active: set[int]
) -> None:
    if id(node) in active:  # a recursive alias; its lines are already recorded
        return
    active.add(id(node))
    if isinstance(node, yaml.MappingNode):
        seen: dict[str, int] = {}
        for key_node, value_node in node.value:
            if key_node.tag == "tag:yaml.org,2002:merge":  # '<<: *anchor' merges another mapping
                _record_lines(value_node, path, lines, source, active)
                continue
            key = key_node.value if isinstance(key_node, yaml.ScalarNode) else str(key_node.value)
            line = key_node.start_mark.line + 1
            if key in seen:
                raise ScenarioError(
                    source, (*path, key), line, f"duplicate key '{key}' (first written on line {seen[key]})"
                )
            seen[key] = line
            lines[(*path, key)] = line
            _record_lines(value_node, (*path, key), lines, source, active)
    elif isinstance(node, yaml.SequenceNode):
        for index, item in enumerate(node.value):
            lines[(*path, index)] = item.start_mark.line + 1
            _record_lines(item, (*path, index), lines, source, active)
    active.discard(id(node))


def read_text_file(path: Path, what: str, error: type[ScenarioError] = ScenarioError) -> str:
    """The UTF-8 text of the `what` file `path` ("scenario", "sweep"), or `error` naming it."""
    try:
        return path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise error(path, "", None, f"no such {what} file") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise error(path, "", None, f"cannot read the file ({exc})") from None


def read_yaml(text: str, source: Path | None = None) -> YamlDocument:
    """Parse scenario YAML text into data and a line index.

    Raises:
        ScenarioError: for malformed YAML (with the line the parser stopped at) and duplicate keys.
    """
    loader = yaml.SafeLoader(text)
    try:
        node = loader.get_single_node()
        data = loader.construct_document(node) if node is not None else None
    except yaml.MarkedYAMLError as exc:
        mark = exc.problem_mark or exc.context_mark
        line = mark.line + 1 if mark is not None else None
        unit_after_list = _unit_after_list_error(text, line, source) if line is not None else None
        if unit_after_list is not None:
            raise unit_after_list from None
        context = exc.context
        if context and exc.context_mark is not None and exc.context_mark.line + 1 != line:
            context += f" started on line {exc.context_mark.line + 1},"  # where the open bracket is
        reason = " ".join(part for part in (context, exc.problem) if part)
        raise ScenarioError(source, "", line, f"invalid YAML: {reason}") from None
    except yaml.YAMLError as exc:
        raise ScenarioError(source, "", None, f"invalid YAML: {exc}") from None
    finally:
        loader.dispose()
    lines: dict[KeyPath, int] = {}
    if node is not None:
        lines[()] = node.start_mark.line + 1
        _record_lines(node, (), lines, source, set())
    return YamlDocument(data, lines)
