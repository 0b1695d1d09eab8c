"""``forgepath sweep``: what the command does, behind ``forgepath.cli.cmd_sweep``.

    forgepath sweep sweeps/deburr_robustness.yaml -o out/robustness
    forgepath sweep scenarios/deburr_casting.yaml --vary payloads.spindle.mass=0..25kg:11 \\
        --vary surfaces.workpiece.stiffness=1e4..1e9N/m:6:log --seeds 20 --pass rms_force_error_N<=3

The first argument is a sweep file or a scenario file (a sweep file names a scenario). With a
sweep file, the options add to it: ``--vary`` adds (or replaces) dimensions, ``--seeds``,
``--controllers``, ``--duration``, ``--pass`` and ``--min-pass-rate`` replace its values.
"""

from __future__ import annotations

import argparse
import logging
import sys
from pathlib import Path

from forgepath.exit_codes import ExitCode
from forgepath.overrides import parse_set_option
from forgepath.scenario import ScenarioError
from forgepath.scenario.yaml_source import read_yaml
from forgepath.termination import interrupt_exit_code, interrupt_reason

from .dimensions import DimensionError, parse_values_text
from .spec import SweepError, is_sweep_document, parse_criterion, sweep_from_data

_log = logging.getLogger("forgepath")


def _option_data(args: argparse.Namespace) -> tuple[dict, dict]:
    """(sweep-file data the options give, key path -> the option to name in errors)."""
    data: dict = {}
    origin: dict = {}
    for text in args.vary or []:
        key, sep, values = text.partition("=")
        if not sep or not key.strip():
            raise SweepError(
                None, f"--vary {text}", None, "write --vary KEY=VALUES, e.g. --vary payloads.spindle.mass=0..25kg:11"
            )
        key = key.strip()
        try:
            data.setdefault("dimensions", {})[key] = parse_values_text(values)
        except DimensionError as exc:
            raise SweepError(None, f"--vary {key}", None, str(exc)) from None
        origin[("dimensions", key)] = f"--vary {key}"
    for text in getattr(args, "set", None) or []:
        try:
            key, value = parse_set_option(text)
        except ScenarioError as exc:
            raise SweepError(None, exc.key_path, None, exc.reason) from None
        data.setdefault("set", {})[key] = value
        origin[("set", key)] = f"--set {key}"
    if args.seeds is not None:
        data["seeds"] = args.seeds
        origin[("seeds",)] = "--seeds"
    if args.controllers:
        data["controllers"] = list(args.controllers)
        origin[("controllers",)] = "--controllers"
    if args.duration is not None:
        data["duration"] = f"{args.duration!r} s"
        origin[("duration",)] = "--duration"
    if args.criteria:
        data["metrics"] = {}
        for text in args.criteria:
            try:
                metric, criterion = parse_criterion(text)
            except DimensionError as exc:
                raise SweepError(None, f"--pass {text}", None, str(exc)) from None
            data["metrics"][metric] = criterion.model_dump(exclude_none=True)
            origin[("metrics", metric)] = f"--pass {text}"
    if args.min_pass_rate is not None:
        data["min_pass_rate"] = args.min_pass_rate
        origin[("min_pass_rate",)] = "--min-pass-rate"
    if args.samples is not None:
        data["sampling"] = {"method": args.sampling, "count": args.samples}
        origin[("sampling",)] = "--samples"
    if args.no_jerk_limit:
        data["planning"] = {"jerk_limited": False}
    return data, origin


def load_command_sweep(args: argparse.Namespace):
    """The Sweep the command line describes (a sweep file and/or options)."""
    path = Path(args.target)
    if not path.exists():
        raise SweepError(path, "", None, "no such sweep or scenario file")
    text = path.read_text(encoding="utf-8")
    document = read_yaml(text, path)
    options, origin = _option_data(args)
    if is_sweep_document(document.data):
        data = dict(document.data)
        for key, value in options.items():
            if key in ("dimensions", "set"):
                data[key] = {**(data.get(key) or {}), **value}
            else:
                data[key] = value
        return sweep_from_data(data, source=path, lines=dict(document.lines), origin=origin)
    data = {"scenario": str(path), **options}
    data.setdefault(
        "name",
        f"{(document.data or {}).get('name', path.stem)}_sweep" if isinstance(document.data, dict) else path.stem,
    )
    return sweep_from_data(data, source=None, scenario_path=path, origin=origin)


def errors_exit_code(name: str, summary: dict, journal: Path) -> ExitCode | None:
    """INTERNAL_ERROR if a run of the sweep ended in a bug (or its worker was lost every time),
    else ENVIRONMENT if a run could not run on its worker, each logged; None otherwise. A run
    that went wrong is never exit code 0, whatever the pass rate (errors at points that cannot
    be planned are results: they count against the pass rate only)."""
    codes = summary.get("error_codes", {})
    for code, why in ((ExitCode.INTERNAL_ERROR, "ended in an internal error (a bug, or a worker lost every time it "
                       f"ran the run; the tracebacks are in {journal})"),
                      (ExitCode.ENVIRONMENT, "could not run on their worker (it lacks something: see the errors)")):  # fmt: skip
        if codes.get(int(code)):
            _log.error("%s: %d of %d runs %s", name, codes[int(code)], summary["runs"], why)
            return code
    return None


def sweep_command(args: argparse.Namespace) -> int:
    """Run the sweep the arguments describe; the exit code (see ``forgepath sweep --help``)."""
    from .progress import SweepProgressBar
    from .results import JOURNAL
    from .runner import run_sweep
    from .summary import format_summary

    sweep = load_command_sweep(args)
    output = Path(args.output) if args.output else Path("out") / sweep.name
    bar = SweepProgressBar(f"sweep {sweep.name}", enabled=not args.quiet)
    try:
        outcome = run_sweep(sweep, output, force=args.force, scheduler=args.scheduler, n_workers=args.workers,
                            progress=bar, plots=not args.no_plots)  # fmt: skip
    except KeyboardInterrupt as exc:  # Ctrl-C, or SIGTERM / SIGHUP (forgepath/termination.py)
        bar.close()
        print(f"forgepath: {interrupt_reason(exc)}; the finished runs are kept in {output / JOURNAL}: "
              "run the same command again to resume", file=sys.stderr)  # fmt: skip
        return interrupt_exit_code(exc)
    finally:
        bar.close()
    summary = outcome.summary
    print(format_summary(summary))
    resumed = f" ({outcome.skipped} found done)" if outcome.skipped else ""
    print(f"{outcome.ran} runs in {outcome.elapsed_s:.0f} s{resumed}; table {outcome.table}, summary "
          f"{outcome.folder / 'summary.json'}")  # fmt: skip
    not_passed = summary["failed"] + summary["errors"]
    if not_passed:
        _log.warning("%s: %d of %d runs did not pass (%d failed, %d errors)", sweep.name, not_passed, summary["runs"],
                     summary["failed"], summary["errors"])  # fmt: skip
    code = errors_exit_code(sweep.name, summary, outcome.folder / JOURNAL)
    if code is not None:
        return code
    if summary["meets_min_pass_rate"] is False:
        _log.error("%s: pass rate %.1f %% is below the minimum %.1f %%", sweep.name, 100 * summary["pass_rate"],
                   100 * sweep.min_pass_rate)  # fmt: skip
        return ExitCode.LIMITS_OR_SAFETY
    return ExitCode.OK


__all__ = ["errors_exit_code", "load_command_sweep", "sweep_command"]
