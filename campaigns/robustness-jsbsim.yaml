# The paper's four experiments flown on JSBSim's F-16 (aircraft.plant: jsbsim, issue 15) under
# the plant-only model error of campaigns/robustness-paper.yaml, written into the derived
# JSBSim aircraft (sitl.jsbsim.model_error): +-20 % on the Z-force, pitching-, rolling- and
# yawing-moment coefficients and on each surface's effectiveness, the true CG anywhere in
# 0.30-0.38 c_bar (JSBSim's own CG moved by (xcg - 0.35) c_bar) and the mass +-10 %.
# 32 scrambled-Sobol points, each flown in all four experiments: 128 runs (the Python loop:
# the JSBSim plant is not compiled), judged by the table `make demo` prints.
#   f16-gcs campaign campaigns/robustness-jsbsim.yaml --out out/robustness-jsbsim
name: robustness-jsbsim
scenario:
  - ../scenarios/paper-attitude.yaml
  - ../scenarios/paper-load-factor.yaml
  - ../scenarios/paper-altitude.yaml
  - ../scenarios/paper-velocity.yaml
runs: 128
seed: 12
sampling: sobol
vary:
  aircraft.plant: {grid: [jsbsim]}
  uncertainty.CZ: {uniform: [0.8, 1.2]}
  uncertainty.Cm: {uniform: [0.8, 1.2]}
  uncertainty.Cl: {uniform: [0.8, 1.2]}
  uncertainty.Cn: {uniform: [0.8, 1.2]}
  uncertainty.elevator: {uniform: [0.8, 1.2]}
  uncertainty.aileron: {uniform: [0.8, 1.2]}
  uncertainty.rudder: {uniform: [0.8, 1.2]}
  uncertainty.xcg: {uniform: [0.30, 0.38]}
  uncertainty.mass: {uniform: [0.9, 1.1]}
