"""Faults injected into a simulated run: plain values, and the injector that applies them.

    from forgepath.control.faults import FTFreeze, SurfaceRemoved
    log = run(cell, controller, reference, 4.0, faults=[SurfaceRemoved(surface="workpiece", at=2.0),
                                                      FTFreeze(at=1.0, duration=0.5)])

Families (one file each), SI units:

- surface (:mod:`.surface`): :class:`SurfaceRemoved`, :class:`SurfaceMoved`,
  :class:`StiffnessChange`;
- sensors (:mod:`.sensor`): :class:`FTDropout`, :class:`FTFreeze`, :class:`FTBiasDrift`,
  :class:`EncoderNoiseBurst`, :class:`EncoderJump`, :class:`ExtraDelay`;
- payload (:mod:`.payload`): :class:`PayloadDrop`, :class:`PayloadSlip`;
- obstacle (:mod:`.obstacle`): :class:`UnplannedObstacle` (the cell must be built with it);
- the cell's safety input (:mod:`.stop_request`): :class:`StopRequest` (a protective stop asked for).

Each is a frozen dataclass with ``kind``, ``at`` (s) and, for windowed faults, ``duration``
(s, None: until the end); :class:`FaultInjector` holds a run's fault state.
"""

from forgepath.control.faults.injector import FAULT_STREAM, FaultInjector
from forgepath.control.faults.obstacle import OBSTACLE_SHAPES, UnplannedObstacle
from forgepath.control.faults.payload import PayloadDrop, PayloadSlip
from forgepath.control.faults.sensor import (
    FT_DROPOUT_VALUES,
    EncoderJump,
    EncoderNoiseBurst,
    ExtraDelay,
    FTBiasDrift,
    FTDropout,
    FTFreeze,
)
from forgepath.control.faults.stop_request import StopRequest
from forgepath.control.faults.surface import StiffnessChange, SurfaceMoved, SurfaceRemoved
from forgepath.control.faults.window import Fault, WindowedFault

FAULT_TYPES = {
    cls.__dataclass_fields__["kind"].default: cls
    for cls in (SurfaceRemoved, SurfaceMoved, StiffnessChange, FTDropout, FTFreeze, FTBiasDrift, EncoderNoiseBurst,
                EncoderJump, ExtraDelay, PayloadDrop, PayloadSlip, UnplannedObstacle, StopRequest)
}  # fmt: skip
"""Fault classes by ``kind``."""


def describe(fault: Fault) -> dict:
    """A fault as plain JSON-ready values: kind, at (s), end (s, None: the end of the run), parameters."""
    end = fault.end
    return {"kind": fault.kind, "at": fault.at, "end": None if end == float("inf") else end, **fault.parameters()}


__all__ = [
    "FAULT_STREAM", "FAULT_TYPES", "FT_DROPOUT_VALUES", "OBSTACLE_SHAPES", "EncoderJump", "EncoderNoiseBurst",
    "ExtraDelay", "FTBiasDrift", "FTDropout", "FTFreeze", "Fault", "FaultInjector", "PayloadDrop", "PayloadSlip",
    "StiffnessChange", "StopRequest", "SurfaceMoved", "SurfaceRemoved", "UnplannedObstacle", "WindowedFault", "describe",
]  # fmt: skip
