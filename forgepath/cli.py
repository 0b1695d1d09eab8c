"""The `forgepath` command line: a thin layer over the Python API."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

from . import __version__
from .robots import RobotError, builtin_names, load
from .robots.errors import DynamicsBuildError
from .scenario import ScenarioError, load_scenario, scenario_json_schema


def _table(rows: list[list[str]], header: list[str]) -> str:
    widths = [max(len(str(r[i])) for r in [header, *rows]) for i in range(len(header))]
    line = "  ".join(h.rjust(w) for h, w in zip(header, widths))
    out = [line, "  ".join("-" * w for w in widths)]
    out += ["  ".join(str(c).rjust(w) for c, w in zip(r, widths)) for r in rows]
    return "\n".join(out)


def _fmt(x: float, digits: int = 1) -> str:
    return "inf" if not np.isfinite(x) else f"{x:.{digits}f}"


def cmd_robots(args: argparse.Namespace) -> int:
    names = args.names or builtin_names()
    for name in names:
        robot = load(name)
        lim = robot.limits
        print(f"{robot.name}: {robot.nq} joints, tool frame '{robot.tool_frame}'")
        if robot.source is not None:
            print(f"  from {robot.source}")
        rows = []
        for i, joint in enumerate(robot.joint_names):
            row = [
                joint,
                f"{np.rad2deg(lim.position_min[i]):.0f} .. {np.rad2deg(lim.position_max[i]):.0f}",
                _fmt(np.rad2deg(lim.velocity_max[i]), 0),
                _fmt(lim.acceleration_max[i], 1),
                _fmt(lim.torque_rated[i], 0),
                _fmt(lim.torque_max[i], 0),
            ]
            if robot.drives is not None:
                d = robot.drives[i]
                row += [f"{d.gear_ratio:g}", f"{d.efficiency:g}", f"{d.armature:.2f}"]
            rows.append(row)
        header = ["joint", "range deg", "max deg/s", "max rad/s2", "rated Nm", "max Nm"]
        if robot.drives is not None:
            header += ["gear N", "eta", "armature kgm2"]
        print(_table(rows, header))
        print()
    if robot.drives is not None:
        print("Joint-side limits from Table 1: max speed = motor max speed / N; torque = N * eta * motor torque;")
        print("acceleration = max torque / armature (the unloaded rotor: a hard bound; torque binds first); armature = N^2 J_rotor.")
    return 0


def cmd_schema(args: argparse.Namespace) -> int:
    """Print the JSON Schema of scenario files (for editors and validators), or check files."""
    if not args.check:
        print(json.dumps(scenario_json_schema(), indent=2))
        return 0
    for path in args.check:  # the first bad file raises ScenarioError: main reports it
        scenario = load_scenario(path)
        print(f"{path}: ok ({len(scenario.segments)} segments)")
    return 0


def cmd_plan(args: argparse.Namespace) -> int:
    from .plan_output import write_plan
    from .planner import plan

    result = plan(args.scenario, jerk_limited=not args.no_jerk_limit, progress=True)
    out = write_plan(result, args.output)
    summary = result.summary()
    print(f"{summary['scenario']}: {summary['duration_s']:.3f} s, "
          f"{'within' if summary['within_limits'] else 'BEYOND'} the limits; written to {out}")  # fmt: skip
    peaks = summary["peak_percent_of_limit"]
    rows = [[j, f"{peaks['velocity'][j]:.0f}", f"{peaks['acceleration'][j]:.0f}", f"{peaks['torque'][j]:.0f}"]
            for j in result.robot.joint_names]  # fmt: skip
    print(_table(rows, ["joint", "peak speed %", "peak accel %", "peak torque %"]))
    return 0


DEFAULT_SCENARIO = "deburr_casting.yaml"
METRIC_ROWS = (
    ("rms_position_error_mm", "RMS position error [mm]", 3),
    ("max_position_error_mm", "max position error [mm]", 3),
    ("rms_orientation_error_deg", "RMS orientation error [deg]", 3),
    ("rms_force_error_N", "RMS normal force error [N]", 2),
    ("force_overshoot_pct", "force overshoot at impact [%]", 1),
    ("torque_saturation_s", "torque saturation [s]", 3),
    ("joint_limit_violations", "joint limit violations", 0),
    ("qp_solve_us_p50", "QP solve p50 [us]", 1),
    ("qp_solve_us_p99", "QP solve p99 [us]", 1),
    ("step_us_p99", "controller step p99 [us]", 1),
    ("realtime_factor", "real-time factor", 1),
)


def _default_scenario() -> Path:
    """scenarios/deburr_casting.yaml of the working directory, else of the forgepath checkout."""
    for root in (Path.cwd(), Path(__file__).resolve().parent.parent):
        candidate = root / "scenarios" / DEFAULT_SCENARIO
        if candidate.exists():
            return candidate
    raise FileNotFoundError(f"no scenarios/{DEFAULT_SCENARIO} here; name a scenario file")


def _metrics_table(results: dict) -> str:
    rows = []
    for key, label, digits in METRIC_ROWS:
        row = [label]
        for result in results.values():
            value = result.metrics.get(key, float("nan"))
            row.append("n/a" if value is None or not np.isfinite(value) else f"{value:.{digits}f}")
        rows.append(row)
    return _table(rows, ["metric", *results.keys()])


def cmd_simulate(args: argparse.Namespace) -> int:
    from .simulate import simulate
    from .simulation_output import write_simulation

    result = simulate(args.scenario, controller=args.controller, seed=args.seed)
    write_simulation(result, args.output, label=f"{result.plan.scenario.name} / {args.controller}")
    print(_metrics_table({args.controller: result}))
    print(f"written to {args.output}")
    return 0


def cmd_compare(args: argparse.Namespace) -> int:
    from .planner import plan
    from .simulate import simulate

    planned = plan(args.scenario, progress=True)
    results = {name: simulate(None, controller=name, seed=args.seed, plan=planned) for name in args.controllers}
    print(f"{planned.scenario.name}: {planned.trajectory.duration:.2f} s, seed {args.seed}")
    print(_metrics_table(results))
    return 0


def cmd_run(args: argparse.Namespace) -> int:
    from .plan_output import atomic_directory, write_plan_files
    from .planner import plan
    from .simulate import simulate
    from .simulation_output import _json_ready, write_simulation_files

    scenario = args.scenario or _default_scenario()
    planned = plan(scenario, progress=True)
    results = {name: simulate(None, controller=name, seed=args.seed, plan=planned) for name in ("hybrid", "pid")}
    output = Path(args.output or Path("out") / planned.scenario.name)
    with atomic_directory(output) as out:
        (out / "plan").mkdir()
        write_plan_files(planned, out / "plan")
        for name, result in results.items():
            (out / name).mkdir()
            write_simulation_files(out / name, result, f"{planned.scenario.name} / {name}")
        comparison = {name: _json_ready(r.metrics) for name, r in results.items()}
        (out / "comparison.json").write_text(json.dumps(comparison, indent=2) + "\n")
    print(f"{planned.scenario.name}: planned {planned.trajectory.duration:.2f} s; report in {output}")
    print(_metrics_table(results))
    return 0


def cmd_export_c(args: argparse.Namespace) -> int:
    from .export import export_c

    from forgepath.control.new_directory import check_new_directory

    output = Path(args.output)
    check_new_directory(output)  # before planning, which takes seconds
    exported = export_c(args.scenario, output, control_dt=args.control_dt, progress=True)
    sizes = exported.source_bytes()
    print(f"exported the hybrid controller of {args.scenario} to {output}")
    print(f"  reference: {exported.reference.samples} samples every {exported.reference.period * 1e3:g} ms "
          f"({exported.reference.duration:.2f} s); QP {exported.qp.n} variables x {exported.qp.m} rows")  # fmt: skip
    print("  sources: " + ", ".join(f"{k} {v / 1024:.0f} KiB" for k, v in sizes.items()))
    print(f"  build: make -C {output}   (or: cmake -S {output} -B {output}/build && cmake --build {output}/build)")
    print(f"  API: {exported.header}")
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="forgepath",
        description="Trajectory planning and hybrid position/force control for robots in forging and casting cells.",
    )
    parser.add_argument("--version", action="version", version=f"forgepath {__version__}")
    sub = parser.add_subparsers(dest="command", required=True)
    p = sub.add_parser("robots", help="list the built-in robots and their joint limits")
    p.add_argument("names", nargs="*", help="robot names or URDF/MJCF files (default: all built-in robots)")
    p.set_defaults(func=cmd_robots)
    p = sub.add_parser("plan", help="plan a scenario: trajectory CSV/NPZ, JSON summary and plots")
    p.add_argument("scenario", help="scenario YAML file")
    p.add_argument("-o", "--output", required=True, help="output folder (replaced as a whole when done)")
    p.add_argument("--no-jerk-limit", action="store_true", help="keep TOPP-RA's time-optimal timing, no jerk limits")
    p.set_defaults(func=cmd_plan)
    p = sub.add_parser("simulate", help="plan a scenario and track it with a controller in MuJoCo")
    p.add_argument("scenario", help="scenario YAML file")
    p.add_argument("--controller", default="hybrid", help="hybrid (default), pid or ctc")
    p.add_argument("--seed", type=int, default=0, help="seed of the sensor noise")
    p.add_argument("-o", "--output", required=True, help="output folder (replaced as a whole when done)")
    p.set_defaults(func=cmd_simulate)
    p = sub.add_parser("compare", help="run several controllers on the same plan and print a table")
    p.add_argument("scenario", help="scenario YAML file")
    p.add_argument("--controllers", nargs="+", default=["hybrid", "pid", "ctc"])
    p.add_argument("--seed", type=int, default=0)
    p.set_defaults(func=cmd_compare)
    p = sub.add_parser("run", help="the main job: plan, simulate hybrid and PID, write the report folder")
    p.add_argument("scenario", nargs="?", help=f"scenario YAML file (default scenarios/{DEFAULT_SCENARIO})")
    p.add_argument("-o", "--output", help="report folder (default out/<scenario name>)")
    p.add_argument("--seed", type=int, default=0)
    p.set_defaults(func=cmd_run)
    p = sub.add_parser("export-c", help="write the scenario's hybrid controller as a self-contained C99 library")
    p.add_argument("scenario", help="scenario YAML file")
    p.add_argument("-o", "--output", required=True, help="folder to create (must not exist or be empty)")
    p.add_argument("--control-dt", type=float, default=0.001, help="control period, s (default 0.001)")
    p.set_defaults(func=cmd_export_c)
    p = sub.add_parser("schema", help="print the JSON Schema of the scenario file format")
    p.add_argument("--check", nargs="+", metavar="SCENARIO", help="instead, load and check these scenario files")
    p.set_defaults(func=cmd_schema)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return args.func(args)
    except (RobotError, DynamicsBuildError, ScenarioError, FileNotFoundError, FileExistsError) as exc:
        print(f"forgepath: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
