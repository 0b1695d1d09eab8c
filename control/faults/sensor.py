"""Faults of what the controller reads: the wrist F/T sensor, the encoders, the fieldbus delay.

They act on the measurement after the sensor noise and before the transport delay: a frozen
sensor repeats its last (noisy) sample, a delayed one arrives late with everything else.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from forgepath.control.faults.window import TIME_TOLERANCE, WindowedFault

FT_DROPOUT_VALUES = ("nan", "zero")


@dataclass(frozen=True, kw_only=True)
class FTDropout(WindowedFault):
    """The F/T sensor delivers no data over the window.

    Real sensors flag it (a status word, e.g. a NetFT's RDT status bit) and the driver hands
    the controller either an invalid sample or a zero-filled one; `value` says which:

    - ``"nan"`` (default): all 6 components are NaN (a driver marking the sample invalid);
    - ``"zero"``: all 6 are 0 N / 0 N m (a fieldbus zero-filling a missing process image).

    Attributes:
        at, duration: s, the window (duration None: until the end).
        value: "nan" or "zero".
    """

    kind: str = field(init=False, default="ft_dropout", repr=False)
    value: str = "nan"

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.value not in FT_DROPOUT_VALUES:
            raise ValueError(f"value must be one of {', '.join(FT_DROPOUT_VALUES)}, got {self.value!r}")


@dataclass(frozen=True, kw_only=True)
class FTFreeze(WindowedFault):
    """The F/T sensor repeats its last reading from before the window, all through it (a hung
    sensor whose driver keeps the last good sample).

    Attributes:
        at, duration: s, the window.
    """

    kind: str = field(init=False, default="ft_freeze", repr=False)


@dataclass(frozen=True, kw_only=True)
class FTBiasDrift(WindowedFault):
    """An F/T bias growing linearly: bias = rate (t - at) over the window, in the sensor frame;
    after the window it stays at what it reached (a thermal drift does not undo itself).

    Attributes:
        rate: (6,) [force N/s (x, y, z), torque N m/s (x, y, z)], sensor frame.
        at, duration: s, the window over which it drifts.
    """

    kind: str = field(init=False, default="ft_bias_drift", repr=False)
    rate: tuple[float, float, float, float, float, float]

    def __post_init__(self) -> None:
        super().__post_init__()
        rate = tuple(float(v) for v in self.rate)
        if len(rate) != 6 or not all(math.isfinite(v) for v in rate):
            raise ValueError(f"rate must be 6 finite values (N/s, N m/s), got {self.rate}")
        object.__setattr__(self, "rate", rate)

    def active(self, t: float) -> bool:
        return t >= self.at - TIME_TOLERANCE  # drifting in the window, then the bias stays

    def bias_at(self, t: float) -> float:
        """s of drift accumulated at `t` (multiply by `rate`)."""
        return max(0.0, min(t, self.end) - self.at)


@dataclass(frozen=True, kw_only=True)
class EncoderNoiseBurst(WindowedFault):
    """Extra Gaussian encoder noise (EMI on the encoder lines) over the window, seeded per run.

    Attributes:
        std: rad, standard deviation added to the joint positions.
        joints: 0-based joint indices affected; None: all joints.
        at, duration: s, the window.
    """

    kind: str = field(init=False, default="encoder_noise_burst", repr=False)
    std: float
    joints: tuple[int, ...] | None = None

    def __post_init__(self) -> None:
        super().__post_init__()
        if not (math.isfinite(self.std) and self.std > 0.0):
            raise ValueError(f"std must be a finite angle > 0 rad, got {self.std}")
        if self.joints is not None:
            object.__setattr__(self, "joints", tuple(int(j) for j in self.joints))


@dataclass(frozen=True, kw_only=True)
class EncoderJump(WindowedFault):
    """A step offset on one joint's encoder reading (a lost count, a slipped encoder).

    Attributes:
        joint: 0-based joint index.
        offset: rad, added to that joint's measured position.
        at, duration: s, from when and for how long (None: for good).
    """

    kind: str = field(init=False, default="encoder_jump", repr=False)
    joint: int
    offset: float

    def __post_init__(self) -> None:
        super().__post_init__()
        if int(self.joint) != self.joint or self.joint < 0:
            raise ValueError(f"joint must be a 0-based joint index, got {self.joint}")
        if not math.isfinite(self.offset):
            raise ValueError(f"offset must be a finite angle (rad), got {self.offset}")


@dataclass(frozen=True, kw_only=True)
class ExtraDelay(WindowedFault):
    """More measurement delay: the controller gets samples `samples` control periods older
    than the settings' ``delay_samples`` over the window (a congested fieldbus). At the start
    the controller sees older samples again; at the end it skips to the current ones.

    Attributes:
        samples: extra control periods of delay, >= 1.
        at, duration: s, the window.
    """

    kind: str = field(init=False, default="extra_delay", repr=False)
    samples: int

    def __post_init__(self) -> None:
        super().__post_init__()
        if int(self.samples) != self.samples or self.samples < 1:
            raise ValueError(f"samples must be a whole number >= 1, got {self.samples}")
        object.__setattr__(self, "samples", int(self.samples))
