"""Simulate the hybrid position/force controller and the joint PID on one plan, and plot the
normal force of each against the setpoint.

    python examples/02_simulate_and_plot.py [SCENARIO] [OUTPUT_PNG]

The controllers do not know the spindle's payload and run on a model whose links are 20 %
heavier than the simulated arm's: the hybrid controller still tracks the force.
"""

import sys
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

import forgepath as fp

ROOT = Path(__file__).resolve().parent.parent
scenario = Path(sys.argv[1]) if len(sys.argv) > 1 else ROOT / "scenarios" / "deburr_casting.yaml"
output = Path(sys.argv[2]) if len(sys.argv) > 2 else Path("out") / "example_force.png"
duration = 6.0  # s of the plan: the approach, the force ramp and the first edge

plan = fp.plan(scenario, jerk_limited=False)  # TOPP-RA's time-optimal timing: plans faster
fig = Figure(figsize=(9, 4), constrained_layout=True)
ax = fig.subplots()
for controller in ("hybrid", "pid"):
    result = fp.simulate(plan, controller=controller, duration=duration, model_mass_scale=1.2)
    m = result.metrics
    print(f"{controller:>6}: RMS position error {m['rms_position_error_mm']:.3f} mm, "
          f"RMS force error {m['rms_force_error_N']:.2f} N, real time x{m['realtime_factor']:.1f}")  # fmt: skip
    ax.plot(result.log["t"], result.log["force_n"], lw=1, label=f"{controller} (actual)")
ax.plot(result.log["t"], np.where(result.log["contact_ref"], result.log["force_n_ref"], np.nan), "k--", lw=1,
        label="setpoint")  # fmt: skip
ax.set_xlabel("time [s]")
ax.set_ylabel("normal force [N]")
ax.legend()
output.parent.mkdir(parents=True, exist_ok=True)
fig.savefig(output, dpi=120)
print(f"plot written to {output}")
