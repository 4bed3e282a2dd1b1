"""The Lyapunov property of the backstepping law on its own design model.

The plant is replaced by the law's design model (Eqs. 1-3 with the on-board Morelli
coefficients; airspeed, dynamic pressure, thrust and surface linearisation point frozen per
Assumption 2), the law is evaluated continuously (inside every Runge-Kutta stage), there are
no actuator limits. Then V2 must decrease monotonically at the designed rate
-z1'K1z1 - z2'K2z2 (within 1 %), with and without integral action.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from autopilot.control.backstepping import (
    backstepping_law,
    design_model_rates,
    design_x1,
    design_x2,
    solve3,
    x2d_function,
)
from autopilot.onboard_model import AircraftConstants, atmosphere, load_morelli

C = load_morelli()
AC = AircraftConstants().to_array()
V = 175.0
RHO = atmosphere(4500.0)[0]
THRUST = 9000.0
U0 = np.array([-0.01, 0.002, -0.003])
BIAS = np.zeros(3)
K1, K2 = 5.0, 11.0
FD = 1e-4


def reference(t):
    """Smooth references x1d(t) with exact first and second derivatives."""
    w = np.array([1.3, 0.7, 0.9])
    amp = np.array([0.03, 0.01, 0.4])
    off = np.array([0.06, 0.0, 0.0])
    x = off + amp * np.sin(w * t)
    xd = amp * w * np.cos(w * t)
    xdd = -amp * w * w * np.sin(w * t)
    return x, xd, xdd


def law_at(t, s, ki):
    x1, x2, theta, chi = s[0:3], s[3:6], s[6], s[7:10]
    r, rd, rdd = reference(t)
    return backstepping_law(C, AC, x1.copy(), x2.copy(), theta, chi.copy(), np.ones(3), r, rd,
                            rdd, K1, K2, ki, V, RHO, THRUST, U0, BIAS, FD)


def rhs(t, s, ki):
    out = law_at(t, s, ki)
    u, z1 = out[0], out[1]
    x1_dot, x2_dot, theta_dot = design_model_rates(C, AC, s[0:3].copy(), s[3:6].copy(), s[6], u,
                                                   V, RHO, THRUST, U0, BIAS)
    ds = np.empty(10)
    ds[0:3] = x1_dot
    ds[3:6] = x2_dot
    ds[6] = theta_dot
    ds[7:10] = z1
    return ds


def simulate(ki, s0, t_end=4.0, dt=1e-3):
    s = s0.copy()
    n = int(round(t_end / dt))
    v2 = np.empty(n + 1)
    v2dot = np.empty(n + 1)
    for k in range(n + 1):
        t = k * dt
        out = law_at(t, s, ki)
        v2[k] = out[10]
        v2dot[k] = out[12]
        if k == n:
            break
        k1 = rhs(t, s, ki)
        k2 = rhs(t + dt / 2, s + dt / 2 * k1, ki)
        k3 = rhs(t + dt / 2, s + dt / 2 * k2, ki)
        k4 = rhs(t + dt, s + dt * k3, ki)
        s = s + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return v2, v2dot, dt


S0 = np.array([0.09, 0.02, -0.1, 0.1, -0.05, 0.05, 0.05, 0.0, 0.0, 0.0])


@pytest.mark.parametrize("ki", [np.zeros(3), np.array([4.0, 2.0, 2.0])],
                         ids=["pure", "integral"])
def test_v2_decreases_at_the_designed_rate(ki):
    v2, v2dot, dt = simulate(ki, S0)
    assert v2[0] > 1e-3
    # monotone decrease (up to round-off)
    assert np.all(np.diff(v2) <= 1e-12 * v2[0])
    assert v2[-1] < 1e-3 * v2[0]
    # numerical rate (central difference of the RK4 trajectory) vs the designed rate
    num = (v2[2:] - v2[:-2]) / (2 * dt)
    des = v2dot[1:-1]
    mask = v2[1:-1] > 1e-9 * v2[0]
    rel = np.abs(num[mask] - des[mask]) / np.abs(des[mask])
    assert rel.max() < 0.01, rel.max()


def test_designed_rate_is_negative_definite_in_the_errors():
    out = law_at(0.3, S0, np.zeros(3))
    z1, z2 = out[1], out[2]
    assert out[12] == pytest.approx(-K1 * z1 @ z1 - K2 * z2 @ z2, rel=1e-12)


def test_x2d_dot_is_the_derivative_of_x2d_along_the_model():
    """The central difference inside the law equals d/dt x2d along the design-model flow."""
    ki = np.array([4.0, 2.0, 2.0])
    s = S0.copy()
    s[7:10] = (0.01, -0.005, 0.002)
    t, h = 0.4, 1e-5
    out = law_at(t, s, ki)
    x2d_dot = out[4]
    ds = rhs(t, s, ki)

    def x2d_at(tt, ss):
        r, rd, _ = reference(tt)
        return x2d_function(C, AC, ss[0:3].copy(), ss[6], ss[7:10].copy(), r, rd, K1, ki, V, RHO,
                            THRUST, U0, BIAS)

    num = (x2d_at(t + h, s + h * ds) - x2d_at(t - h, s - h * ds)) / (2 * h)
    assert np.allclose(x2d_dot, num, rtol=1e-5, atol=1e-8)


def test_design_matrices():
    x1 = np.array([0.1, 0.03, 0.4])
    x2 = np.array([0.2, 0.05, -0.1])
    theta = 0.15
    f1, g1 = design_x1(C, AC, x1[0], x1[1], x1[2], theta, V, RHO, THRUST, U0, BIAS)
    # G1 is the Jacobian of x1_dot w.r.t. x2: x1_dot is affine in x2 on the design model
    h = 1e-6
    for j in range(3):
        e = np.zeros(3)
        e[j] = h
        up = design_model_rates(C, AC, x1, x2 + e, theta, U0, V, RHO, THRUST, U0, BIAS)[0]
        dn = design_model_rates(C, AC, x1, x2 - e, theta, U0, V, RHO, THRUST, U0, BIAS)[0]
        assert np.allclose((up - dn) / (2 * h), g1[:, j], rtol=1e-7, atol=1e-10)
    # g2 is the surface Jacobian of the model's body-rate derivative at u0
    f2, g2 = design_x2(C, AC, x1[0], x1[1], x2[0], x2[1], x2[2], V, RHO, U0)
    for j in range(3):
        e = np.zeros(3)
        e[j] = h
        up = design_x2(C, AC, x1[0], x1[1], x2[0], x2[1], x2[2], V, RHO, U0 + e)[0]
        dn = design_x2(C, AC, x1[0], x1[1], x2[0], x2[1], x2[2], V, RHO, U0 - e)[0]
        assert np.allclose((up - dn) / (2 * h), g2[:, j], rtol=1e-6, atol=1e-8)
    # the structure of Eq. (2): elevator only pitches, aileron and rudder only roll/yaw
    assert g2[1, 1] == 0 and g2[1, 2] == 0 and g2[0, 0] == 0 and g2[2, 0] == 0
    assert g2[1, 0] < 0 and g2[0, 1] < 0 and g2[2, 2] < 0  # sign rule of the surfaces
    # kinematic part at beta = 0, theta = 0 has det -cos(alpha)
    _, g1k = design_x1(C, AC, 0.2, 0.0, 0.0, 0.0, V, 1e-12, THRUST, U0, BIAS)
    assert np.linalg.det(g1k) == pytest.approx(-math.cos(0.2), rel=1e-9)


def test_solve3():
    rng = np.random.default_rng(0)
    for _ in range(20):
        a = rng.normal(size=(3, 3))
        y = rng.normal(size=3)
        assert np.allclose(solve3(a, y), np.linalg.solve(a, y), rtol=1e-9, atol=1e-12)
    assert np.all(solve3(np.zeros((3, 3)), np.ones(3)) == 0.0)
