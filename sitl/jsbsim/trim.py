"""Trim of JSBSim's F-16 through our trim's unknowns (see ``sitl.jsbsim.plant``)."""

from __future__ import annotations

import math

import numpy as np

from sitl.jsbsim.plant import E_THRUST, TRIM_TOL_MPS2, JsbsimError, JsbsimPlant
from sitl.trim import (
    ALPHA_MAX_DEG,
    ALPHA_MIN_DEG,
    BETA_MAX_DEG,
    TrimResult,
    TrimTarget,
    _theta_for_flight_path,
    trim_state,
)
from sitl.units import DEG_TO_RAD


def trim_jsbsim(target: TrimTarget, plant: JsbsimPlant, params: np.ndarray) -> TrimResult:
    """Trim ``plant`` at ``target`` (wings level; a turn is refused) and leave it there.

    ``params`` are our plant's (``sitl.plant.build_params``), for ``trim_state``'s layout
    only. Raises :class:`JsbsimError` naming the acceleration left when it cannot."""
    from scipy.optimize import least_squares  # lazily: start-up cost

    target.validate()
    if target.turn_rate_deg_s != 0.0:
        raise JsbsimError("the jsbsim plant trims wings-level flight only (turn rate 0)")
    lim = plant.config.actuators
    el, ail, rud = (lim.elevator_max_deg * DEG_TO_RAD, lim.aileron_max_deg * DEG_TO_RAD,
                    lim.rudder_max_deg * DEG_TO_RAD)
    lo = np.array([ALPHA_MIN_DEG * DEG_TO_RAD, -BETA_MAX_DEG * DEG_TO_RAD, 0.0, -el, -ail,
                   -rud])
    hi = np.array([ALPHA_MAX_DEG * DEG_TO_RAD, BETA_MAX_DEG * DEG_TO_RAD, 1.0, el, ail, rud])

    def residuals(z: np.ndarray) -> np.ndarray:
        x, u = trim_state(z, target, params, False)
        plant.set_initial(x, u)
        return plant.accelerations()

    best = None
    for alpha0_deg, throttle0 in ((3.0, 0.3), (10.0, 0.6), (-2.0, 0.1)):
        z0 = np.clip(np.array([alpha0_deg * DEG_TO_RAD, 0.0, throttle0, -2.0 * DEG_TO_RAD,
                               0.0, 0.0]), lo + 1e-9, hi - 1e-9)
        sol = least_squares(residuals, z0, bounds=(lo, hi), xtol=1e-14, ftol=1e-14,
                            gtol=1e-14, max_nfev=300, diff_step=1e-7)
        if best is None or sol.cost < best.cost:
            best = sol
        if np.max(np.abs(sol.fun)) < TRIM_TOL_MPS2:
            break
    assert best is not None
    worst = float(np.max(np.abs(best.fun)))
    if not worst < TRIM_TOL_MPS2:
        raise JsbsimError(
            f"cannot trim JSBSim's F-16 at {target.altitude_m:g} m, "
            f"{target.airspeed_mps:g} m/s, gamma {target.flight_path_deg:g} deg: body "
            f"accelerations left {np.round(best.fun, 6).tolist()} (tolerance "
            f"{TRIM_TOL_MPS2:g})")
    x, u = trim_state(best.x, target, params, False)
    plant.set_initial(x, u)
    state = plant.state()
    gamma = target.flight_path_deg * DEG_TO_RAD
    return TrimResult(
        state=state, controls=u, alpha_rad=float(best.x[0]), beta_rad=float(best.x[1]),
        phi_rad=0.0, theta_rad=_theta_for_flight_path(best.x[0], best.x[1], 0.0, gamma),
        thrust_n=float(plant.extras()[E_THRUST]), lef_rad=float(state[17]),
        residual=float(math.sqrt(float(np.sum(best.fun**2)))))
