# The turbulence campaign flown by each inner law (issue 14): turbulence.yaml's 60 runs
# (2 conditions x 3 levels x 10 seeds, realistic sensors) by backstepping, the PI-LQR and the
# NDI: 180 runs.
#   f16-gcs campaign campaigns/turbulence-laws.yaml --out out/turbulence-laws
name: turbulence-laws
scenario:
  - ../scenarios/paper-attitude.yaml
  - ../scenarios/paper-altitude.yaml
runs: 180
seed: 3
vary:
  controller: {grid: [backstepping, lqr, ndi]}
  disturbances.turbulence.level: {grid: [light, moderate, severe]}
  disturbances.seed: {grid: [1, 2, 3, 4, 5, 6, 7, 8, 9, 10]}
  disturbances.sensors: {grid: [realistic]}
