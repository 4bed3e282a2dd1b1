# Live flight (f16-gcs run without --launch): descend from 4500 m to 4000 m in AUTOPILOT
# mode, wait until the aircraft is nearly there, hold for 10 s, then check the result.
# Times: at_s from the first telemetry sample; after_s from the previous entry (here: the
# moment the wait was met). Waits and duration_s are simulation seconds.
# Fly it: f16-gcs run missions/descend-and-hold.yaml --connect udpout:127.0.0.1:PORT \
#           --record out/dh.rrd --tlog out/dh.tlog --out out/dh
name: descend-and-hold
aircraft: {aero: hifi, xcg: 0.35}
trim: {altitude_m: 4500, airspeed_mps: 175}
duration_s: 60
commands:
  - {at_s: 0, mode: AUTOPILOT}
  - {at_s: 1, altitude_m: 4000, climb_rate_mps: 20}
  - {wait: {altitude_m: {below: 4010}}, timeout_s: 50}
  - {after_s: 10, airspeed_mps: 175}
expect:
  - {field: mode, equals: AUTOPILOT}
  - {field: altitude_m, within: [3980, 4020]}
  - {field: airspeed_mps, within: [165, 185]}
  - {field: nz_g, max: 2.5}
  - {field: nz_g, min: -0.5}
