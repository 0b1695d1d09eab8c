"""The plan as tables the exported controller reads: joint reference samples and segments.

``fp_ref_joint[k]`` holds [q, qd, qdd] at t_k = min(k * period, duration), sampled from
``plan.trajectory`` exactly as control/simulation/reference.py samples it on the control grid, so the C
controller and the Python one see the same joint reference; the tool's pose, twist and
acceleration are computed from it in C (``fp_reference_tool_motion``) with the function the
Python reference uses (control/cell/tool_motion.py). ``fp_segments[i]`` says for plan segment i when it
starts, which surface it presses on with which force profile, and which contact the next
segment will ask for (control/simulation/reference.py ``upcoming_contacts``). Numbers are written with
Python's shortest round-trip repr, which C compilers read back to the same double.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from forgepath.control.export_c.c_literal import c_double
from forgepath.control.simulation.reference import ReferenceGenerator, force_sample, upcoming_contacts
from forgepath.planning.task.force_profile import ForceHold, ForceRamp

SOURCE = "fp_reference_table.c"
HEADER = "fp_reference_table.h"

PROFILE_NONE, PROFILE_RAMP, PROFILE_HOLD = 0, 1, 2


@dataclass(frozen=True)
class ReferenceTable:
    """The sampled plan.

    Attributes:
        period: s between samples (the control period).
        duration: s, the trajectory's.
        joint: (samples, 3 n) rows [q (rad), qd (rad/s), qdd (rad/s^2)].
        segments: one dict of C field values per plan segment (see ``_segment_fields``).
    """

    period: float
    duration: float
    joint: np.ndarray
    segments: tuple[dict, ...]

    @property
    def samples(self) -> int:
        return int(self.joint.shape[0])


def _vector(values) -> list[float]:
    return [float(x) for x in values]


def _segment_fields(plan, index: int, reference: ReferenceGenerator, upcoming: dict) -> dict:
    segment = plan.segments[index]
    fields = dict(t_start=float(segment.t_start), scenario_index=int(segment.index), contact=0,
                  normal=[0.0, 0.0, 1.0], point=[0.0] * 3, stiffness=0.0, profile=PROFILE_NONE,
                  force_initial=0.0, force_final=0.0, ramp_duration=1.0, upcoming=0,
                  upcoming_normal=[0.0, 0.0, 1.0], upcoming_point=[0.0] * 3, upcoming_stiffness=0.0,
                  upcoming_force=0.0, upcoming_force_rate=0.0)  # fmt: skip
    contact = reference._contact_of(index)
    if contact is not None:
        surface, profile, _ = contact
        fields.update(contact=1, normal=_vector(surface.normal), point=_vector(surface.position),
                      stiffness=float(surface.stiffness))  # fmt: skip
        if isinstance(profile, ForceRamp):
            fields.update(profile=PROFILE_RAMP, force_initial=float(profile.initial), force_final=float(profile.final),
                          ramp_duration=float(profile.duration))  # fmt: skip
        elif isinstance(profile, ForceHold):
            fields.update(profile=PROFILE_HOLD, force_initial=float(profile.value), force_final=float(profile.value))
        else:
            raise TypeError(f"force profile {profile!r} cannot be exported")
        # the C evaluates the profile as control/simulation/reference.py force_sample does
        assert force_sample(profile, 0.0).accel == 0.0
    coming = upcoming.get(segment.index)
    if coming is not None:
        fields.update(upcoming=1, upcoming_normal=_vector(coming.normal), upcoming_point=_vector(coming.point),
                      upcoming_stiffness=float(coming.stiffness), upcoming_force=float(coming.force),
                      upcoming_force_rate=float(coming.force_rate))  # fmt: skip
        if coming.force_accel != 0.0:
            raise ValueError("an upcoming contact with a force acceleration cannot be exported")
    return fields


def sample_plan(plan, period: float) -> ReferenceTable:
    """The table of `plan` at `period` (s): samples t_k = min(k period, duration), k = 0..K
    with K period the first multiple at or beyond the duration."""
    duration = float(plan.trajectory.duration)
    count = int(math.ceil(duration / period - 1e-9)) + 1
    times = np.minimum(np.arange(count) * period, duration)
    q, qd, qdd = plan.trajectory.sample(times)
    reference = ReferenceGenerator(plan, period=None)
    upcoming = upcoming_contacts(plan)
    segments = tuple(_segment_fields(plan, i, reference, upcoming) for i in range(len(plan.segments)))
    return ReferenceTable(period, duration, np.hstack([q, qd, qdd]), segments)


def _number(x: float) -> str:
    return c_double(x, "value in the reference table")


_SEGMENT_STRUCT = """typedef struct {
    double t_start;       /* s */
    int scenario_index;   /* the scenario's segment */
    int contact;          /* presses on a surface */
    double normal[3], point[3], stiffness; /* that surface (world, m, N/m) */
    int profile;          /* FP_PROFILE_RAMP or FP_PROFILE_HOLD */
    double force_initial, force_final, ramp_duration; /* N, N, s (hold: force_initial) */
    int upcoming;         /* free motion before a contact segment: that contact */
    double upcoming_normal[3], upcoming_point[3], upcoming_stiffness, upcoming_force, upcoming_force_rate;
} fp_segment_data;"""

_ORDER = ("t_start", "scenario_index", "contact", "normal", "point", "stiffness", "profile", "force_initial",
          "force_final", "ramp_duration", "upcoming", "upcoming_normal", "upcoming_point", "upcoming_stiffness",
          "upcoming_force", "upcoming_force_rate")  # fmt: skip


def _initializer(value) -> str:
    if isinstance(value, list):
        return "{" + ", ".join(_number(x) for x in value) + "}"
    if isinstance(value, int):
        return str(value)
    return _number(value)


def write_reference_table(table: ReferenceTable, directory: Path) -> None:
    """``fp_reference_table.h/.c`` in `directory`."""
    header = f"""/* The embedded reference: forgepath's plan sampled every {table.period} s (generated). */
#ifndef FP_REFERENCE_TABLE_H
#define FP_REFERENCE_TABLE_H

#include "fp_sizes.h"

#define FP_REF_PERIOD {_number(table.period)}
#define FP_REF_SAMPLES {table.samples}L
#define FP_REF_DURATION {_number(table.duration)}
#define FP_SEGMENTS {len(table.segments)}
#define FP_PROFILE_NONE {PROFILE_NONE}
#define FP_PROFILE_RAMP {PROFILE_RAMP}
#define FP_PROFILE_HOLD {PROFILE_HOLD}

{_SEGMENT_STRUCT}

/* [q (rad), qd (rad/s), qdd (rad/s^2)] at t_k = min(k FP_REF_PERIOD, FP_REF_DURATION) */
extern const double fp_ref_joint[FP_REF_SAMPLES][3 * FP_NQ];
extern const fp_segment_data fp_segments[FP_SEGMENTS];

#endif
"""
    (directory / HEADER).write_text(header)
    with open(directory / SOURCE, "w") as out:
        out.write('/* The embedded reference (generated by forgepath). */\n#include "fp_reference_table.h"\n\n')
        out.write("const fp_segment_data fp_segments[FP_SEGMENTS] = {\n")
        for fields in table.segments:
            out.write("    {" + ", ".join(_initializer(fields[k]) for k in _ORDER) + "},\n")
        out.write("};\n\nconst double fp_ref_joint[FP_REF_SAMPLES][3 * FP_NQ] = {\n")
        for row in table.joint:
            out.write("    {" + ", ".join(map(_number, row)) + "},\n")
        out.write("};\n")
