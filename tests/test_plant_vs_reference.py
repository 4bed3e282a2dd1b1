"""Differential tests: the SI quaternion plant against the reference models' own equations.

The plant shares only the coefficient build-ups and the engine with ``sitl.reference``; its
equations of motion (quaternion, body velocities, full inertia tensor, SI) are independent of
the references' Euler-angle / (VT, alpha, beta) forms, so agreement here checks the plant's
rigid-body dynamics, units and CG transfer against nlplant and Stevens & Lewis.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from sitl.eom import euler_from_quat, quat_from_euler
from sitl.mass import MassProperties
from sitl.plant import Y_THRUST, PlantConfig, build_params, plant_outputs, plant_xdot
from sitl.reference import nlplant_xdot, stevens_lewis_xdot
from sitl.state import N_STATE
from sitl.units import DEG_TO_RAD, FT_TO_M, LBF_TO_N, M_TO_FT, SLUG_FT2_TO_KG_M2, SLUG_TO_KG


def random_state(rng, lef=True):
    vt = rng.uniform(300, 900) * FT_TO_M
    alpha = rng.uniform(-10, 40) * DEG_TO_RAD
    beta = rng.uniform(-20, 20) * DEG_TO_RAD
    phi, theta, psi = rng.uniform(-3, 3), rng.uniform(-1.4, 1.4), rng.uniform(-3, 3)
    x = np.zeros(N_STATE)
    x[0:2] = rng.uniform(-1e4, 1e4, 2)
    x[2] = -rng.uniform(0, 40000) * FT_TO_M
    x[3:6] = vt * np.array([math.cos(alpha) * math.cos(beta), math.sin(beta),
                            math.sin(alpha) * math.cos(beta)])
    x[6:10] = quat_from_euler(phi, theta, psi)
    x[10:13] = rng.uniform(-1.5, 1.5, 3)
    x[13] = rng.uniform(0, 100)
    x[14] = rng.uniform(-25, 25) * DEG_TO_RAD
    x[15] = rng.uniform(-21.5, 21.5) * DEG_TO_RAD
    x[16] = rng.uniform(-30, 30) * DEG_TO_RAD
    x[17] = rng.uniform(0, 25) * DEG_TO_RAD if lef else 0.0
    x[18] = alpha
    return x, (vt, alpha, beta, phi, theta, psi)


def reference_rates_from_plant(x, xd):
    """(VT, alpha, beta, Euler) rates implied by the plant's derivatives."""
    u, v, w = x[3:6]
    ud, vd, wd = xd[3:6]
    vt = math.sqrt(u * u + v * v + w * w)
    vt_dot = (u * ud + v * vd + w * wd) / vt
    alpha_dot = (u * wd - w * ud) / (u * u + w * w)
    beta_dot = (vt * vd - v * vt_dot) / (vt * vt * math.cos(math.asin(v / vt)))
    h = 1e-7
    e_plus = np.array(euler_from_quat(*(x[6:10] + h * xd[6:10])))
    e_minus = np.array(euler_from_quat(*(x[6:10] - h * xd[6:10])))
    euler_dot = (e_plus - e_minus) / (2 * h)
    return vt_dot, alpha_dot, beta_dot, euler_dot


@pytest.mark.parametrize("heng", [0.0, 160.0])
def test_hifi_plant_matches_nlplant(heng):
    rng = np.random.default_rng(7)
    for k in range(40):
        xcg = rng.uniform(0.2, 0.45)
        config = PlantConfig(aero="hifi", mass=MassProperties(
            x_cg=xcg, engine_momentum_kg_m2_s=heng * SLUG_FT2_TO_KG_M2))
        params = build_params(config)
        x, (vt, alpha, beta, phi, theta, psi) = random_state(rng)
        u = np.array([0.5, 0.0, 0.0, 0.0])
        xd = plant_xdot(0.0, x, u, params)
        thrust_lbf = plant_outputs(x, u, params)[Y_THRUST] / LBF_TO_N
        xr = [x[0] * M_TO_FT, x[1] * M_TO_FT, -x[2] * M_TO_FT, phi, theta, psi, vt * M_TO_FT,
              alpha, beta, *x[10:13]]
        ref = nlplant_xdot(xr, thrust_lbf, *(x[14:18] / DEG_TO_RAD), xcg, heng)
        vt_dot, alpha_dot, beta_dot, euler_dot = reference_rates_from_plant(x, xd)
        ours = np.array([xd[0] * M_TO_FT, xd[1] * M_TO_FT, -xd[2] * M_TO_FT, *euler_dot,
                         vt_dot * M_TO_FT, alpha_dot, beta_dot, *xd[10:13]])
        scale = np.maximum(1.0, np.abs(ref))
        err = np.abs(ours - ref) / scale
        # Euler rates come from a finite difference of the quaternion map (~1e-8 there).
        tol = np.full(12, 1e-9)
        tol[3:6] = 1e-6
        assert np.all(err <= tol), f"state {k}: relative errors {err}"


def test_lofi_plant_matches_stevens_lewis():
    rng = np.random.default_rng(11)
    for k in range(40):
        xcg = rng.uniform(0.2, 0.45)
        # The book's mass: rm = 1.57e-3 1/slug (nlplant's 636.94 slug is 4e-6 heavier).
        params = build_params(PlantConfig(aero="lofi", mass=MassProperties(
            x_cg=xcg, mass_kg=SLUG_TO_KG / 1.57e-3)))
        x, (vt, alpha, beta, phi, theta, psi) = random_state(rng, lef=False)
        x[14] = rng.uniform(-24, 24) * DEG_TO_RAD
        throttle = rng.uniform(0, 1)
        u = np.array([throttle, *x[14:17]])
        xd = plant_xdot(0.0, x, u, params)
        xr = [vt * M_TO_FT, alpha, beta, phi, theta, psi, *x[10:13], x[0] * M_TO_FT,
              x[1] * M_TO_FT, -x[2] * M_TO_FT, x[13]]
        ur = [throttle, *(x[14:17] / DEG_TO_RAD)]
        ref = stevens_lewis_xdot(xr, ur, xcg)
        vt_dot, alpha_dot, beta_dot, euler_dot = reference_rates_from_plant(x, xd)
        ours = np.array([vt_dot * M_TO_FT, alpha_dot, beta_dot, *euler_dot, *xd[10:13],
                         xd[0] * M_TO_FT, xd[1] * M_TO_FT, -xd[2] * M_TO_FT, xd[13]])
        err = np.abs(ours - ref) / np.maximum(1.0, np.abs(ref))
        # The book converts angles with RTOD = 57.29578 (8.5e-9 relative from 180/pi); its
        # c1..c9 inertia constants are rounded to four digits (up to 3e-4 relative in p, q,
        # r dot). Those set the tolerances; the exact-inertia rotational dynamics are held to
        # 1e-9 by the nlplant test above.
        tol = np.full(13, 1e-7)
        tol[6:9] = 1e-3
        assert np.all(err <= tol), f"state {k}: relative errors {err}"
