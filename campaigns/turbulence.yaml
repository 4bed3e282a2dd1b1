# Dryden turbulence (MIL-F-8785C) at the paper's two conditions: the attitude experiment at
# 900 m / 250 m/s and the altitude experiment at 4500 m / 175 m/s, at each level, with ten
# turbulence seeds, and realistic sensors: 2 x 3 x 10 = 60 runs (a full factorial).
#   f16-gcs campaign campaigns/turbulence.yaml --out out/turbulence
name: turbulence
scenario:
  - ../scenarios/paper-attitude.yaml
  - ../scenarios/paper-altitude.yaml
runs: 60
seed: 3
vary:
  disturbances.turbulence.level: {grid: [light, moderate, severe]}
  disturbances.seed: {grid: [1, 2, 3, 4, 5, 6, 7, 8, 9, 10]}
  disturbances.sensors: {grid: [realistic]}
