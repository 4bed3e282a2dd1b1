# Issue 15: the mode-switch experiment on JSBSim's F-16 (FCS bypassed, sitl.jsbsim), the
# schedule of tests/test_modes_commands.py::test_bumpless_mode_switches as a scenario:
# ATTITUDE manoeuvre, PILOT takes over (holds the load factor), a 1.5 g pull, AUTOPILOT
# (holds the altitude where the climb stops), back to ATTITUDE. Default gains.
name: jsbsim-mode-switch
aircraft: {plant: jsbsim}
trim: {altitude_m: 4500, airspeed_mps: 175}
duration_s: 35
commands:
  - {at_s: 0, mode: ATTITUDE, beta_deg: 0}
  - {at_s: 0.5, alpha_delta_deg: 3, roll_deg: 20}
  - {at_s: 3, mode: PILOT}
  - {at_s: 4, nz_g: 1.5, roll_deg: 0}
  - {at_s: 7, mode: AUTOPILOT}
  - {at_s: 30, mode: ATTITUDE}
