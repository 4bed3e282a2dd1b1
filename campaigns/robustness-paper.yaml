# The paper's four experiments under plant-only model error (the on-board model stays
# nominal): +-20 % on the Z-force, pitching-, rolling- and yawing-moment coefficients and on
# each surface's effectiveness, the true CG anywhere in 0.30-0.38 c_bar and the mass +-10 %.
# 256 scrambled-Sobol points, each flown in all four experiments: 1024 runs, judged by the
# table `make demo` prints for each experiment.
#   f16-gcs campaign campaigns/robustness-paper.yaml --out out/robustness-paper
name: robustness-paper
scenario:
  - ../scenarios/paper-attitude.yaml
  - ../scenarios/paper-load-factor.yaml
  - ../scenarios/paper-altitude.yaml
  - ../scenarios/paper-velocity.yaml
runs: 1024
seed: 12
sampling: sobol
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
