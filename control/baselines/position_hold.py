"""The protective stop of the baselines, which have no braking profile of their own: from the
step after the request the reference is the position measured there, at rest, with the payload
carried then, and each joint's loop brakes as hard as its gains and torque limits let it (an
industrial joint controller's "hold position"); held until reset. The step's info names it as
the C step's does (value: the fastest joint's speed then, rad/s; index: that joint)."""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from forgepath.control.cell.signals import Measurement, Reference
from forgepath.control.hybrid.step_status import EVENT_KINDS

STOP_REQUESTED = next(value for value, kind in EVENT_KINDS.items() if kind == "stop_requested")


class PositionHold:
    """A requested stop's state: requested, and where and since when it holds (rad, s)."""

    def __init__(self) -> None:
        self.reset()

    def reset(self) -> None:
        self.requested = False
        self.position: np.ndarray | None = None
        self.since = 0.0

    def request(self) -> None:
        self.requested = True

    def reference(self, t: float, state: Measurement, reference: Reference) -> Reference:
        """The reference to track: the plan's, or after a request the position held, at rest."""
        if not self.requested:
            return reference
        if self.position is None:
            self.position, self.since = np.array(state.q, dtype=float), t
            self.fastest = int(np.argmax(np.abs(state.qd)))
            self.speed = float(np.abs(state.qd[self.fastest]))
            self.payload = reference.payload  # what is held: the cell's program halts with the arm
        rest = np.zeros_like(self.position)
        return replace(reference, q=self.position, qd=rest, qdd=rest, payload=self.payload)

    @property
    def engaged(self) -> bool:
        """The hold has begun (the step after the request)."""
        return self.position is not None

    def info(self) -> dict:
        """The step info's event entries (none before a request)."""
        if self.position is None:
            return {}
        return {"event": STOP_REQUESTED, "event_index": self.fastest, "event_t": self.since,
                "event_value": self.speed, "event_threshold": 0.0, "stopping": 1}  # fmt: skip


class HoldsPositionOnStop:
    """The stop input of a baseline controller (PID, CTC): it keeps a PositionHold in ``hold``,
    asks it for the reference of each step and resets it with the controller."""

    hold: PositionHold

    def request_stop(self) -> None:
        """The cell's protective stop: hold the position of the next step."""
        self.hold.request()

    @property
    def stopped(self) -> bool:
        """In the requested stop: the cell's program halts with it."""
        return self.hold.engaged
