"""Issue 11's targets in a turbulent sky: AUTOPILOT hold at 4500 m / 175 m/s, three seeds.

    .venv/bin/python benchmarks/bench_sky_targets.py [--levels moderate severe]
                                                     [--seeds 1 2 3] [--duration-s 600]

Flies ``benchmarks/scenarios/sky-hold-moderate.yaml`` (hi-fi plant, x_cg 0.35, AUTOPILOT
hold at 4500 m, the autothrottle on the complementary-filtered airspeed with an integral term:
``SPD_FILT_S`` 5 s, ``SPD_KI`` 0.1 1/s^2 set as the first command) with each turbulence level
and seed offline (``gcs_tools.flight.simulate``: the same bytes as over UDP) and prints, per
run, the figures the issue sets targets on: altitude error RMS and max [m] (targets <= 3,
<= 10), mean airspeed error [m/s] (<= 0.5; the true airspeed relative to the air minus the
175 m/s target), max |beta| [deg] (<= 1.5), and the largest surface deflections [deg]
against their limits (25, 21.5, 30), plus the CPU time.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
LIMITS_DEG = {"elevator": 25.0, "aileron": 21.5, "rudder": 30.0}


def figures(columns: dict[str, np.ndarray], altitude_m: float, airspeed_mps: float
            ) -> dict[str, float]:
    """The target figures of one hold."""
    err = columns["altitude_m"] - altitude_m
    out = {"alt_rms_m": float(np.sqrt(np.mean(err**2))),
           "alt_max_m": float(np.max(np.abs(err))),
           "v_mean_err_mps": float(np.mean(columns["airspeed_mps"]) - airspeed_mps),
           "beta_max_deg": float(np.max(np.abs(columns["beta_deg"])))}
    for s in LIMITS_DEG:
        out[f"{s}_max_deg"] = float(np.max(np.abs(columns[f"{s}_deg"])))
    return out


def main(argv: list[str] | None = None) -> int:
    from gcs_tools.flight.scenario import load_scenario
    from gcs_tools.flight.simulate import simulate

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--levels", nargs="+", default=["moderate", "severe"])
    ap.add_argument("--seeds", nargs="+", type=int, default=[1, 2, 3])
    ap.add_argument("--duration-s", type=float, default=600.0)
    args = ap.parse_args(argv)
    base = load_scenario(HERE / "scenarios" / "sky-hold-moderate.yaml")
    print("level     seed  alt_rms_m  alt_max_m  v_mean_err_mps  beta_max_deg  "
          "elev/ail/rud_max_deg  cpu_s")
    for level in args.levels:
        for seed in args.seeds:
            d = base.disturbances
            assert d is not None
            s = base.model_copy(update={
                "duration_s": args.duration_s,
                "disturbances": d.model_copy(update={
                    "seed": seed, "turbulence": d.turbulence.model_copy(  # type: ignore[union-attr]
                        update={"level": level})})})
            c0 = time.process_time()
            r = simulate(s)
            cpu = time.process_time() - c0
            f = figures(r.columns, s.trim.altitude_m, s.trim.airspeed_mps)
            print(f"{level:9s} {seed:4d}  {f['alt_rms_m']:9.3f}  {f['alt_max_m']:9.3f}  "
                  f"{f['v_mean_err_mps']:14.3f}  {f['beta_max_deg']:12.3f}  "
                  f"{f['elevator_max_deg']:5.2f}/{f['aileron_max_deg']:5.2f}/"
                  f"{f['rudder_max_deg']:5.2f}     {cpu:6.1f}", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
