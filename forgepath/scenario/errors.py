"""ScenarioError: what is wrong in a scenario file, and where."""

from __future__ import annotations

from pathlib import Path
from typing import Sequence

KeyPath = Sequence["str | int"]


def format_key_path(key_path: "str | KeyPath") -> str:
    """``('segments', 3, 'contact', 'surface')`` -> ``'segments[3].contact.surface'``."""
    if isinstance(key_path, str):
        return key_path
    text = ""
    for part in key_path:
        if isinstance(part, int):
            text += f"[{part}]"
        else:
            text += f".{part}" if text else str(part)
    return text


class ScenarioError(ValueError):
    """A scenario cannot be used as written.

    Carries where the problem is, so that every stage (the loader, and later IK reporting an
    unreachable pose) can point at the same place in the file::

        scenarios/deburr_casting.yaml:42: segments[3].blend_radius: 80 mm is larger than ...

    Attributes:
        path: the scenario file (None for scenarios not read from a file).
        key_path: where in the document, e.g. ``'segments[3].contact.surface'`` ('' = whole file).
        line: 1-based line number in the file, or None when unknown.
        reason: what is wrong, in words.
        more: the other problems found in the same pass (all in one go, as a compiler lists
            them); ``str()`` gives one line per problem, this one first.
    """

    def __init__(
        self,
        path: "str | Path | None",
        key_path: "str | KeyPath",
        line: int | None,
        reason: str,
        more: "Sequence[ScenarioError]" = (),
    ):
        path = None if path is None else Path(path)
        key_path = format_key_path(key_path)
        # args keeps the constructor arguments, so the error pickles (multiprocessing) intact.
        super().__init__(path, key_path, line, reason, tuple(more))
        self.path = path
        self.key_path = key_path
        self.line = line
        self.reason = reason
        self.more = tuple(more)  # further problems found in the same pass, one line each

    @classmethod
    def all_of(cls, problems: "Sequence[ScenarioError]") -> "ScenarioError":
        """One error for `problems` (at least one, found in one pass): the first, of its own
        class, with the others in ``more``."""
        first, *rest = problems
        return type(first)(first.path, first.key_path, first.line, first.reason, rest)

    def problem_text(self) -> str:
        """This problem alone: ``file:line: key.path: reason``."""
        where = str(self.path) if self.path is not None else "<scenario>"
        if self.line is not None:
            where += f":{self.line}"
        if self.key_path:
            where += f": {self.key_path}"
        return f"{where}: {self.reason}"

    def __str__(self) -> str:
        return "\n".join(problem.problem_text() for problem in (self, *self.more))
