# The campaign of issue 15: how often does the fettling program keep its tolerances when the
# spindle's mass and the casting's stiffness differ from the nominal ones?
#   11 masses x 6 stiffnesses x 20 seeds = 1320 runs of the whole program (~26 s simulated each),
#   66 plans (both values are scenario values: each pair is planned, jerk-limited).
# Hours on one 2-core machine: run it on a cluster (docs/sweeps.md):
#   forgepath sweep sweeps/deburr_robustness.yaml --scheduler tcp://scheduler:8786
version: 1
scenario: ../scenarios/deburr_casting.yaml
controllers: [hybrid]
seeds: 20
set:
  noise_wrench: [1.0, 0.05]          # wrist F/T noise std: 1 N, 0.05 N m
dimensions:
  payloads.spindle.mass: 5..25 kg:11       # 2 kg steps (a payload has a mass > 0)
  surfaces.workpiece.stiffness: 1e4..1e9 N/m:6:log
metrics:
  rms_force_error_N: {max: 3}        # 2 % of the 150 N setpoint
  rms_position_error_mm: {max: 0.5}
  force_overshoot_pct: {max: 20}
min_pass_rate: 0.95
