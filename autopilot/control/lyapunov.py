"""Lyapunov functions of the three-axis backstepping law and their rates.

With ``z1 = x1 - x1d``, ``z2 = x2 - x2d`` and the integrator states ``chi`` (``chi_dot = z1``
while integrating), the law of :mod:`autopilot.control.backstepping` makes

    V1 = |z1|^2 / 2 + sum_i ki_i chi_i^2 / 2,      V1_dot = -z1' K1 z1 + z1' G1 z2,
    V2 = V1 + |z2|^2 / 2,                          V2_dot = -z1' K1 z1 - z2' K2 z2

on its design model (ERRATA, Eq. 17; the integral term is the ERRATA prototype's
``K_I |chi|^2 / 2``). ``K1 = k1 I``, ``K2 = k2 I``.
"""

from __future__ import annotations

from autopilot.protocol.jit import njit


@njit(cache=True)
def lyapunov_values(z1, z2, chi, ki):
    """(V1, V2) for error vectors ``z1``, ``z2``, integrators ``chi`` and gains ``ki``."""
    v1 = 0.0
    v2 = 0.0
    for i in range(3):
        v1 += 0.5 * z1[i] * z1[i] + 0.5 * ki[i] * chi[i] * chi[i]
        v2 += 0.5 * z2[i] * z2[i]
    return v1, v1 + v2


@njit(cache=True)
def lyapunov_design_rates(z1, z2, g1, k1, k2):
    """Designed rates (V1_dot, V2_dot) = (-z1'K1z1 + z1'G1z2, -z1'K1z1 - z2'K2z2)."""
    a = 0.0
    b = 0.0
    cross = 0.0
    for i in range(3):
        a += z1[i] * z1[i]
        b += z2[i] * z2[i]
        cross += z1[i] * (g1[i, 0] * z2[0] + g1[i, 1] * z2[1] + g1[i, 2] * z2[2])
    return -k1 * a + cross, -k1 * a - k2 * b


@njit(cache=True)
def lyapunov_model_rates(z1, z2, chi, chi_dot, ki, z1_dot, z2_dot):
    """Rates (V1_dot, V2_dot) from given error rates (e.g. the model evaluated at the measured
    surface positions rather than at the command)."""
    v1d = 0.0
    v2d = 0.0
    for i in range(3):
        v1d += z1[i] * z1_dot[i] + ki[i] * chi[i] * chi_dot[i]
        v2d += z2[i] * z2_dot[i]
    return v1d, v1d + v2d
