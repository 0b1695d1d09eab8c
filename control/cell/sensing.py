"""What the controller cabinet reads: the cell's true sensor values with noise and delay.

The simulation loop (control/simulation/loop_c/fp_loop.c) adds zero-mean Gaussian noise
(seeded, so runs are reproducible) to each sample and delays the samples by a whole number
of control periods, as a fieldbus that delivers last cycle's encoder and F/T data. Sensor
faults (``forgepath.control.faults``) act between the two: on the noisy sample, before the
delay, which they can lengthen.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class SensorNoise:
    """Standard deviations of the measurement noise (Gaussian, zero mean, independent).

    Attributes:
        q: joint positions, rad.
        qd: joint velocities, rad/s.
        force: F/T sensor force components, N.
        torque: F/T sensor torque components, N m.
    """

    q: float = 0.0
    qd: float = 0.0
    force: float = 0.0
    torque: float = 0.0

    def __post_init__(self) -> None:
        for name in ("q", "qd", "force", "torque"):
            value = getattr(self, name)
            if not (np.isfinite(value) and value >= 0.0):
                raise ValueError(f"noise standard deviation '{name}' must be finite and >= 0, got {value}")

    def std_vector(self, n: int) -> np.ndarray:
        """The standard deviations of one sample of `n` joints, [q (n), qd (n), wrench (6)];
        each sample draws 2 n + 6 standard normals (all of them, even for a zero deviation,
        so that one channel's noise does not depend on whether another is noisy)."""
        return np.concatenate((np.full(n, self.q), np.full(n, self.qd), np.repeat([self.force, self.torque], 3)))
