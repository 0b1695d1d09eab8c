"""Controller gains as small frozen values, and reading them from an options dict.

The hybrid controller's gains are those of the paper's linear outer loops: with feedback
linearization (eq. 8-9) every task coordinate obeys e'' + kv e' + kp e = 0 (eq. 13 for
positions, eq. 20 for forces), so a gain pair is best chosen as a natural frequency and a
damping ratio: kp = w^2, kv = 2 zeta w.
"""

from __future__ import annotations

import dataclasses
import functools
import math
from dataclasses import dataclass, field
from typing import Any, Mapping, TypeVar

import numpy as np

from forgepath.control.hybrid.force_loop import GAIN_MARGIN, max_bandwidth
from forgepath.control.registry import ControllerOptionError


@functools.cache
def default_force_bandwidth_max() -> float:
    """The force schedule's default cap, rad/s: 1 kHz, one period of delay, gain margin 2
    (213 rad/s); computed on first use (a bisection, 8 ms), not at import."""
    return max_bandwidth(1e-3, delay=1) / GAIN_MARGIN


@dataclass(frozen=True)
class PdGains:
    """Gains of one second-order error loop e'' + kv e' + kp e = 0.

    Attributes:
        kp: stiffness gain, 1/s^2.
        kv: damping gain, 1/s.
    """

    kp: float
    kv: float

    def __post_init__(self) -> None:
        if not (self.kp >= 0.0 and self.kv >= 0.0):
            raise ValueError(f"gains must be >= 0, got kp={self.kp}, kv={self.kv}")

    @classmethod
    def critically_damped(cls, natural_frequency: float, damping_ratio: float = 1.0) -> "PdGains":
        """kp = w^2, kv = 2 zeta w for a natural frequency w (rad/s) and damping ratio zeta."""
        return cls(kp=natural_frequency**2, kv=2.0 * damping_ratio * natural_frequency)

    @property
    def natural_frequency(self) -> float:
        """sqrt(kp), rad/s."""
        return math.sqrt(self.kp)

    @property
    def damping_ratio(self) -> float:
        """kv / (2 sqrt(kp)); inf for kp = 0."""
        return self.kv / (2.0 * math.sqrt(self.kp)) if self.kp > 0 else math.inf


@dataclass(frozen=True)
class TaskWeights:
    """QP weights of the tasks (cost = sum of weight * squared acceleration residual).

    The four weights only matter when the tasks cannot all be met (torque or joint limits
    active, or near a singularity): the 6 Cartesian rows are then traded off in these ratios.
    The posture weight is small so that the posture only uses what the Cartesian tasks leave
    free (a soft null space), while keeping the QP strictly convex near singularities.
    """

    tangential: float = 1.0
    normal: float = 1.0
    orientation: float = 1.0
    posture: float = 1e-4


@dataclass(frozen=True)
class HybridGains:
    """Outer-loop gains of the hybrid position/force controller (paper eq. 12 and 19).

    Attributes:
        translation: tangential (and in free motion all) tool position loop, eq. 12-13.
        orientation: tool orientation loop on the SO(3) log error.
        force: normal force loop, eq. 19-20 (kp in 1/s^2, kv in 1/s acting on force errors).
        force_integral: integral gain on the force error, 1/s^3 (0: the paper's PD law; a
            positive value removes the steady error a model error leaves, ki < kp kv).
        posture: joint posture loop of the (soft) null-space task.
        weights: QP weights of the tasks.
        force_schedule: on entering each contact, raise the force loop's bandwidth from
            `force`'s to the contact's natural frequency sqrt(k_e / m_eff) (m_eff the arm's
            effective mass along the normal there), kp and kv and the integral gain with it,
            at most to `force_bandwidth_max` (control/hybrid/force_loop.py, docs/force_control.md).
        force_bandwidth_max: rad/s, the schedule's cap: the largest bandwidth of the sampled
            loop at 1 kHz with one period of measurement delay, over a gain margin of 2.
        applied_force_integral: 1/s, on a contact stiffer than that cap can follow
            (k_e > m_eff force_bandwidth_max^2, with the schedule on) the arm applies the
            commanded force plus a gain times the force error's integral, instead of
            moving into the spring to produce it (docs/force_control.md): this gain at the
            cap, raised with the contact's natural frequency (times sqrt(k_e / m_eff) /
            force_bandwidth_max) up to force_bandwidth_max / 3.
        payload_gain_margin: with the schedule on, the bandwidth also stays within
            w_p / sqrt(this), w_p = sqrt(k_e / m_p) the payload's own frequency on the contact
            (m_p the payload's mass, as estimated, beyond the wrist sensor): pressing, the
            reading carries the payload's inertia at the sampling rate, a loop gain (w / w_p)^2
            (control/hybrid/force_loop.py, docs/force_control.md); 0: no such limit.
    """

    translation: PdGains = field(default_factory=lambda: PdGains.critically_damped(20.0))
    orientation: PdGains = field(default_factory=lambda: PdGains.critically_damped(20.0))
    force: PdGains = field(default_factory=lambda: PdGains.critically_damped(40.0))
    force_integral: float = 0.0
    posture: PdGains = field(default_factory=lambda: PdGains.critically_damped(10.0))
    weights: TaskWeights = field(default_factory=TaskWeights)
    force_schedule: bool = True
    force_bandwidth_max: float = field(default_factory=default_force_bandwidth_max)
    applied_force_integral: float = 20.0
    payload_gain_margin: float = 1.0


def _joint_vector(value: Any, name: str) -> tuple[float, ...]:
    array = np.atleast_1d(np.asarray(value, dtype=float))
    if array.ndim != 1 or not np.all(np.isfinite(array)) or np.any(array < 0):
        raise ValueError(f"{name} must be finite values >= 0, one per joint, got {value!r}")
    return tuple(float(x) for x in array)


@dataclass(frozen=True)
class JointPdGains:
    """Per-joint PD gains of a joint-space loop qdd_e + kv qd_e + kp q_e = 0 (1/s^2, 1/s)."""

    kp: tuple[float, ...]
    kv: tuple[float, ...]

    def __post_init__(self) -> None:
        object.__setattr__(self, "kp", _joint_vector(self.kp, "kp"))
        object.__setattr__(self, "kv", _joint_vector(self.kv, "kv"))
        if len(self.kp) != len(self.kv):
            raise ValueError("kp and kv need one entry per joint each")

    @classmethod
    def uniform(cls, n: int, natural_frequency: float, damping_ratio: float = 1.0) -> "JointPdGains":
        pd = PdGains.critically_damped(natural_frequency, damping_ratio)
        return cls(kp=(pd.kp,) * n, kv=(pd.kv,) * n)


@dataclass(frozen=True)
class PidGains:
    """Independent joint PID gains, tau_i = kp e + ki int(e) + kd de/dt (N m/rad, N m/(rad s),
    N m s/rad), one entry per joint."""

    kp: tuple[float, ...]
    ki: tuple[float, ...]
    kd: tuple[float, ...]

    def __post_init__(self) -> None:
        for name in ("kp", "ki", "kd"):
            object.__setattr__(self, name, _joint_vector(getattr(self, name), name))
        if not len(self.kp) == len(self.ki) == len(self.kd):
            raise ValueError("kp, ki and kd need one entry per joint each")

    @classmethod
    def from_inertia(
        cls, inertia: np.ndarray, bandwidth: float = 20.0, damping_ratio: float = 1.0, integral_ratio: float = 0.2
    ) -> "PidGains":
        """Gains that give each joint, seen as an inertia I_i (kg m^2) alone, the closed loop of
        a critically damped PD at `bandwidth` (rad/s), with an integral action whose corner is
        `integral_ratio` of the bandwidth (slow enough not to destabilise it)."""
        inertia = np.asarray(inertia, dtype=float)
        kp = inertia * bandwidth**2
        kd = inertia * 2.0 * damping_ratio * bandwidth
        ki = kp * integral_ratio * bandwidth
        return cls(kp=tuple(kp), ki=tuple(ki), kd=tuple(kd))


T = TypeVar("T")


def replace_from_options(value: T, options: Mapping[str, Any] | None, where: str = "") -> T:
    """`value` (a frozen dataclass) with the fields named in `options` replaced, recursively:
    a dict for a dataclass field updates that field's own fields, a pair (w, zeta) or a dict
    {"natural_frequency": w, "damping_ratio": zeta} sets a PdGains, and lists set tuples.

    Every setting is a physical quantity >= 0 (a time, force, gain, fraction or count) or a
    switch, so a new value must be of its default's kind: true or false for a switch, a whole
    number >= 0 for a count, a finite number >= 0 otherwise (a list of them for a tuple).

    Raises:
        ControllerOptionError (a ValueError): an unknown key, or a value not of its setting's
            kind, naming the option's path (`where` + key).
    """
    if not options:
        return value
    if not isinstance(options, Mapping):
        raise ControllerOptionError(f"{where.rstrip('.') or 'the options'} is a group of options, not {options!r}")
    known = {f.name: f for f in dataclasses.fields(value)}  # type: ignore[arg-type]
    unknown = sorted(set(options) - set(known))
    if unknown:
        raise ControllerOptionError(f"unknown option(s) {unknown} for {type(value).__name__}; known: {sorted(known)}")
    changes = {}
    for key, new in options.items():
        old, path = getattr(value, key), f"{where}{key}"
        try:
            if isinstance(old, PdGains) and isinstance(new, Mapping) and "natural_frequency" in new:
                changes[key] = PdGains.critically_damped(_quantity(new["natural_frequency"], path),
                                                         _quantity(new.get("damping_ratio", 1.0), path))  # fmt: skip
            elif isinstance(old, PdGains) and isinstance(new, (tuple, list)) and len(new) == 2:
                changes[key] = PdGains.critically_damped(_quantity(new[0], path), _quantity(new[1], path))
            elif dataclasses.is_dataclass(old):
                changes[key] = replace_from_options(old, new, f"{path}.")
            else:
                changes[key] = _setting(old, new, path)
        except ControllerOptionError:
            raise
        except (TypeError, ValueError) as exc:  # a dataclass's own check (PdGains: gains >= 0)
            raise ControllerOptionError(f"{path}: {exc}") from None
    return dataclasses.replace(value, **changes)  # type: ignore[type-var]


def _quantity(new: Any, path: str) -> float:
    if isinstance(new, bool) or not isinstance(new, (int, float, np.number)) or not (math.isfinite(new) and new >= 0):
        raise ControllerOptionError(f"{path} is a finite number >= 0, got {new!r}")
    return float(new)


def _setting(old: Any, new: Any, path: str) -> Any:
    """`new` as the setting whose default is `old` takes it (see replace_from_options)."""
    if isinstance(old, bool):
        if not isinstance(new, (bool, np.bool_)):
            raise ControllerOptionError(f"{path} is true or false, got {new!r}")
        return bool(new)
    if isinstance(old, int):
        if isinstance(new, float) and new.is_integer():
            new = int(new)
        if isinstance(new, bool) or not isinstance(new, (int, np.integer)) or new < 0:
            raise ControllerOptionError(f"{path} is a whole number >= 0, got {new!r}")
        return int(new)
    if isinstance(old, tuple):
        if not isinstance(new, (tuple, list, np.ndarray)):
            raise ControllerOptionError(f"{path} is a list of {len(old)} numbers, got {new!r}")
        return tuple(_quantity(x, path) for x in new)
    return _quantity(new, path)  # a float, or None (unset: the setting's own default)
