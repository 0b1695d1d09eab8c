# A few minutes on 2 cores: what the controller gets wrong about the cell, on one plan.
#   stiffness it assumes (x0.5, x1, x2) x its link masses (as built, +20 %) x wrist sensor noise
#   (none, 2 N / 0.1 N m) x 3 seeds = 36 runs of the first 4 s (the approach, the descent and the
#   force build-up), the plan without jerk limits.
#   forgepath sweep sweeps/deburr_quick.yaml
version: 1
scenario: ../scenarios/deburr_casting.yaml
planning: {jerk_limited: false}
duration: 4 s
controllers: [hybrid]
seeds: 3
dimensions:
  stiffness_scale: [0.5, 1.0, 2.0]
  model_mass_scale: [1.0, 1.2]
  noise_wrench: [[0.0, 0.0], [2.0, 0.1]]
metrics:
  rms_position_error_mm: {max: 0.5}
  max_force_N: {max: 225}            # the contact's default max_force (1.5 x 150 N)
