"""Reading scenario YAML while remembering the line of every key and list item.

Two things plain ``yaml.safe_load`` does not do:

* Line numbers. Errors found long after parsing (by the schema, the geometric checks, or IK
  finding a pose unreachable) must point at the line in the file. We compose the YAML node
  tree, construct the data from it as SafeLoader does, and walk the same nodes to record
  ``key path -> line`` (``('segments', 3, 'to') -> 42``).
* Lists with a unit after the brackets. ``position: [1.2, 0.0, 0.8] m`` is how people write a
  vector quantity, but it is not valid YAML (a flow sequence cannot be followed by text). Before
  parsing, such a list is quoted (``'[1.2, 0.0, 0.8] m'``), which only inserts characters and
  never newlines, so line numbers stay those of the file. :mod:`.units` parses the string.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from .errors import ScenarioError

KeyPath = tuple["str | int", ...]

# A unit after a closing bracket: one or more space-separated tokens ('m', 'deg/s', 'kg m^2'),
# then the end of the value (a comma or bracket in flow context, a comment, or the line end).
_UNIT_AFTER_LIST = re.compile(
    r"[ \t]+([^\s,\[\]{}#'\"]+(?:[ \t]+[^\s,\[\]{}#'\"]+)*?)(?=[ \t]*(?:[,\]}]|\n|\r|$|[ \t]#))"
)
_BLOCK_SCALAR_HEADER = re.compile(r"[|>][-+0-9]*[ \t]*(?:#[^\n]*)?(?=\n|$)")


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


def _matching_bracket(text: str, start: int) -> int | None:
    """Index of the ']' closing the '[' at `start`, if the list holds only plain numbers/words.

    Lists containing quotes, comments or mappings are left alone (returns None): they are not
    vector quantities, and quoting them would change their meaning.
    """
    depth = 0
    for i in range(start, len(text)):
        c = text[i]
        if c == "[":
            depth += 1
        elif c == "]":
            depth -= 1
            if depth == 0:
                return i
        elif c in "'\"{}#":
            return None
    return None


def _starts_value(text: str, pos: int) -> bool:
    """Whether the character at `pos` begins a YAML value (not the middle of a plain scalar)."""
    before = text[:pos].rstrip(" \t")
    return not before or before[-1] in "\n:-,[{"


def _line_indent(text: str, pos: int) -> int:
    line_start = text.rfind("\n", 0, pos) + 1
    line = text[line_start:pos]
    return len(line) - len(line.lstrip(" "))


def _skip_block_scalar(text: str, pos: int, key_indent: int) -> int:
    """End of the block scalar (``|`` / ``>``) whose header ends at `pos`: its lines are text."""
    while pos < len(text):
        end = text.find("\n", pos + 1)
        end = len(text) if end < 0 else end
        line = text[pos + 1 : end]
        if line.strip() and len(line) - len(line.lstrip(" ")) <= key_indent:
            return pos
        pos = end
    return pos


def quote_unit_lists(text: str) -> str:
    """Quote every ``[ ... ] unit`` in `text` so YAML reads it as one string. Keeps line numbers."""
    out: list[str] = []
    i = 0
    n = len(text)
    while i < n:
        c = text[i]
        previous = text[i - 1] if i else "\n"
        if c == "#" and previous in " \t\n":  # a comment runs to the end of the line
            end = text.find("\n", i)
            end = n if end < 0 else end
            out.append(text[i:end])
            i = end
        elif c in "'\"" and previous in " \t\n[{,:-":  # a quoted scalar: copy it unchanged
            end = i + 1
            while end < n:
                if text[end] == "\\" and c == '"':
                    end += 2
                    continue
                if text[end] == c:
                    if c == "'" and end + 1 < n and text[end + 1] == "'":  # '' escapes ' in '...'
                        end += 2
                        continue
                    break
                end += 1
            out.append(text[i : end + 1])
            i = end + 1
        elif c in "|>" and previous in " \t" and _BLOCK_SCALAR_HEADER.match(text, i):
            header_end = _BLOCK_SCALAR_HEADER.match(text, i).end()
            end = _skip_block_scalar(text, header_end, _line_indent(text, i))
            out.append(text[i:end])
            i = end
        elif c == "[" and _starts_value(text, i):
            close = _matching_bracket(text, i)
            unit = _UNIT_AFTER_LIST.match(text, close + 1) if close is not None else None
            if unit is not None:
                out.append("'" + text[i : unit.end(1)] + "'")
                i = unit.end(1)
            else:
                out.append(c)
                i += 1
        else:
            out.append(c)
            i += 1
    return "".join(out)


def _record_lines(node: yaml.Node, path: KeyPath, lines: dict[KeyPath, int], source: Path | None, active: set[int]) -> None:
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


def read_yaml(text: str, source: Path | None = None) -> YamlDocument:
    """Parse scenario YAML text into data and a line index.

    Raises:
        ScenarioError: for malformed YAML (with the line the parser stopped at) and duplicate keys.
    """
    loader = yaml.SafeLoader(quote_unit_lists(text))
    try:
        node = loader.get_single_node()
        data = loader.construct_document(node) if node is not None else None
    except yaml.MarkedYAMLError as exc:
        mark = exc.problem_mark or exc.context_mark
        line = mark.line + 1 if mark is not None else None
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
