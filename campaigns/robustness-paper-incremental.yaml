# robustness-paper.yaml's 1024 runs (the same 256 Sobol points x the four paper experiments,
# the same plant-only model error) flown with the laws' robustness option (docs/robustness.md,
# off by default): the moment and force-coefficient bias estimates at the actuators' time
# scale (incremental backstepping: the law then uses the measured angular acceleration and
# the accelerometer's forces, the on-board model only for its control derivatives and the
# half-frame prediction) and a 5 g/s load-factor onset rate (PILOT), which leaves the elevator
# the rate margin an aft-CG, low-effectiveness aircraft needs.
#   f16-gcs campaign campaigns/robustness-paper-incremental.yaml --out out/robustness-incremental
name: robustness-paper-incremental
scenario:
  - ../scenarios/paper-attitude.yaml
  - ../scenarios/paper-load-factor.yaml
  - ../scenarios/paper-altitude.yaml
  - ../scenarios/paper-velocity.yaml
runs: 1024
seed: 12
sampling: sobol
params:
  BS_MBIAS_TAU: 0.03
  BS_BIAS_TAU: 0.05
  NZPF_RATE: 5
vary:
  uncertainty.CZ: {uniform: [0.8, 1.2]}
  uncertainty.Cm: {uniform: [0.8, 1.2]}
  uncertainty.Cl: {uniform: [0.8, 1.2]}
  uncertainty.Cn: {uniform: [0.8, 1.2]}
  uncertainty.elevator: {uniform: [0.8, 1.2]}
  uncertainty.aileron: {uniform: [0.8, 1.2]}
  uncertainty.rudder: {uniform: [0.8, 1.2]}
  uncertainty.xcg: {uniform: [0.30, 0.38]}
  uncertainty.mass: {uniform: [0.9, 1.1]}
