"""What the hybrid controller reads off its sensors each control step, in one compiled call.

From the joint and wrist readings of this step and those of the previous one follow:

1. the joint acceleration differentiated from the velocity readings, a = (qd - qd0) / dt, and
   its first-order low-pass filtered value (HybridSettings.acceleration_filter_time);
2. the tool measurement at it (control/contact_force.py): TCP pose and twist, the payload
   regressor, the wrist wrench in the tool frame, the payload-compensated contact force;
3. the disturbance observer's next estimate (control/disturbance_observer.py) from the
   previous sample and the torque applied since.

They are one CasADi function, ``sensor_readout``, that calls ``tool_measurement`` and
``observer_update`` on shared symbols (their expressions inlined), compiled once: one call a
step instead of three evaluations with a dozen numpy operations between them. The exported C
controller calls the two functions one after the other on the same expressions, so both get
the same numbers to the bit (tests/test_export_c.py).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import NamedTuple

import casadi
import numpy as np

from forgepath.robots import Robot

from .compiled_function import bind_buffers, compiled, output_arrays
from .contact_force import ToolMeasurement, tool_measurement_function
from .disturbance_observer import ObserverSettings, observer_update_function
from .model_terms import PAYLOAD_SIZE


class Readout(NamedTuple):
    """One step's readout.

    Attributes:
        tool: the tool measurement (views of the readout's buffers, valid until the next step).
        qdd: joint acceleration from the velocity readings, rad/s^2 (zeros on a first step).
        qdd_filtered: the same, low-pass filtered.
        disturbance: the observer's estimate of tau - tau_model, N m (a new array whenever it
            changes, never edited afterwards).
    """

    tool: ToolMeasurement
    qdd: np.ndarray
    qdd_filtered: np.ndarray
    disturbance: np.ndarray


def sensor_readout_function(measurement: casadi.Function, observer: casadi.Function, n: int) -> casadi.Function:
    """casadi.Function ``sensor_readout(q, v, wrench, payload, q0, v0, wrench0, dt, gain,
    a_filtered0, tau, estimate)`` -> (a, a_filtered, the tool measurement's six outputs,
    estimate_next): a = (v - v0) / dt, a_filtered = a_filtered0 + gain (a - a_filtered0), the
    measurement at (q, v, a, a_filtered, wrench, payload) and the observer's update from the
    previous sample (q0, v0, wrench0)."""
    q, v, q0, v0 = (casadi.SX.sym(name, n) for name in ("q", "v", "q0", "v0"))
    wrench, wrench0 = casadi.SX.sym("wrench", 6), casadi.SX.sym("wrench0", 6)
    payload = casadi.SX.sym("payload", PAYLOAD_SIZE)
    dt, gain = casadi.SX.sym("dt"), casadi.SX.sym("gain")
    a_filtered0, tau, estimate = (casadi.SX.sym(name, n) for name in ("a_filtered0", "tau", "estimate"))
    # written as the controller's C export computes them (bit-identical)
    a = (v - v0) / dt
    a_filtered = a_filtered0 + gain * (a - a_filtered0)
    tool = measurement(q, v, a, a_filtered, wrench, payload)
    estimate_next = observer(q0, v0, wrench0, v, dt, tau, estimate)
    inputs = [q, v, wrench, payload, q0, v0, wrench0, dt, gain, a_filtered0, tau, estimate]
    names = ["q", "v", "wrench", "payload", "q0", "v0", "wrench0", "dt", "gain", "a_filtered0", "tau", "estimate"]
    return casadi.Function("sensor_readout", inputs, [a, a_filtered, *tool, estimate_next], names,
                           ["a", "a_filtered", *measurement.name_out(), "estimate_next"])  # fmt: skip


class SensorReadout:
    """Evaluates ``sensor_readout`` each step (state: the previous sample, the filtered
    acceleration, the observer's estimate).

    Args:
        robot: the model the controller runs on.
        torque_max: joint torque limits, N m (n,); the observer's estimate is bounded by a
            fraction of them (ObserverSettings.limit_fraction).
        observer: the disturbance observer's settings.
        acceleration_filter_time: s, time constant of the acceleration's low-pass filter.
        state: the arrays (q, qd, wrench) the caller writes each step's readings into before
            ``update`` (read in place, not copied).
        compile: evaluate it compiled to C (cached).

    ``measurement_function`` and ``observer_function`` are the two functions it is made of
    (what the C export contains).
    """

    def __init__(self, robot: Robot, torque_max: np.ndarray, observer: ObserverSettings,
                 acceleration_filter_time: float, state: Sequence[np.ndarray], compile: bool = True):  # fmt: skip
        n = robot.nq
        self.n = n
        self.observer_settings = observer
        self.acceleration_filter_time = float(acceleration_filter_time)
        bound = observer.limit_fraction * np.asarray(torque_max, dtype=float)
        self.measurement_function = tool_measurement_function(robot)
        self.observer_function = observer_update_function(robot, observer.filter_time, bound)
        self.symbolic = sensor_readout_function(self.measurement_function, self.observer_function, n)
        self.function = compiled(self.symbolic) if compile else self.symbolic
        self._q, self._qd, self._wrench = state
        # the previous sample (q0, v0, wrench0), then dt, the filter gain, the previous filtered
        # acceleration, the torque applied since and the estimate
        self._previous = (np.zeros(n), np.zeros(n), np.zeros(6))
        self._payload, self._dt, self._gain = np.zeros(PAYLOAD_SIZE), np.zeros(1), np.zeros(1)
        self._filtered_previous, self._tau, self._estimate_in = np.zeros(n), np.zeros(n), np.zeros(n)
        inputs = [self._q, self._qd, self._wrench, self._payload, *self._previous, self._dt, self._gain,
                  self._filtered_previous, self._tau, self._estimate_in]  # fmt: skip
        self._outputs = output_arrays(self.symbolic)
        self._buffer, self._trigger = bind_buffers(self.function, inputs, self._outputs)
        o = self._outputs
        # views of the output buffers, the same every step (matrices come column-major: their
        # transposes are the numpy matrices)
        self._tool = ToolMeasurement(o[2], o[3].T, o[4], o[5].T, o[6], o[7])
        self.reset()

    def reset(self) -> None:
        """Forget the previous sample, the filtered acceleration and the estimate."""
        self._previous_t: float | None = None
        self._filtered_previous[:] = 0.0
        self.estimate = np.zeros(self.n)

    def update(self, t: float, payload: np.ndarray, tau_applied: np.ndarray | None) -> Readout:
        """The readout at time t (s) for the readings now in the state arrays, the assumed
        `payload` (10 parameters, tool frame) and the torque applied since the previous step
        (N m; None: unknown, the observer is not updated)."""
        q0, v0, wrench0 = self._previous
        fresh = self._previous_t is not None and t > self._previous_t
        if fresh:
            dt = t - self._previous_t
            self._dt[0] = dt
            self._gain[0] = dt / (self.acceleration_filter_time + dt)
        else:  # no earlier sample (or the same instant again): zero acceleration, filter held
            v0[:] = self._qd
            self._dt[0] = 1.0
            self._gain[0] = 0.0
        self._payload[:] = payload
        observe = fresh and tau_applied is not None and self.observer_settings.enabled
        if observe:
            self._tau[:] = tau_applied
            self._estimate_in[:] = self.estimate
        self._trigger()
        o = self._outputs
        self._filtered_previous[:] = o[1]
        if observe and math.isfinite(o[8].sum()):  # a NaN or inf anywhere makes the sum non-finite
            self.estimate = o[8].copy()
        self._previous_t = t
        q0[:], v0[:], wrench0[:] = self._q, self._qd, self._wrench
        return Readout(self._tool, o[0], o[1], self.estimate)
