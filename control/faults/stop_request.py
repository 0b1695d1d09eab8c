"""The cell's safety controller asks for a protective stop (a light curtain broken, a door
opened, an operator's stop button): not a fault of the arm, an input the controller must act on."""

from __future__ import annotations

from dataclasses import dataclass, field

from forgepath.control.faults.window import Fault


@dataclass(frozen=True, kw_only=True)
class StopRequest(Fault):
    """At `at` (s) the controller is asked for a protective stop (``request_stop()``); the loop
    raises ValueError for a controller without that input.

    Attributes:
        at: s.
    """

    kind: str = field(init=False, default="stop_request", repr=False)
