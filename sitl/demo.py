"""``make demo`` (plant part): trims at the paper's conditions and short open-loop flights."""

from __future__ import annotations

import math
import sys

import numpy as np

from sitl.mass import MassProperties
from sitl.plant import (
    DEFAULT_PLANT_DT_S,
    Y_ALPHA,
    Y_ALT,
    Y_BETA,
    Y_PHI,
    Y_THETA,
    Y_VT,
    PlantConfig,
    build_params,
    plant_advance,
    plant_outputs,
)
from sitl.trim import TrimTarget, trim
from sitl.units import RAD_TO_DEG

PAPER_CONDITIONS = ((900.0, 250.0), (4500.0, 175.0))


def open_loop_summary(config: PlantConfig, altitude_m: float, airspeed_mps: float,
                      duration_s: float) -> str:
    """Trim, hold the trim controls for ``duration_s`` and describe how far the state moved."""
    params = build_params(config)
    result = trim(TrimTarget(altitude_m, airspeed_mps), config, params)
    x, u = result.state.copy(), result.controls
    n = int(round(duration_s / DEFAULT_PLANT_DT_S))
    worst = np.zeros(5)
    y0 = plant_outputs(x, u, params)
    idx = [Y_VT, Y_ALPHA, Y_THETA, Y_ALT, Y_BETA]
    per = int(round(1.0 / DEFAULT_PLANT_DT_S))
    for _ in range(0, n, per):
        x = plant_advance(x, u, DEFAULT_PLANT_DT_S, per, params)
        y = plant_outputs(x, u, params)
        worst = np.maximum(worst, np.abs(y[idx] - y0[idx]))
    y = plant_outputs(x, u, params)
    return (f"{config.aero} {altitude_m:g} m {airspeed_mps:g} m/s, {duration_s:g} s open loop "
            f"from trim: final VT {y[Y_VT]:.3f} m/s, alpha {y[Y_ALPHA] * RAD_TO_DEG:.4f} deg, "
            f"theta {y[Y_THETA] * RAD_TO_DEG:.4f} deg, phi {y[Y_PHI] * RAD_TO_DEG:.4f} deg, "
            f"altitude {y[Y_ALT]:.2f} m; largest excursions VT {worst[0]:.2e} m/s, alpha "
            f"{math.degrees(worst[1]):.2e} deg, theta {math.degrees(worst[2]):.2e} deg, "
            f"altitude {worst[3]:.2e} m, beta {math.degrees(worst[4]):.2e} deg")


def main() -> int:
    for aero in ("hifi", "lofi"):
        config = PlantConfig(aero=aero, mass=MassProperties(x_cg=0.35))
        for alt, vt in PAPER_CONDITIONS:
            r = trim(TrimTarget(alt, vt), config)
            s = r.summary()
            print(f"trim {aero} {alt:g} m {vt:g} m/s: alpha {s['alpha_deg']:.4f} deg, elevator "
                  f"{s['elevator_deg']:.4f} deg, throttle {s['throttle']:.4f}, thrust "
                  f"{s['thrust_n']:.0f} N, lef {s['lef_deg']:.3f} deg, residual "
                  f"{s['residual']:.1e}")
            print("  " + open_loop_summary(config, alt, vt, 10.0))
    return 0


if __name__ == "__main__":
    sys.exit(main())
