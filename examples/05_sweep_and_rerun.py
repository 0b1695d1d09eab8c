"""A small robustness sweep on Dask, then its worst run again, alone, from the values the
sweep gave it.

    python examples/05_sweep_and_rerun.py [SCENARIO] [OUTPUT_FOLDER]

The hybrid controller assumes the contact 2x too soft or 2x too stiff, with and without wrist
F/T noise, for the first 6 s of the plan (the approach, the force ramp and the first edge):
4 runs on a local cluster of this machine's cores. The worst run by RMS force error is then simulated in this
process with ``fp.with_values`` (the Python face of ``--set``) and gives the same metrics:
runs are deterministic. The command line does the same with the command the sweep's summary
prints (``forgepath simulate ... --set ...``).
"""

import sys
from pathlib import Path

import forgepath as fp
from forgepath.sweep import run_sweep, sweep_from_data
from forgepath.sweep.rerun import rerun_command, run_values

ROOT = Path(__file__).resolve().parent.parent


def main() -> None:
    scenario = Path(sys.argv[1]) if len(sys.argv) > 1 else ROOT / "scenarios" / "deburr_casting.yaml"
    output = Path(sys.argv[2]) if len(sys.argv) > 2 else Path("out") / "example_sweep"
    sweep = sweep_from_data(
        {
            "name": "example_sweep",
            "scenario": str(scenario),
            "planning": {"jerk_limited": False},  # TOPP-RA's timing: plans faster
            "duration": "6 s",
            "dimensions": {"stiffness_scale": [0.5, 2.0], "noise_wrench": [0.0, 2.0]},
            "metrics": {"rms_force_error_N": {"max": 3.0}},
        },
        scenario_path=scenario,
    )
    outcome = run_sweep(sweep, output, force=True, plots=False)
    summary = outcome.summary
    print(f"{summary['passed']} of {summary['runs']} runs passed; table {outcome.table}")

    worst = max(outcome.records, key=lambda r: r["metrics"].get("rms_force_error_N", float("-inf")))
    values = run_values(sweep, worst)
    print(f"worst run {worst['run_id']}: RMS force error {worst['metrics']['rms_force_error_N']:.3f} N at {values}")
    print(f"  on the command line: {rerun_command(sweep, worst)}")

    changed = fp.with_values(scenario, values)
    plan = fp.plan(changed.scenario, jerk_limited=sweep.jerk_limited)
    again = fp.simulate(plan, controller=worst["controller"], seed=worst["noise_seed"],
                        duration=sweep.duration, **changed.simulate_keywords())  # fmt: skip
    same = again.metrics["rms_force_error_N"] == worst["metrics"]["rms_force_error_N"]
    print(f"again, alone: RMS force error {again.metrics['rms_force_error_N']:.3f} N (the same: {same})")


if __name__ == "__main__":  # the sweep's workers are processes that import this file
    main()
