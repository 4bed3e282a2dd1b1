"""Trim: steady wings-level flight, steady climbs and coordinated turns (S&L Sect. 3.6).

Unknowns: alpha, beta, throttle, elevator, aileron, rudder (and roll angle in a turn). The
pitch angle follows from the flight-path constraint (S&L 3.6-4), the body rates from the turn
rate (S&L 3.6-6), the engine power from the throttle gearing, the flap from its law's steady
state, so every other derivative is zero by construction; the six body accelerations (plus the
lateral specific force in a turn, for coordination) are driven to zero by
``scipy.optimize.least_squares`` within the surface, throttle and table limits.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from sitl.actuators import lef_steady_state_rad
from sitl.atmosphere import air_data
from sitl.engine import tgear
from sitl.eom import quat_from_euler
from sitl.plant import (
    C_AIL_MAX,
    C_EL_MAX,
    C_LEF_MAX,
    C_RUD_MAX,
    Y_FY,
    Y_THRUST,
    PlantConfig,
    build_params,
    plant_outputs,
    plant_xdot,
)
from sitl.state import N_STATE
from sitl.units import DEG_TO_RAD, RAD_TO_DEG

ALPHA_MIN_DEG = -10.0
ALPHA_MAX_DEG = 45.0
"""Highest trim alpha [deg] inside the tables: both models' data end at 45 deg (the hi-fi
leading-edge-flap increments, the whole lo-fi set)."""
LOFI_ALPHA_MAX_DEG = 50.0
"""Highest trim alpha [deg] of the lo-fi model, whose tables are extended linearly beyond 45
deg exactly as the book's Fortran does (S&L Sect. 3.5), one 5-deg cell: far enough for the
book's own 130 ft/s sea-level case (Table 3.6-2: alpha 45.6 deg)."""
HIFI_EDGE_MARGIN_DEG = 5.0
"""A failed trim whose best alpha is within this of the table edge [deg] says why it stops."""
HIFI_TABLE_EDGE_NOTE = (
    "the hi-fi trim is bounded at alpha 45 deg because the TP-1538 leading-edge-flap tables "
    "end there (clamped beyond; nlplant aborts), and up to there the model gives less lift "
    "than this condition needs")
BETA_MAX_DEG = 20.0
PHI_MAX_DEG = 80.0
ACCEL_TOL_MPS2 = 1e-6
"""A trim is accepted when every body acceleration is below this [m/s^2] (and rad/s^2)."""


class TrimError(ValueError):
    """The requested condition cannot be trimmed; the message says what could not be met."""


@dataclass(frozen=True)
class TrimTarget:
    """The steady condition asked for."""

    altitude_m: float
    """Altitude above mean sea level [m]."""
    airspeed_mps: float
    """True airspeed [m/s]."""
    flight_path_deg: float = 0.0
    """Flight-path angle gamma [deg], positive climbing."""
    turn_rate_deg_s: float = 0.0
    """Heading rate [deg/s], positive turning right; 0 gives wings-level flight."""

    def validate(self) -> None:
        for name in ("altitude_m", "airspeed_mps", "flight_path_deg", "turn_rate_deg_s"):
            v = getattr(self, name)
            if not math.isfinite(v):
                raise TrimError(f"{name} must be finite, got {v}")
        if not -500.0 <= self.altitude_m <= 20000.0:
            raise TrimError(f"altitude {self.altitude_m} m outside -500..20000 m")
        if not 30.0 <= self.airspeed_mps <= 700.0:
            raise TrimError(f"airspeed {self.airspeed_mps} m/s outside 30..700 m/s")
        if abs(self.flight_path_deg) > 60.0:
            raise TrimError(f"flight-path angle {self.flight_path_deg} deg beyond +-60 deg")
        if abs(self.turn_rate_deg_s) > 30.0:
            raise TrimError(f"turn rate {self.turn_rate_deg_s} deg/s beyond +-30 deg/s")


@dataclass(frozen=True)
class TrimResult:
    """A converged trim: the full plant state, the controls and what they mean."""

    state: np.ndarray
    """Packed plant state (``sitl.state`` layout)."""
    controls: np.ndarray
    """Packed controls [throttle, elevator, aileron, rudder] (rad)."""
    alpha_rad: float
    beta_rad: float
    phi_rad: float
    theta_rad: float
    thrust_n: float
    """Engine thrust at the trim [N]."""
    lef_rad: float
    residual: float
    """Euclidean norm of the six body accelerations at the trim [m/s^2, rad/s^2]."""

    def summary(self) -> dict[str, float]:
        """The trim in boundary units (the CLI's JSON)."""
        return {
            "alpha_deg": self.alpha_rad * RAD_TO_DEG,
            "beta_deg": self.beta_rad * RAD_TO_DEG,
            "phi_deg": self.phi_rad * RAD_TO_DEG,
            "theta_deg": self.theta_rad * RAD_TO_DEG,
            "elevator_deg": float(self.controls[1]) * RAD_TO_DEG,
            "aileron_deg": float(self.controls[2]) * RAD_TO_DEG,
            "rudder_deg": float(self.controls[3]) * RAD_TO_DEG,
            "throttle": float(self.controls[0]),
            "power_pct": float(self.state[13]),
            "thrust_n": self.thrust_n,
            "lef_deg": self.lef_rad * RAD_TO_DEG,
            "residual": self.residual,
        }


def _theta_for_flight_path(alpha: float, beta: float, phi: float, gamma: float) -> float:
    """Pitch angle giving flight-path angle ``gamma`` (S&L eq. 3.6-4)."""
    a = math.cos(alpha) * math.cos(beta)
    b = math.sin(phi) * math.sin(beta) + math.cos(phi) * math.sin(alpha) * math.cos(beta)
    sg = math.sin(gamma)
    den = a * a - sg * sg
    return math.atan2(a * b + sg * math.sqrt(max(a * a - sg * sg + b * b, 0.0)), den)


def trim_state(z: np.ndarray, target: TrimTarget, params: np.ndarray, turning: bool
               ) -> tuple[np.ndarray, np.ndarray]:
    """Plant state and controls for the trim unknowns ``z`` (see the module docstring)."""
    alpha, beta, throttle, el, ail, rud = z[:6]
    phi = float(z[6]) if turning else 0.0
    gamma = target.flight_path_deg * DEG_TO_RAD
    theta = _theta_for_flight_path(alpha, beta, phi, gamma)
    psi_dot = target.turn_rate_deg_s * DEG_TO_RAD
    vt = target.airspeed_mps
    x = np.zeros(N_STATE)
    x[2] = -target.altitude_m
    x[3:6] = vt * np.array([math.cos(alpha) * math.cos(beta), math.sin(beta),
                            math.sin(alpha) * math.cos(beta)])
    x[6:10] = quat_from_euler(phi, theta, 0.0)
    x[10:13] = psi_dot * np.array([-math.sin(theta), math.cos(theta) * math.sin(phi),
                                   math.cos(theta) * math.cos(phi)])
    x[13] = tgear(throttle)
    x[14], x[15], x[16] = el, ail, rud
    _, qbar, ps, _, _, _ = air_data(target.altitude_m, vt)
    x[17] = lef_steady_state_rad(alpha, qbar / ps, params[C_LEF_MAX] * RAD_TO_DEG)
    x[18] = alpha
    u = np.array([throttle, el, ail, rud])
    return x, u


def trim(target: TrimTarget, config: PlantConfig | None = None,
         params: np.ndarray | None = None) -> TrimResult:
    """Trim the plant at ``target``; raises ``TrimError`` naming what could not be met."""
    target.validate()
    config = config or PlantConfig()
    params = build_params(config) if params is None else params
    turning = target.turn_rate_deg_s != 0.0
    lo = [ALPHA_MIN_DEG * DEG_TO_RAD, -BETA_MAX_DEG * DEG_TO_RAD, 0.0, -params[C_EL_MAX],
          -params[C_AIL_MAX], -params[C_RUD_MAX]]
    hi = [ALPHA_MAX_DEG * DEG_TO_RAD, BETA_MAX_DEG * DEG_TO_RAD, 1.0, params[C_EL_MAX],
          params[C_AIL_MAX], params[C_RUD_MAX]]
    if turning:
        lo.append(-PHI_MAX_DEG * DEG_TO_RAD)
        hi.append(PHI_MAX_DEG * DEG_TO_RAD)
    lo_a, hi_a = np.array(lo), np.array(hi)

    def residuals(z: np.ndarray) -> np.ndarray:
        x, u = trim_state(z, target, params, turning)
        xd = plant_xdot(0.0, x, u, params)
        r = np.concatenate([xd[3:6], xd[10:13]])
        if turning:
            r = np.append(r, plant_outputs(x, u, params)[Y_FY])
        return r

    names = ["alpha", "beta", "throttle", "elevator", "aileron", "rudder", "roll angle"]
    best = _solve(residuals, target, turning, lo_a, hi_a)
    if (not np.max(np.abs(best.fun)) < ACCEL_TOL_MPS2 and config.aero == "lofi"
            and hi_a[0] - best.x[0] < 1e-6 * (hi_a[0] - lo_a[0])):
        # only when the table range is not enough: a second solve on the extrapolated range,
        # so every trim inside the tables keeps the solver's path (and its digits)
        hi_x = hi_a.copy()
        hi_x[0] = LOFI_ALPHA_MAX_DEG * DEG_TO_RAD
        best = _solve(residuals, target, turning, lo_a, hi_x, alpha0_deg=ALPHA_MAX_DEG)
        hi_a = hi_x
    x, u = trim_state(best.x, target, params, turning)
    worst = float(np.max(np.abs(best.fun)))
    if not worst < ACCEL_TOL_MPS2:
        span = hi_a - lo_a
        at_limit = [names[i] for i in range(len(best.x))
                    if min(best.x[i] - lo_a[i], hi_a[i] - best.x[i]) < 1e-6 * span[i]]
        eq = ["u_dot (thrust against drag)", "v_dot (side force)", "w_dot (lift against weight)",
              "p_dot (rolling moment)", "q_dot (pitching moment)", "r_dot (yawing moment)",
              "lateral specific force (turn coordination)"]
        k = int(np.argmax(np.abs(best.fun)))
        limits = (", ".join(at_limit) + " at their limits") if at_limit else "no limit reached"
        raise TrimError(
            f"cannot trim at {target.altitude_m:g} m, {target.airspeed_mps:g} m/s, "
            f"gamma {target.flight_path_deg:g} deg, turn rate {target.turn_rate_deg_s:g} deg/s "
            f"({config.aero}, x_cg {config.mass.x_cg:g}): {limits}; {eq[k]} is left at "
            f"{best.fun[k]:.3g} (tolerance {ACCEL_TOL_MPS2:g})"
            + _table_edge_note(config, float(best.x[0])))
    y = plant_outputs(x, u, params)
    phi = float(best.x[6]) if turning else 0.0
    gamma = target.flight_path_deg * DEG_TO_RAD
    return TrimResult(
        state=x, controls=u, alpha_rad=float(best.x[0]), beta_rad=float(best.x[1]),
        phi_rad=phi, theta_rad=_theta_for_flight_path(best.x[0], best.x[1], phi, gamma),
        thrust_n=float(y[Y_THRUST]), lef_rad=float(x[17]),
        residual=float(np.linalg.norm(best.fun[:6])))


def _table_edge_note(config: PlantConfig, alpha_rad: float) -> str:
    """Why a trim that ends near the top of the tables stops there (empty otherwise)."""
    if alpha_rad < (ALPHA_MAX_DEG - HIFI_EDGE_MARGIN_DEG) * DEG_TO_RAD:
        return ""
    if config.aero == "hifi":
        return (f"; the closest point is at alpha {alpha_rad * RAD_TO_DEG:.1f} deg: "
                f"{HIFI_TABLE_EDGE_NOTE}")
    return (f"; the closest point is at alpha {alpha_rad * RAD_TO_DEG:.1f} deg, the lo-fi "
            f"extrapolation ends at {LOFI_ALPHA_MAX_DEG:g} deg")


def _solve(residuals: Callable[[np.ndarray], np.ndarray], target: TrimTarget, turning: bool,
           lo_a: np.ndarray, hi_a: np.ndarray, alpha0_deg: float | None = None) -> Any:
    """The best of a few least-squares starts (the first converged one)."""
    from scipy.optimize import least_squares  # lazily: scipy.optimize costs start-up time

    starts: tuple[tuple[float, float], ...] = ((3.0, 0.3), (10.0, 0.6), (20.0, 0.9), (-2.0, 0.1))
    if alpha0_deg is not None:
        starts = ((alpha0_deg, 0.8),)
    best = None
    phi0 = math.atan(target.airspeed_mps * target.turn_rate_deg_s * DEG_TO_RAD / 9.8)
    for a0_deg, throttle0 in starts:
        z0 = np.array([a0_deg * DEG_TO_RAD, 0.0, throttle0, -2.0 * DEG_TO_RAD, 0.0, 0.0]
                      + ([phi0] if turning else []))
        z0 = np.clip(z0, lo_a + 1e-9, hi_a - 1e-9)
        sol = least_squares(residuals, z0, bounds=(lo_a, hi_a), xtol=1e-15, ftol=1e-15,
                            gtol=1e-15, max_nfev=400)
        if best is None or sol.cost < best.cost:
            best = sol
        if np.max(np.abs(sol.fun)) < ACCEL_TOL_MPS2:
            break
    assert best is not None
    return best


def linearise(x: np.ndarray, u: np.ndarray, params: np.ndarray, rel_step: float = 1e-6
              ) -> tuple[np.ndarray, np.ndarray]:
    """Jacobians A = df/dx, B = df/du of the plant at (x, u) by central differences.

    In the plant's own coordinates (``sitl.state`` layout, SI); the step of each variable is
    ``rel_step * max(1, |value|)``. Piecewise-linear tables and limiters make f only piecewise
    smooth: at a breakpoint or a limit the result is the average of the one-sided slopes.
    """
    x = np.asarray(x, dtype=float)
    u = np.asarray(u, dtype=float)
    n, m = x.size, u.size
    a = np.empty((n, n))
    b = np.empty((n, m))
    for j in range(n):
        h = rel_step * max(1.0, abs(x[j]))
        xp, xm = x.copy(), x.copy()
        xp[j] += h
        xm[j] -= h
        a[:, j] = (plant_xdot(0.0, xp, u, params) - plant_xdot(0.0, xm, u, params)) / (2 * h)
    for j in range(m):
        h = rel_step * max(1.0, abs(u[j]))
        up, um = u.copy(), u.copy()
        up[j] += h
        um[j] -= h
        b[:, j] = (plant_xdot(0.0, x, up, params) - plant_xdot(0.0, x, um, params)) / (2 * h)
    return a, b
