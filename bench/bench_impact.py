"""Impact-aware approach on the deburring path (issue 14): for surface stiffnesses k_e from
1e4 to 1e9 N/m, the planned arrival speed, the effective mass, the expected peak impact force
v sqrt(k_e m_eff) and the approach time the slow-down adds.

The deburring scenario with only `surfaces.workpiece.stiffness` changed, planned as
`forgepath plan` plans it (jerk-limited); the approach is `descend` (100 mm at 50 mm/s onto the
workpiece, then the 0-150 N ramp in the dwell `load_force`; max_force defaults to 225 N).

    python bench/bench_impact.py [--no-jerk-limit] [--stiffness 1e5 1e9]

Prints a Markdown table (for bench/RESULTS.md).
"""

from __future__ import annotations

import argparse
import datetime
import tempfile
import time
from pathlib import Path

import forgepath as fp

ROOT = Path(__file__).resolve().parent.parent
DEBURR = ROOT / "scenarios" / "deburr_casting.yaml"
STIFFNESSES = ("1e4", "1e5", "1e6", "1e7", "1e8", "1e9")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--no-jerk-limit", action="store_true", help="TOPP-RA timing only")
    parser.add_argument("--stiffness", nargs="*", default=STIFFNESSES, help="k_e values, N/m")
    args = parser.parse_args()
    text = DEBURR.read_text()
    assert text.count("stiffness: 1e5 N/m") == 1
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for k in args.stiffness:
            path = Path(tmp) / f"deburr_{k}.yaml"
            path.write_text(text.replace("stiffness: 1e5 N/m", f"stiffness: {k} N/m"))
            tic = time.perf_counter()
            plan = fp.plan(path, jerk_limited=not args.no_jerk_limit)
            seconds = time.perf_counter() - tic
            (a,) = plan.approaches
            rows.append((k, a, seconds, plan.summary()["within_limits"]))
    timing = "TOPP-RA" if args.no_jerk_limit else "jerk-limited"
    print(f"### {datetime.date.today().isoformat()} — impact-aware approach, deburr_casting `descend` ({timing})\n")
    print(f"max_force {rows[0][1].max_force:g} N (default 1.5 x 150 N), approach_distance "
          f"{rows[0][1].approach_distance * 1e3:g} mm, segment cap {rows[0][1].speed_cap * 1e3:g} mm/s, "
          f"m_eff along the normal at the touch pose (6 kg spindle and armature included).\n")  # fmt: skip
    print(
        "| k_e (N/m) | m_eff (kg) | v limit (mm/s) | slowed | planned arrival (mm/s) | expected peak (N) "
        "| unslowed arrival (mm/s) | unslowed peak (N) | approach (s) | time added (s) | within limits | plan (s) |"
    )
    print("|---|---|---|---|---|---|---|---|---|---|---|---|")
    for k, a, seconds, ok in rows:
        print(
            f"| {k} | {a.effective_mass:.2f} | {a.impact_speed_limit * 1e3:.4g} | {'yes' if a.slowed else 'no'} "
            f"| {a.arrival_speed * 1e3:.4g} | {a.peak_impact_force:.4g} | {a.unslowed_arrival_speed * 1e3:.4g} "
            f"| {a.unslowed_peak_impact_force:.4g} | {a.duration:.3f} | {a.time_added:.3f} | {ok} | {seconds:.1f} |"
        )


if __name__ == "__main__":
    main()
