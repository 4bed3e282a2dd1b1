# Issue 13: PILOT's lateral input as a roll-rate stick (PILOT_ROLL_MODE 1) at 4500 m, 175 m/s:
# a full roll at 90 deg/s, one at -180 deg/s (both at 1 g), then 30 deg/s into a turn at
# 1.41 g, held with the stick centred.
name: envelope-roll-rate
aircraft: {aero: hifi, xcg: 0.35}
trim: {altitude_m: 4500, airspeed_mps: 175}
duration_s: 19.5
commands:
  - {at_s: 0, mode: PILOT, params: {PILOT_ROLL_MODE: 1}}
  - {at_s: 1, nz_g: 1, roll_rate_dps: 90}
  - {at_s: 5, nz_g: 1, roll_rate_dps: 0}
  - {at_s: 7, nz_g: 1, roll_rate_dps: -180}
  - {at_s: 9, nz_g: 1, roll_rate_dps: 0}
  - {at_s: 11, nz_g: 1.414, roll_rate_dps: 30}
  - {at_s: 12.5, nz_g: 1.414, roll_rate_dps: 0}
