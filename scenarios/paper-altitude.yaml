# Paper Figs. 10-12: descent to 4000 m at 20 m/s in AUTOPILOT mode from 4500 m, 175 m/s.
name: paper-altitude
aircraft: {aero: hifi, xcg: 0.35}
trim: {altitude_m: 4500, airspeed_mps: 175}
duration_s: 60
commands:
  - {at_s: 0, mode: AUTOPILOT}
  - {at_s: 5, altitude_m: 4000, climb_rate_mps: -20}
