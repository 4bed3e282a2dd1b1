"""Three-axis alpha/beta/phi backstepping on the on-board Morelli model (Eqs. 1-17, ERRATA).

States ``x1 = [alpha, beta, phi]``, ``x2 = [p, q, r]``, ``x3 = theta``; controls
``u = [de, da, dr]``. The design model (Eq. 4 with Assumption 5) is

    x1_dot = f1(x1, x3) + G1(x1, x3) x2,       G1 = g1 + g1a            (Eq. 1, 10)
    x2_dot = F2(x1, x2; u0) + g2(x1; u0) (u - u0)                        (Eq. 2)

with airspeed, air density, thrust and the force-coefficient biases frozen (Assumption 2).
``u0`` is the *measured* surface position: the forces in ``f1`` are evaluated there (that is
how ``h1 u`` is dropped without losing the trim elevator's lift), and because the Morelli
``Cm`` is nonlinear in ``de`` the moments are linearised there: ``g2`` holds the analytic
surface derivatives of the polynomials and ``F2`` the full model moment at ``u0`` (inertia
coupling, engine gyroscopic term, rate damping ``f2a x2``). The law is

    x2d = G1^-1 (-K1 z1 - K_I chi - f1 + x1d_dot)                        (Eq. 14 corrected)
    u   = u0 + g2^-1 (-K2 z2 - G1' z1 - F2 - d2 + x2d_dot)               (Eq. 17 corrected)

and gives ``V2_dot = -z1'K1z1 - z2'K2z2`` for ``V2 = |z1|^2/2 + K_I|chi|^2/2 + |z2|^2/2``
(``chi_dot = z1``; the cross terms ``-K_I z1'chi`` and ``+K_I chi'z1`` cancel).

Moment (angular-acceleration) bias ``d2``: the plant's rate dynamics are taken as
``x2_dot = F2 + g2 (u - u0) + d``, ``d`` the on-board model's moment error (the Morelli
``Cm`` differs from the plant's by about -0.010, ERRATA; unmodelled thrust moments, leading-
edge flaps ...). ``d2`` is an on-line estimate of ``d`` (:func:`moment_bias_step`)

    d2 = lowpass_tau( (x2(k) - x2(k-1)) / (t_k - t_(k-1)) - (a(k) + a(k-1)) / 2 )

with ``a = F2(x, u_meas)`` the on-board model's body-rate derivative at the measured state
and the MEASURED surface positions of the same frame (what produced the measured
acceleration: the actuators lag the commands; and no algebraic loop through the command
being computed), trapezoidal so that the difference quotient and the model term describe
the same interval; ``t`` are the frames' time stamps. The law cancels ``d2`` exactly as a
known disturbance (the ``- d2`` above; certainty equivalence). With the estimation error
``e = d - d2``, ``z2_dot = -K2 z2 - G1' z1 + e``, so

    V2_dot = -z1'K1z1 - z2'K2z2 + z2'e:

the designed rate whenever the estimate is correct (e = 0, e.g. a constant mismatch once the
low-pass has converged, or no mismatch at all: then d2 -> 0), and input-to-state stable in
``e`` otherwise (``e`` decays with the low-pass time constant for a slowly varying ``d``).
``d2`` does not enter ``x2d`` (the x1 dynamics do not contain it), so ``x2d_dot`` is
unchanged. At a fresh start the estimate is initialised assuming steady flight
(``x2_dot = 0``: ``d2 = -F2``), so engaging at trim commands exactly the measured surfaces.

``x2d_dot``: a central difference of the ``x2d`` function along the model flow,
``[x2d(s + h s_dot) - x2d(s - h s_dot)] / 2h`` with ``s = (x1, theta, chi, x1d, x1d_dot)`` and
``s_dot = (f1 + G1 x2, q cos(phi) - r sin(phi), chi_dot, x1d_dot, x1d_ddot)``, frozen as in
Assumption 2 (the ERRATA prototype's choice). It is the exact directional derivative
``dx2d/dx1 x1_dot + dx2d/dx3 x3_dot + G1^-1 (K1 x1d_dot + x1d_ddot - K_I chi_dot)`` up to
O(h^2), costs two evaluations of ``x2d``, and needs no hand-derived Jacobian of the
polynomials.

Actuator limits (pseudo-control hedging, ERRATA): the prefilter states are integrated with
``x1d_ddot - H G1 g2 (u_cmd - u_meas)`` while the feed-forward uses the unhedged
acceleration. Along the real plant that subtracts exactly the deficit ``g2 (u_cmd - u_meas)``
from ``z2_dot``: the law's ``x2d_dot`` exceeds the hedged reference's by ``G1^-1 hedge =
g2 (u_cmd - u_meas)``, which cancels the pseudo-control the actuators did not deliver, so the
errors relative to the hedged reference keep the designed ``V2_dot`` (for H = I) and the
reference slows down instead of the loop winding into the rate limits.
"""

from __future__ import annotations

import math

import numpy as np

from autopilot.control.lyapunov import lyapunov_design_rates, lyapunov_values
from autopilot.onboard_model import (
    AC_B,
    AC_C1,
    AC_CBAR,
    AC_G,
    AC_HENG,
    AC_MASS,
    AC_S,
    AC_XCG,
    AC_XCG_REF,
    model_forces,
    morelli_control_derivatives,
    morelli_core,
    morelli_rate_derivatives,
)
from autopilot.protocol.jit import njit

COS_THETA_MIN = math.cos(80.0 * math.pi / 180.0)
"""Floor on cos(theta) in the roll kinematics of the design model."""


@njit(cache=True)
def solve3(a, y):
    """Solve the 3x3 system ``a x = y`` by cofactors (zeros if singular)."""
    x = np.zeros(3)
    x[0], x[1], x[2] = solve3_rows((a[0, 0], a[0, 1], a[0, 2], a[1, 0], a[1, 1], a[1, 2],
                                    a[2, 0], a[2, 1], a[2, 2]), (y[0], y[1], y[2]))
    return x


@njit(cache=True)
def solve3_rows(a, y):
    """:func:`solve3` of ``a`` given as its 9 entries row by row and ``y`` as a 3-tuple; the
    solution as a 3-tuple (the hot loop's form: nothing allocated)."""
    a00, a01, a02, a10, a11, a12, a20, a21, a22 = a
    c00 = a11 * a22 - a12 * a21
    c01 = a12 * a20 - a10 * a22
    c02 = a10 * a21 - a11 * a20
    det = a00 * c00 + a01 * c01 + a02 * c02
    if abs(det) < 1e-14:
        return 0.0, 0.0, 0.0
    inv = 1.0 / det
    y0, y1, y2 = y
    return ((c00 * y0 + (a02 * a21 - a01 * a22) * y1 + (a01 * a12 - a02 * a11) * y2) * inv,
            (c01 * y0 + (a00 * a22 - a02 * a20) * y1 + (a02 * a10 - a00 * a12) * y2) * inv,
            (c02 * y0 + (a01 * a20 - a00 * a21) * y1 + (a00 * a11 - a01 * a10) * y2) * inv)


@njit(cache=True)
def design_x1(c, ac, alpha, beta, phi, theta, airspeed, rho, thrust, u0, bias):
    """``f1`` (3,) and ``G1 = g1 + g1a`` (3, 3) of Eq. (1) with the ERRATA sign fix.

    Forces at zero rates with the surfaces at ``u0`` plus the coefficient ``bias``
    (CX, CY, CZ); ``thrust`` [N] along body x; ``rho`` [kg/m^3].
    """
    f, g = design_x1_rows(c, ac, alpha, beta, phi, theta, airspeed, rho, thrust, u0, bias)
    f1 = np.zeros(3)
    f1[0], f1[1] = f[0], f[1]
    g1 = np.zeros((3, 3))
    for i in range(3):
        for j in range(3):
            g1[i, j] = g[3 * i + j]
    return f1, g1


@njit(cache=True)
def design_x1_rows(c, ac, alpha, beta, phi, theta, airspeed, rho, thrust, u0, bias):
    """:func:`design_x1` as tuples, ``f1`` (3) and ``G1``'s 9 entries row by row (the hot
    loop's form: nothing allocated)."""
    m = ac[AC_MASS]
    s = ac[AC_S]
    b = ac[AC_B]
    cbar = ac[AC_CBAR]
    g = ac[AC_G]
    v = max(airspeed, 1.0)
    fx, fy, fz = model_forces(c, ac, alpha, beta, 0.0, 0.0, 0.0, v, rho, u0, bias, thrust)
    sa, ca = math.sin(alpha), math.cos(alpha)
    sb, cb = math.sin(beta), math.cos(beta)
    sp, cp = math.sin(phi), math.cos(phi)
    st, ct = math.sin(theta), math.cos(theta)
    tb = sb / cb
    # tan(theta) of the roll kinematics, bounded at 80 deg (Assumption 3 keeps |theta| below
    # pi/2; the bound keeps G1 finite if the aircraft goes through the vertical anyway)
    tt = st / max(ct, COS_THETA_MIN)
    # alpha row: (-sin a X + cos a Z)/(m V cos b) + gravity (exact S&L wind-axis form)
    f10 = (-sa * fx + ca * fz) / (m * v * cb) + g / (v * cb) * (ca * cp * ct + sa * st)
    # beta row: the Z term is -sin a sin b Z (ERRATA: the paper prints +)
    f11 = ((-ca * sb * fx + cb * fy - sa * sb * fz) / (m * v)
           + g / v * (ca * sb * st + cb * sp * ct - sa * sb * cp * ct))
    cxq, cyp, cyr, czq = morelli_rate_derivatives(c, alpha)
    k = rho * s / (4.0 * m)  # qbar S (c/2V) / (m V) = rho S c / (4 m)
    g1 = (-ca * tb, 1.0 + k * cbar * (-sa * cxq + ca * czq) / cb, -sa * tb,
          sa + k * b * cb * cyp, k * cbar * (-ca * sb * cxq - sa * sb * czq),
          -ca + k * b * cb * cyr,
          1.0, sp * tt, cp * tt)
    return (f10, f11, 0.0), g1


@njit(cache=True)
def design_x2(c, ac, alpha, beta, p, q, r, airspeed, rho, u0):
    """``F2`` (3,): model body-rate derivative at the surfaces ``u0``; ``g2`` (3, 3): its
    derivative with respect to ``u = [de, da, dr]`` (Eq. 2 with the ERRATA fixes: pitch row
    ``c5 p r - c6 (p^2 - r^2)``, damping via the polynomials' own rate terms)."""
    s = ac[AC_S]
    b = ac[AC_B]
    cbar = ac[AC_CBAR]
    xcg = ac[AC_XCG]
    xcgr = ac[AC_XCG_REF]
    c1, c2, c3, c4, c5 = ac[AC_C1], ac[AC_C1 + 1], ac[AC_C1 + 2], ac[AC_C1 + 3], ac[AC_C1 + 4]
    c6, c7, c8, c9 = ac[AC_C1 + 5], ac[AC_C1 + 6], ac[AC_C1 + 7], ac[AC_C1 + 8]
    he = ac[AC_HENG]
    v = max(airspeed, 1.0)
    qs = 0.5 * rho * v * v * s
    _, _, _, cl, cm, cn = morelli_core(c, alpha, beta, p, q, r, u0[0], u0[1], u0[2], v, xcg, b,
                                       cbar, xcgr)
    roll = qs * b * cl
    pitch = qs * cbar * cm
    yaw = qs * b * cn
    f2 = np.zeros(3)
    # S&L moment equations (the paper's I1..I9 are c1..c9)
    f2[0] = (c1 * r + c2 * p + c4 * he) * q + c3 * roll + c4 * yaw
    f2[1] = (c5 * p - c7 * he) * r - c6 * (p * p - r * r) + c7 * pitch
    f2[2] = (c8 * p - c2 * r + c9 * he) * q + c4 * roll + c9 * yaw
    (_, _, dcm_de, _, _, dcl_da, dcl_dr, dcn_da,
     dcn_dr) = morelli_control_derivatives(c, alpha, beta, u0[0], xcg, b, cbar, xcgr)
    g2 = np.zeros((3, 3))
    g2[0, 1] = qs * b * (c3 * dcl_da + c4 * dcn_da)
    g2[0, 2] = qs * b * (c3 * dcl_dr + c4 * dcn_dr)
    g2[1, 0] = qs * cbar * c7 * dcm_de
    g2[2, 1] = qs * b * (c4 * dcl_da + c9 * dcn_da)
    g2[2, 2] = qs * b * (c4 * dcl_dr + c9 * dcn_dr)
    return f2, g2


@njit(cache=True)
def x2d_function(c, ac, x1, theta, chi, x1d, x1d_dot, k1, ki, airspeed, rho, thrust, u0, bias):
    """Virtual control ``x2d = G1^-1 (-K1 z1 - K_I chi - f1 + x1d_dot)`` (Eq. 14 corrected)."""
    x = x2d_rows(c, ac, (x1[0], x1[1], x1[2]), theta, (chi[0], chi[1], chi[2]),
                 (x1d[0], x1d[1], x1d[2]), (x1d_dot[0], x1d_dot[1], x1d_dot[2]), k1, ki,
                 airspeed, rho, thrust, u0, bias)
    out = np.empty(3)
    out[0], out[1], out[2] = x
    return out


@njit(cache=True)
def x2d_rows(c, ac, x1, theta, chi, x1d, x1d_dot, k1, ki, airspeed, rho, thrust, u0, bias):
    """:func:`x2d_function` on 3-tuples ``x1``, ``chi``, ``x1d``, ``x1d_dot``, the result a
    3-tuple (the central difference's form: nothing allocated)."""
    f1, g1 = design_x1_rows(c, ac, x1[0], x1[1], x1[2], theta, airspeed, rho, thrust, u0,
                            bias)
    rhs = (-k1 * (x1[0] - x1d[0]) - ki[0] * chi[0] - f1[0] + x1d_dot[0],
           -k1 * (x1[1] - x1d[1]) - ki[1] * chi[1] - f1[1] + x1d_dot[1],
           -k1 * (x1[2] - x1d[2]) - ki[2] * chi[2] - f1[2] + x1d_dot[2])
    return solve3_rows(g1, rhs)


@njit(cache=True)
def _first_step(f1, g1, x1, x2, x1d, x1d_dot, chi, chi_gate, k1, ki):
    """Step 1 of both backstepping laws (Eqs. 1-9): x1_dot along the model, z1, the
    integrators' rates and the virtual control x2d = G1^-1 (-K1 z1 - K_I chi - f1 + x1d_dot)."""
    x1_dot = np.empty(3)
    z1 = np.empty(3)
    chi_dot = np.empty(3)
    for i in range(3):
        x1_dot[i] = f1[i] + g1[i, 0] * x2[0] + g1[i, 1] * x2[1] + g1[i, 2] * x2[2]
        z1[i] = x1[i] - x1d[i]
        chi_dot[i] = chi_gate[i] * z1[i]
    rhs = (-k1 * z1[0] - ki[0] * chi[0] - f1[0] + x1d_dot[0],
           -k1 * z1[1] - ki[1] * chi[1] - f1[1] + x1d_dot[1],
           -k1 * z1[2] - ki[2] * chi[2] - f1[2] + x1d_dot[2])
    x2d = np.empty(3)
    x2d[0], x2d[1], x2d[2] = solve3_rows((g1[0, 0], g1[0, 1], g1[0, 2], g1[1, 0], g1[1, 1],
                                          g1[1, 2], g1[2, 0], g1[2, 1], g1[2, 2]), rhs)
    return x1_dot, z1, chi_dot, x2d


@njit(cache=True)
def _second_step(f2, g2, x2, z1, g1, x2d, x2d_dot, chi, k1, k2, ki, u0, d2):
    """Step 2 of both backstepping laws (Eqs. 10-17 corrected): z2, the surfaces
    u = u0 + g2^-1 (-K2 z2 - G1' z1 - F2 - d2 + x2d_dot) and the Lyapunov values and rates;
    ``f2``, ``g2`` are :func:`design_x2` at the state and ``u0``."""
    z2 = x2 - x2d
    g1tz1 = (g1[0, 0] * z1[0] + g1[1, 0] * z1[1] + g1[2, 0] * z1[2],
             g1[0, 1] * z1[0] + g1[1, 1] * z1[1] + g1[2, 1] * z1[2],
             g1[0, 2] * z1[0] + g1[1, 2] * z1[1] + g1[2, 2] * z1[2])
    nu = (-k2 * z2[0] - g1tz1[0] - f2[0] - d2[0] + x2d_dot[0],
          -k2 * z2[1] - g1tz1[1] - f2[1] - d2[1] + x2d_dot[1],
          -k2 * z2[2] - g1tz1[2] - f2[2] - d2[2] + x2d_dot[2])
    du = solve3_rows((g2[0, 0], g2[0, 1], g2[0, 2], g2[1, 0], g2[1, 1], g2[1, 2], g2[2, 0],
                      g2[2, 1], g2[2, 2]), nu)
    u = np.empty(3)
    for i in range(3):
        u[i] = u0[i] + du[i]
    v1, v2 = lyapunov_values(z1, z2, chi, ki)
    v1_dot, v2_dot = lyapunov_design_rates(z1, z2, g1, k1, k2)
    return u, z2, v1, v2, v1_dot, v2_dot


@njit(cache=True)
def backstepping_law(c, ac, x1, x2, theta, chi, chi_gate, x1d, x1d_dot, x1d_ddot, k1, k2, ki,
                     airspeed, rho, thrust, u0, bias, d2, fd_step):
    """The control law ``u = u0 + g2^-1 (-K2 z2 - G1' z1 - F2 - d2 + x2d_dot)`` (Eq. 17
    corrected, with the moment bias cancelled as a known disturbance) on the frozen design
    model.

    Arguments: ``x1 = [alpha, beta, phi]`` [rad], ``x2 = [p, q, r]`` [rad/s], ``theta`` [rad],
    integrators ``chi`` [rad s] and ``chi_gate`` (1 where the axis integrates, 0 frozen),
    references ``x1d``, ``x1d_dot``, ``x1d_ddot``; gains ``k1``, ``k2`` [1/s], ``ki`` (3,)
    [1/s^2]; frozen airspeed [m/s], density [kg/m^3], thrust [N], surfaces ``u0`` [rad],
    force-coefficient ``bias`` (3,); angular-acceleration bias ``d2`` (3,) [rad/s^2] (zeros
    for the pure law); ``fd_step`` [s] of the central difference.

    Returns ``(u, z1, z2, x2d, x2d_dot, x1_dot, g1, g2, f2, v1, v2, v1_dot, v2_dot)`` with the
    designed Lyapunov rates (``f2`` is the model's ``F2``, without ``d2``). Along
    ``x2_dot = F2 + g2 (u - u0) + d`` the designed ``V2_dot`` holds exactly when ``d2 = d``.
    """
    f1, g1 = design_x1(c, ac, x1[0], x1[1], x1[2], theta, airspeed, rho, thrust, u0, bias)
    f2, g2 = design_x2(c, ac, x1[0], x1[1], x2[0], x2[1], x2[2], airspeed, rho, u0)
    return backstepping_law_from(f1, g1, f2, g2, c, ac, x1, x2, theta, chi, chi_gate, x1d,
                                 x1d_dot, x1d_ddot, k1, k2, ki, airspeed, rho, thrust, u0,
                                 bias, d2, fd_step)


@njit(cache=True, inline="always")
def _along(x, x_dot, h):
    """``x + h x_dot`` of 3-vectors as a 3-tuple (``h`` negative: ``x - |h| x_dot``, the
    same numbers as the subtraction)."""
    return (x[0] + h * x_dot[0], x[1] + h * x_dot[1], x[2] + h * x_dot[2])


@njit(cache=True)
def backstepping_law_from(f1, g1, f2, g2, c, ac, x1, x2, theta, chi, chi_gate, x1d, x1d_dot,
                          x1d_ddot, k1, k2, ki, airspeed, rho, thrust, u0, bias, d2, fd_step):
    """:func:`backstepping_law` given its design model at the state: ``f1, g1 =
    design_x1(...)`` and ``f2, g2 = design_x2(...)`` of the same arguments (a caller that
    has them already does not evaluate them twice); same returns."""
    x1_dot, z1, chi_dot, x2d = _first_step(f1, g1, x1, x2, x1d, x1d_dot, chi, chi_gate, k1, ki)
    theta_dot = x2[1] * math.cos(x1[2]) - x2[2] * math.sin(x1[2])

    # x2d_dot: central difference of x2d along the model flow (V, rho, T, u0, bias frozen);
    # one set of work vectors serves both sides, filled as x + h x_dot, then x - h x_dot
    h = fd_step
    x2d_p = x2d_rows(c, ac, _along(x1, x1_dot, h), theta + h * theta_dot,
                     _along(chi, chi_dot, h), _along(x1d, x1d_dot, h),
                     _along(x1d_dot, x1d_ddot, h), k1, ki, airspeed, rho, thrust, u0, bias)
    x2d_m = x2d_rows(c, ac, _along(x1, x1_dot, -h), theta - h * theta_dot,
                     _along(chi, chi_dot, -h), _along(x1d, x1d_dot, -h),
                     _along(x1d_dot, x1d_ddot, -h), k1, ki, airspeed, rho, thrust, u0, bias)
    two_h = 2.0 * h
    x2d_dot = np.empty(3)
    for i in range(3):
        x2d_dot[i] = (x2d_p[i] - x2d_m[i]) / two_h

    u, z2, v1, v2, v1_dot, v2_dot = _second_step(f2, g2, x2, z1, g1, x2d, x2d_dot, chi, k1, k2,
                                                 ki, u0, d2)
    return u, z1, z2, x2d, x2d_dot, x1_dot, g1, g2, f2, v1, v2, v1_dot, v2_dot


@njit(cache=True)
def moment_bias_step(d2, x2_prev, a_prev, x2, a_now, dt, tau):
    """One update of the angular-acceleration bias estimate over a frame interval ``dt > 0``
    [s] (the difference of the two frames' time stamps); returns the new ``d2`` (3,).

    ``x2_prev``, ``x2``: body rates [rad/s] of the previous and this frame; ``a_prev``,
    ``a_now``: the on-board model's body-rate derivative at those frames' states and measured
    surfaces [rad/s^2]. The raw bias ``(x2 - x2_prev)/dt - (a_prev + a_now)/2`` is exact to
    O(dt^2) for a constant model error; ``tau`` [s] is the low-pass time constant.
    """
    out = np.empty(3)
    out[0], out[1], out[2] = moment_bias_rows(d2, x2_prev, a_prev, x2, a_now, dt, tau)
    return out


@njit(cache=True)
def moment_bias_rows(d2, x2_prev, a_prev, x2, a_now, dt, tau):
    """:func:`moment_bias_step` as a 3-tuple (the control step's form: nothing allocated)."""
    k = 1.0 - math.exp(-dt / tau) if tau > 1e-9 else 1.0
    r0 = (x2[0] - x2_prev[0]) / dt - 0.5 * (a_prev[0] + a_now[0])
    r1 = (x2[1] - x2_prev[1]) / dt - 0.5 * (a_prev[1] + a_now[1])
    r2 = (x2[2] - x2_prev[2]) / dt - 0.5 * (a_prev[2] + a_now[2])
    return d2[0] + k * (r0 - d2[0]), d2[1] + k * (r1 - d2[1]), d2[2] + k * (r2 - d2[2])


@njit(cache=True)
def design_model_rates(c, ac, x1, x2, theta, u, airspeed, rho, thrust, u0, bias):
    """Right-hand side of the design model: (x1_dot, x2_dot, theta_dot) with the controls
    ``u`` applied through ``g2`` about ``u0`` (used by tests and diagnostics)."""
    f1, g1 = design_x1(c, ac, x1[0], x1[1], x1[2], theta, airspeed, rho, thrust, u0, bias)
    f2, g2 = design_x2(c, ac, x1[0], x1[1], x2[0], x2[1], x2[2], airspeed, rho, u0)
    x1_dot = np.empty(3)
    x2_dot = np.empty(3)
    for i in range(3):
        x1_dot[i] = f1[i] + g1[i, 0] * x2[0] + g1[i, 1] * x2[1] + g1[i, 2] * x2[2]
        x2_dot[i] = f2[i] + (g2[i, 0] * (u[0] - u0[0]) + g2[i, 1] * (u[1] - u0[1])
                             + g2[i, 2] * (u[2] - u0[2]))
    theta_dot = x2[1] * math.cos(x1[2]) - x2[2] * math.sin(x1[2])
    return x1_dot, x2_dot, theta_dot


# --- roll about the velocity vector (issue 13: high alpha, through the vertical) -------------
#
# With ``x1 = [alpha, beta, sigma]``, sigma the roll angle about the velocity vector
# accumulated from the stability-axis roll rate, ``sigma_dot = p_s = p cos(alpha) + r
# sin(alpha)`` (Stevens & Lewis Sect. 2.4, stability axes), the third row of the design model
# is ``f1 = 0``, ``G1 = [cos a, 0, sin a]``: no Euler angle, no tan(theta), so it holds through
# the vertical. Gravity enters the alpha and beta rows through the body-axis gravity direction
# ``g_b = (-sin theta, sin phi cos theta, cos phi cos theta)`` (non-singular; propagated in the
# central difference by ``g_b_dot = -omega x g_b``). Tracking beta = 0 with this row makes the
# law roll about the velocity vector with the rudder coordinating (``r = p tan(alpha)`` at
# beta = 0), so a roll at high alpha does not turn alpha into sideslip.


@njit(cache=True)
def gravity_direction(phi, theta):
    """Body-axis unit vector of gravity (NED down in body axes) [-]."""
    ct = math.cos(theta)
    return np.array((-math.sin(theta), math.sin(phi) * ct, math.cos(phi) * ct))


@njit(cache=True)
def velocity_bank(alpha, beta, gb):
    """Bank of the velocity vector mu [rad] and cos(gamma) [-] from the aero angles and the
    body-axis gravity direction (the wind-axis form of S&L Sect. 2.4: cos g sin mu = the beta row's
    gravity factor, cos g cos mu = the alpha row's); mu is undefined where cos(gamma) = 0."""
    sa, ca = math.sin(alpha), math.cos(alpha)
    sb, cb = math.sin(beta), math.cos(beta)
    s = -ca * sb * gb[0] + cb * gb[1] - sa * sb * gb[2]
    c = -sa * gb[0] + ca * gb[2]
    return math.atan2(s, c), math.hypot(s, c)


@njit(cache=True)
def design_x1_vv(c, ac, alpha, beta, gb, airspeed, rho, thrust, u0, bias):
    """``f1``, ``G1`` of the design model with the velocity-vector roll row (see above)."""
    m = ac[AC_MASS]
    s = ac[AC_S]
    b = ac[AC_B]
    cbar = ac[AC_CBAR]
    g = ac[AC_G]
    v = max(airspeed, 1.0)
    fx, fy, fz = model_forces(c, ac, alpha, beta, 0.0, 0.0, 0.0, v, rho, u0, bias, thrust)
    sa, ca = math.sin(alpha), math.cos(alpha)
    sb, cb = math.sin(beta), math.cos(beta)
    tb = sb / cb
    f1 = np.zeros(3)
    f1[0] = (-sa * fx + ca * fz) / (m * v * cb) + g / (v * cb) * (ca * gb[2] - sa * gb[0])
    f1[1] = ((-ca * sb * fx + cb * fy - sa * sb * fz) / (m * v)
             + g / v * (-ca * sb * gb[0] + cb * gb[1] - sa * sb * gb[2]))
    cxq, cyp, cyr, czq = morelli_rate_derivatives(c, alpha)
    k = rho * s / (4.0 * m)
    g1 = np.zeros((3, 3))
    g1[0, 0] = -ca * tb
    g1[0, 1] = 1.0 + k * cbar * (-sa * cxq + ca * czq) / cb
    g1[0, 2] = -sa * tb
    g1[1, 0] = sa + k * b * cb * cyp
    g1[1, 1] = k * cbar * (-ca * sb * cxq - sa * sb * czq)
    g1[1, 2] = -ca + k * b * cb * cyr
    g1[2, 0] = ca
    g1[2, 2] = sa
    return f1, g1


@njit(cache=True)
def _x2d_vv(c, ac, x1, gb, chi, x1d, x1d_dot, k1, ki, airspeed, rho, thrust, u0, bias):
    f1, g1 = design_x1_vv(c, ac, x1[0], x1[1], gb, airspeed, rho, thrust, u0, bias)
    rhs = np.empty(3)
    for i in range(3):
        rhs[i] = -k1 * (x1[i] - x1d[i]) - ki[i] * chi[i] - f1[i] + x1d_dot[i]
    return solve3(g1, rhs)


@njit(cache=True)
def backstepping_law_vv(c, ac, x1, x2, gb, chi, chi_gate, x1d, x1d_dot, x1d_ddot, k1, k2, ki,
                        airspeed, rho, thrust, u0, bias, d2, fd_step):
    """:func:`backstepping_law` with ``x1 = [alpha, beta, sigma]`` (velocity-vector roll row)
    and the gravity direction ``gb`` in place of (phi, theta); same returns."""
    f1, g1 = design_x1_vv(c, ac, x1[0], x1[1], gb, airspeed, rho, thrust, u0, bias)
    f2, g2 = design_x2(c, ac, x1[0], x1[1], x2[0], x2[1], x2[2], airspeed, rho, u0)
    return backstepping_law_vv_from(f1, g1, f2, g2, c, ac, x1, x2, gb, chi, chi_gate, x1d,
                                    x1d_dot, x1d_ddot, k1, k2, ki, airspeed, rho, thrust, u0,
                                    bias, d2, fd_step)


@njit(cache=True)
def backstepping_law_vv_from(f1, g1, f2, g2, c, ac, x1, x2, gb, chi, chi_gate, x1d, x1d_dot,
                             x1d_ddot, k1, k2, ki, airspeed, rho, thrust, u0, bias, d2,
                             fd_step):
    """:func:`backstepping_law_vv` given ``design_x1_vv`` and ``design_x2`` at the state (as
    :func:`backstepping_law_from`); same returns."""
    x1_dot, z1, chi_dot, x2d = _first_step(f1, g1, x1, x2, x1d, x1d_dot, chi, chi_gate, k1, ki)
    # g_b_dot = -omega x g_b (the gravity direction seen from the rotating body)
    gb_dot = np.array((-(x2[1] * gb[2] - x2[2] * gb[1]), -(x2[2] * gb[0] - x2[0] * gb[2]),
                       -(x2[0] * gb[1] - x2[1] * gb[0])))
    h = fd_step
    xp = x1 + h * x1_dot
    xm = x1 - h * x1_dot
    x2d_p = _x2d_vv(c, ac, xp, gb + h * gb_dot, chi + h * chi_dot, x1d + h * x1d_dot,
                    x1d_dot + h * x1d_ddot, k1, ki, airspeed, rho, thrust, u0, bias)
    x2d_m = _x2d_vv(c, ac, xm, gb - h * gb_dot, chi - h * chi_dot, x1d - h * x1d_dot,
                    x1d_dot - h * x1d_ddot, k1, ki, airspeed, rho, thrust, u0, bias)
    x2d_dot = (x2d_p - x2d_m) / (2.0 * h)
    u, z2, v1, v2, v1_dot, v2_dot = _second_step(f2, g2, x2, z1, g1, x2d, x2d_dot, chi, k1, k2,
                                                 ki, u0, d2)
    return u, z1, z2, x2d, x2d_dot, x1_dot, g1, g2, f2, v1, v2, v1_dot, v2_dot
