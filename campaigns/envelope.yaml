# The flight envelope: a trim at every altitude x airspeed of the grid (300-12,000 m x
# 120-350 m/s), then in AUTOPILOT mode a 100 m climb at 10 m/s and a +10 m/s airspeed step
# (both relative to the trim). A condition that cannot be trimmed is a failed run with the
# trim's reason. 8 x 8 = 64 runs.
#   f16-gcs campaign campaigns/envelope.yaml --out out/envelope
name: envelope
scenario:
  name: envelope-step
  aircraft: {aero: hifi, xcg: 0.35}
  trim: {altitude_m: 4500, airspeed_mps: 175}
  duration_s: 40
  commands:
    - {at_s: 0, mode: AUTOPILOT}
    - {at_s: 2, altitude_m: 4600, climb_rate_mps: 10, airspeed_mps: 185}
runs: 64
vary:
  trim.altitude_m: {grid: [300, 1000, 2000, 4000, 6000, 8000, 10000, 12000]}
  trim.airspeed_mps: {grid: [120, 150, 175, 200, 250, 280, 320, 350]}
  commands.1.altitude_m: {offset: [trim.altitude_m, 100]}
  commands.1.airspeed_mps: {offset: [trim.airspeed_mps, 10]}
targets:
  "altitude: max |climb-rate error| on the ramp": {metric: steps.0.max_climb_rate_error_mps, max: 1.0}
  "altitude: final |error|": {metric: steps.0.final_abs_error_m, max: 1.0}
  "altitude: overshoot": {metric: steps.0.overshoot_abs, max: 3.0}
  "airspeed: within 0.5 m/s after": {metric: steps.1.time_within_band_s, max: 20.0}
  "surfaces: time on a position limit": {metric: experiment.position_limit_total_s, max: 0.0}
  "surfaces: time on a rate limit": {metric: experiment.rate_limit_total_s, max: 0.2}
