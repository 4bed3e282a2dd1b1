# Paper Figs. 8-9: load-factor command in PILOT mode at 4500 m, 175 m/s.
name: paper-load-factor
aircraft: {aero: hifi, xcg: 0.35}
trim: {altitude_m: 4500, airspeed_mps: 175}
duration_s: 12
commands:
  - {at_s: 0, mode: PILOT}
  - {at_s: 1, nz_g: 3}
  - {at_s: 5, nz_g: 1}
