"""Trim of JSBSim's F-16 through our trim's unknowns (see ``sitl.jsbsim.plant``).

Wings-level flight, steady climbs and descents, and steady coordinated turns, as
``sitl.trim`` trims our plant (S&L Sect. 3.6): the unknowns alpha, beta, throttle, elevator,
aileron, rudder (and the roll angle in a turn); the pitch angle from the flight-path
constraint (S&L eq. 3.6-4) and the body rates from the turn rate (S&L eq. 3.6-6:
``p, q, r = psi_dot (-sin theta, sin phi cos theta, cos phi cos theta)``) set on JSBSim's
initial condition (``ic/phi,theta-rad``, ``ic/p,q,r-rad_sec``: ``JsbsimPlant.set_initial``);
JSBSim's own six body accelerations (plus, in a turn, its lateral specific force, for
coordination: the sideslip and the roll angle are both unknowns) driven to zero by
``scipy.optimize.least_squares``.
"""

from __future__ import annotations

import math

import numpy as np

from sitl.jsbsim.plant import E_AY, E_THRUST, TRIM_TOL_MPS2, JsbsimError, JsbsimPlant
from sitl.trim import (
    ALPHA_MAX_DEG,
    ALPHA_MIN_DEG,
    BETA_MAX_DEG,
    PHI_MAX_DEG,
    TrimResult,
    TrimTarget,
    _theta_for_flight_path,
    trim_state,
)
from sitl.units import DEG_TO_RAD, G0_MPS2

RESIDUAL_NAMES = ("u_dot", "v_dot", "w_dot", "p_dot", "q_dot", "r_dot",
                  "lateral specific force")
"""What each residual is ([m/s^2] for the velocities and the specific force, [rad/s^2] for
the rates), in ``trim_jsbsim``'s order."""

def trim_jsbsim(target: TrimTarget, plant: JsbsimPlant, params: np.ndarray) -> TrimResult:
    """Trim ``plant`` at ``target`` (level, climbing or turning) and leave it there.

    ``params`` are our plant's (``sitl.plant.build_params``), for ``trim_state``'s layout
    only. Raises :class:`JsbsimError` naming every residual left when it cannot."""
    from scipy.optimize import least_squares  # lazily: start-up cost

    target.validate()
    turning = target.turn_rate_deg_s != 0.0
    lim = plant.config.actuators
    el, ail, rud = (lim.elevator_max_deg * DEG_TO_RAD, lim.aileron_max_deg * DEG_TO_RAD,
                    lim.rudder_max_deg * DEG_TO_RAD)
    lo = [ALPHA_MIN_DEG * DEG_TO_RAD, -BETA_MAX_DEG * DEG_TO_RAD, 0.0, -el, -ail, -rud]
    hi = [ALPHA_MAX_DEG * DEG_TO_RAD, BETA_MAX_DEG * DEG_TO_RAD, 1.0, el, ail, rud]
    if turning:
        lo.append(-PHI_MAX_DEG * DEG_TO_RAD)
        hi.append(PHI_MAX_DEG * DEG_TO_RAD)
    lo_a, hi_a = np.array(lo), np.array(hi)

    def residuals(z: np.ndarray) -> np.ndarray:
        x, u = trim_state(z, target, params, turning)
        plant.set_initial(x, u)
        r = plant.accelerations()
        if turning:  # coordination: no lateral specific force (S&L Sect. 3.6)
            r = np.append(r, plant.extras()[E_AY])
        return r

    # the level-turn bank of a point mass, tan(phi) = V psi_dot / g (S&L eq. 3.6-5, beta 0)
    phi0 = math.atan(target.airspeed_mps * target.turn_rate_deg_s * DEG_TO_RAD / G0_MPS2)
    best = None
    for alpha0_deg, throttle0 in ((3.0, 0.3), (10.0, 0.6), (-2.0, 0.1)):
        z0 = np.clip(np.array([alpha0_deg * DEG_TO_RAD, 0.0, throttle0, -2.0 * DEG_TO_RAD,
                               0.0, 0.0] + ([phi0] if turning else [])),
                     lo_a + 1e-9, hi_a - 1e-9)
        sol = least_squares(residuals, z0, bounds=(lo_a, hi_a), xtol=1e-14, ftol=1e-14,
                            gtol=1e-14, max_nfev=300, diff_step=1e-7)
        if best is None or sol.cost < best.cost:
            best = sol
        if np.max(np.abs(sol.fun)) < TRIM_TOL_MPS2:
            break
    assert best is not None
    worst = float(np.max(np.abs(best.fun)))
    if not worst < TRIM_TOL_MPS2:
        names = RESIDUAL_NAMES[:best.fun.size]
        left = ", ".join(f"{n} {v:.3g}" for n, v in zip(names, best.fun, strict=True))
        raise JsbsimError(
            f"cannot trim JSBSim's F-16 at {target.altitude_m:g} m, "
            f"{target.airspeed_mps:g} m/s, gamma {target.flight_path_deg:g} deg, turn rate "
            f"{target.turn_rate_deg_s:g} deg/s: residuals left {left} (tolerance "
            f"{TRIM_TOL_MPS2:g} m/s^2, rad/s^2)")
    x, u = trim_state(best.x, target, params, turning)
    plant.set_initial(x, u)
    state = plant.state()
    gamma = target.flight_path_deg * DEG_TO_RAD
    phi = float(best.x[6]) if turning else 0.0
    return TrimResult(
        state=state, controls=u, alpha_rad=float(best.x[0]), beta_rad=float(best.x[1]),
        phi_rad=phi, theta_rad=_theta_for_flight_path(best.x[0], best.x[1], phi, gamma),
        thrust_n=float(plant.extras()[E_THRUST]), lef_rad=float(state[17]),
        residual=float(math.sqrt(float(np.sum(best.fun[:6]**2)))))
