"""What the controller cabinet reads: the cell's true sensor values with noise and delay.

A :class:`MeasurementChannel` sits between the simulated sensors and the controller. It adds
zero-mean Gaussian noise (seeded, so runs are reproducible) and delays the samples by a whole
number of control periods, as a fieldbus that delivers last cycle's encoder and F/T data.
Sensor faults (``forgepath.control.faults``) act between the two: on the noisy sample, before
the delay, which they can lengthen.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass

import numpy as np

from forgepath.control.cell.signals import Measurement

NOISE_BLOCK = 1000  # samples of noise drawn at once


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


class MeasurementChannel:
    """Noisy, delayed view of the true measurements, one sample per control period.

    Args:
        noise: noise standard deviations.
        delay_samples: how many control periods old the delivered sample is (0: current).
            Until that many samples exist, the oldest one is delivered.
        seed: seed of the noise generator.
        faults: optional fault injector (``forgepath.control.faults.FaultInjector``): its
            ``on_measurement(sample)`` changes each noisy sample (F/T dropout, freeze, drift,
            encoder faults), its ``extra_delay(t)`` adds periods of delay (at most
            ``max_extra_delay``).
    """

    def __init__(self, noise: SensorNoise, delay_samples: int, seed: int, faults=None):
        if delay_samples < 0:
            raise ValueError(f"delay_samples must be >= 0, got {delay_samples}")
        self.noise = noise
        self.delay_samples = int(delay_samples)
        self._seed = seed
        self._faults = faults if faults else None  # an injector without faults: the plain channel
        self._extra = int(self._faults.max_extra_delay) if self._faults is not None else 0
        self._wrench_std = np.repeat([noise.force, noise.torque], 3)
        # Without noise a sample is delivered as it was taken: nothing drawn, nothing added
        # (~10 us a control period less in the closed loop).
        self._noiseless = noise.q == 0.0 and noise.qd == 0.0 and noise.force == 0.0 and noise.torque == 0.0
        self.reset()

    def reset(self) -> None:
        """Forget the buffered samples and restart the noise sequence from the seed."""
        self._rng = np.random.default_rng(self._seed)
        self._buffer: deque[Measurement] = deque(maxlen=self.delay_samples + 1 + self._extra)
        self._block = np.zeros((0, 0))
        self._row = 0

    def _noise_row(self, n: int) -> np.ndarray:
        """Standard normal draws for one sample: n for q, n for qd, 6 for the wrench. Drawn
        NOISE_BLOCK samples at a time (one generator call per sample costs ~3 us); always
        drawn, even for zero noise, so that one channel's noise does not depend on whether
        another is noisy (same seed: same q noise with or without F/T noise)."""
        if self._row >= len(self._block) or self._block.shape[1] != 2 * n + 6:
            self._block = self._rng.standard_normal((NOISE_BLOCK, 2 * n + 6))
            self._row = 0
        row = self._block[self._row]
        self._row += 1
        return row

    def _noisy(self, true: Measurement) -> Measurement:
        noise = self.noise
        n = len(true.q)
        z = self._noise_row(n)
        q = true.q + noise.q * z[:n]
        qd = true.qd + noise.qd * z[n : 2 * n]
        wrench = true.wrench + self._wrench_std * z[2 * n :]
        return Measurement(true.t, q, qd, wrench)

    def sample(self, true: Measurement) -> Measurement:
        """Take the sample `true` (time of sampling, true values) and return what the controller
        receives now: the noisy sample of `delay_samples` periods ago (its ``t`` is the time it
        was taken)."""
        sample = true if self._noiseless else self._noisy(true)
        if self._faults is None:
            self._buffer.append(sample)
            return self._buffer[0]
        self._buffer.append(self._faults.on_measurement(sample))
        delay = min(self.delay_samples + self._faults.extra_delay(true.t), len(self._buffer) - 1)
        return self._buffer[-1 - delay]

    # --- for a loop that runs the channel in C (control/simulation/loop_c) ----------------

    @property
    def noiseless(self) -> bool:
        return self._noiseless

    def noise_std(self, n: int) -> np.ndarray:
        """The standard deviations of one sample's noise, [q (n), qd (n), wrench (6)]."""
        return np.concatenate((np.full(n, self.noise.q), np.full(n, self.noise.qd), self._wrench_std))

    def take_noise(self, count: int, n: int) -> np.ndarray:
        """The standard normal draws of the next samples, as ``sample`` would take them: up to
        `count` rows (fewer at the end of a block), taken; :meth:`give_back_noise` returns
        what was not used."""
        if self._row >= len(self._block) or self._block.shape[1] != 2 * n + 6:
            self._noise_row(n)  # draws the next block, then the row is given back
            self._row -= 1
        rows = self._block[self._row : self._row + count]
        self._row += len(rows)
        return rows

    def give_back_noise(self, count: int) -> None:
        """The last `count` rows taken by :meth:`take_noise` were not used."""
        self._row -= count

    @property
    def held(self) -> list[Measurement]:
        """The samples held for the delay, oldest first."""
        return list(self._buffer)

    def hold(self, samples: list[Measurement]) -> None:
        """Hold `samples` (oldest first) instead, as if they had been taken through ``sample``."""
        self._buffer.clear()
        self._buffer.extend(samples)
