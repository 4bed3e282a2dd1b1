# The issue's scale figure: 1000 runs of 60 s of flight (60,000 s, 6.0 million control
# steps), the paper's four experiments each flown for 60 s under robustness-paper's
# plant-only model error (250 scrambled-Sobol points x 4 experiments).
#   time .venv/bin/f16-gcs campaign benchmarks/campaigns/scale-1000x60s.yaml --out DIR --workers 2
# Goal (issue 12): <= 60 s for the whole command on this 2-core machine, <= 5 s of start-up
# and cluster set-up before the first flight.
name: scale-1000x60s
scenario:
  - ../../scenarios/paper-attitude.yaml
  - ../../scenarios/paper-load-factor.yaml
  - ../../scenarios/paper-altitude.yaml
  - ../../scenarios/paper-velocity.yaml
runs: 1000
seed: 12
sampling: sobol
vary:
  duration_s: {grid: [60]}
  uncertainty.CZ: {uniform: [0.8, 1.2]}
  uncertainty.Cm: {uniform: [0.8, 1.2]}
  uncertainty.Cl: {uniform: [0.8, 1.2]}
  uncertainty.Cn: {uniform: [0.8, 1.2]}
  uncertainty.elevator: {uniform: [0.8, 1.2]}
  uncertainty.aileron: {uniform: [0.8, 1.2]}
  uncertainty.rudder: {uniform: [0.8, 1.2]}
  uncertainty.xcg: {uniform: [0.30, 0.38]}
  uncertainty.mass: {uniform: [0.9, 1.1]}
