"""Two-time-scale nonlinear dynamic inversion (NDI) on alpha, beta, phi: the inversion baseline.

The same on-board Morelli design model as the backstepping law
(:mod:`autopilot.control.backstepping`: ``x1_dot = f1 + G1 x2``, ``x2_dot = F2 + g2 (u - u0)``,
airspeed, density and thrust frozen, forces at the measured surfaces ``u0``), the same
prefiltered and hedged references, the same force-coefficient and moment bias estimates and
the same integrators; only the design differs. The classic two-time-scale inversion (Snell,
Enns & Garrard 1992; Enns, Bugajski, Hendrick & Stein 1994, "dynamic inversion: an evolving
methodology"): each loop inverts its own dynamics for LINEAR desired dynamics and treats the
other loop's variable as a command, on the assumption that the inner (rate) loop is much
faster than the outer (attitude) loop:

    slow: x2c = G1^-1 (x1d_dot - k_s (x1 - x1d) - K_I chi - f1)     x1 error: -k_s
    fast: u   = u0 + g2^-1 (k_f (x2c - x2) + G1^-1 x1d_ddot - F2 - d2)   x2 error: -k_f

with ``k_f >= 3 k_s`` (``ndi_k_fast``, ``ndi_k_slow``). Unlike backstepping, the rate command
is NOT differentiated along the model (no ``x2d_dot`` of Eq. 17, only the prefilter's
acceleration fed forward through the frozen ``G1``: the command-filter feed-forward) and
there is no ``-G1' z1`` cross term, so no Lyapunov function is designed: the closed loop is
stable by the time-scale separation, not by construction.
"""

from __future__ import annotations

import numpy as np

from autopilot.control.backstepping import design_x1, design_x2, solve3
from autopilot.protocol.jit import njit


@njit(cache=True)
def ndi_law(c, ac, x1, x2, theta, chi, x1d, x1d_dot, x1d_ddot, k_slow, k_fast, ki, airspeed,
            rho, thrust, u0, bias, d2):
    """The NDI surface command.

    Arguments as :func:`autopilot.control.backstepping.backstepping_law`: ``x1 = [alpha,
    beta, phi]`` [rad], ``x2 = [p, q, r]`` [rad/s], ``theta`` [rad], integrators ``chi``
    [rad s], the reference and its derivatives, ``k_slow``, ``k_fast`` [1/s], ``ki`` (3,)
    [1/s^2], frozen airspeed [m/s], density [kg/m^3], thrust [N], measured surfaces ``u0``
    [rad], force-coefficient ``bias`` (3,), moment bias ``d2`` (3,) [rad/s^2].

    Returns ``(u, z1, z2, x2c, x1_dot, f2)``: the command [rad], ``x1 - x1d``, ``x2 - x2c``,
    the rate command [rad/s], the model's ``x1_dot`` and ``F2``.
    """
    f1, g1 = design_x1(c, ac, x1[0], x1[1], x1[2], theta, airspeed, rho, thrust, u0, bias)
    z1 = np.empty(3)
    rhs = np.empty(3)
    x1_dot = np.empty(3)
    for i in range(3):
        z1[i] = x1[i] - x1d[i]
        rhs[i] = x1d_dot[i] - k_slow * z1[i] - ki[i] * chi[i] - f1[i]
        x1_dot[i] = f1[i] + g1[i, 0] * x2[0] + g1[i, 1] * x2[1] + g1[i, 2] * x2[2]
    x2c = solve3(g1, rhs)
    x2c_ff = solve3(g1, x1d_ddot)
    f2, g2 = design_x2(c, ac, x1[0], x1[1], x2[0], x2[1], x2[2], airspeed, rho, u0)
    nu = np.empty(3)
    z2 = np.empty(3)
    for i in range(3):
        z2[i] = x2[i] - x2c[i]
        nu[i] = -k_fast * z2[i] + x2c_ff[i] - f2[i] - d2[i]
    u = u0 + solve3(g2, nu)
    return u, z1, z2, x2c, x1_dot, f2
