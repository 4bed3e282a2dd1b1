# Paper Figs. 5-7: alpha/beta/roll tracking in ATTITUDE mode at 900 m, 250 m/s.
# alpha_delta_deg is relative to the trim angle of attack (known only after trimming).
name: paper-attitude
aircraft: {aero: hifi, xcg: 0.35}
trim: {altitude_m: 900, airspeed_mps: 250}
duration_s: 16
commands:
  - {at_s: 0, mode: ATTITUDE, beta_deg: 0}
  - {at_s: 1, alpha_delta_deg: 4, roll_deg: 45}
  - {at_s: 6, alpha_delta_deg: 0, roll_deg: -45}
  - {at_s: 11, roll_deg: 0}
