"""Guarded approach and bumpless switching between free motion and contact.

The normal direction of a contacted surface is in one of three phases:

    FREE      position control of all three tool directions (the plan's reference);
    APPROACH  the plan wants contact but the force reading shows none yet: the normal
              position target moves from where the tool is along -normal at
              ``approach_speed`` (a position ramp, tracked by the translation gains, so that
              a model error only makes the tool lag the ramp, not stall), so that it meets the
              surface at a speed whose impact the force loop can absorb;
    CONTACT   force control (eq. 19). The force command starts at the force measured when
              contact was detected and blends smoothly into the plan's force profile over
              ``handover_time`` (no step in the command, hence no kick).

Transitions:

    FREE -> APPROACH       the reference asks for contact and the reading is below detection.
    FREE -> CONTACT        the reference asks for contact and the reading already shows it; or
                           the tool touches the surface the next segment will press on before
                           the free segment ends (the surface is higher than planned, within
                           ``early_contact_distance``, the touch read for ``early_contact_time``):
                           the force then goes to the next segment's initial force instead of
                           growing with the position error.
    APPROACH -> CONTACT    the reading reaches ``detect_force``.
    CONTACT -> APPROACH    the reading drops below ``lost_force`` while the command is well
                           above detection (contact lost, e.g. past an edge).
    any -> FREE            the reference no longer asks for contact (and none is coming):
                           the normal position offset between tool and reference at that
                           instant is faded out over ``release_time`` (no jump in the
                           position error).

Impact: approaching at speed v onto a spring k_e, the force rises at k_e v. Detection at
f_detect stops the approach and the force loop (natural frequency w_f) brakes; for a
critically damped loop the overshoot above the command is at most about k_e v / (e w_f), e.g.
1e5 N/m * 0.01 m/s / (2.72 * 40 /s) = 9 N, well below half of a 150 N setpoint.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from .signals import ContactReference
from .tasks import NormalCommand


class ContactPhase(enum.IntEnum):
    FREE = 0
    APPROACH = 1
    CONTACT = 2


@dataclass(frozen=True)
class GuardedApproach:
    """Settings of the contact switch.

    Attributes:
        detect_force: N, payload-compensated normal force at which contact is declared.
        lost_force: N, below this (with a command above 2 detect_force) contact is lost.
        approach_speed: m/s, speed of the approach ramp along -normal.
        max_depth: m, how far beyond the planned surface the approach may go; there the ramp
            stops and waits, rather than run into whatever is below.
        handover_time: s, blend from the measured force at contact to the plan's profile.
        release_time: s, blend of the normal position offset out after leaving contact.
        early_contact_distance: m, in free motion a touch of the next segment's surface is
            only believed when the TCP is within this distance of it (the wrist reading
            during fast free moves carries payload-compensation errors of several N).
        early_contact_time: s, and only when the touch has been read that long without a break.
        integral_limit: N s, bound of the force-error integral (used when the force loop
            has an integral gain, HybridGains.force_integral).
    """

    detect_force: float = 5.0
    lost_force: float = 1.0
    approach_speed: float = 0.01
    max_depth: float = 0.02
    handover_time: float = 0.1
    release_time: float = 0.2
    early_contact_distance: float = 0.005
    early_contact_time: float = 0.005
    integral_limit: float = 20.0


def smoothstep(s: float) -> tuple[float, float, float]:
    """Quintic blend 0 -> 1 on s in [0, 1] and its first two derivatives (zero at both ends)."""
    if s <= 0.0:
        return 0.0, 0.0, 0.0
    if s >= 1.0:
        return 1.0, 0.0, 0.0
    s2 = s * s
    return s2 * s * (10.0 - 15.0 * s + 6.0 * s2), 30.0 * s2 * (1.0 - s) ** 2, 60.0 * s * (1.0 - s) * (1.0 - 2.0 * s)


class SwitchOutput(NamedTuple):
    """What the contact switch decides for one control step.

    Attributes:
        phase: the phase after this step's transitions.
        normal_command: the normal direction's command, None in FREE (position control).
        position_offset, velocity_offset, acceleration_offset: added to the tool position
            reference (m, m/s, m/s^2, world) while a release blends out; zeros otherwise.
        surface_normal: normal of the surface in contact or approached (None in FREE).
    """

    phase: ContactPhase
    normal_command: NormalCommand | None
    position_offset: np.ndarray
    velocity_offset: np.ndarray
    acceleration_offset: np.ndarray
    surface_normal: np.ndarray | None = None


# The offsets of a step without release blending (the same read-only object, so that a caller
# can skip adding them by identity).
NO_OFFSET = np.zeros(3)
NO_OFFSET.setflags(write=False)
_FREE = SwitchOutput(ContactPhase.FREE, None, NO_OFFSET, NO_OFFSET, NO_OFFSET)  # free motion, no release blend


def _floats(vector) -> list[float]:
    """A 3-vector (numpy array, or any sequence a caller built a ContactReference with) as floats."""
    return vector.tolist() if isinstance(vector, np.ndarray) else [float(x) for x in vector]


class ContactSwitch:
    """The phase of the normal direction and its command (state: phase and blend origins).

    Args:
        settings: thresholds, speeds and blend times.
        stiffness_scale: factor on the surface stiffness the controller assumes (1: the
            scenario's k_e), for robustness studies.
    """

    def __init__(self, settings: GuardedApproach = GuardedApproach(), stiffness_scale: float = 1.0):
        self.settings = settings
        self.stiffness_scale = float(stiffness_scale)
        self.reset()

    def reset(self) -> None:
        self.phase = ContactPhase.FREE
        self._handover_start = 0.0
        self._handover_offset = 0.0  # measured minus desired force at the switch, N
        self._release_start = -np.inf
        self._release_offset = NO_OFFSET
        self._early = False  # in contact during free motion, with the next segment's surface
        self._early_touch_since: float | None = None  # since when the early touch has been read
        self._normal = np.array([0.0, 0.0, 1.0])  # of the surface last approached or pressed
        self._approach_start = 0.0
        self._approach_height = 0.0  # TCP height above the surface when the approach began, m
        self._force_integral = 0.0  # integral of (commanded - measured) force in contact, N s
        self._last_t: float | None = None

    def _enter_approach(self, t: float, height: float) -> None:
        self.phase = ContactPhase.APPROACH
        self._approach_start = t
        self._approach_height = height

    def _enter_contact(self, t: float, measured: float, desired: float) -> None:
        self.phase = ContactPhase.CONTACT
        self._handover_start = t
        self._handover_offset = measured - desired
        self._force_integral = 0.0

    def update(
        self,
        t: float,
        contact: ContactReference | None,
        upcoming: ContactReference | None,
        contact_force: np.ndarray,
        tool_position: np.ndarray,
        reference_position: np.ndarray,
    ) -> SwitchOutput:
        """Advance the phase and return this step's command.

        Args:
            t: time, s.
            contact: the reference's desired contact, None in free motion.
            upcoming: in free motion, the contact the next segment will ask for (so that an
                early touch is recognised), else None.
            contact_force: payload-compensated force the surface exerts on the tool, N, world.
            tool_position: measured TCP position, m, world.
            reference_position: the plan's TCP position, m, world.
        """
        dt = 0.0 if self._last_t is None else max(t - self._last_t, 0.0)
        self._last_t = t
        target = contact if contact is not None else upcoming
        measured = 0.0  # normal force, N
        height = 0.0  # of the TCP above the (undeformed) surface, m
        if target is not None:
            # written out on Python floats (not numpy dot products, nor numpy scalars, which cost
            # several times more per operation): summed in the order the C export sums them
            n0, n1, n2 = _floats(target.normal)
            p0, p1, p2 = _floats(target.point)
            f0, f1, f2 = contact_force.tolist()
            x0, x1, x2 = tool_position.tolist()
            measured = n0 * f0 + n1 * f1 + n2 * f2
            height = n0 * (x0 - p0) + n1 * (x1 - p1) + n2 * (x2 - p2)
        if contact is not None:
            self._contact_transition(t, contact, measured, height)
        else:
            self._free_transition(t, upcoming, measured, height, tool_position, reference_position)

        if self.phase == ContactPhase.FREE:
            return self._free_output(t)
        self._normal = np.asarray(target.normal, dtype=float)
        stiffness = float(target.stiffness) * self.stiffness_scale
        s = self.settings
        if self.phase == ContactPhase.APPROACH:
            travelled = s.approach_speed * (t - self._approach_start)
            target_height = self._approach_height - travelled
            speed = s.approach_speed
            if target_height <= -s.max_depth:
                target_height, speed = -s.max_depth, 0.0
            command = NormalCommand(self._normal, stiffness, measured_force=measured, approach=True,
                                    approach_height=target_height - height, approach_speed=speed)  # fmt: skip
        else:
            force, rate, accel = self._command(t, target)
            integral = self._force_integral + (force - measured) * dt
            self._force_integral = min(max(integral, -s.integral_limit), s.integral_limit)  # floats: no np.clip
            command = NormalCommand(self._normal, stiffness, force, rate, accel, measured_force=measured,
                                    force_integral=self._force_integral)  # fmt: skip
        return SwitchOutput(self.phase, command, NO_OFFSET, NO_OFFSET, NO_OFFSET, self._normal)

    def _contact_transition(self, t: float, contact: ContactReference, measured: float, height: float) -> None:
        s = self.settings
        if self.phase == ContactPhase.CONTACT and self._early:
            # The segment that was coming has begun: hand over again, from the measured force
            # to this segment's profile.
            self._enter_contact(t, measured, contact.force)
        elif self.phase != ContactPhase.CONTACT:
            if measured >= s.detect_force:
                self._enter_contact(t, measured, contact.force)
            elif self.phase == ContactPhase.FREE:
                self._enter_approach(t, height)
        elif measured < s.lost_force and self._command(t, contact)[0] > 2.0 * s.detect_force:
            self._enter_approach(t, height)
        self._early = False

    def _free_transition(
        self,
        t: float,
        upcoming: ContactReference | None,
        measured: float,
        height: float,
        tool_position: np.ndarray,
        reference_position: np.ndarray,
    ) -> None:
        if upcoming is not None:
            if self.phase == ContactPhase.CONTACT and self._early:
                return  # pressing early on the coming segment's surface, stay
            if measured >= self.settings.detect_force and height <= self.settings.early_contact_distance:
                # Believed once it has lasted early_contact_time: braking at the end of a fast
                # move leaves a payload-compensation error that crosses detect_force for a
                # sample or two (with 20 kg: +-10 N for ~10 ms).
                if self._early_touch_since is None:
                    self._early_touch_since = t
                if t - self._early_touch_since >= self.settings.early_contact_time:
                    self._early_touch_since = None
                    self._enter_contact(t, measured, upcoming.force)
                    self._early = True
                    return
            else:
                self._early_touch_since = None
        else:
            self._early_touch_since = None
        if self.phase != ContactPhase.FREE:
            self.phase = ContactPhase.FREE
            self._early = False
            self._release_start = t
            n, d = self._normal, tool_position - reference_position
            self._release_offset = n * float(n[0] * d[0] + n[1] * d[1] + n[2] * d[2])  # summed as in the C export

    def _command(self, t: float, target: ContactReference) -> tuple[float, float, float]:
        """Force command: the profile plus the handover offset fading out (N, N/s, N/s^2)."""
        T = self.settings.handover_time
        if T <= 0.0:
            return float(target.force), float(target.force_rate), float(target.force_accel)
        sigma, dsigma, ddsigma = smoothstep((t - self._handover_start) / T)
        e0 = self._handover_offset
        return (
            float(target.force) + e0 * (1.0 - sigma),
            float(target.force_rate) - e0 * dsigma / T,
            float(target.force_accel) - e0 * ddsigma / T**2,
        )

    def _free_output(self, t: float) -> SwitchOutput:
        T = self.settings.release_time
        elapsed = t - self._release_start
        if T <= 0.0 or elapsed >= T:
            return _FREE
        sigma, dsigma, ddsigma = smoothstep(elapsed / T)
        e0 = self._release_offset
        return SwitchOutput(ContactPhase.FREE, None, e0 * (1.0 - sigma), -e0 * dsigma / T, -e0 * ddsigma / T**2)
