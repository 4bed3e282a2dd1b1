# Issue 11 targets: AUTOPILOT altitude/airspeed hold at the paper's trim in moderate Dryden
# turbulence (MIL-F-8785C, 4500 m: sigma 2.46 m/s, L 533 m), hi-fi plant, x_cg 0.35.
# `f16-gcs simulate benchmarks/scenarios/sky-hold-moderate.yaml --out DIR` writes wind.png.
name: sky-hold-moderate
aircraft: {aero: hifi, xcg: 0.35}
trim: {altitude_m: 4500, airspeed_mps: 175}
duration_s: 600
# The autothrottle regulates the complementary-filtered airspeed (SPD_FILT_S, TECS-style)
# with an integral term (SPD_KI): Eq. 30 on the raw airspeed chases the gusts onto idle.
commands:
  - {at_s: 0, params: {SPD_FILT_S: 5, SPD_KI: 0.1}, mode: AUTOPILOT, altitude_m: 4500}
disturbances:
  seed: 1
  turbulence: {level: moderate}
