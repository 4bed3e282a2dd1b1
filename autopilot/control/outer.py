"""Outer loops: load factor -> alpha (Eq. 18), altitude -> flight path -> load factor
(Eqs. 19-24 as corrected in the ERRATA), airspeed -> throttle (Eqs. 25-30 corrected) and the
heading-to-bank law of AUTOPILOT mode.
"""

from __future__ import annotations

import math

from autopilot.onboard_model import (
    AC_CBAR,
    AC_G,
    AC_MASS,
    AC_S,
    model_forces,
    morelli_cz_alpha,
    power_from_thrust,
    steady_thrust,
    tgear_inverse,
    thrust_from_power,
    thrust_gain,
)
from autopilot.protocol.jit import njit


@njit(cache=True)
def nz_to_alpha(c, ac, nz_d, beta, q_lp, de_lp, airspeed, rho, bias_cz, alpha_guess, alpha_min,
                alpha_max):
    """alpha_d from a load-factor demand by inverting the on-board C_Z (Eq. 18).

    ``n_z = -qbar S C_Z / (m g)`` (ERRATA sign) with ``C_Z = CZ0(alpha, beta, de_lp) +
    CZq(alpha) q_lp cbar / 2V + bias_cz``; ``q_lp`` and ``de_lp`` are low-passed (ERRATA: this
    breaks the algebraic loop elevator -> alpha_d -> elevator). Safeguarded Newton on
    [alpha_min, alpha_max], where C_Z decreases with alpha; the demand is clipped there.
    """
    m = ac[AC_MASS]
    g = ac[AC_G]
    cbar = ac[AC_CBAR]
    v = max(airspeed, 1.0)
    qs = max(0.5 * rho * v * v * ac[AC_S], 1.0)
    cz_target = -nz_d * m * g / qs - bias_cz
    f_lo = morelli_cz_alpha(c, alpha_min, beta, q_lp, de_lp, v, cbar)[0] - cz_target
    if f_lo <= 0.0:
        return alpha_min
    f_hi = morelli_cz_alpha(c, alpha_max, beta, q_lp, de_lp, v, cbar)[0] - cz_target
    if f_hi >= 0.0:
        return alpha_max
    lo = alpha_min
    hi = alpha_max
    a = min(max(alpha_guess, lo), hi)
    for _ in range(30):
        cz, dcz = morelli_cz_alpha(c, a, beta, q_lp, de_lp, v, cbar)
        f = cz - cz_target
        if f > 0.0:
            lo = a
        else:
            hi = a
        if dcz < 0.0:
            an = a - f / dcz
        else:
            an = 0.5 * (lo + hi)
        if an <= lo or an >= hi:
            an = 0.5 * (lo + hi)
        if abs(an - a) < 1e-11:
            a = an
            break
        a = an
    return a


@njit(cache=True)
def altitude_law(altitude, climb_rate, airspeed, phi, h_d, h_d_dot, h_d_ddot, k_h, k_gamma,
                 climb_max, g):
    """Load-factor demand that makes the altitude error obey ``z_h_dot = -k_H z_h``.

    ERRATA Eq. 24: a flight-path command between H and alpha (flying the printed alpha law
    has a positive real root): ``gamma_d = asin((H_d_dot - k_H z_h)/V)``; from
    ``V gamma_dot = g (n_z cos(phi) - cos(gamma))``,
    ``n_z,d = [cos(gamma) + (V/g)(gamma_d_dot + k_gamma (gamma_d - gamma))] / cos(phi)``
    (the ERRATA's form at wings level), with ``gamma_d_dot`` from the prefilter derivatives
    and the measured climb rate (V frozen).

    Returns ``(nz_d, gamma_d, gamma, z_h)``.
    """
    v = max(airspeed, 1.0)
    z_h = altitude - h_d
    hc = h_d_dot - k_h * z_h
    hc_dot = h_d_ddot - k_h * (climb_rate - h_d_dot)
    # the corrective climb rate is limited, but never below the reference's own rate (an
    # entry at a climb rate beyond the limit decays through the prefilter, not a step)
    lim = max(climb_max, abs(h_d_dot))
    if hc > lim:
        hc = lim
        hc_dot = 0.0
    elif hc < -lim:
        hc = -lim
        hc_dot = 0.0
    s = min(max(hc / v, -0.9), 0.9)
    gamma_d = math.asin(s)
    gamma_d_dot = hc_dot / (v * math.cos(gamma_d))
    gamma = math.asin(min(max(climb_rate / v, -0.99), 0.99))
    cphi = max(math.cos(phi), 0.3)
    nz_d = (math.cos(gamma) + v / g * (gamma_d_dot + k_gamma * (gamma_d - gamma))) / cphi
    return nz_d, gamma_d, gamma, z_h


@njit(cache=True)
def speed_dynamics(c, ac, eng, alpha, beta, phi, theta, p, q, r, airspeed, rho, mach,
                   altitude, power_pct, u0, bias):
    """``f`` of Eq. (26): dV/dt at the present thrust (on-board map at the measured power)
    with the bias-corrected on-board forces, and that thrust [N]."""
    m = ac[AC_MASS]
    g = ac[AC_G]
    v = max(airspeed, 1.0)
    thrust = thrust_from_power(eng, power_pct, mach, altitude)
    fx, fy, fz = model_forces(c, ac, alpha, beta, p, q, r, v, rho, u0, bias, thrust)
    sa, ca = math.sin(alpha), math.cos(alpha)
    sb, cb = math.sin(beta), math.cos(beta)
    sp, cp = math.sin(phi), math.cos(phi)
    st, ct = math.sin(theta), math.cos(theta)
    f = ((ca * cb * fx + sb * fy + sa * cb * fz) / m
         + g * (-ca * cb * st + sb * sp * ct + sa * cb * cp * ct))
    return f, thrust


@njit(cache=True)
def along_path_acceleration(alpha, beta, phi, theta, fx, fy, fz, g):
    """Measured acceleration along the air path [m/s^2]: the accelerometer's specific force
    (body axes) plus gravity, projected on the wind x axis (the kinematics of Eq. 26 with the
    measured force instead of the model's). In still air it is dV/dt; in a wind field it is
    the inertial part of dV/dt, without the air mass's own acceleration (the gusts)."""
    sa, ca = math.sin(alpha), math.cos(alpha)
    sb, cb = math.sin(beta), math.cos(beta)
    sp, cp = math.sin(phi), math.cos(phi)
    st, ct = math.sin(theta), math.cos(theta)
    return (ca * cb * fx + sb * fy + sa * cb * fz
            + g * (-ca * cb * st + sb * sp * ct + sa * cb * cp * ct))


@njit(cache=True)
def airspeed_filter_step(v_hat, v_meas, a_along, dt, tau):
    """One step of the complementary airspeed filter (TECS, Lambregts 1983; ArduPilot's
    ``AP_TECS::_update_speed``): ``v_hat_dot = a_along + (v_meas - v_hat) / tau``, the
    correction discretised exactly over ``dt`` [s]. High frequencies come from the
    accelerometer, low ones from the air data, so the air mass's gusts faster than ``tau``
    never reach the speed law."""
    k = 1.0 - math.exp(-dt / tau)
    return v_hat + dt * a_along + k * (v_meas - v_hat)


@njit(cache=True)
def velocity_law(c, ac, eng, alpha, beta, phi, theta, p, q, r, airspeed, rho, mach, altitude,
                 power_pct, u0, bias, v_d, v_d_dot, k_v, thr_min, thr_max, v_est, a_integral):
    """Throttle from Eq. (30) corrected: ``h u = -k_V z_V - f + V_d_dot``.

    ``h u`` is the thrust increment through the on-board steady map: the law asks for
    ``T_des = T + m (-k_V z_V - f + V_d_dot) / (cos a cos b)`` and the lever is the steady
    map's inverse at ``T_des`` (TGEAR^-1 of the power whose thrust is ``T_des``), i.e. Eq. 30
    with ``h = cos a cos b C_T / m`` and ``C_T = dT/dthrottle`` exact on each linear piece of
    the map (idle..mil, mil..max).

    ``z_V = v_est - V_d`` with ``v_est`` the airspeed the law regulates (the measured one,
    or the complementary filter's :func:`airspeed_filter_step`); ``a_integral`` [m/s^2]
    (``k_I,V`` times the integral of z_V; exactly 0 when off) is subtracted from the demanded
    acceleration: ``h u = -k_V z_V - a_integral - f + V_d_dot``.

    Returns ``(throttle, hedge, z_v, f, thrust, c_t)``: ``hedge`` [m/s^2] is the
    acceleration lost to the lever limits, for the airspeed prefilter.
    """
    m = ac[AC_MASS]
    f, thrust = speed_dynamics(c, ac, eng, alpha, beta, phi, theta, p, q, r, airspeed, rho,
                               mach, altitude, power_pct, u0, bias)
    z_v = v_est - v_d
    h_unit = math.cos(alpha) * math.cos(beta) / m  # dV_dot / dT [1/kg]
    h_unit = max(h_unit, 1e-3 / m)
    a_des = -k_v * z_v
    if a_integral != 0.0:  # off: Eq. 30's expression, bit for bit
        a_des -= a_integral
    t_des = thrust + (a_des - f + v_d_dot) / h_unit
    p_des = power_from_thrust(eng, t_des, mach, altitude)
    thr = min(max(tgear_inverse(p_des), thr_min), thr_max)
    t_ach = steady_thrust(eng, thr, mach, altitude)
    hedge = h_unit * (t_des - t_ach)
    c_t = thrust_gain(eng, thr, mach, altitude)
    return thr, hedge, z_v, f, thrust, c_t


NZ_BANK_ZERO = 0.2
"""Load-factor demand [g] at and below which heading hold commands wings level."""
NZ_BANK_FULL = 0.8
"""Load-factor demand [g] from which heading hold commands its full bank."""


@njit(cache=True)
def wrap_pi(angle):
    """Angle wrapped to [-pi, pi)."""
    return (angle + math.pi) % (2.0 * math.pi) - math.pi


@njit(cache=True)
def heading_to_bank(psi, psi_d, airspeed, k_psi, bank_max, g, nz_d):
    """Proportional heading hold: the coordinated-turn bank for a turn rate
    ``k_psi * (psi_d - psi)``, ``phi_d = atan(V k_psi e / g)``, limited to +-bank_max.

    A bank turns the aircraft only through the lift's horizontal part, g n_z sin(phi) / V:
    while the longitudinal loop pushes below ``NZ_BANK_FULL`` g (a push-over to stop a climb
    on entering AUTOPILOT) the bank demand fades out linearly to wings level at
    ``NZ_BANK_ZERO`` g, so a banked push-over never turns the wrong way and the heading
    loop never winds the bank up against it."""
    e = wrap_pi(psi_d - psi)
    phi_d = math.atan(airspeed * k_psi * e / g)
    fade = min(max((nz_d - NZ_BANK_ZERO) / (NZ_BANK_FULL - NZ_BANK_ZERO), 0.0), 1.0)
    return fade * min(max(phi_d, -bank_max), bank_max)
