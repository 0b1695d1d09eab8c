"""The `forgepath` command line: a thin layer over the Python API."""

from __future__ import annotations

import argparse
import json
import sys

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
    p = sub.add_parser("schema", help="print the JSON Schema of the scenario file format")
    p.add_argument("--check", nargs="+", metavar="SCENARIO", help="instead, load and check these scenario files")
    p.set_defaults(func=cmd_schema)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return args.func(args)
    except (RobotError, DynamicsBuildError, ScenarioError) as exc:
        print(f"forgepath: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
