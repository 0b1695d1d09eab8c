"""Measure time parametrization: plain TOPP-RA's limit overshoot, forgepath's fix, jerk limits.

    python bench/bench_time_parametrization.py [--json results.json] [--samples 20001]

For a few joint paths on smec6 (20 kg payload) and the UR5, and for 50/100/400/1000 grid
points, re-sampled at --samples instants:

- plain TOPP-RA (toppra's own constraint classes): duration, largest overshoot of the joint
  velocity, acceleration and torque limits (% of the limit; > 0 is a violation; torque with the
  robot's friction, and "torque_toppra_model" with the model toppra was given, RNEA + Coulomb
  fc sign(qd), without the viscous friction its torque constraint cannot express), solve time;
- forgepath's ``parametrize_path`` (dense check + refinement/tightening): duration, ratio to
  plain TOPP-RA's on the N-point grid ("ratio") and on forgepath's initial grid, the N points
  plus the path's breakpoints ("ratio*"; the bound is 1.02 for both), largest usage (<= 0 % is
  required), solves, final grid points, time per stage;
- the jerk-limited re-timing (``jerk_limited_piece`` with its default JerkSettings, jerk =
  reachable acceleration / 0.05 s) warm-started from the 400-point result: its duration over
  TOPP-RA's, solves, time per stage;
- for smec6, which constraint is active where (grid interval spans).

With forgepath's Cartesian path and IK available, a blended polyline on smec6 with tool speed
caps is added (s is then the tool arc length in m, |dp/ds| and |omega_s| from the Cartesian
path).
"""

from __future__ import annotations

import argparse
import importlib.metadata
import json
import time

import numpy as np
import toppra

import forgepath.robots as fr
from forgepath.planning.timing import constraints as C
from forgepath.planning.timing import jerk as J
from forgepath.planning.timing import motion_limits as ML
from forgepath.planning.timing import topp as T
from forgepath.planning.timing import verify as V
from forgepath.planning.timing.inverse_dynamics import InverseDynamics, payload_parameters

PAYLOAD = fr.Payload(mass=20.0, com=(0.0, 0.0, 0.1))
GRIDS = (50, 100, 400, 1000)
FAMILIES = ("velocity", "acceleration", "torque", "tool_linear_speed", "tool_angular_speed")


def ur5() -> fr.Robot:
    urdf = importlib.metadata.distribution("example-robot-data").locate_file(
        "cmeel.prefix/share/example-robot-data/robots/ur_description/urdf/ur5_robot.urdf"
    )
    return fr.load(urdf)


def spline(waypoints) -> toppra.SplineInterpolator:
    w = np.asarray(waypoints, dtype=float)
    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(w, axis=0), axis=1))])
    return toppra.SplineInterpolator(s, w)


def joint_cases(smec6: fr.Robot, arm: fr.Robot):
    """(name, robot, path, payload, acceleration_max, tool cap, tool tangent)."""
    ur5_accel = ML.default_motion_limits(arm).acceleration_max  # the UR5 file gives none
    yield "smec6 sweep (J1, stretched)", smec6, spline(
        [[-1.5, 0.9, -0.6, 0, 0.3, 0], [-0.5, 1.1, -0.9, 0.8, -0.4, 1.0], [0.5, 0.9, -0.5, -0.6, 0.6, -1.0],
         [1.5, 1.2, -1.0, 0.4, -0.2, 0.8]]), PAYLOAD, None, None, None  # fmt: skip
    yield "smec6 wavy", smec6, spline(
        [[0, 0.3, 0.2, 0, 0.4, 0], [0.6, 0.7, -0.3, 1.2, -0.6, 1.6], [1.1, 0.1, 0.5, -0.4, 0.9, -0.8],
         [1.7, 0.8, -0.4, 1.0, -0.3, 1.2], [2.2, 0.2, 0.6, -0.8, 0.7, -1.4], [2.8, 0.6, -0.1, 0.3, 0.0, 0.5]]
    ), PAYLOAD, None, None, None  # fmt: skip
    yield "ur5 wavy", arm, spline(
        [[0, -1.5, 1.5, -1.5, -1.5, 0], [1.0, -1.0, 0.6, -0.5, -0.5, 1.5], [1.8, -2.0, 2.0, -2.3, -1.2, -0.5],
         [2.6, -1.0, 0.9, -0.7, 0.3, 1.0], [3.2, -1.6, 1.7, -1.8, -0.9, -0.6]]
    ), None, ur5_accel, None, None  # fmt: skip
    rng = np.random.default_rng(7)
    w = [rng.uniform(-2, 2, 6)]
    for _ in range(7):
        w.append(np.clip(w[-1] + rng.uniform(-1.2, 1.2, 6), -2.5, 2.5))
    yield "ur5 random 8 waypoints", arm, spline(w), None, ur5_accel, None, None


def cartesian_case(smec6: fr.Robot):
    """Lines blended by arcs (r = 0.08 m) on smec6 through forgepath's IK, tool speed capped."""
    try:
        from forgepath.planning.ik.path_ik import solve_path_ik
        from forgepath.planning.ik.tool_kinematics import ToolKinematics
        from forgepath.planning.paths.path_builder import PathBuilder
    except ImportError:
        return None
    q0 = np.array([0.2, 0.3, 0.4, 0.3, 0.6, 0.2])
    start = ToolKinematics.for_robot(smec6).pose(q0)
    p = start.translation
    corners = [p + [0.0, 0.4, 0.0], p + [-0.2, 0.4, -0.3], p + [-0.4, 0.0, -0.3], p + [-0.4, -0.2, 0.0]]
    cartesian = PathBuilder(start).polyline(corners, 0.08).build()  # lines blended by arcs
    joint_path = solve_path_ik(smec6, cartesian, q0)
    if len(joint_path.runs()) > 1:
        return None  # a corner: TOPP-RA per run would be needed
    tangent = C.ToolTangent(
        linear=lambda s: np.linalg.norm(cartesian.derivatives(s).tangent, axis=-1),
        angular=lambda s: np.linalg.norm(cartesian.derivatives(s).angular_rate, axis=-1),
    )
    cap = C.ToolSpeedCap(linear=1.0, angular=2.0)
    name = "smec6 blended polyline via IK, tool <= 1 m/s, 2 rad/s"
    return name, smec6, joint_path.as_toppra_path(), PAYLOAD, None, cap, tangent


def toppra_model_torque_overshoot(robot: fr.Robot, piece, payload, samples: int) -> float:
    """Largest |RNEA + fc sign(qd)| / torque_max - 1, in %: the torque as toppra's
    JointTorqueConstraint models it (so what remains is its discretization error)."""
    rnea = InverseDynamics(robot, friction=False)
    t = np.linspace(0.0, piece.duration, samples)
    q, qd, qdd = piece.sample(t)
    tau = rnea.torque(q, qd, qdd, payload) + robot.friction_coulomb * np.sign(qd)
    return round(100.0 * (float(np.max(np.abs(tau) / robot.limits.torque_max)) - 1.0), 3)


def violation(usage: V.LimitUsage) -> dict[str, float]:
    return {f: round(100.0 * usage.violation(f), 3) for f in FAMILIES if usage.peak(f).max() > 0}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--json", help="write the figures to this file")
    parser.add_argument("--samples", type=int, default=20_001, help="re-sampling instants (>= 20 000)")
    args = parser.parse_args()
    smec6, arm = fr.load("smec6"), ur5()
    cases = list(joint_cases(smec6, arm))
    extra = cartesian_case(smec6)
    if extra is not None:
        cases.append(extra)
    results = []
    for name, robot, path, payload, accel, cap, tangent in cases:
        checked = robot if accel is None else ML.with_acceleration_max(robot, accel)
        print(f"\n== {name}: path length {path.path_interval[1] - path.path_interval[0]:.3f}")
        print(f"{'grid':>5} {'TOPP-RA s':>10} {'solve s':>8}  {'overshoot % (vel, acc, tau, tool)':<70}"
              f"{'fixed s':>9} {'ratio':>7} {'ratio*':>7} {'worst %':>8} {'solves':>6} {'grid':>5} "
              f"{'total s':>8}  stages s")  # fmt: skip
        case = {"case": name, "grids": []}
        fixed_400 = None
        for n in GRIDS:
            grid = T.uniform_gridpoints(path, n)
            plain = C.plain_toppra_constraints(robot, payload, cap, tangent, accel)
            tic = time.perf_counter()
            raw = T.toppra_piece(path, plain, grid, payload_start=payload_parameters(payload), tool_speed_cap=cap)
            raw_seconds = time.perf_counter() - tic
            raw_usage = V.verify_piece(checked, raw, args.samples)
            own_model = toppra_model_torque_overshoot(robot, raw, payload, args.samples)
            fixed = T.parametrize_path(path, robot, payload, tool_speed_cap=cap, tool_tangent=tangent, gridpoints=n,
                                       acceleration_max=accel)  # fmt: skip
            fixed_usage = V.verify_piece(checked, fixed, args.samples)
            stats = fixed.report.stats
            if n == 400:
                fixed_400 = fixed
            over = violation(raw_usage)
            over["torque_toppra_model"] = own_model
            print(f"{n:5d} {raw.duration:10.4f} {raw_seconds:8.3f}  {str(over):<70}{fixed.duration:9.4f} "
                  f"{fixed.duration / raw.duration:7.4f} {fixed.duration / stats.reference_duration:7.4f} "
                  f"{100 * (fixed_usage.max_ratio - 1):+8.4f} {stats.iterations:6d} "
                  f"{stats.gridpoints:5d} {stats.stage_seconds['total']:8.3f}  "
                  + ", ".join(f"{k} {v:.3f}" for k, v in stats.stage_seconds.items() if k != "total"))  # fmt: skip
            case["grids"].append({
                "gridpoints": n, "toppra_duration": raw.duration, "toppra_seconds": raw_seconds,
                "toppra_overshoot_percent": over, "fixed_duration": fixed.duration,
                "ratio": fixed.duration / raw.duration, "reference_duration": stats.reference_duration,
                "ratio_to_reference": fixed.duration / stats.reference_duration,
                "fixed_worst_percent": 100 * (fixed_usage.max_ratio - 1),
                "solves": stats.iterations, "final_gridpoints": stats.gridpoints, "stage_seconds": stats.stage_seconds,
            })  # fmt: skip
        jerk_max = ML.default_motion_limits(robot, payload).jerk_max
        tic = time.perf_counter()
        jerky = J.jerk_limited_piece(path, robot, jerk_max, payload, tool_speed_cap=cap, tool_tangent=tangent,
                                     warm_start=fixed_400, acceleration_max=accel)  # fmt: skip
        jerk_seconds = time.perf_counter() - tic
        jerk_usage = V.verify_piece(checked, jerky, args.samples, jerk_max=jerk_max)
        stages = ", ".join(f"{k} {v:.3f}" for k, v in jerky.report.stats.stage_seconds.items())
        print(f"jerk-limited: {jerky.duration:.4f} s = {jerky.duration / fixed_400.duration:.4f} x TOPP-RA (400), "
              f"worst {100 * (jerk_usage.max_ratio - 1):+.4f} % ({jerk_usage.worst()[0]}), "
              f"{jerky.report.stats.iterations} solves, {jerk_seconds:.2f} s ({stages})")  # fmt: skip
        spans = [(a.constraint, round(a.s_start, 3), round(a.s_end, 3)) for a in fixed_400.report.active_spans]
        print("active (400 grid points):", spans)
        print("peak |qd|/v_max:", np.round(fixed_400.report.peak_velocity_ratio, 3),
              " peak |tau|/tau_max:", np.round(fixed_400.report.peak_torque_ratio, 3))  # fmt: skip
        case.update({
            "jerk_duration": jerky.duration, "jerk_ratio": jerky.duration / fixed_400.duration,
            "jerk_worst_percent": 100 * (jerk_usage.max_ratio - 1), "jerk_seconds": jerk_seconds,
            "active_spans_400": spans, "report_400": fixed_400.report.to_dict(),
        })  # fmt: skip
        results.append(case)
    if args.json:
        with open(args.json, "w") as f:
            json.dump(results, f, indent=1)


if __name__ == "__main__":
    main()
