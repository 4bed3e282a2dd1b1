# Issue 13: a max-performance turn in PILOT mode at 4500 m, 175 m/s: 9 g demanded with an
# 80 deg bank for 7 s (the alpha limit holds the load factor), then 1 g wings level.
name: envelope-turn
aircraft: {aero: hifi, xcg: 0.35}
trim: {altitude_m: 4500, airspeed_mps: 175}
duration_s: 18
commands:
  - {at_s: 0, mode: PILOT}
  - {at_s: 1, nz_g: 9, roll_deg: 80}
  - {at_s: 8, nz_g: 1, roll_deg: 0}
