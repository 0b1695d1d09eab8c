"""Which payload the robot carries on each segment, and its mass along the segment.

The robot carries at most one payload at a time (one rigid body at the tool, as
``forgepath.robots.Payload`` models it): ``attach`` while already carrying is an error.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, NamedTuple

import numpy as np

from .fields import Vec3

if TYPE_CHECKING:
    from ..robots import Payload
    from .schema import Scenario

Matrix3 = tuple[Vec3, Vec3, Vec3]


class CarriedPayload(NamedTuple):
    """The payload on one segment.

    Attributes:
        name: the payload's name in the scenario.
        mass_start, mass_end: kg at the segment start and end; in between the mass changes
            linearly in the path parameter (in time for a dwell).
        com: centre of mass in the TCP frame, m.
        inertia: rotational inertia about the centre of mass in TCP axes at `mass_start`,
            kg m^2 (3x3, rows); it scales with the mass along the segment.
    """

    name: str
    mass_start: float
    mass_end: float
    com: Vec3
    inertia: Matrix3

    def mass_at(self, s: float) -> float:
        """Mass (kg) at path parameter s in [0, 1]."""
        s = min(max(s, 0.0), 1.0)
        return self.mass_start + s * (self.mass_end - self.mass_start)

    def inertia_at(self, s: float) -> np.ndarray:
        """3x3 inertia (kg m^2) at path parameter s: same shape, scaled with the mass."""
        return np.array(self.inertia) * (self.mass_at(s) / self.mass_start)

    def at(self, s: float = 0.0) -> "Payload":
        """The payload at path parameter s as a ``forgepath.robots.Payload`` (TCP frame)."""
        from ..robots import Payload

        return Payload(mass=self.mass_at(s), com=self.com, inertia=self.inertia_at(s))


def reference_inertia(scenario: "Scenario", name: str) -> np.ndarray:
    """The payload's inertia at its written mass (robots.Payload's default if not written)."""
    from ..robots import Payload

    spec = scenario.payloads[name]
    if spec.inertia is not None:
        return np.array(spec.inertia)
    return np.array(Payload(mass=spec.mass, com=spec.com).inertia)


def carried_payloads(scenario: "Scenario") -> tuple[CarriedPayload | None, ...]:
    """The payload carried on every segment of `scenario`.

    Raises:
        ScenarioError: at the offending key, for unknown payload names, detaching what is not
            carried, attaching while carrying, or changing the mass of what is not carried.
    """
    masses = {name: spec.mass for name, spec in scenario.payloads.items()}

    def known(name: str, where: tuple) -> str:
        if name not in scenario.payloads:
            defined = ", ".join(scenario.payloads) or "none defined"
            raise scenario.error_at_key(where, f"unknown payload '{name}' (payloads: {defined})")
        return name

    carried = None
    if scenario.start.payload is not None:
        carried = known(scenario.start.payload, ("start", "payload"))
    result: list[CarriedPayload | None] = []
    for i, segment in enumerate(scenario.segments):
        if segment.detach is not None:
            known(segment.detach, ("segments", i, "detach"))
            if carried != segment.detach:
                holding = f"carrying '{carried}'" if carried else "carrying nothing"
                raise scenario.error_at(i, f"cannot detach '{segment.detach}': it is not carried ({holding})", "detach")
            carried = None
        if segment.attach is not None:
            known(segment.attach, ("segments", i, "attach"))
            if carried is not None:
                raise scenario.error_at(
                    i, f"cannot attach '{segment.attach}' while carrying '{carried}' (detach it first)", "attach"
                )
            carried = segment.attach
        change = segment.payload_change
        if change is not None:
            known(change.payload, ("segments", i, "payload_change", "payload"))
            if change.payload != carried:
                holding = f"carrying '{carried}'" if carried else "carrying nothing"
                raise scenario.error_at(
                    i, f"payload_change of '{change.payload}', which is not carried ({holding})", "payload_change"
                )
        if carried is None:
            result.append(None)
            continue
        spec = scenario.payloads[carried]
        mass_start = masses[carried]
        mass_end = change.mass_to if change is not None else mass_start
        inertia = reference_inertia(scenario, carried) * (mass_start / spec.mass)
        result.append(
            CarriedPayload(
                name=carried,
                mass_start=mass_start,
                mass_end=mass_end,
                com=spec.com,
                inertia=tuple(tuple(float(c) for c in row) for row in inertia),  # type: ignore[arg-type]
            )
        )
        masses[carried] = mass_end
    return tuple(result)
