"""Verification interface: the two reference models in their own codes' conventions.

The simulator itself is SI with a quaternion state; these functions exist so that anyone can
hold our aerodynamics, engine and equations against the textbook and nlplant directly:

* ``stevens_lewis_xdot`` is subroutine F of Stevens & Lewis (Aircraft Control and Simulation,
  3rd ed., Sect. 3.5 / App. A) with the low-fidelity tables and the F100 engine: rm =
  1.57e-3 1/slug, the c1..c9 moment constants, he = 160 slug ft^2/s, g = 32.17 ft/s^2.
* ``nlplant_xdot`` is UMN nlplant.c with the NASA TP-1538 tables, thrust given directly, with
  dZdQ using ``delta_Czq_lef`` (the distributed code's ``delta_Cz_lef`` is a slip).

Both share the compiled coefficient build-ups with the plant (``sitl.aero``), so agreement of
these with the reference codes is agreement of the plant's aerodynamics.
"""

from __future__ import annotations

import math
from functools import lru_cache

import numpy as np

from sitl.aero.hifi import hifi_coefficients, load_hifi_tables
from sitl.aero.lofi import load_lofi_tables, lofi_coefficients
from sitl.atmosphere import adc_ft
from sitl.engine import load_engine_tables, power_rate, tgear, thrust_lbf

# Stevens & Lewis constants (subroutine F's DATA statements).
SL_S, SL_B, SL_CBAR, SL_XCGR = 300.0, 30.0, 11.32, 0.35
SL_RM, SL_HX, SL_GD = 1.57e-3, 160.0, 32.17
SL_C = (-0.770, 0.02755, 1.055e-4, 1.642e-6, 0.9604, 1.759e-2, 1.792e-5, -0.7336, 1.587e-5)

# nlplant.c constants.
NL_G, NL_M, NL_B, NL_S, NL_CBAR, NL_XCGR = 32.17, 636.94, 30.0, 300.0, 11.32, 0.35
NL_JX, NL_JY, NL_JZ, NL_JXZ = 9496.0, 55814.0, 63100.0, 982.0
R2D = 180.0 / math.acos(-1.0)  # nlplant: r2d = 180/acos(-1)
SL_RTOD = 57.29578  # the book's DATA RTOD


@lru_cache(maxsize=1)
def _tables() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    # Read-only data, loaded on first use (never at import).
    return load_hifi_tables(), load_lofi_tables(), load_engine_tables()


def stevens_lewis_xdot(x, u, xcg: float) -> np.ndarray:
    """State derivative of the S&L low-fidelity F-16 (book units and state order).

    x = [VT ft/s, alpha, beta, phi, theta, psi rad, P, Q, R rad/s, north, east, altitude ft,
    power %]; u = [throttle 0..1, elevator, aileron, rudder deg]. Returns the 13 derivatives.
    """
    x = np.asarray(x, dtype=float)
    u = np.asarray(u, dtype=float)
    if x.shape != (13,) or u.shape != (4,):
        raise ValueError("x must have 13 entries and u 4")
    _, lofi, engine = _tables()
    c1, c2, c3, c4, c5, c6, c7, c8, c9 = SL_C
    thtl, el, ail, rdr = u
    vt, alpha_r, beta_r, phi, theta, psi, p, q, r, _, _, alt, pow_ = x
    amach, qbar, _, _, _ = adc_ft(alt, vt)
    xd = np.empty(13)
    xd[12] = power_rate(pow_, tgear(thtl))
    t = thrust_lbf(engine, 0, pow_, alt, amach)
    tvt = 0.5 / vt
    cxt, cyt, czt, clt, cmt, cnt, _ = lofi_coefficients(
        lofi, 0, alpha_r * SL_RTOD, beta_r * SL_RTOD, el, ail, rdr, SL_B * tvt * p,
        SL_CBAR * tvt * q, SL_B * tvt * r)
    cmt = cmt + czt * (SL_XCGR - xcg)
    cnt = cnt - cyt * (SL_XCGR - xcg) * SL_CBAR / SL_B
    cbta = math.cos(beta_r)
    uu = vt * math.cos(alpha_r) * cbta
    vv = vt * math.sin(beta_r)
    ww = vt * math.sin(alpha_r) * cbta
    sth, cth = math.sin(theta), math.cos(theta)
    sph, cph = math.sin(phi), math.cos(phi)
    sps, cps = math.sin(psi), math.cos(psi)
    qs = qbar * SL_S
    qsb = qs * SL_B
    rmqs = SL_RM * qs
    gcth = SL_GD * cth
    qsph = q * sph
    udot = r * vv - q * ww - SL_GD * sth + SL_RM * (qs * cxt + t)
    vdot = p * ww - r * uu + gcth * sph + rmqs * cyt
    wdot = q * uu - p * vv + gcth * cph + rmqs * czt
    dum = uu * uu + ww * ww
    xd[0] = (uu * udot + vv * vdot + ww * wdot) / vt
    xd[1] = (uu * wdot - ww * udot) / dum
    xd[2] = (vt * vdot - vv * xd[0]) * cbta / dum
    xd[3] = p + (sth / cth) * (qsph + r * cph)
    xd[4] = q * cph - r * sph
    xd[5] = (qsph + r * cph) / cth
    roll, pitch, yaw = qsb * clt, qs * SL_CBAR * cmt, qsb * cnt
    xd[6] = (c2 * p + c1 * r + c4 * SL_HX) * q + c3 * roll + c4 * yaw
    xd[7] = (c5 * p - c7 * SL_HX) * r + c6 * (r * r - p * p) + c7 * pitch
    xd[8] = (c8 * p - c2 * r + c9 * SL_HX) * q + c4 * roll + c9 * yaw
    t1, t2, t3 = sph * cps, cph * sth, sph * sps
    s1, s2 = cth * cps, cth * sps
    s3, s4 = t1 * sth - cph * sps, t3 * sth + cph * cps
    s5, s6, s7, s8 = sph * cth, t2 * cps + t3, t2 * sps - t1, cph * cth
    xd[9] = uu * s1 + vv * s3 + ww * s6
    xd[10] = uu * s2 + vv * s4 + ww * s7
    xd[11] = uu * sth - vv * s5 - ww * s8
    return xd


def nlplant_xdot(x, thrust_lbf: float, elevator_deg: float, aileron_deg: float,
                 rudder_deg: float, lef_deg: float, xcg: float, heng: float = 160.0) -> np.ndarray:
    """State derivative of nlplant's high-fidelity F-16 (its units and state order).

    x = [north, east, altitude ft, phi, theta, psi rad, VT ft/s, alpha, beta rad, P, Q, R
    rad/s]. Returns the 12 derivatives in the same order.
    """
    x = np.asarray(x, dtype=float)
    if x.shape != (12,):
        raise ValueError("x must have 12 entries")
    hifi, _, _ = _tables()
    _, _, alt, phi, theta, psi, vt, alpha_r, beta_r, p, q, r = x
    vt = max(vt, 0.01)
    sa, ca = math.sin(alpha_r), math.cos(alpha_r)
    sb, cb = math.sin(beta_r), math.cos(beta_r)
    st, ct, tt = math.sin(theta), math.cos(theta), math.tan(theta)
    sphi, cphi = math.sin(phi), math.cos(phi)
    spsi, cpsi = math.sin(psi), math.cos(psi)
    _, qbar, _, _, _ = adc_ft(alt, vt)
    half_v = 1.0 / (2.0 * vt)
    cx, cy, cz, cl, cm, cn, _ = hifi_coefficients(
        hifi, 0, alpha_r * R2D, beta_r * R2D, elevator_deg, aileron_deg, rudder_deg, lef_deg,
        NL_B * half_v * p, NL_CBAR * half_v * q, NL_B * half_v * r)
    cm = cm + cz * (NL_XCGR - xcg)
    cn = cn - cy * (NL_XCGR - xcg) * (NL_CBAR / NL_B)
    xd = np.empty(12)
    uu, vv, ww = vt * ca * cb, vt * sb, vt * sa * cb
    xd[0] = uu * (ct * cpsi) + vv * (sphi * cpsi * st - cphi * spsi) + ww * (cphi * st * cpsi + sphi * spsi)  # noqa: E501
    xd[1] = uu * (ct * spsi) + vv * (sphi * spsi * st + cphi * cpsi) + ww * (cphi * st * spsi - sphi * cpsi)  # noqa: E501
    xd[2] = uu * st - vv * (sphi * ct) - ww * (cphi * ct)
    xd[3] = p + tt * (q * sphi + r * cphi)
    xd[4] = q * cphi - r * sphi
    xd[5] = (q * sphi + r * cphi) / ct
    udot = r * vv - q * ww - NL_G * st + qbar * NL_S * cx / NL_M + thrust_lbf / NL_M
    vdot = p * ww - r * uu + NL_G * ct * sphi + qbar * NL_S * cy / NL_M
    wdot = q * uu - p * vv + NL_G * ct * cphi + qbar * NL_S * cz / NL_M
    xd[6] = (uu * udot + vv * vdot + ww * wdot) / vt
    xd[7] = (uu * wdot - ww * udot) / (uu * uu + ww * ww)
    xd[8] = (vdot * vt - vv * xd[6]) / (vt * vt * cb)
    l_tot, m_tot, n_tot = cl * qbar * NL_S * NL_B, cm * qbar * NL_S * NL_CBAR, cn * qbar * NL_S * NL_B  # noqa: E501
    jx, jy, jz, jxz = NL_JX, NL_JY, NL_JZ, NL_JXZ
    denom = jx * jz - jxz * jxz
    xd[9] = (jz * l_tot + jxz * n_tot - (jz * (jz - jy) + jxz * jxz) * q * r
             + jxz * (jx - jy + jz) * p * q + jxz * q * heng) / denom
    xd[10] = (m_tot + (jz - jx) * p * r - jxz * (p * p - r * r) - r * heng) / jy
    xd[11] = (jx * n_tot + jxz * l_tot + (jx * (jx - jy) + jxz * jxz) * p * q
              - jxz * (jx - jy + jz) * q * r + jx * q * heng) / denom
    return xd
