"""Plan a scenario: one joint trajectory through its segments, within the Table 1 limits.

    python examples/01_plan_a_scenario.py [SCENARIO] [OUTPUT_FOLDER]

Prints the duration, the peak use of each limit and the active constraint per segment, and
writes the trajectory (CSV, NPZ), summary.json and the plots.
"""

import sys
from pathlib import Path

import forgepath as fp

ROOT = Path(__file__).resolve().parent.parent
scenario = Path(sys.argv[1]) if len(sys.argv) > 1 else ROOT / "scenarios" / "billet_transfer.yaml"
output = Path(sys.argv[2]) if len(sys.argv) > 2 else Path("out") / "example_plan"

plan = fp.plan(scenario)  # planning per segment: IK, TOPP-RA, jerk-limited re-timing, Ruckig moves
summary = plan.summary()
print(f"{summary['scenario']}: {summary['duration_s']:.2f} s, within limits: {summary['within_limits']}")
for joint in plan.robot.joint_names:
    peaks = summary["peak_percent_of_limit"]
    print(f"  {joint}: speed {peaks['velocity'][joint]:5.1f} %  torque {peaks['torque'][joint]:5.1f} % of Table 1")

t = [0.0, plan.trajectory.duration / 2, plan.trajectory.duration]
q, qd, qdd = plan.trajectory.sample(t)  # rad, rad/s, rad/s^2 at the given times (s)
print("joint positions at the start, middle and end [rad]:\n", q.round(3))

fp.write_plan(plan, output)  # replaced as a whole, only when every file is written
print(f"written to {output}")
