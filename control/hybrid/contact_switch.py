"""Guarded approach and bumpless switching between free motion and contact: the phases and
their settings (the switch itself is part of the C step, control/hybrid/controller_c/).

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
                           On a surface stiffer than the force loop can follow (docs/force_control.md)
                           a touch read at the arrival speed with 3 detect_force is believed at
                           once, and such an early touch that reads nothing any more (bounced
                           off) goes back to FREE.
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
        approach_impact_force: N, and at most this impact's speed, approach_impact_force /
            sqrt(k_e m_eff) (the peak of a tool of effective mass m_eff arriving on a spring
            k_e): 10.3 mm/s on a 1e5 N/m casting at 84 kg, 0.1 mm/s on a 1e9 N/m die; 0: no limit.
        max_depth: m, how far beyond the planned surface the approach may go; there the ramp
            stops and waits, rather than run into whatever is below. Deeper than this, in
            the approach or pressing, and reading under a quarter of the surface's force there
            (k_e times the depth), the step reports surface_missing: the tool falls through where
            the surface was (make_hybrid refuses a plan pressing that deep).
        max_search_time: s, and at most what the ramp covers in this long beyond the planned
            surface (from the approach's start if that is below it): the impact-limited speed
            on a stiff die is slow (0.1 mm/s at 1e9 N/m, 84 kg), and 20 mm there would take
            200 s to report a missing workpiece; 10 s searches 1 mm there, 10 mm at 1e7 N/m,
            and all of max_depth at 10 mm/s.
        wrench_filter_time: s, low-pass of the wrist reading that the dynamics compensate while
            a surface stiffer than the force loop can follow (docs/force_control.md) is within
            early_contact_distance and not yet pressed (free motion near it, or the approach).
            There the tool creeps in at the impact-limited speed under a constant payload
            wrench, but compensated sample by sample the F/T noise (2 N) shook it along the
            normal by 47 um/s (std) against a 0.086 mm/s arrival on a 1e9 N/m die; filtered
            over 20 ms, by 12 um/s. Elsewhere, and pressed, the raw reading: on a surface the
            loop follows, the raw reading at the touch holds the tool on it. The filter starts
            afresh from the reading whenever it is switched in, so that a contact just left is
            not compensated on. 0: the raw reading everywhere.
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
    approach_impact_force: float = 30.0
    max_depth: float = 0.02
    max_search_time: float = 10.0
    wrench_filter_time: float = 0.02
    handover_time: float = 0.1
    release_time: float = 0.2
    early_contact_distance: float = 0.005
    early_contact_time: float = 0.005
    integral_limit: float = 20.0
