# The robustness campaign flown by each inner law (issue 14): the model error of
# robustness-paper.yaml (the same Sobol design, its first 64 points), each point flown in the
# four paper experiments by backstepping, the PI-LQR and the NDI: 64 x 4 x 3 = 768 runs.
#   f16-gcs campaign campaigns/robustness-laws.yaml --out out/robustness-laws
name: robustness-laws
scenario:
  - ../scenarios/paper-attitude.yaml
  - ../scenarios/paper-load-factor.yaml
  - ../scenarios/paper-altitude.yaml
  - ../scenarios/paper-velocity.yaml
runs: 768
seed: 12
sampling: sobol
vary:
  controller: {grid: [backstepping, lqr, ndi]}
  uncertainty.CZ: {uniform: [0.8, 1.2]}
  uncertainty.Cm: {uniform: [0.8, 1.2]}
  uncertainty.Cl: {uniform: [0.8, 1.2]}
  uncertainty.Cn: {uniform: [0.8, 1.2]}
  uncertainty.elevator: {uniform: [0.8, 1.2]}
  uncertainty.aileron: {uniform: [0.8, 1.2]}
  uncertainty.rudder: {uniform: [0.8, 1.2]}
  uncertainty.xcg: {uniform: [0.30, 0.38]}
  uncertainty.mass: {uniform: [0.9, 1.1]}
