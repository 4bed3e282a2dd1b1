# Issue 13: a loop in PILOT mode from 4500 m, 300 m/s: 6 g from t = 2 s with the lateral
# input centred, held through the whole loop (26 s here), then AUTOPILOT at t = 28 s.
name: envelope-loop
aircraft: {aero: hifi, xcg: 0.35}
trim: {altitude_m: 4500, airspeed_mps: 300}
duration_s: 60
commands:
  - {at_s: 0, mode: PILOT}
  - {at_s: 2, nz_g: 6}
  - {at_s: 28, mode: AUTOPILOT}
