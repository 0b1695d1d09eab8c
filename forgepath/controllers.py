"""A registered controller built for a plan (``forgepath.simulate`` and ``forgepath.export_c``):
a plan the controller refuses is pointed at in its scenario file, as a ScenarioError."""

from __future__ import annotations

from typing import Any

from forgepath.control.hybrid.controller import PressBeyondMaxDepth
from forgepath.control.registry import factory

from .planner import Plan

MAX_DEPTH_HINT = " (on the command line: --set controller.approach.max_depth=...)"


def build_controller(plan: Plan, name: str, options: dict[str, Any] | None = None) -> Any:
    """The controller registered as `name`, built by its factory for `plan` with `options`.

    Raises:
        ScenarioError: the plan presses deeper than the hybrid controller's max_depth (at the
            segment's contact, in the scenario file).
        KeyError: `name` is not registered; ControllerOptionError: an option it does not take.
    """
    try:
        return factory(name)(plan, dict(options or {}))
    except PressBeyondMaxDepth as exc:
        raise plan.scenario.error_at(exc.segment_index, exc.reason + MAX_DEPTH_HINT, key="contact") from None


__all__ = ["build_controller"]
