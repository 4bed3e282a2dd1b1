# 300 s of flight for the closed-loop real-time-factor benchmark: every mode and several
# targets, so the laws are working, not holding trim.
name: long-300s
aircraft: {aero: hifi, xcg: 0.35}
trim: {altitude_m: 4500, airspeed_mps: 175}
duration_s: 300
commands:
  - {at_s: 0, mode: AUTOPILOT}
  - {at_s: 5, altitude_m: 4000, climb_rate_mps: -20}
  - {at_s: 60, airspeed_mps: 200}
  - {at_s: 100, mode: PILOT}
  - {at_s: 101, nz_g: 3.0}
  - {at_s: 105, nz_g: 1.0}
  - {at_s: 120, mode: ATTITUDE}
  - {at_s: 121, roll_deg: 45}
  - {at_s: 126, roll_deg: -45}
  - {at_s: 131, roll_deg: 0}
  - {at_s: 140, mode: AUTOPILOT}
  - {at_s: 145, altitude_m: 4500, climb_rate_mps: 20}
  - {at_s: 200, airspeed_mps: 180}
