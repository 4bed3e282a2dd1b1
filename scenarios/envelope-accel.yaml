# Issue 13: a 40 m/s acceleration in AUTOPILOT at 8000 m, 200 m/s (afterburner), then back.
name: envelope-accel
aircraft: {aero: hifi, xcg: 0.35}
trim: {altitude_m: 8000, airspeed_mps: 200}
duration_s: 45
commands:
  - {at_s: 0, mode: AUTOPILOT}
  - {at_s: 5, airspeed_mps: 240}
  - {at_s: 35, airspeed_mps: 200}
