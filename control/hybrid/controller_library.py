"""The hybrid controller's step as a C library: the one implementation, for the simulation and the export.

    code = ControllerCode(nq, qp_data, functions, osqp_settings, equality_rows)
    library = build_library(code)            # cached on disk: once per robot model and QP shape
    # its ctypes binding: control/hybrid/controller_binding.py

The library is the C step (``controller_c/``: the API in forgepath_controller.c, the step's parts
in fp_*.c, fp_internal.h lists them), the controller's CasADi
functions generated as C (casadi_code.py: QP data, tool measurement, observer and RLS
updates, model terms), OSQP's embedded code generated for the QP's shape
(osqp_codegen.py) and generated headers: ``fp_sizes.h`` (sizes); ``fp_settings.h``,
``fp_step_info.h`` and ``fp_reference_type.h`` (the settings, the step's report and its
reference, from ``settings_fields``, ``info_fields`` and control/cell/signals.py's
``reference_fields``, which the ctypes mirrors and the reference's packing follow too); and
``fp_memory.h`` (struct fp_controller). Gains,
weights and limits are constant Parameters of the QP data (control/hybrid/parameter.py) that the
settings carry (``qp_constants``), so the compiled code depends on the robot model, the QP's
shape and OSQP's settings only. ``forgepath export-c`` writes the same sources
(``write_sources``) plus the plan and the scenario's settings.
"""

from __future__ import annotations

import ctypes
import functools
import logging
import os
import shutil
import subprocess
import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Mapping, Sequence

import casadi
import numpy as np
import osqp

from forgepath.control.c_struct import c_typedef, ctypes_struct
from forgepath.control.cell.signals import reference_fields
from forgepath.control.hybrid.casadi_code import CasadiCode, write_casadi_code
from forgepath.control.hybrid.compiled_function import cached_library
from forgepath.control.hybrid.osqp_codegen import EmbeddedQp, generate_embedded_qp
from forgepath.control.hybrid.qp import QpData
from forgepath.robots.build_cache import native_cpu

logger = logging.getLogger(__name__)

C_DIRECTORY = Path(__file__).with_name("controller_c")
# The step's own sources (the API in forgepath_controller.c/.h, its parts in fp_*.c, fp_internal.h).
C_SOURCES = tuple(sorted(p.name for p in C_DIRECTORY.iterdir() if p.suffix in (".c", ".h")))
C_LAW = tuple(name for name in C_SOURCES if name.endswith(".c"))
QP_PREFIX = "fpqp_"
# IEEE arithmetic: no -ffast-math (nor FMA contraction, which -std=c99 keeps off), so the
# step's numbers are those of the exported C at any optimisation level. -O3 and this machine's
# instructions (-march=native, when the compiler takes it) make the step about a quarter
# faster than -O2 (bench/RESULTS.md, 2026-12-24, session 17); the cache key has the CPU.
COMPILE_FLAGS = ("-std=c99", "-O3", "-fPIC", "-shared", "-DFP_STEP_TIMER")
# Outputs of controller_terms (control/hybrid/model_terms.py) the damped hold and the stop read.
TERMS_OUTPUTS = ("mass_matrix", "bias", "jacobian", "wrench")


def settings_fields(n: int, constants: int) -> list[tuple[str, str, int, str]]:
    """Fields of struct fp_settings: (name, "int" or "double", count, comment)."""
    return [
        ("known_payload", "int", 1, "1: compensate with fp_controller_set_payload's payload, 0: estimate it"),
        ("observer_enabled", "int", 1, "estimate and compensate the model error"),
        ("predict_warm_start", "int", 1, "start OSQP from 2 s1 - s0 of its last two solutions"),
        ("failures_before_stop", "int", 1, "consecutive failed QPs before the stop"),
        ("stiffness_scale", "double", 1, "factor on the surface stiffness assumed"),
        ("acceleration_filter_time", "double", 1, "s, low-pass of the differentiated joint acceleration"),
        ("torque_limit_slack", "double", 1, "a QP torque beyond torque_max (1 + this) is not trusted"),
        ("max_iter_residual", "double", 1, "primal residual up to which an iterate at OSQP's cap is used"),
        ("detect_force", "double", 1, "N, contact declared"),
        ("lost_force", "double", 1, "N, contact lost below (command above 2 detect_force)"),
        ("approach_speed", "double", 1, "m/s, guarded approach ramp"),
        ("approach_impact_force", "double", 1, "N, the ramp's speed is at most this / sqrt(k_e m_eff)"),
        ("max_depth", "double", 1, "m, the ramp stops this far beyond the planned surface"),
        ("max_search_time", "double", 1, "s, or once it has gone this long beyond it"),
        ("wrench_filter_time", "double", 1, "s, low-pass of the reading the dynamics compensate near a stiff surface, unpressed"),
        ("handover_time", "double", 1, "s, measured force at contact -> the plan's profile"),
        ("release_time", "double", 1, "s, normal position offset faded out after contact"),
        ("early_contact_distance", "double", 1, "m, an early touch is believed this close to the surface"),
        ("early_contact_time", "double", 1, "s, and after being read this long"),
        ("integral_limit", "double", 1, "N s, bound of the force error integral"),
        ("estimator_forgetting_time", "double", 1, "s, payload estimator memory"),
        ("estimator_filter_time", "double", 1, "s, low-pass on both sides of the regression"),
        ("estimator_force_noise", "double", 1, "N"),
        ("estimator_outlier_force", "double", 1, "N, force residual beyond which a sample is rejected"),
        ("estimator_warmup_time", "double", 1, "s of data before outliers are rejected"),
        ("estimator_update_period", "double", 1, "s between updates"),
        ("estimator_trace_limit", "double", 1, "bound of the covariance's trace"),
        ("estimator_prior", "double", 10, "payload assumed before any data"),
        ("estimator_prior_covariance", "double", 100, "its covariance (column-major)"),
        ("estimator_row_weight", "double", 6, "1 / noise of the wrench rows"),
        ("observer_filter_time", "double", 1, "s, model error filter"),
        ("observer_bound", "double", n, "N m, bound of the model error estimate"),
        ("friction_coulomb", "double", n, "N m, the model's Coulomb friction, fed forward in the reference's direction"),
        ("friction_presliding", "double", 1, "rad the reference moves before that direction turns (0: no feed-forward)"),
        ("friction_smoothing", "double", 1, "rad/s, the model's smoothing of its Coulomb friction on the measured speed"),
        ("hold_damping", "double", 1, "1/s, damped hold"),
        ("stop_kp", "double", 1, "1/s^2, tracking of the stop"),
        ("stop_kv", "double", 1, "1/s"),
        ("brake_velocity_max", "double", n, "rad/s, the stop's limits"),
        ("brake_acceleration_max", "double", n, "rad/s^2"),
        ("brake_jerk_max", "double", n, "rad/s^3"),
        ("torque_max", "double", n, "N m, joint torque limits (clipping)"),
        ("qp_constants", "double", max(constants, 1), "the QP's constant parameters (gains, weights, limits), in order"),
        ("force_schedule", "int", 1, "schedule the force loop's bandwidth from k_e and the effective mass"),
        ("force_bandwidth_max", "double", 1, "rad/s, its cap (control/hybrid/force_loop.py)"),
        ("applied_force_integral", "double", 1, "1/s, integral gain of the applied force on a contact stiffer than the cap"),
        ("payload_gain_margin", "double", 1, "the schedule keeps w^2 within k_e / (this x the payload's mass); 0: off"),
        # supervision (protective stop, issue 14)
        ("supervision_enabled", "int", 1, "check the rules below and stop on an event"),
        ("ft_frozen_steps", "int", 1, "steps of a bit-identical F/T reading while moving (frozen), or of zeros after a load (dropout)"),
        ("ft_invalid_steps", "int", 1, "consecutive non-finite F/T readings: failed sensor"),
        ("collision_steps", "int", 1, "consecutive steps beyond a collision threshold"),
        ("force_limit_steps", "int", 1, "consecutive steps beyond force_limit"),
        ("force_limit", "double", 1, "N, contact force limit (the plan's max_force)"),
        ("collision_torque_floor", "double", n, "N m, joint residual threshold floor"),
        ("collision_residual_factor", "double", 1, "threshold += this x |model error estimate|"),
        ("collision_filter_time", "double", 1, "s, low-pass of the fast joint torque residual"),
        ("collision_force", "double", 1, "N, wrist force change in free motion"),
        ("contact_side_force", "double", 1, "N, contact force across the normal while pressing: a tool collision"),
        ("reference_jump_accel", "double", 1, "m/s^2, a step of the reference acceleration this large holds that rule off"),
        ("collision_force_filter_time", "double", 1, "s, slow baseline of the wrist force in free motion"),
        ("tracking_error_max", "double", 1, "m, TCP position error (tangential in contact)"),
        ("force_error_fraction", "double", 1, "pressing, a force error beyond this share of the plan's force"),
        ("force_error_floor", "double", 1, "N, plus this"),
        ("force_error_time", "double", 1, "s, for this long: force tracking (0: off)"),
        ("ft_force_range", "double", 1, "N, F/T sensor range (force components)"),
        ("ft_torque_range", "double", 1, "N m, F/T sensor range (torque components)"),
        ("encoder_jump_max", "double", 1, "rad, position step beyond the velocities' integral"),
        ("retract_distance", "double", 1, "m, retraction of the protective stop"),
        ("retract_time", "double", 1, "s, its duration (quintic; at least, after an event where nothing pushes)"),
        ("collision_retract_angle", "double", 1, "rad, a link collision's give-way along the external joint torque"),
        ("model_error_fraction", "double", 1, "the observer's model error beyond this share of observer_bound on a joint (0: off)"),
        ("model_error_time", "double", 1, "s, for this long: model_error"),
        ("payload_mismatch_time", "double", 1, "s of the payload estimator's observations rejected in a row: payload_mismatch (0: off)"),
        ("implied_force_filter_time", "double", 1, "s, low-pass of the force the joints imply while pressing: beyond force_limit, or as far below the plan's force, implied_force (0: off)"),
    ]  # fmt: skip


def info_fields(n: int) -> list[tuple[str, str, int, str]]:
    """Fields of fp_step_info, what the last step did (for logs and tests): (name, "int" or
    "double", count, comment)."""
    return [
        ("status", "int", 1, "what the step returned"),
        ("phase", "int", 1, "normal direction: 0 free motion, 1 approach, 2 force control"),
        ("qp_status", "int", 1, "OSQP's status value (0: no QP solved, FP_QP_REFUSED)"),
        ("qp_iterations", "int", 1, "ADMM iterations"),
        ("stopping", "int", 1, "the stop is engaged (latched)"),
        ("event", "int", 1, "fp_event of the first supervision event (0: none), latched"),
        ("event_index", "int", 1, "its joint or wrench component (-1: none)"),
        ("normal_force", "double", 1, "payload-compensated normal force measured, N"),
        ("force_command", "double", 1, "normal force commanded, N (0 outside force control)"),
        ("implied_force", "double", 1, "pressing, the contact force the joint torques imply, low-passed, N (supervision's "
                                       "implied_force; NaN before the press settles, outside it and in a stop)"),
        ("contact_force", "double", 3, "payload-compensated contact force on the tool, N, world"),
        ("payload", "double", 10, "payload the step compensated the wrench with (estimate), tool frame"),
        ("disturbance", "double", n, "model error the observer compensates, N m"),
        ("compensated_wrench", "double", 6, "the wrist reading the dynamics compensated, sensor frame: the raw "
                                          "one, or low-passed near a stiff surface, unpressed (wrench_filter_time)"),
        ("step_us", "double", 1, "the step's duration, us (0 unless built with FP_STEP_TIMER)"),
        ("qp_us", "double", 1, "its QP's, us"),
        ("event_time", "double", 1, "s, the event's step time"),
        ("event_value", "double", 1, "the value that crossed the threshold (units of the rule)"),
        ("event_threshold", "double", 1, "the threshold it crossed"),
        ("force_bandwidth", "double", 1, "rad/s, the force loop's bandwidth for the last surface in reach (0: none yet)"),
        ("force_share", "double", 1, "the share of the measured normal force compensated there (1: all, less on a "
                                     "contact stiffer than the loop can follow; 0: none yet)"),
        ("friction_feedforward", "double", n, "N m, Coulomb friction fed forward in the reference's direction, with "
                                              "the disturbance in the dynamics (0 when no QP was solved)"),
    ]  # fmt: skip


# fields that are arrays even of one element (one per joint: a one-joint arm keeps them arrays),
# of fp_settings, fp_step_info and fp_reference
_ARRAY_FIELDS = {"collision_torque_floor", "observer_bound", "friction_coulomb", "brake_velocity_max", "brake_acceleration_max", "brake_jerk_max", "torque_max",
                 "qp_constants", "estimator_prior", "estimator_prior_covariance", "estimator_row_weight",
                 "contact_force", "payload", "disturbance", "friction_feedforward", "q", "qd", "qdd"}  # fmt: skip
_KINDS = {"int": ctypes.c_int, "double": ctypes.c_double}


def _struct_header(type_name: str, title: str, fields: list[tuple[str, str, int, str]]) -> str:
    """A header with the typedef of struct `type_name` from `fields` (what settings_fields,
    info_fields and reference_fields give)."""
    guard = f"{type_name.upper()}_TYPE_H"  # not the header fp_reference.h of an export
    return (f"/* {title} (generated by forgepath from control/hybrid/controller_library.py). */\n"
            f"#ifndef {guard}\n#define {guard}\n\n{c_typedef(type_name, fields, _ARRAY_FIELDS)}\n#endif\n")  # fmt: skip


def struct_headers(n: int, constants: int) -> dict[str, str]:
    """The generated headers of the structs C and Python share, by file name: what the
    library is compiled against, so its cache key holds them whole (field lists and shapes)."""
    return {
        "fp_settings.h": _struct_header("fp_settings", "Settings of the hybrid controller: every gain, limit and "
                                        "threshold (the Python controller fills them from HybridSettings)",
                                        settings_fields(n, constants)),
        "fp_reference_type.h": _struct_header("fp_reference", "What the plan wants at one instant, world frame",
                                              reference_fields(n)),
        "fp_step_info.h": _struct_header("fp_step_info", "What the hybrid controller's last step did", info_fields(n)),
    }  # fmt: skip


@functools.cache
def settings_type(n: int, constants: int) -> type[ctypes.Structure]:
    """The ctypes mirror of struct fp_settings (the same field list as its header)."""
    return ctypes_struct("fp_settings", settings_fields(n, constants), _KINDS, _ARRAY_FIELDS)


@functools.cache
def info_type(n: int) -> type[ctypes.Structure]:
    """The ctypes mirror of fp_step_info (the same field list as its header)."""
    return ctypes_struct("fp_step_info", info_fields(n), _KINDS, _ARRAY_FIELDS)


@dataclass(frozen=True)
class ControllerCode:
    """What the C library is generated from.

    Attributes:
        nq: joints.
        qp: the QP data function and its sparsity (control/hybrid/qp.py).
        functions: the CasADi functions the step calls: hybrid_qp_data, tool_measurement,
            observer_update, rls_update, controller_terms.
        osqp_settings: OSQP's setup keywords (qp.osqp_settings).
        equality_rows: (m,) bool, the QP rows with l == u (the dynamics).
    """

    nq: int
    qp: QpData
    functions: tuple[casadi.Function, ...]
    osqp_settings: Mapping[str, Any]
    equality_rows: np.ndarray

    @property
    def constants(self) -> int:
        return sum(p.size for p in self.qp.constants)

    def key(self) -> bytes:
        """Everything the library depends on (the compiler is added by cached_library)."""
        parts = [f.serialize() for f in self.functions]
        parts += [repr(sorted(self.osqp_settings.items())), osqp.__version__, " ".join(COMPILE_FLAGS)]
        parts += [(C_DIRECTORY / name).read_text() for name in C_SOURCES]
        parts += [*struct_headers(self.nq, self.constants).values(), self.equality_rows.tobytes().hex()]
        return "\n".join(parts).encode()


@dataclass(frozen=True)
class Sources:
    """Sources written by write_sources (paths relative to `directory`).

    Attributes:
        own: the controller's .c files (strict warnings apply).
        solver: OSQP's .c files (compiled with their own flags).
        include_dirs: folders for -I.
    """

    directory: Path
    own: tuple[str, ...]
    solver: tuple[str, ...]
    include_dirs: tuple[str, ...]
    casadi: CasadiCode
    qp: EmbeddedQp


def write_sources(code: ControllerCode, directory: Path, extra_functions: Sequence[casadi.Function] = ()) -> Sources:
    """Write the library's sources into `directory` (which exists); `extra_functions` are
    generated into fp_casadi.c too (the export's reference tool motion)."""
    casadi_code = write_casadi_code([*code.functions, *extra_functions], directory)
    setup = code.qp.setup_data(code.equality_rows)
    P, A = code.qp.matrices(setup)
    qp = generate_embedded_qp(P, setup.q, A, setup.l, setup.u, code.osqp_settings, directory / "osqp", prefix=QP_PREFIX)
    for name in C_SOURCES:
        shutil.copyfile(C_DIRECTORY / name, directory / name)
    for name, text in struct_headers(code.nq, code.constants).items():
        (directory / name).write_text(text)
    (directory / "fp_sizes.h").write_text(_sizes_header(code, qp))
    (directory / "fp_memory.h").write_text(_memory_header(code, casadi_code, qp))
    solver = tuple(str(p.relative_to(directory)) for p in qp.sources)
    includes = (".",) + tuple(str(p.relative_to(directory)) for p in qp.include_dirs if p != directory)
    return Sources(directory, (*C_LAW, "fp_casadi.c"), solver, includes, casadi_code, qp)


def _sizes_header(code: ControllerCode, qp: EmbeddedQp) -> str:
    names = list(code.functions[-1].name_out())
    terms = "\n".join(f"#define FP_TERMS_{name.upper()} {names.index(name)}" for name in TERMS_OUTPUTS)
    return f"""/* Sizes of the controller (generated by forgepath). */
#ifndef FP_SIZES_H
#define FP_SIZES_H

#define FP_NQ {code.nq}            /* joints */
#define FP_QP_VARIABLES {qp.n} /* [qdd, tau] */
#define FP_QP_ROWS {qp.m}
#define FP_P_NNZ {qp.P_nnz}
#define FP_A_NNZ {qp.A_nnz}
#define FP_QP_CONSTANTS {max(code.constants, 1)} /* the QP's constant parameters */
/* outputs of fp_controller_terms */
#define FP_TERMS_OUTPUTS {len(names)}
{terms}

#endif
"""


def _memory_header(code: ControllerCode, casadi_code: CasadiCode, qp: EmbeddedQp) -> str:
    parameters = code.qp.parameters
    members = "\n".join(f"    double {p.name}[{p.size}];" for p in parameters)
    arguments = " ".join(f"(ARG)[{i}] = (P)->{p.name};" for i, p in enumerate(parameters))
    copies, offset = [], 0
    for p in code.qp.constants:
        copies.append(f"memcpy((P)->{p.name}, (X) + {offset}, sizeof (P)->{p.name});")
        offset += p.size
    return f"""/* Memory of one controller (generated by forgepath; included by forgepath_controller.h
 * after its types). Fields are private: use the functions. */
#ifndef FP_MEMORY_H
#define FP_MEMORY_H

#include "fp_sizes.h"
#include "fp_casadi.h"
#include "{qp.header.name}"

#define FP_CASADI_SZ_ARG {casadi_code.sz_arg}
#define FP_CASADI_SZ_RES {casadi_code.sz_res}
#define FP_CASADI_SZ_IW {casadi_code.sz_iw}
#define FP_CASADI_SZ_W {casadi_code.sz_w}

/* The QP's parameters, in the order of fp_hybrid_qp_data's inputs (matrices column-major). */
typedef struct {{
{members}
}} fp_qp_parameters;

#define FP_QP_ARGUMENTS(P, ARG) do {{ {arguments} }} while (0)
/* The constant parameters from fp_settings.qp_constants. */
#define FP_QP_SET_CONSTANTS(P, X) do {{ {" ".join(copies)} }} while (0)

typedef struct fp_controller {{
    unsigned long initialized;
    fp_settings s;
    double payload[10];           /* set by fp_controller_set_payload */
    /* joint acceleration estimate */
    int has_last_t;
    double last_t, period, last_qd[FP_NQ], qdd_raw[FP_NQ], qdd_filtered[FP_NQ]; /* period: s since the last step (0: first) */
    double qdd_command[FP_NQ], qdd_command_filtered[FP_NQ], qdd_contact[FP_NQ]; /* the last step's, the same filter; the payload's */
    /* the reading the dynamics compensate: low-passed near a stiff surface, unpressed (then filtered: 1) */
    int wrench_filtered;
    double wrench_lowpass[6];
    double tool_position[3], tool_rotation[9], tool_twist[6], regressor[60], wrench_tool[6], contact_force[3];
    /* contact switch */
    int phase, early, has_early_touch, has_release, switch_has_last_t, normal_command_active, search_ended; /* search_ended: the approach found no surface (its depth, its time or the contact ran out) */
    double handover_start, handover_offset, release_start, release_offset[3], switch_normal[3];
    double approach_start, approach_height, force_integral, switch_last_t, early_touch_since;
    double approach_reached, approach_floor; /* m above the planned surface: the tool's last in the approach; where its search ended */
    double base_force_gains[3], approach_speed_limit; /* the force gains configured; m/s, from the impact (0: none) */
    double touch_normal[3], touch_stiffness, touch_measured, force_share; /* the surface in reach; the share of its force compensated */
    int near_surface, touching, switch_epoch, scheduled_epoch, released_epoch; /* in reach of a surface; a touch read; its entries counted; the one scheduled; the contact whose observer push was released */
    /* payload estimator */
    double estimate[10], covariance[100], filtered_regressor[60], filtered_wrench[6];
    int estimator_has_filter, estimator_has_last_t, estimator_has_update;
    double estimator_last_t, estimator_last_update, accepted_time;
    long rejected;
    int rejecting; /* the estimator's last observation was rejected, as every one since rejected_since (s) */
    double rejected_since, rejected_force; /* s; N, the last rejected observation's force residual */
    /* disturbance observer */
    double disturbance[FP_NQ], observer_q0[FP_NQ], observer_v0[FP_NQ], observer_wrench0[6], observer_previous_t;
    int observer_has_previous;
    /* torque history, fallback */
    int consecutive_failures, stopping;
    long total_failures;
    double last_finite_q[FP_NQ], stop_start, retract_duration; /* s, when it started; s, its retraction's */
    double stop_reading_torque[FP_NQ], stop_payload_time; /* N m, J^T w of the reading a stop before the warm-up compensates: held after the braking; s, the last payload set in it */
    int has_stop_reading, payload_told_in_stop, stop_requested; /* stop_requested: by fp_controller_request_stop */
    double friction_feedforward[FP_NQ]; /* N m, in the last torque (0 when no QP was solved) */
    double friction_direction[FP_NQ]; /* -1..1 per joint, the way the reference last moved */
    /* the model's share of the torque of the last steps (the torque less friction_feedforward)
     * and when each was sent (s), a ring, the newest at torque_newest; torque_held: how many */
    double torque_history[FP_MAX_MEASUREMENT_DELAY + 1][FP_NQ], torque_time[FP_MAX_MEASUREMENT_DELAY + 1];
    int torque_held, torque_newest;
    fp_stop_profile stop[FP_NQ];
    /* supervision */
    double fast_disturbance[FP_NQ], force_baseline[3], last_wrench[6], last_q[FP_NQ];
    double retract_dq[FP_NQ], switch_height, last_reference_accel[3], reference_jump_t;
    double force_error_lowpass, force_error_since; /* N, the size of the reading's error against the plan's force, low-passed; s, since when beyond */
    double model_error_since; /* s, since when no joint's model error is beyond its limit */
    double tool_jacobian[6 * FP_NQ]; /* the TCP's, LOCAL_WORLD_ALIGNED, column-major, from fp_tool_measurement */
    int implied_force_active, has_implied_force_base; /* pressing; its baseline taken */
    double implied_force_since, implied_force_base, implied_force_lowpass, implied_reading_lowpass; /* s, pressing since; N, the observer's force along the normal then; N, the force the joints imply, and the reading, low-passed */
    int zero_dropout, has_reference_accel, side_count, has_force_baseline, has_last_wrench, has_last_q, frozen_count, invalid_count, collision_count, force_count, switch_target, force_error_active;
    /* the QP, its last solution, the last two accepted ones ([0] the older) */
    fp_qp_parameters p;
    double P_x[FP_P_NNZ], q_linear[FP_QP_VARIABLES], A_x[FP_A_NNZ], lower[FP_QP_ROWS], upper[FP_QP_ROWS];
    double qp_solution[FP_QP_VARIABLES], qp_dual[FP_QP_ROWS];
    int qp_history;
    double qp_x[2][FP_QP_VARIABLES], qp_y[2][FP_QP_ROWS];
    /* model terms of the hold and the stop */
    double terms_mass_matrix[FP_NQ * FP_NQ], terms_bias[FP_NQ], terms_jacobian[6 * FP_NQ], terms_wrench[6];
    fp_step_info info;
    /* CasADi's work arrays */
    casadi_int iw[FP_CASADI_SZ_IW];
    casadi_real w[FP_CASADI_SZ_W];
    /* OSQP's workspace, in this struct */
    {qp.prefix}memory qp;
}} fp_controller;

#endif
"""


class NoCompilerError(RuntimeError):
    """No C compiler (or FORGEPATH_NO_COMPILE is set): the hybrid controller is C."""


def build_library(code: ControllerCode) -> Path:
    """The compiled library for `code` (cached by a hash of everything it is built from).

    Raises:
        NoCompilerError: no C compiler (or FORGEPATH_NO_COMPILE is set): the hybrid controller
            is C and cannot run without one.
        subprocess.CalledProcessError: the build failed.
    """
    library = cached_library("hybrid_controller", code.key(), lambda compiler, path: _build(code, compiler, path))
    if library is None:
        raise NoCompilerError("the hybrid controller is C: it needs a C compiler (gcc, clang, or $CC)")
    return library


def _build(code: ControllerCode, compiler: str, library: Path) -> None:
    with tempfile.TemporaryDirectory(dir=library.parent) as work:
        sources = write_sources(code, Path(work))
        root = sources.directory
        partial = root / library.name
        inputs = [*(f"-I{root / d}" for d in sources.include_dirs), *(str(root / s) for s in sources.own + sources.solver),
                  "-o", str(partial), "-lm"]  # fmt: skip
        native = ("-march=native",) if native_cpu(compiler) else ()
        try:
            subprocess.run([compiler, *COMPILE_FLAGS, *native, *inputs], check=True, capture_output=True, text=True)
        except subprocess.CalledProcessError as exc:
            if not native:
                raise
            # an assembler older than the compiler's idea of this CPU, say: the portable build
            # gives the same torques, a quarter slower
            reason = next((line for line in exc.stderr.splitlines() if "error" in line), exc.stderr.strip()[:200])
            logger.warning("building the controller for this CPU (-march=native) failed (%s); building it without",
                           reason)  # fmt: skip
            subprocess.run([compiler, *COMPILE_FLAGS, *inputs], check=True, capture_output=True, text=True)
        os.replace(partial, library)  # atomic: concurrent processes see all of it or nothing
