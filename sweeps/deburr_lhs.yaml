# Latin hypercube over continuous simulation parameters (no count: sampled), crossed with a
# grid of the controller's link-mass error and two controllers; one plan for every run.
#   40 samples x 2 model errors x 2 controllers = 160 runs of 6 s.
# model_mass_scale stays a grid: every distinct value is another model, whose dynamics and
# compiled controller library are built (and cached on disk) once.
version: 1
scenario: ../scenarios/deburr_casting.yaml
planning: {jerk_limited: false}
duration: 6 s
controllers: [hybrid, ctc]
seeds: 1
dimensions:
  stiffness_scale: {from: 0.5, to: 2.0, scale: log}
  noise_q: {from: 0, to: 2e-5}       # encoder noise std, rad
  noise_qd: {from: 0, to: 2e-3}      # joint velocity noise std, rad/s
  model_mass_scale: [1.0, 1.2]
sampling: {method: lhs, count: 40, seed: 1}
metrics:
  rms_position_error_mm: {max: 1.0}
  rms_force_error_N: {max: 7.5}
