# Issue 13: a loop in PILOT mode from 4500 m, 300 m/s: 6 g from t = 2 s with the lateral
# input centred, held through the whole loop (26 s here), then AUTOPILOT at t = 28 s (the
# issue's 36 s is 10 s into a second loop at 84 m/s, nose up: below 80 m/s whatever the
# laws do, tests/test_envelope_flight.py::test_loop_hand_over_at_36_s_*).
name: envelope-loop
aircraft: {aero: hifi, xcg: 0.35}
trim: {altitude_m: 4500, airspeed_mps: 300}
duration_s: 60
commands:
  - {at_s: 0, mode: PILOT}
  - {at_s: 2, nz_g: 6}
  - {at_s: 28, mode: AUTOPILOT}
