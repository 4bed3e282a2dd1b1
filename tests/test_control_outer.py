"""Outer loops: C_Z inversion (Eq. 18), altitude/flight-path law (ERRATA Eq. 24), throttle law
(Eq. 30 corrected) and heading hold."""

from __future__ import annotations

import math

import numpy as np
import pytest

from autopilot.control.outer import (
    altitude_law,
    heading_to_bank,
    nz_to_alpha,
    speed_dynamics,
    velocity_law,
    wrap_pi,
)
from autopilot.onboard_model import (
    AircraftConstants,
    atmosphere,
    load_engine,
    load_morelli,
    morelli_cz_alpha,
    steady_thrust,
    tgear,
    tgear_inverse,
)

C = load_morelli()
K = AircraftConstants()
AC = K.to_array()
ENG = load_engine()
D = math.pi / 180.0
G = K.g_mps2


def nz_of(alpha, beta, q, de, v, rho, bias=0.0):
    cz = morelli_cz_alpha(C, alpha, beta, q, de, v, K.cbar_m)[0] + bias
    return -0.5 * rho * v * v * K.s_m2 * cz / (K.mass_kg * G)


@pytest.mark.parametrize("alpha_deg", [-4.0, 0.0, 3.0, 8.0, 15.0, 22.0])
def test_nz_inversion_round_trip(alpha_deg):
    rho = atmosphere(4500.0)[0]
    v, beta, q, de, bias = 175.0, 0.01, 0.05, -0.02, 0.03
    nz = nz_of(alpha_deg * D, beta, q, de, v, rho, bias)
    a = nz_to_alpha(C, AC, nz, beta, q, de, v, rho, bias, 0.0, -5 * D, 25 * D)
    assert a == pytest.approx(alpha_deg * D, abs=1e-9)


def test_nz_inversion_clips_at_the_alpha_limits():
    rho = atmosphere(4500.0)[0]
    assert nz_to_alpha(C, AC, 15.0, 0.0, 0.0, 0.0, 175.0, rho, 0.0, 0.1, -5 * D, 25 * D) == \
        pytest.approx(25 * D)
    assert nz_to_alpha(C, AC, -8.0, 0.0, 0.0, 0.0, 175.0, rho, 0.0, 0.1, -5 * D, 25 * D) == \
        pytest.approx(-5 * D)


def test_altitude_law_at_equilibrium_and_its_corrections():
    # on the reference in level flight: 1 g (wings level), 1/cos(phi) banked
    nz, gd, gam, zh = altitude_law(4500.0, 0.0, 175.0, 0.0, 4500.0, 0.0, 0.0, 1.5, 1.2, 60.0, G)
    assert nz == pytest.approx(1.0) and gd == 0.0 and zh == 0.0
    nz, *_ = altitude_law(4500.0, 0.0, 175.0, math.radians(30), 4500.0, 0.0, 0.0, 1.5, 1.2, 60.0, G)
    assert nz == pytest.approx(1.0 / math.cos(math.radians(30)))
    # below the reference: pull; above: push (the printed Eq. 24's sign would do the opposite)
    assert altitude_law(4490.0, 0.0, 175.0, 0.0, 4500.0, 0.0, 0.0, 1.5, 1.2, 60.0, G)[0] > 1.0
    assert altitude_law(4510.0, 0.0, 175.0, 0.0, 4500.0, 0.0, 0.0, 1.5, 1.2, 60.0, G)[0] < 1.0
    # on a steady -20 m/s ramp the flight-path command is asin(-20/V)
    nz, gd, gam, zh = altitude_law(4000.0, -20.0, 175.0, 0.0, 4000.0, -20.0, 0.0, 1.5, 1.2, 60.0,
                                   G)
    assert gd == pytest.approx(math.asin(-20.0 / 175.0))
    assert gam == pytest.approx(gd)
    assert nz == pytest.approx(math.cos(gd))
    # the flight-path demand from H_d_ddot: gamma_d_dot = H_d_ddot / (V cos gamma_d)
    nz2, *_ = altitude_law(4500.0, 0.0, 175.0, 0.0, 4500.0, 0.0, 2.0, 1.5, 1.2, 60.0, G)
    assert nz2 == pytest.approx(1.0 + 175.0 / G * 2.0 / 175.0)


def test_velocity_law_holds_trim_and_asks_for_more_thrust_when_slow():
    alt, v = 4500.0, 175.0
    rho, _, a = atmosphere(alt)
    mach = v / a
    u0 = np.array([-0.01, 0.0, 0.0])
    bias = np.zeros(3)
    alpha = 0.05
    # find the power at which the model is in equilibrium (f = 0) at this alpha, theta = alpha
    lo, hi = 0.0, 100.0
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        f, _ = speed_dynamics(C, AC, ENG, alpha, 0.0, 0.0, alpha, 0.0, 0.0, 0.0, v, rho, mach,
                              alt, mid, u0, bias)
        lo, hi = (mid, hi) if f < 0 else (lo, mid)
    power = 0.5 * (lo + hi)
    thr, hedge, zv, f, thrust, ct = velocity_law(C, AC, ENG, alpha, 0.0, 0.0, alpha, 0.0, 0.0,
                                                 0.0, v, rho, mach, alt, power, u0, bias, v, 0.0,
                                                 0.9, 0.0, 1.0, v, 0.0)
    assert abs(f) < 1e-6 and zv == 0.0 and hedge == pytest.approx(0.0, abs=1e-9)
    assert tgear(thr) == pytest.approx(power, abs=1e-6)  # lever whose steady power is this
    # 5 m/s slow: thrust increment m k_V z_V / cos(alpha) through the steady map (Eq. 30)
    thr2, *_ = velocity_law(C, AC, ENG, alpha, 0.0, 0.0, alpha, 0.0, 0.0, 0.0, v, rho, mach, alt,
                            power, u0, bias, v + 5.0, 0.0, 0.9, 0.0, 1.0, v, 0.0)
    dt = steady_thrust(ENG, thr2, mach, alt) - steady_thrust(ENG, thr, mach, alt)
    assert dt == pytest.approx(K.mass_kg * 0.9 * 5.0 / math.cos(alpha), rel=1e-6)
    # beyond the lever's range: clipped, and the shortfall is reported as a hedge
    thr3, hedge3, *_ = velocity_law(C, AC, ENG, alpha, 0.0, 0.0, alpha, 0.0, 0.0, 0.0, v, rho,
                                    mach, alt, power, u0, bias, v + 200.0, 0.0, 0.9, 0.0, 1.0,
                                    v, 0.0)
    assert thr3 == 1.0 and hedge3 > 0.0
    assert tgear_inverse(tgear(0.9)) == pytest.approx(0.9)


def test_heading_hold():
    assert wrap_pi(3 * math.pi / 2) == pytest.approx(-math.pi / 2)
    assert heading_to_bank(0.0, 0.0, 175.0, 0.3, 0.5, G, 1.0) == 0.0
    # turn right towards a heading to the right, the short way round
    assert heading_to_bank(math.radians(350), math.radians(10), 175.0, 0.3, 0.5, G, 1.0) > 0.0
    assert heading_to_bank(math.radians(10), math.radians(350), 175.0, 0.3, 0.5, G, 1.0) < 0.0
    small = math.radians(1.0)
    assert heading_to_bank(0.0, small, 175.0, 0.3, 0.5, G, 1.0) == pytest.approx(
        math.atan(175.0 * 0.3 * small / G))
    assert heading_to_bank(0.0, math.radians(120), 175.0, 0.3, 0.5, G, 1.0) == pytest.approx(0.5)


def test_heading_hold_levels_the_wings_in_a_push_over():
    """Below 0.8 g demanded the bank fades, and at 0.2 g and less it is wings level: a bank
    with little or negative lift turns the aircraft the wrong way or not at all."""
    full = heading_to_bank(0.0, math.radians(30), 175.0, 0.3, 0.5, G, 1.0)
    assert full == pytest.approx(0.5)
    assert heading_to_bank(0.0, math.radians(30), 175.0, 0.3, 0.5, G, 0.5) == pytest.approx(
        0.25)
    assert heading_to_bank(0.0, math.radians(30), 175.0, 0.3, 0.5, G, 0.2) == 0.0
    assert heading_to_bank(0.0, math.radians(30), 175.0, 0.3, 0.5, G, -0.5) == 0.0
