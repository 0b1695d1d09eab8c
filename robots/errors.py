"""Errors raised by forgepath.robots."""

from __future__ import annotations


class RobotError(ValueError):
    """A robot description could not be loaded or is not physically meaningful.

    The message names the file (when there is one) and the reason.
    """


class DynamicsBuildError(RuntimeError):
    """The symbolic dynamics could not be generated (missing compiler, failed build)."""
