"""Test helper (not a test module): a 6-DOF aircraft built from the autopilot's OWN on-board
model (Morelli aerodynamics, nominal mass, on-board atmosphere and F100 map with its power
lag, first-order rate/position-limited actuators), for closed-loop tests of the autopilot on
its design model without the plant. Flat earth, Euler angles, plain Python floats.
"""

from __future__ import annotations

import math

import numpy as np

from autopilot.nav import NavState
from autopilot.onboard_model import (
    AircraftConstants,
    atmosphere,
    load_engine,
    load_morelli,
    morelli_core,
    power_rate,
    tgear,
    thrust_from_power,
)

K = AircraftConstants()
COEF = load_morelli()
ENG = load_engine()
C1 = K.inertia_constants()
ACT_K = 20.2  # actuator bandwidth [1/s]
ULIM = (K.elevator_max_rad, K.aileron_max_rad, K.rudder_max_rad)
RLIM = (K.elevator_rate_max_rps, K.aileron_rate_max_rps, K.rudder_rate_max_rps)

# state: u v w phi theta psi p q r north east alt power de da dr
N = 16


def loads(x):
    u, v, w = x[0], x[1], x[2]
    vt = math.sqrt(u * u + v * v + w * w)
    alpha = math.atan2(w, u)
    beta = math.asin(v / vt)
    rho, _, a = atmosphere(x[11])
    qs = 0.5 * rho * vt * vt * K.s_m2
    cx, cy, cz, cl, cm, cn = morelli_core(COEF, alpha, beta, x[6], x[7], x[8], x[13], x[14],
                                          x[15], vt, K.xcg, K.b_m, K.cbar_m, K.xcg_ref)
    thrust = thrust_from_power(ENG, x[12], vt / a, x[11])
    return (alpha, beta, vt, vt / a, qs * cx + thrust, qs * cy, qs * cz, qs * K.b_m * cl,
            qs * K.cbar_m * cm, qs * K.b_m * cn, thrust)


def xdot(x, cmd):
    """cmd = (throttle, de, da, dr)."""
    _, _, _, _, fx, fy, fz, ml, mm, mn, _ = loads(x)
    u, v, w, phi, theta, psi, p, q, r = x[:9]
    g, m = K.g_mps2, K.mass_kg
    c1, c2, c3, c4, c5, c6, c7, c8, c9 = C1
    he = K.h_eng_kgm2_s
    sp, cp, st, ct, ss, cs = (math.sin(phi), math.cos(phi), math.sin(theta), math.cos(theta),
                              math.sin(psi), math.cos(psi))
    d = np.empty(N)
    d[0] = r * v - q * w - g * st + fx / m
    d[1] = p * w - r * u + g * ct * sp + fy / m
    d[2] = q * u - p * v + g * ct * cp + fz / m
    d[3] = p + st / ct * (q * sp + r * cp)
    d[4] = q * cp - r * sp
    d[5] = (q * sp + r * cp) / ct
    d[6] = (c1 * r + c2 * p + c4 * he) * q + c3 * ml + c4 * mn
    d[7] = (c5 * p - c7 * he) * r - c6 * (p * p - r * r) + c7 * mm
    d[8] = (c8 * p - c2 * r + c9 * he) * q + c4 * ml + c9 * mn
    d[9] = u * ct * cs + v * (sp * st * cs - cp * ss) + w * (cp * st * cs + sp * ss)
    d[10] = u * ct * ss + v * (sp * st * ss + cp * cs) + w * (cp * st * ss - sp * cs)
    d[11] = u * st - v * sp * ct - w * cp * ct
    d[12] = power_rate(x[12], min(max(cmd[0], 0.0), 1.0))
    for j in range(3):
        target = min(max(cmd[1 + j], -ULIM[j]), ULIM[j])
        d[13 + j] = min(max(ACT_K * (target - x[13 + j]), -RLIM[j]), RLIM[j])
    return d


def rk4(x, cmd, dt):
    k1 = xdot(x, cmd)
    k2 = xdot(x + dt / 2 * k1, cmd)
    k3 = xdot(x + dt / 2 * k2, cmd)
    k4 = xdot(x + dt * k3, cmd)
    return x + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)


def trim(altitude_m, airspeed_mps):
    """Wings-level trim of the on-board model: (state, throttle)."""
    from scipy.optimize import least_squares

    def build(z):
        alpha, de, thr = z
        x = np.zeros(N)
        x[0], x[2] = airspeed_mps * math.cos(alpha), airspeed_mps * math.sin(alpha)
        x[4] = alpha
        x[11] = altitude_m
        x[12] = tgear(thr)
        x[13] = de
        return x, thr

    def res(z):
        x, thr = build(z)
        d = xdot(x, (thr, z[1], 0.0, 0.0))
        return [d[0], d[2], d[7]]

    sol = least_squares(res, [0.05, -0.02, 0.3], bounds=([-0.2, -0.4, 0.0], [0.6, 0.4, 1.0]),
                        xtol=1e-14, ftol=1e-14, gtol=1e-14)
    x, thr = build(sol.x)
    return x, thr


def nav_of(x, t, throttle):
    alpha, beta, vt, mach, fx, fy, fz, _, _, _, thrust = loads(x)
    m = K.mass_kg
    phi, theta = x[3], x[4]
    climb = xdot(x, (throttle, x[13], x[14], x[15]))[11]
    rho = atmosphere(x[11])[0]
    return NavState(
        time_s=t, alpha_rad=alpha, beta_rad=beta, airspeed_mps=vt, phi_rad=phi,
        theta_rad=theta, psi_rad=math.remainder(x[5], 2 * math.pi), p_rps=x[6], q_rps=x[7],
        r_rps=x[8], north_m=x[9], east_m=x[10], altitude_m=x[11], climb_rate_mps=climb,
        specific_force_b_mps2=((fx) / m, fy / m, fz / m), elevator_rad=x[13],
        aileron_rad=x[14], rudder_rad=x[15], lef_rad=0.0, throttle=throttle, power_pct=x[12],
        thrust_n=thrust, mach=mach, qbar_pa=0.5 * rho * vt * vt, static_pressure_pa=0.0)
