"""FaultInjector: applies a run's faults to the simulated cell and to the measurements.

The closed loop (:func:`forgepath.control.simulation.loop.run`) calls it at these points of a
control step k (t = k control_dt), at the steps ``python_steps()`` names (the loop runs in C and
calls Python only there):

    payloads = injector.true_payloads(times, planned)   once, before the loop: what is really
                                                        carried (the controller keeps the plan's)
    injector.on_cell(k, t)          before the sensors are computed: surfaces moved, removed,
                                    stiffer; obstacles appearing; a regional stiffness change's
                                    region test
    injector.on_sensed(k)           after mj_forward: contact forces on unplanned obstacles
    injector.on_measurement(m)      on the sample, after the sensor noise, and
    injector.extra_delay(t)         the transport delay it adds

Which faults are active at each step (``active``, the log's ``fault_active``) is known from
their windows before the run, but for a regional stiffness change, whose region ``on_cell``
tests against the TCP.

Randomness (the encoder noise burst) is drawn from one generator per fault, seeded by
``SeedSequence(seed, spawn_key=(FAULT_STREAM, index))``: the same seed and faults give the
same log, and the faults' draws do not disturb the sensor noise's.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

import numpy as np

from forgepath.control.faults.obstacle import UnplannedObstacle
from forgepath.control.faults.payload import PayloadDrop, PayloadSlip
from forgepath.control.faults.sensor import EncoderJump, EncoderNoiseBurst, ExtraDelay, FTBiasDrift, FTDropout, FTFreeze
from forgepath.control.faults.stop_request import StopRequest
from forgepath.control.faults.surface import StiffnessChange, SurfaceMoved, SurfaceRemoved
from forgepath.control.faults.window import Fault

if TYPE_CHECKING:
    from forgepath.control.cell.cell import Cell
    from forgepath.control.cell.signals import Measurement

FAULT_STREAM = 0x46415554  # spawn-key tag of the faults' generators ("FAUT")

_CELL_FAULTS = (SurfaceRemoved, SurfaceMoved, StiffnessChange, UnplannedObstacle)
_SENSOR_FAULTS = (FTDropout, FTFreeze, FTBiasDrift, EncoderNoiseBurst, EncoderJump)


class FaultInjector:
    """The faults of one run and their state (last F/T sample, generators, the cell's changes).

    Args:
        faults: the fault values (``forgepath.control.faults``), in the order they are logged.
        cell: the simulated cell; surfaces and obstacles named by the faults must exist in it.
            Its fault state (surfaces, obstacles) is reset to nominal here.
        seed: the run's seed (``SimulationSettings.seed``).
        steps: control steps of the run (rows of the activity log).
        control_dt: s, the control period (step k is at k control_dt).

    Raises:
        ValueError: a fault names a surface, joint or obstacle the cell does not have.
    """

    def __init__(self, faults: Sequence[Fault], cell: "Cell", seed: int, steps: int, control_dt: float = 0.001):
        self.faults = tuple(faults)
        self.cell = cell
        for fault in self.faults:
            if not isinstance(fault, Fault):
                raise TypeError(f"not a fault value: {fault!r}")
            self._check(fault)
        self._rngs = [np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(FAULT_STREAM, i)))
                      for i in range(len(self.faults))]  # fmt: skip
        self._cell_faults = [(i, f) for i, f in enumerate(self.faults) if isinstance(f, _CELL_FAULTS)]
        self._sensor_faults = [(i, f) for i, f in enumerate(self.faults) if isinstance(f, _SENSOR_FAULTS)]
        self._delays = [(i, f) for i, f in enumerate(self.faults) if isinstance(f, ExtraDelay)]
        self.max_extra_delay = sum(f.samples for _, f in self._delays)
        self.has_obstacles = any(isinstance(f, UnplannedObstacle) for f in self.faults)
        times = (np.arange(steps) * control_dt).tolist()  # each k * control_dt, as on_cell gets it
        self.active = np.zeros((steps, len(self.faults)), dtype=bool)
        for i, fault in enumerate(self.faults):
            self.active[:, i] = np.fromiter(map(fault.active, times), dtype=bool, count=steps)
        self.obstacle_force = np.zeros(steps) if self.has_obstacles else None
        self._k = 0
        self._last_wrench: np.ndarray | None = None
        self._cell_state: dict[tuple, Any] = {}
        cell.reset_faults()

    def __bool__(self) -> bool:
        return bool(self.faults)

    def stop_requests(self) -> np.ndarray:
        """(steps,) bool: the steps at which a protective stop is asked for (a StopRequest's
        first active step); the loop calls the controller's ``request_stop()`` before them."""
        out = np.zeros(len(self.active), dtype=bool)
        for i, fault in enumerate(self.faults):
            if isinstance(fault, StopRequest) and self.active[:, i].any():
                out[int(np.argmax(self.active[:, i]))] = True
        return out

    def python_steps(self) -> tuple[np.ndarray, np.ndarray]:
        """The steps at which the faults need Python, each (steps,) bool: ``on_cell`` (the
        first step, where a cell fault's activity changes, and each step of a regional
        stiffness change's window and the one after it); ``on_sensed`` with
        ``on_measurement`` and ``extra_delay`` (the steps a sensor fault, an extra delay or
        an obstacle is active, and the one before each window: a freeze holds the sample
        taken before it). On the others the faults change nothing."""
        steps = len(self.active)
        cell, sensed = np.zeros(steps, dtype=bool), np.zeros(steps, dtype=bool)
        for i, fault in enumerate(self.faults):
            active = self.active[:, i]
            if isinstance(fault, _CELL_FAULTS):
                cell[:1] = True
                cell[1:] |= active[1:] != active[:-1]
                if isinstance(fault, StiffnessChange) and fault.center is not None:
                    cell |= active | np.concatenate(([False], active[:-1]))
            if isinstance(fault, (*_SENSOR_FAULTS, ExtraDelay, UnplannedObstacle)):
                sensed |= active | np.concatenate((active[1:], [False]))
        return cell, sensed

    def _check(self, fault: Fault) -> None:
        cell = self.cell
        surface = getattr(fault, "surface", None)
        if surface is not None and surface not in cell.surfaces:
            raise ValueError(
                f"{fault.kind}: no surface '{surface}' in the cell (surfaces: {', '.join(cell.surfaces) or 'none'})"
            )
        joints = [fault.joint] if isinstance(fault, EncoderJump) else list(getattr(fault, "joints", None) or [])
        for j in joints:
            if not 0 <= j < cell.nq:
                raise ValueError(f"{fault.kind}: joint index {j} out of range (0..{cell.nq - 1})")
        if isinstance(fault, UnplannedObstacle) and fault.name not in cell.obstacles:
            raise ValueError(f"unplanned obstacle '{fault.name}' is not in the cell: build it with "
                             "build_cell(..., obstacles=[...the UnplannedObstacle faults...])")  # fmt: skip

    # --- the physics ---------------------------------------------------------------------

    def payload_fault_starts(self, times: np.ndarray) -> np.ndarray:
        """(N,) bool: the first of `times` (s) at or after each payload drop or slip, the only
        rows where ``true_payloads`` changes what a constant program carries."""
        starts = np.zeros(len(times), dtype=bool)
        for fault in self.faults:
            if isinstance(fault, (PayloadDrop, PayloadSlip)):
                row = int(np.searchsorted(times, fault.at - 1e-12))
                if row < len(times):
                    starts[row] = True
        return starts

    def true_payloads(self, times: np.ndarray, planned: np.ndarray) -> np.ndarray:
        """(N, 10) payload parameters really carried at `times` (s), from the planned ones."""
        payloads = np.array(planned, dtype=float, copy=True)
        for fault in self.faults:
            if isinstance(fault, (PayloadDrop, PayloadSlip)):
                rows = times >= fault.at - 1e-12
                if rows.any():
                    payloads[rows] = fault.apply(payloads[rows])
        return payloads

    def on_cell(self, k: int, t: float) -> None:
        """Step k at time t, before the sensors: set the cell's faulted state (and a regional
        stiffness change's activity, which depends on where the TCP is)."""
        active = self.active[k]
        if not self._cell_faults:
            return
        cell = self.cell
        offsets: dict[str, np.ndarray] = {}
        present: dict[str, bool] = {}
        factors: dict[str, float] = {}
        tcp = None
        for i, fault in self._cell_faults:
            if isinstance(fault, SurfaceRemoved):
                if active[i]:
                    present[fault.surface] = False
            elif isinstance(fault, SurfaceMoved):
                if active[i]:
                    offsets[fault.surface] = offsets.get(fault.surface, np.zeros(3)) + fault.offset
            elif isinstance(fault, StiffnessChange):
                if active[i] and fault.center is not None:
                    if tcp is None:  # the TCP of the last physics step (one physics step old)
                        tcp = cell.data.site_xpos[cell.tool_site_id]
                    active[i] = fault.in_region(tcp, np.asarray(cell.surfaces[fault.surface].normal))
                if active[i]:
                    factors[fault.surface] = factors.get(fault.surface, 1.0) * fault.factor
            elif isinstance(fault, UnplannedObstacle):
                self._set(("obstacle", fault.name), bool(active[i]), cell.set_obstacle_present, fault.name)
        for name in {f.surface for _, f in self._cell_faults if hasattr(f, "surface")}:
            self._set(("present", name), present.get(name, True), cell.set_surface_present, name)
            self._set(("offset", name), tuple(offsets.get(name, np.zeros(3))), cell.set_surface_offset, name)
            self._set(("stiffness", name), factors.get(name, 1.0), cell.set_surface_stiffness_factor, name)

    def _set(self, key: tuple, value: Any, setter, name: str) -> None:
        """Call ``setter(name, value)`` when the value changes (and the first time)."""
        if self._cell_state.get(key, None) != value:
            setter(name, np.array(value) if isinstance(value, tuple) else value)
            self._cell_state[key] = value

    def on_sensed(self, k: int) -> None:
        """After mj_forward at step k: record the contact force on the unplanned obstacles."""
        self._k = k
        if self.obstacle_force is not None:
            self.obstacle_force[k] = self.cell.obstacle_force()

    # --- the measurement -----------------------------------------------------------------

    def on_measurement(self, m: "Measurement") -> "Measurement":
        """The sample the sensors deliver under the active sensor faults (after their noise)."""
        from forgepath.control.cell.signals import Measurement

        active = self.active[self._k]
        q, wrench = m.q, m.wrench
        frozen, dropout = False, None
        for i, fault in self._sensor_faults:
            if isinstance(fault, FTBiasDrift):
                if active[i]:
                    wrench = wrench + np.asarray(fault.rate) * fault.bias_at(m.t)
            elif not active[i]:
                continue
            elif isinstance(fault, EncoderJump):
                q = q.copy()
                q[fault.joint] += fault.offset
            elif isinstance(fault, EncoderNoiseBurst):
                draw = self._rngs[i].standard_normal(len(q))  # drawn for all joints: same stream
                mask = np.ones(len(q), dtype=bool) if fault.joints is None else np.isin(np.arange(len(q)), fault.joints)
                q = q + fault.std * draw * mask
            elif isinstance(fault, FTFreeze):
                frozen = True
            elif isinstance(fault, FTDropout):
                dropout = fault.value
        if frozen and self._last_wrench is not None:
            wrench = self._last_wrench
        else:
            self._last_wrench = np.array(wrench, dtype=float, copy=True)
        if dropout is not None:
            wrench = np.full(6, np.nan) if dropout == "nan" else np.zeros(6)
        if q is m.q and wrench is m.wrench:
            return m
        return Measurement(m.t, q, m.qd, np.array(wrench, dtype=float, copy=True))

    def extra_delay(self, t: float) -> int:
        """Control periods of delay added at time t (s)."""
        return sum(f.samples for i, f in self._delays if self.active[self._k, i])

    # --- the record ----------------------------------------------------------------------

    def arrays(self, rows: int) -> dict[str, np.ndarray]:
        """Log entries: ``fault_active`` (rows, F) bool and, with obstacles, ``obstacle_force_n``."""
        out = {"fault_active": self.active[:rows]}
        if self.obstacle_force is not None:
            out["obstacle_force_n"] = self.obstacle_force[:rows]
        return out
