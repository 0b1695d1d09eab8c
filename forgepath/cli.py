"""The `forgepath` command line: a thin layer over the Python API.

Every user error is one line on stderr naming what is wrong and where, and each kind of outcome
has its exit code (``forgepath.exit_codes``). Progress goes to stderr, results to stdout, and
``-v`` / ``-q`` set how much is logged.
"""

from __future__ import annotations

import argparse
import difflib
import json
import logging
import os
import sys
import traceback
from pathlib import Path

import numpy as np

from . import __version__
from .exit_codes import ExitCode, describe, exit_code_of
from .output_folder import OutputExistsError, check_output_folder
from .progress import PlanProgress, SimulationProgress
from .robots import RobotError, builtin_names, load
from .scenario import Scenario, ScenarioError, load_scenario, scenario_json_schema
from .termination import interrupt_exit_code, interrupt_reason, terminating_signals_interrupt

_log = logging.getLogger("forgepath")

DEFAULT_SCENARIO = "deburr_casting.yaml"
METRIC_ROWS = (
    ("rms_position_error_mm", "RMS position error [mm]", 3),
    ("max_position_error_mm", "max position error [mm]", 3),
    ("rms_orientation_error_deg", "RMS orientation error [deg]", 3),
    ("rms_force_error_N", "RMS normal force error [N]", 2),
    ("force_overshoot_pct", "force overshoot at impact [%]", 1),
    ("torque_saturation_s", "torque saturation [s]", 3),
    ("joint_limit_violations", "joint limit violations", 0),
    ("unplanned_contact_peak_force_N", "unplanned contact peak [N]", 1),
    ("failed_solves", "failed QP solves (held)", 0),
    ("qp_solve_us_p50", "QP solve p50 [us]", 1),
    ("qp_solve_us_p99", "QP solve p99 [us]", 1),
    ("step_us_p99", "controller step p99 [us]", 1),
    ("realtime_factor", "real-time factor", 1),
)


class UsageError(Exception):
    """The command line asks for something that does not exist (exit code USAGE)."""


class _Parser(argparse.ArgumentParser):
    """argparse, but a usage error is one line (with a pointer to --help), exit code USAGE."""

    def error(self, message: str) -> None:  # type: ignore[override]
        self.exit(int(ExitCode.USAGE), f"{self.prog}: error: {message} (see {self.prog} --help)\n")


# -- small helpers ------------------------------------------------------------------------------


def _table(rows: list[list[str]], header: list[str]) -> str:
    widths = [max(len(str(r[i])) for r in [header, *rows]) for i in range(len(header))]
    line = "  ".join(h.rjust(w) for h, w in zip(header, widths))
    out = [line, "  ".join("-" * w for w in widths)]
    out += ["  ".join(str(c).rjust(w) for c, w in zip(r, widths)) for r in rows]
    return "\n".join(out)


def _fmt(x: float, digits: int = 1) -> str:
    return "inf" if not np.isfinite(x) else f"{x:.{digits}f}"


def _default_scenario() -> Path:
    """scenarios/deburr_casting.yaml of the working directory, else of the forgepath checkout."""
    for root in (Path.cwd(), Path(__file__).resolve().parent.parent):
        candidate = root / "scenarios" / DEFAULT_SCENARIO
        if candidate.exists():
            return candidate
    raise ScenarioError(
        Path("scenarios") / DEFAULT_SCENARIO, "", None, "no default scenario here; name a scenario file"
    )


def _check_controllers(names: list[str]) -> None:
    """Unknown controller names are usage errors, found before any planning."""
    from forgepath.control.registry import controller_names

    known = controller_names()
    for name in names:
        if name not in known:
            guess = difflib.get_close_matches(name, known, n=1)
            hint = f"; did you mean '{guess[0]}'?" if guess else ""
            raise UsageError(f"unknown controller '{name}' (choose from {', '.join(known)}){hint}")


def _changed(args: argparse.Namespace, path, uses: tuple[str, ...] = ("simulation", "controller")):
    """The scenario file `path` with the command's --set values (a ChangedScenario); a value
    the command does not use (a simulation setting for ``plan``) is an error, not ignored."""
    from .overrides import ChangedScenario, with_values

    sets = getattr(args, "set", None) or []
    if not sets:
        return ChangedScenario(load_scenario(path))
    changed = with_values(path, sets)
    for key, kind in changed.kinds.items():
        if kind != "scenario" and kind not in uses:
            raise ScenarioError(Path(path), f"--set {key}", None,
                                f"a {kind} {'setting' if kind == 'simulation' else 'option'}, which "
                                f"'forgepath {args.command}' does not use")  # fmt: skip
    _log.info("%s with %s", changed.scenario.name, ", ".join(f"{k}={v}" for k, v in changed.values.items()))
    return changed


def _plan(args: argparse.Namespace, scenario, jerk_limited: bool = True):
    from .planner import plan

    loaded = scenario if isinstance(scenario, Scenario) else load_scenario(scenario)
    bar = PlanProgress(f"planning {loaded.name}", enabled=not args.quiet)
    try:
        return plan(loaded, jerk_limited=jerk_limited, progress=bar,
                    allow_collisions=getattr(args, "allow_collisions", False),
                    slow_for_stops=getattr(args, "slow_for_stops", False))  # fmt: skip
    finally:
        bar.close()


def _simulate(args: argparse.Namespace, planned, controller: str, changed=None, controller_options: bool = True):
    """Simulate `controller` on `planned` with the --set settings and options of `changed`
    (its controller.* options only if `controller_options`)."""
    from .control.registry import ControllerOptionError
    from .simulate import simulate

    keywords = changed.simulate_keywords(controller_options) if changed is not None else {}
    bar = SimulationProgress(f"simulating {controller}", enabled=not args.quiet)
    try:
        duration = getattr(args, "duration", None)
        return simulate(None, controller=controller, seed=args.seed, plan=planned, duration=duration, progress=bar,
                        **keywords)  # fmt: skip
    except ControllerOptionError as exc:  # name the --set it came from
        keys = [k for k, kind in changed.kinds.items() if kind == "controller"] if changed is not None else []
        if not keys:
            raise
        raise ScenarioError(planned.scenario.source, f"--set {', '.join(keys)}", None, f"{controller}: {exc}") from None
    finally:
        bar.close()


def _write_values(folder: Path, changed) -> None:
    """set.json: what --set changed, kept with the outputs it changed."""
    if changed.values:
        (folder / "set.json").write_text(json.dumps(changed.values, indent=2) + "\n")


def _report_safety(results: dict) -> ExitCode:
    from .simulate import safety_problems  # here: the simulator (MuJoCo) loads after MUJOCO_GL is chosen

    code = ExitCode.OK
    for name, result in results.items():
        for problem in safety_problems(result):
            _log.error("%s: %s", name, problem)
            code = ExitCode.LIMITS_OR_SAFETY
    return code


def _metrics_table(results: dict) -> str:
    rows = []
    for key, label, digits in METRIC_ROWS:
        row = [label]
        for result in results.values():
            value = result.metrics.get(key, float("nan"))
            row.append("n/a" if value is None or not np.isfinite(value) else f"{value:.{digits}f}")
        rows.append(row)
    return _table(rows, ["metric", *results.keys()])


def _render_video(args: argparse.Namespace, result, path: Path, controller: str) -> None:
    """video.mp4 of a run: 720p, 30 fps, at --video-speed x real time (the overlay says so when
    it is not 1), without shadows, which would double the rendering time in software OpenGL."""
    from .video import render_simulation_video

    _log.info("rendering %s", path.name)
    render_simulation_video(result, path, speed=args.video_speed, shadows=False, title=f"{result.plan.scenario.name} / {controller}",
                            progress=False if args.quiet else None)  # fmt: skip


# -- commands -----------------------------------------------------------------------------------


def cmd_robots(args: argparse.Namespace) -> ExitCode:
    names = args.names or builtin_names()
    if (args.urdf or args.mjcf) and len(names) != 1:
        raise UsageError("--urdf / --mjcf write one robot's description: name exactly one robot")
    for name in names:
        robot = load(name)
        if args.urdf or args.mjcf:
            return _write_descriptions(robot, args)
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
        print(
            "acceleration = max torque / armature (the unloaded rotor: a hard bound; torque binds first); armature = N^2 J_rotor."
        )
    return ExitCode.OK


def _write_descriptions(robot, args: argparse.Namespace) -> ExitCode:
    """`robots NAME --urdf FILE --mjcf FILE`: the descriptions the robot object holds."""
    from .plan_output import write_text_atomically

    targets = [(args.urdf, robot.urdf, "URDF"), (args.mjcf, robot.mjcf, "MJCF")]
    for path, text, kind in targets:
        if path is None:
            continue
        if text is None:
            raise RobotError(f"robot '{robot.name}' has no {kind} description (it was loaded from {robot.source})")
        path = Path(path)
        if path.exists() and not args.force:
            raise OutputExistsError(f"{path} exists: choose another file, or pass --force to replace it")
        write_text_atomically(path, text)
        print(f"{robot.name}: {kind} written to {path}")
    return ExitCode.OK


def cmd_schema(args: argparse.Namespace) -> ExitCode:
    """Print the JSON Schema of scenario files (for editors and validators), or check files."""
    if not args.check:
        print(json.dumps(scenario_json_schema(), indent=2))
        return ExitCode.OK
    bad = 0
    for path in args.check:  # every file, as a linter checks them: all the bad ones are listed
        try:
            scenario = load_scenario(path)
        except ScenarioError as exc:
            _print_error(exc, args.verbose)
            bad += 1
            continue
        print(f"{path}: ok ({len(scenario.segments)} segments)")
    if bad and len(args.check) > 1:
        print(f"{bad} of {len(args.check)} scenario files have problems", file=sys.stderr)
    return ExitCode.BAD_INPUT if bad else ExitCode.OK


def cmd_plan(args: argparse.Namespace) -> ExitCode:
    from .plan_output import atomic_directory, write_plan_files

    output = check_output_folder(args.output, args.force)
    changed = _changed(args, args.scenario, uses=())
    result = _plan(args, changed.scenario, jerk_limited=not args.no_jerk_limit)
    with atomic_directory(output) as staging:
        write_plan_files(result, staging)
        _write_values(staging, changed)
    out = output
    summary = result.summary()
    within = summary["within_limits"]
    print(f"{summary['scenario']}: {summary['duration_s']:.3f} s, "
          f"{'within' if within else 'BEYOND'} the limits; written to {out}")  # fmt: skip
    peaks = summary["peak_percent_of_limit"]
    rows = [[j, f"{peaks['velocity'][j]:.0f}", f"{peaks['acceleration'][j]:.0f}", f"{peaks['torque'][j]:.0f}"]
            for j in result.robot.joint_names]  # fmt: skip
    print(_table(rows, ["joint", "peak speed %", "peak accel %", "peak torque %"]))
    stops = summary.get("protective_stops")
    if stops is None and summary.get("collision") is not None:
        print("protective stops: not checked (no C compiler for the controller's braking)")
    if stops is not None:
        closest = stops["min_clearance_m"]
        where = f"{' / '.join(stops['closest_pair'] or ())} at t = {stops['t_s']:.2f} s" if closest is not None else ""
        if closest is None:
            room = "no braking near the cell"
        elif closest < 0.0:
            room = f"a collision {-1e3 * closest:.1f} mm deep ({where})"
        else:
            room = f"the closest {1e3 * closest:.1f} mm ({where})"
        print(f"protective stops from {stops['stops_checked']} states of the free motion: {room}; braking up to "
              f"{max(stops['braking_distance_deg']):.1f} deg in {stops['braking_time_s']:.2f} s")  # fmt: skip
    for slowed in result.slowed:
        print(f"slowed for its protective stops: segment '{slowed.name}' to {slowed.caps}")
    if not within:
        _log.error(
            "%s: the plan goes beyond the limits (summary.json says where); written for inspection", summary["scenario"]
        )
        return ExitCode.LIMITS_OR_SAFETY
    collision = summary.get("collision")
    if collision is not None and not collision["collision_free"]:
        _log.error("%s: segments %s collide or come closer than the clearance (summary.json, clearance.png); "
                   "written for inspection", summary["scenario"], ", ".join(collision["violations"]))  # fmt: skip
        return ExitCode.LIMITS_OR_SAFETY
    if stops is not None and stops["problems"]:
        _log.error("%s: %s (summary.json: protective_stops); written for inspection", summary["scenario"],
                   "; ".join(stops["problems"]))  # fmt: skip
        return ExitCode.LIMITS_OR_SAFETY
    return ExitCode.OK


def cmd_simulate(args: argparse.Namespace) -> ExitCode:
    from .plan_output import atomic_directory
    from .simulation_output import write_simulation_files

    _check_controllers([args.controller])
    output = check_output_folder(args.output, args.force)
    changed = _changed(args, args.scenario)
    planned = _plan(args, changed.scenario, jerk_limited=not args.no_jerk_limit)
    result = _simulate(args, planned, args.controller, changed)
    with atomic_directory(output) as out:
        write_simulation_files(out, result, f"{planned.scenario.name} / {args.controller}")
        _write_values(out, changed)
        if args.video:
            _render_video(args, result, out / "video.mp4", args.controller)
    print(_metrics_table({args.controller: result}))
    print(f"written to {output}")
    return _report_safety({args.controller: result})


def cmd_compare(args: argparse.Namespace) -> ExitCode:
    _check_controllers(args.controllers)
    changed = _changed(args, args.scenario)
    tuned = [k for k, kind in changed.kinds.items() if kind == "controller" and k.startswith("controller.")]
    if tuned and "hybrid" not in args.controllers:
        raise UsageError(f"--set {tuned[0]}: controller options tune the hybrid controller in compare, "
                         "which --controllers leaves out (simulate --controller NAME --set ... tunes another)")  # fmt: skip
    planned = _plan(args, changed.scenario)
    # As in run: controller.* options tune the hybrid controller, the baselines run as tuned by default.
    results = {name: _simulate(args, planned, name, changed, name == "hybrid") for name in args.controllers}
    changes = "".join(f", {key}={value}" for key, value in changed.values.items())
    print(f"{planned.scenario.name}: {planned.trajectory.duration:.2f} s, seed {args.seed}{changes}")
    print(_metrics_table(results))
    return _report_safety(results)


def cmd_run(args: argparse.Namespace) -> ExitCode:
    """Plan, simulate hybrid and PID, write the report folder; with --sweep also the default
    robustness sweep into its robustness/ (a pass rate below 100 % is a warning, not an exit code;
    a run of it that ended in an internal error is INTERNAL_ERROR)."""
    from .plan_output import atomic_directory, write_plan_files
    from .report_html import ROBUSTNESS_FOLDER, write_html_report
    from .simulation_output import _json_ready, write_simulation_files

    changed = _changed(args, args.scenario or _default_scenario())
    scenario = changed.scenario
    name = scenario.name
    output = check_output_folder(args.output or Path("out") / name, args.force)
    planned = _plan(args, scenario)
    # controller.* options tune the hybrid controller; the PID baseline runs as industry tunes it
    # (the model errors and settings apply to both).
    results = {controller: _simulate(args, planned, controller, changed, controller == "hybrid")
               for controller in ("hybrid", "pid")}  # fmt: skip
    with atomic_directory(output) as out:
        _write_values(out, changed)
        (out / "plan").mkdir()
        write_plan_files(planned, out / "plan")
        for controller, result in results.items():
            (out / controller).mkdir()
            write_simulation_files(out / controller, result, f"{planned.scenario.name} / {controller}")
            if not args.no_video:
                _render_video(args, result, out / controller / "video.mp4", controller)
        comparison = {controller: _json_ready(r.metrics) for controller, r in results.items()}
        (out / "comparison.json").write_text(json.dumps(comparison, indent=2) + "\n")
        robustness = None
        if args.sweep:
            from .sweep.progress import SweepProgressBar
            from .sweep.robustness import robustness_sweep

            bar = SweepProgressBar(f"robustness sweep {name}", enabled=not args.quiet)
            try:  # on the plan just made: the sweep plans nothing
                robustness = robustness_sweep(scenario, out / ROBUSTNESS_FOLDER, plan=planned, progress=bar,
                                              values=changed.values)  # fmt: skip
            finally:
                bar.close()
        write_html_report(out, planned, results)
    print(f"{planned.scenario.name}: planned {planned.trajectory.duration:.2f} s; report in {output / 'index.html'}")
    print(_metrics_table(results))
    if robustness is not None:
        swept = robustness.summary
        print(f"robustness: {swept['passed']} of {swept['runs']} runs passed ({100 * (swept['pass_rate'] or 0):.1f} %); "
              f"table {output / ROBUSTNESS_FOLDER / 'results.csv'}")  # fmt: skip
    code = _report_safety(results)
    if robustness is not None:
        from .sweep.command import errors_exit_code
        from .sweep.results import JOURNAL

        code = errors_exit_code(f"robustness sweep {name}", robustness.summary,
                                output / ROBUSTNESS_FOLDER / JOURNAL) or code  # fmt: skip
    if not planned.summary()["within_limits"]:
        _log.error("%s: the plan goes beyond the limits (plan/summary.json says where)", name)
        code = ExitCode.LIMITS_OR_SAFETY
    return code


def cmd_view(args: argparse.Namespace) -> ExitCode:
    from .viewer import require_display, view_simulation

    _check_controllers([args.controller])
    require_display()  # before planning and simulating: say at once when there is no display
    changed = _changed(args, args.scenario)
    planned = _plan(args, changed.scenario)
    result = _simulate(args, planned, args.controller, changed)
    view_simulation(result)
    return _report_safety({args.controller: result})


def cmd_export_c(args: argparse.Namespace) -> ExitCode:
    from .export import export_c
    from .plan_output import atomic_directory

    output = check_output_folder(args.output, args.force)  # before planning, which takes seconds
    changed = _changed(args, args.scenario, uses=("controller",))
    planned = _plan(args, changed.scenario)
    with atomic_directory(output) as staging:
        exported = export_c(None, staging, plan=planned, control_dt=args.control_dt, **changed.controller)
        _write_values(staging, changed)
        sizes = exported.source_bytes()  # here: the staging folder is renamed into place next
    print(f"exported the hybrid controller of {args.scenario} to {output}")
    print(f"  reference: {exported.reference.samples} samples every {exported.reference.period * 1e3:g} ms "
          f"({exported.reference.duration:.2f} s); QP {exported.qp.n} variables x {exported.qp.m} rows")  # fmt: skip
    print("  sources: " + ", ".join(f"{k} {v / 1024:.0f} KiB" for k, v in sizes.items()))
    print(f"  build: make -C {output}   (or: cmake -S {output} -B {output}/build && cmake --build {output}/build)")
    print(f'  on the target\'s own CPU: make -C {output} CFLAGS="-O3 -march=native"   (about a quarter faster)')
    print(f"  API: {output / Path(exported.header).name}")
    return ExitCode.OK


def cmd_sweep(args: argparse.Namespace) -> ExitCode:
    """Robustness sweep on Dask: OK when it ran (some runs may fail: a warning says how many),
    INTERNAL_ERROR / ENVIRONMENT when a run ended in a bug / could not run on its worker,
    LIMITS_OR_SAFETY below the sweep's min_pass_rate; a bad sweep file is BAD_INPUT (SweepError)."""
    from .sweep.command import sweep_command

    return sweep_command(args)


# -- the parser ---------------------------------------------------------------------------------


def _slow_option(p: argparse.ArgumentParser) -> None:
    p.add_argument("--slow-for-stops", action="store_true",
                   help="slow a segment down until every protective stop from it keeps the clearance and the joint "
                        "ranges, instead of refusing the plan (summary.json: slowed_for_stops)")  # fmt: skip


def _output_options(p: argparse.ArgumentParser, required: bool = True, what: str = "output folder") -> None:
    p.add_argument("-o", "--output", required=required, metavar="FOLDER",
                   help=f"{what}: must be new or empty, unless --force (written whole, then renamed into place)")  # fmt: skip
    p.add_argument("--force", action="store_true", help="replace the output folder if it exists")


SET_HELP = (
    "change one value for this command (repeatable), as a sweep's set: does (docs/cli.md): a scenario "
    "value (payloads.spindle.mass=25kg), a simulation setting (noise_wrench=2) or a controller option "
    "(controller.approach.max_depth=30mm)"
)


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(
        prog="forgepath",
        description="Trajectory planning and hybrid position/force control for robots in forging and casting cells.",
        epilog="exit codes:\n" + describe(),
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("--version", action="version", version=f"forgepath {__version__}")
    common = argparse.ArgumentParser(add_help=False)
    loudness = common.add_mutually_exclusive_group()
    loudness.add_argument(
        "-v", "--verbose", action="count", default=0, help="log more (-v: steps, -vv: debug, tracebacks)"
    )
    loudness.add_argument("-q", "--quiet", action="store_true", help="only errors: no progress bars, no warnings")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)

    def command(name: str, help_text: str) -> argparse.ArgumentParser:
        return sub.add_parser(name, help=help_text, description=help_text, parents=[common])

    p = command("robots", "list the built-in robots and their joint limits, or write one's URDF/MJCF")
    p.add_argument("names", nargs="*", help="robot names or URDF/MJCF files (default: all built-in robots)")
    p.add_argument("--urdf", metavar="FILE", help="write the robot's URDF (Pinocchio's description) to FILE")
    p.add_argument("--mjcf", metavar="FILE", help="write the robot's MJCF (MuJoCo's description) to FILE")
    p.add_argument("--force", action="store_true", help="replace FILE if it exists")
    p.set_defaults(func=cmd_robots)

    p = command("plan", "plan a scenario: trajectory CSV/NPZ, JSON summary and plots")
    p.add_argument("scenario", help="scenario YAML file")
    _output_options(p)
    p.add_argument("--no-jerk-limit", action="store_true", help="keep TOPP-RA's time-optimal timing, no jerk limits")
    p.add_argument("--allow-collisions", action="store_true",
                   help="write a plan that collides or breaks the clearance, for inspection (exit code 4)")  # fmt: skip
    _slow_option(p)
    p.add_argument("--set", action="append", metavar="KEY=VALUE", help=SET_HELP)
    p.set_defaults(func=cmd_plan)

    p = command("simulate", "plan a scenario and track it with a controller in MuJoCo")
    p.add_argument("scenario", help="scenario YAML file")
    p.add_argument("--controller", default="hybrid", help="hybrid (default), pid or ctc")
    p.add_argument("--seed", type=int, default=0, help="seed of the sensor noise")
    p.add_argument(
        "--duration", type=float, metavar="S", help="simulate only the first S seconds (default: the whole plan)"
    )
    p.add_argument("--no-jerk-limit", action="store_true", help="plan without jerk limits (as a sweep with "
                   "planning: {jerk_limited: false} does)")  # fmt: skip
    _slow_option(p)
    p.add_argument("--video", action="store_true", help="also render video.mp4 of the run (720p, 30 fps)")
    p.add_argument(
        "--video-speed", type=float, default=1.0, metavar="X", help="video playback speed, x real time (default 1)"
    )
    _output_options(p)
    p.add_argument("--set", action="append", metavar="KEY=VALUE", help=SET_HELP)
    p.set_defaults(func=cmd_simulate)

    p = command("compare", "run several controllers on the same plan and print a table")
    p.add_argument("scenario", help="scenario YAML file")
    p.add_argument("--controllers", nargs="+", default=["hybrid", "pid", "ctc"])
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--set", action="append", metavar="KEY=VALUE", help=SET_HELP)
    p.set_defaults(func=cmd_compare)

    p = command("run", "the main job: plan, simulate hybrid and PID, write the report folder with index.html")
    p.add_argument("scenario", nargs="?", help=f"scenario YAML file (default scenarios/{DEFAULT_SCENARIO})")
    _output_options(p, required=False, what="report folder (default out/<scenario name>)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--no-video", action="store_true", help="skip rendering the videos")
    _slow_option(p)
    p.add_argument("--video-speed", type=float, default=2.0, metavar="X",
                   help="video playback speed, x real time (default 2: two videos of a whole run render in about a minute)")  # fmt: skip
    p.add_argument("--sweep", action="store_true",
                   help="also run the default robustness sweep on the plan (24 runs of the whole plan with contact, 8 "
                        "without, on a local Dask cluster) into robustness/ and the report (docs/sweeps.md)")  # fmt: skip
    p.add_argument("--set", action="append", metavar="KEY=VALUE", help=SET_HELP)
    p.set_defaults(func=cmd_run)

    p = command("view", "simulate a scenario and replay it in MuJoCo's interactive viewer (needs a display)")
    p.add_argument("scenario", help="scenario YAML file")
    p.add_argument("--controller", default="hybrid", help="hybrid (default), pid or ctc")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--set", action="append", metavar="KEY=VALUE", help=SET_HELP)
    p.set_defaults(func=cmd_view)

    p = command("export-c", "write the scenario's hybrid controller as a self-contained C99 library")
    p.add_argument("scenario", help="scenario YAML file")
    _output_options(p)
    p.add_argument("--control-dt", type=float, default=0.001, help="control period, s (default 0.001)")
    p.add_argument("--set", action="append", metavar="KEY=VALUE", help=SET_HELP)
    p.set_defaults(func=cmd_export_c)

    p = command("sweep", "robustness sweep: many simulated runs over varied values, on Dask (docs/sweeps.md)")
    p.add_argument(
        "target",
        metavar="SWEEP_OR_SCENARIO",
        help="sweep file (YAML naming a scenario), or a scenario file with --vary",
    )
    p.add_argument("--set", action="append", metavar="KEY=VALUE",
                   help="a value set in every run (the sweep file's set:), e.g. --set noise_wrench=2")  # fmt: skip
    p.add_argument("--vary", action="append", metavar="KEY=VALUES",
                   help="a dimension: payloads.spindle.mass=0..25kg:11, surfaces.workpiece.stiffness=1e4..1e9N/m:6:log, noise_wrench=0,1,2")  # fmt: skip
    p.add_argument("--seeds", type=int, help="replicate seeds per point (default 1, or the sweep file's)")
    p.add_argument("--controllers", nargs="+", help="controllers run at every point (default hybrid)")
    p.add_argument("--duration", type=float, metavar="S", help="simulated seconds per run (default: the whole plan)")
    p.add_argument(
        "--pass",
        dest="criteria",
        action="append",
        metavar="METRIC<=X",
        help="a pass criterion, e.g. rms_force_error_N<=3",
    )
    p.add_argument(
        "--min-pass-rate", type=float, metavar="R", help="exit with code 4 if the pass rate is below R (0..1)"
    )
    p.add_argument("--samples", type=int, metavar="N", help="points drawn for ranges without a count")
    p.add_argument("--sampling", choices=("lhs", "random"), default="lhs", help="how --samples are drawn (default lhs)")
    p.add_argument("--no-jerk-limit", action="store_true", help="plan without jerk limits (faster planning)")
    p.add_argument(
        "--scheduler", metavar="ADDRESS", help="use a running Dask cluster (tcp://host:8786) instead of a local one"
    )
    p.add_argument(
        "--workers", type=int, metavar="N", help="worker processes of the local cluster (default: the cores)"
    )
    p.add_argument("--no-plots", action="store_true", help="skip plots/*.png")
    _output_options(
        p,
        required=False,
        what="sweep folder (default out/<sweep name>); one holding the same sweep is resumed without --force",
    )
    p.set_defaults(func=cmd_sweep)

    p = command("schema", "print the JSON Schema of the scenario file format, or check scenario files")
    p.add_argument("--check", nargs="+", metavar="SCENARIO", help="instead, load and check these scenario files")
    p.set_defaults(func=cmd_schema)
    return parser


def configure_logging(verbose: int, quiet: bool) -> None:
    """forgepath's loggers to stderr: WARNING by default, INFO with -v, DEBUG with -vv, ERROR with -q."""
    level = logging.ERROR if quiet else (logging.WARNING, logging.INFO, logging.DEBUG)[min(verbose, 2)]
    handler = logging.StreamHandler(sys.stderr)
    handler.setFormatter(
        logging.Formatter("forgepath: %(message)s" if verbose < 2 else "%(name)s: %(levelname)s: %(message)s")
    )
    root = logging.getLogger("forgepath")
    root.handlers[:] = [handler]
    root.setLevel(level)
    root.propagate = False


def _exit_code_of(exc: BaseException) -> ExitCode | None:
    """The exit code of an expected error (one line to the user), or None for a bug."""
    return ExitCode.USAGE if isinstance(exc, UsageError) else exit_code_of(exc)


def _offscreen_rendering_default() -> None:
    """Without a display, MuJoCo renders the videos through EGL unless the user chose a
    backend: its default (GLFW) needs a window. Set before anything imports mujoco."""
    if "MUJOCO_GL" not in os.environ and not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")):
        os.environ["MUJOCO_GL"] = "egl"


def main(argv: list[str] | None = None) -> int:
    _offscreen_rendering_default()
    args = build_parser().parse_args(argv)
    configure_logging(args.verbose, args.quiet)
    try:
        with terminating_signals_interrupt():
            return int(args.func(args))
    except KeyboardInterrupt as exc:  # Ctrl-C, or SIGTERM / SIGHUP (forgepath/termination.py)
        print(f"forgepath: {interrupt_reason(exc)}; no output was written", file=sys.stderr)
        return interrupt_exit_code(exc)
    except Exception as exc:  # noqa: BLE001 - every failure becomes one line and an exit code
        code = _exit_code_of(exc)
        if code is None:
            if args.verbose:
                traceback.print_exc()
            where = ""
            tb = traceback.extract_tb(exc.__traceback__)
            if tb:
                where = f" at {Path(tb[-1].filename).name}:{tb[-1].lineno}"
            hint = "" if args.verbose else "; run with -v for the traceback"
            print(f"forgepath: internal error: {type(exc).__name__}{where}: {exc}{hint}", file=sys.stderr)
            return int(ExitCode.INTERNAL_ERROR)
        _print_error(exc, args.verbose)
        return int(code)


def _print_error(exc: Exception, verbose: int) -> None:
    """A user's error on stderr: one line, a scenario's problems one line each (as a compiler
    lists them); any one's further lines only with -v."""
    problems = [exc, *exc.more] if isinstance(exc, ScenarioError) else [exc]
    for problem in problems:
        text = (problem.problem_text() if isinstance(problem, ScenarioError) else str(problem)).strip()
        first, _, details = text.partition("\n")
        if details and verbose:
            first += "\n" + details
        elif details:
            first += " (run with -v for the details)"
        print(f"forgepath: error: {first}", file=sys.stderr)


if __name__ == "__main__":
    sys.exit(main())
