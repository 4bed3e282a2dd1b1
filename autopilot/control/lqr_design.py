"""Design of the gain-scheduled PI-LQR (``python -m autopilot.control.lqr_design``).

Writes ``autopilot/data/lqr_gains.json``, the table :mod:`autopilot.control.lqr` flies. For
every point of a grid of altitude x airspeed:

1. trim the ON-BOARD model (Morelli aerodynamics, nominal mass and inertia, the on-board
   thrust; never the plant) in wings-level flight: ``alpha_dot = q_dot = V_dot = 0`` at
   ``beta = phi = p = q = r = 0``, ``theta = alpha`` (scipy.optimize.fsolve on alpha,
   elevator, thrust);
2. linearise its alpha/beta/phi/p/q/r dynamics there by central differences,
   ``dx_dot = A dx + B du`` with airspeed, density, thrust and theta frozen (the frozen
   quantities of the backstepping design, Assumption 2), forces and moments at the surfaces
   ``u`` (so the elevator's lift is in ``B``);
3. augment with the integrators ``xi_dot = x1 - x1d`` (PI-LQR / LQ servo), discretise with a
   zero-order hold at the control rate and solve the discrete algebraic Riccati equation
   (scipy.linalg.solve_discrete_are) for ``u = -K [dx; xi]``.

Weights (Bryson's rule, ``Q_ii = 1 / (acceptable excursion_i)^2``, ``R_jj = 1 / (acceptable
deflection_j)^2``; :data:`STATE_SCALE`, :data:`INTEGRAL_SCALE`, :data:`INPUT_SCALE`), and why:

- alpha 0.5 deg, beta 0.2 deg, phi 1 deg: the tracking targets are tenths of a degree in alpha
  and about a degree in roll; beta is regulated, not tracked, and weighted hardest because a
  linearisation at the trim alpha misses the roll-yaw coupling ``r = p tan(alpha)`` of a
  roll at +4 deg of alpha (with 0.5 deg the paper's attitude run reached 0.98 deg of
  sideslip, with 0.2 deg and the beta integrator at 0.1 deg s 0.68 deg; backstepping and
  NDI, which invert the kinematics at the present alpha, stay below 0.3 deg);
- p 30 deg/s, q 4 deg/s, r 2 deg/s: the roll rate is free to move (a 45 deg roll step needs
  ~100 deg/s) but damped; q and r tight because pitch and yaw rate are what damp the short
  period and the dutch roll (with r at 10 deg/s the dutch roll kept a damping ratio of 0.3 at
  sea level, 350 m/s; at 2 deg/s every point has zeta >= 0.5);
- integrators 0.2 deg s (alpha), 0.1 deg s (beta), 0.5 deg s (phi): integrator poles at
  ~2 rad/s, so the on-board model's trim error against the aircraft (Cm differs by ~0.01)
  is removed within about a second (at 0.5 deg s they sat at 1 rad/s, too slow for the
  0.3 deg alpha target 2 s after a step); the integrators also stop outside the integration
  zone, as the backstepping law's do, so a 4 deg step does not wind them up;
- elevator 4 deg, aileron 5 deg, rudder 5 deg at 12 kPa, scaled with 1/qbar: the closed loops
  then have about the same poles across the envelope (attitude ~5-8 rad/s, fastest ~13
  rad/s, below the 20 rad/s actuator bandwidth the design model ignores: checked by
  :func:`design_point`, which refuses a weight set breaking that bound).

The table is scheduled in flight on altitude and dynamic pressure (interpolated linearly,
clamped at the grid's edges): ``qbar`` because the aerodynamic gains scale with it, altitude
for what it does not capture (Mach, thrust, density in the rate damping).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path
from typing import Any

import numpy as np

from autopilot.control.lqr import LQR_BLOCK, LQR_DATA_FILE, flatten_table
from autopilot.units import DEG_TO_RAD

ALTITUDES_M = (0.0, 2000.0, 4500.0, 8000.0, 11000.0)
"""Altitudes of the design grid [m] (the paper's 900 m and 4500 m inside, 300-8000 m of the
variants)."""
AIRSPEEDS_MPS = (150.0, 175.0, 210.0, 250.0, 300.0, 350.0)
"""Airspeeds of the design grid [m/s]."""
CONTROL_RATE_HZ = 100.0
"""Rate of the discrete design (the laws' rate) [Hz]."""
STATE_SCALE = (0.5 * DEG_TO_RAD, 0.2 * DEG_TO_RAD, 1.0 * DEG_TO_RAD,
               30.0 * DEG_TO_RAD, 4.0 * DEG_TO_RAD, 2.0 * DEG_TO_RAD)
"""Acceptable excursions of alpha, beta, phi [rad] and p, q, r [rad/s] (Bryson)."""
INTEGRAL_SCALE = (0.2 * DEG_TO_RAD, 0.1 * DEG_TO_RAD, 0.5 * DEG_TO_RAD)
"""Acceptable integrator states of alpha, beta, phi [rad s]."""
INPUT_SCALE = (4.0 * DEG_TO_RAD, 5.0 * DEG_TO_RAD, 5.0 * DEG_TO_RAD)
"""Acceptable elevator, aileron, rudder deflections at ``QBAR_REF_PA`` [rad]; elsewhere
scaled by ``QBAR_REF_PA / qbar`` (a deflection's moment scales with the dynamic pressure, so
this keeps the closed loops' bandwidth about the same across the envelope)."""
QBAR_REF_PA = 12000.0
"""Dynamic pressure of the reference input weights (4500 m, 175 m/s) [Pa]."""
MAX_POLE_RAD_S = 20.0
"""No closed-loop pole may be faster than the actuators' bandwidth [rad/s]."""
FD_STEP = 1e-6
"""Central-difference step of the linearisation [rad, rad/s]."""


def _model(c: np.ndarray, ac: np.ndarray, airspeed: float, rho: float, thrust: float,
           theta: float):
    """``f(x, u) -> x_dot`` of the on-board model, 6 states, 3 surfaces, the rest frozen."""
    from autopilot.control.backstepping import design_model_rates

    zero = np.zeros(3)

    def f(x: np.ndarray, u: np.ndarray) -> np.ndarray:
        x1_dot, x2_dot, _ = design_model_rates(c, ac, x[:3].copy(), x[3:].copy(), theta, u,
                                               airspeed, rho, thrust, u.copy(), zero)
        return np.concatenate((x1_dot, x2_dot))

    return f


def trim_onboard(altitude_m: float, airspeed_mps: float) -> dict[str, float]:
    """Wings-level trim of the on-board model: alpha [rad], elevator [rad], thrust [N]."""
    from scipy.optimize import fsolve

    from autopilot.onboard_model import (
        AC_MASS,
        AircraftConstants,
        atmosphere,
        load_morelli,
        model_forces,
    )

    c = load_morelli()
    ac = AircraftConstants().to_array()
    rho, _, _ = atmosphere(altitude_m)
    zero = np.zeros(3)

    def residual(z: np.ndarray) -> np.ndarray:
        alpha, de, thrust_kn = z
        u = np.array((de, 0.0, 0.0))
        f = _model(c, ac, airspeed_mps, rho, thrust_kn * 1e3, alpha)
        xd = f(np.array((alpha, 0.0, 0.0, 0.0, 0.0, 0.0)), u)
        fx, _, fz = model_forces(c, ac, alpha, 0.0, 0.0, 0.0, 0.0, airspeed_mps, rho, u, zero,
                                 thrust_kn * 1e3)
        v_dot = (fx * math.cos(alpha) + fz * math.sin(alpha)) / ac[AC_MASS]  # gamma = 0
        return np.array((xd[0], xd[4], v_dot))

    z, _, ok, msg = fsolve(residual, np.array((0.08, -0.03, 20.0)), full_output=True,
                           xtol=1e-12)
    if ok != 1 or np.max(np.abs(residual(z))) > 1e-8:
        raise RuntimeError(f"on-board trim failed at {altitude_m} m, {airspeed_mps} m/s: {msg}")
    alpha, de, thrust_kn = (float(v) for v in z)
    if not -5.0 * DEG_TO_RAD < alpha < 20.0 * DEG_TO_RAD or abs(de) > 25.0 * DEG_TO_RAD:
        raise RuntimeError(f"on-board trim outside the model at {altitude_m} m, "
                           f"{airspeed_mps} m/s: alpha {alpha / DEG_TO_RAD:.1f} deg")
    return {"alpha_rad": alpha, "elevator_rad": de, "thrust_n": thrust_kn * 1e3, "rho": rho}


def linearise(altitude_m: float, airspeed_mps: float) -> tuple[dict[str, float], np.ndarray,
                                                               np.ndarray]:
    """The trim and ``(A, B)`` of the on-board model there (central differences)."""
    from autopilot.onboard_model import AircraftConstants, load_morelli

    tr = trim_onboard(altitude_m, airspeed_mps)
    c = load_morelli()
    ac = AircraftConstants().to_array()
    f = _model(c, ac, airspeed_mps, tr["rho"], tr["thrust_n"], tr["alpha_rad"])
    x0 = np.array((tr["alpha_rad"], 0.0, 0.0, 0.0, 0.0, 0.0))
    u0 = np.array((tr["elevator_rad"], 0.0, 0.0))
    a = np.empty((6, 6))
    b = np.empty((6, 3))
    for j in range(6):
        dx = np.zeros(6)
        dx[j] = FD_STEP
        a[:, j] = (f(x0 + dx, u0) - f(x0 - dx, u0)) / (2.0 * FD_STEP)
    for j in range(3):
        du = np.zeros(3)
        du[j] = FD_STEP
        b[:, j] = (f(x0, u0 + du) - f(x0, u0 - du)) / (2.0 * FD_STEP)
    return tr, a, b


def lqr_gains(a: np.ndarray, b: np.ndarray, qbar_pa: float,
              dt: float = 1.0 / CONTROL_RATE_HZ) -> tuple[np.ndarray, np.ndarray]:
    """Discrete PI-LQR gain ``K`` (3 x 9) of the integrator-augmented model at period ``dt``
    [s] and dynamic pressure ``qbar_pa`` [Pa] (the input weights scale with it,
    :data:`INPUT_SCALE`), and the closed loop's poles as continuous-time equivalents [1/s]."""
    from scipy.linalg import expm, solve_discrete_are

    n, m = 9, 3
    aa = np.zeros((n, n))
    aa[:6, :6] = a
    aa[6:, :3] = np.eye(3)  # xi_dot = x1 - x1d
    ba = np.zeros((n, m))
    ba[:6, :] = b
    blk = np.zeros((n + m, n + m))  # zero-order hold: expm of [[A, B], [0, 0]] dt
    blk[:n, :n] = aa * dt
    blk[:n, n:] = ba * dt
    e = expm(blk)
    ad, bd = e[:n, :n], e[:n, n:]
    q = np.diag([1.0 / s**2 for s in (*STATE_SCALE, *INTEGRAL_SCALE)])
    r = np.diag([1.0 / (s * QBAR_REF_PA / qbar_pa)**2 for s in INPUT_SCALE])
    p = solve_discrete_are(ad, bd, q, r)
    k = np.linalg.solve(r + bd.T @ p @ bd, bd.T @ p @ ad)
    z = np.linalg.eigvals(ad - bd @ k)
    if np.max(np.abs(z)) >= 1.0:
        raise RuntimeError("LQR closed loop not stable")
    return k, np.log(z.astype(complex)) / dt


def design_point(altitude_m: float, airspeed_mps: float) -> tuple[list[float], dict[str, Any]]:
    """One table block (layout ``lqr.B_*``) and a summary of the point's closed loop."""
    from autopilot.onboard_model import atmosphere

    tr, a, b = linearise(altitude_m, airspeed_mps)
    rho, _, _ = atmosphere(altitude_m)
    qbar = 0.5 * rho * airspeed_mps**2
    k, poles = lqr_gains(a, b, qbar)
    fastest = float(np.max(np.abs(poles)))
    if fastest > MAX_POLE_RAD_S:
        raise RuntimeError(f"{altitude_m} m, {airspeed_mps} m/s: closed-loop pole at "
                           f"{fastest:.1f} rad/s, faster than the actuators")
    block = [qbar, tr["alpha_rad"], 0.0, 0.0, tr["elevator_rad"], 0.0,
             0.0, *a.ravel(), *b.ravel(), *k.ravel()]
    assert len(block) == LQR_BLOCK
    summary = {"altitude_m": altitude_m, "airspeed_mps": airspeed_mps,
               "alpha_trim_deg": round(tr["alpha_rad"] / DEG_TO_RAD, 3),
               "elevator_trim_deg": round(tr["elevator_rad"] / DEG_TO_RAD, 3),
               "slowest_pole_rad_s": round(float(np.min(np.abs(poles))), 3),
               "fastest_pole_rad_s": round(fastest, 3),
               "min_damping": round(float(np.min(-poles.real / np.abs(poles))), 3)}
    return block, summary


def design_table() -> dict[str, Any]:
    """The whole table as written to ``autopilot/data/lqr_gains.json``."""
    blocks, summaries = [], []
    for h in ALTITUDES_M:
        for v in AIRSPEEDS_MPS:
            block, summary = design_point(h, v)
            blocks.append(block)
            summaries.append(summary)
    flatten_table(list(ALTITUDES_M), list(AIRSPEEDS_MPS), blocks)  # validates
    return {
        "description": "Gain-scheduled PI-LQR of autopilot.control.lqr, designed on the "
                       "on-board Morelli model by python -m autopilot.control.lqr_design "
                       "(see its docstring for the weights and why); blocks altitude major, "
                       "layout autopilot.control.lqr.B_*",
        "control_rate_hz": CONTROL_RATE_HZ,
        "weights": {"state_scale": list(STATE_SCALE), "integral_scale": list(INTEGRAL_SCALE),
                    "input_scale": list(INPUT_SCALE)},
        "altitudes_m": list(ALTITUDES_M),
        "airspeeds_mps": list(AIRSPEEDS_MPS),
        "points": summaries,
        "blocks": blocks,
    }


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m autopilot.control.lqr_design",
                                description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    default = Path(__file__).resolve().parents[1] / "data" / LQR_DATA_FILE
    p.add_argument("--out", type=Path, default=default, help=f"table to write ({default})")
    a = p.parse_args(argv)
    table = design_table()
    a.out.write_text(json.dumps(table, indent=1) + "\n", encoding="utf-8")
    for s in table["points"]:
        print(f"{s['altitude_m']:7.0f} m {s['airspeed_mps']:5.0f} m/s  alpha* "
              f"{s['alpha_trim_deg']:6.2f} deg  poles {s['slowest_pole_rad_s']:.2f}.."
              f"{s['fastest_pole_rad_s']:.2f} rad/s  zeta_min {s['min_damping']:.2f}")
    print(f"wrote {a.out}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
