# Paper Figs. 13-14: airspeed steps in AUTOPILOT mode at 4500 m (altitude held).
name: paper-velocity
aircraft: {aero: hifi, xcg: 0.35}
trim: {altitude_m: 4500, airspeed_mps: 175}
duration_s: 90
commands:
  - {at_s: 0, mode: AUTOPILOT}
  - {at_s: 5, airspeed_mps: 200}
  - {at_s: 45, airspeed_mps: 180}
