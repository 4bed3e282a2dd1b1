"""The autopilot's own model of the F-16: Morelli (1998) aerodynamics, nominal mass and
geometry, a standard atmosphere and a steady F100 thrust map.

This is the *controller's* model, deliberately independent of the plant (``sitl``), which flies
the NASA TP-1538 tables: the difference between the two is the model mismatch the control laws
must tolerate (the paper, Sect. 2). Nothing here imports ``sitl``.

Data are loaded lazily from ``autopilot/data`` through :mod:`importlib.resources` (nothing runs
at import); the loaded arrays are read-only. Hot paths are ``numba.njit(cache=True)`` kernels
that take the coefficient/table arrays as arguments and return tuples; the ``dict`` API
(:func:`morelli_coefficients`) is a thin convenience wrapper for tests and tools.

Conventions: SI and radians; body axes x nose, y right wing, z down; a positive deflection of a
surface decreases its body rate (Russell 2003, Sect. 2.4). ``xcg`` is a fraction of ``cbar``.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from functools import cache
from importlib import resources

import numpy as np

from autopilot import protocol
from autopilot.protocol.jit import njit
from autopilot.units import (  # the autopilot's one place for them (it must not import sitl)
    DEG_TO_RAD,
    FT_TO_M,
    G0_MPS2,
    LBF_TO_N,
    RANKINE_TO_K,
    SLUG_FT2_TO_KG_M2,
    SLUG_FT3_TO_KG_M3,
    SLUG_TO_KG,
)

# ----------------------------------------------------------------------------------------
# Nominal constants
# ----------------------------------------------------------------------------------------


@dataclass(frozen=True)
class AircraftConstants:
    """Nominal F-16 mass, inertia and geometry the control laws assume (SI).

    Defaults are the nlplant / Stevens & Lewis values of ``f16_constants_actuators.json``
    (m = 636.94 slug, Jx 9496, Jy 55814, Jz 63100, Jxz 982 slug ft^2, S 300 ft^2, b 30 ft,
    cbar 11.32 ft, xcg_ref 0.35, he 160 slug ft^2/s) converted exactly to SI.
    """

    mass_kg: float = 636.94 * SLUG_TO_KG
    """Mass [kg] (9295.44)."""
    jx_kgm2: float = 9496.0 * SLUG_FT2_TO_KG_M2
    """Roll moment of inertia Jx [kg m^2] (12874.8)."""
    jy_kgm2: float = 55814.0 * SLUG_FT2_TO_KG_M2
    """Pitch moment of inertia Jy [kg m^2] (75673.6)."""
    jz_kgm2: float = 63100.0 * SLUG_FT2_TO_KG_M2
    """Yaw moment of inertia Jz [kg m^2] (85552.1)."""
    jxz_kgm2: float = 982.0 * SLUG_FT2_TO_KG_M2
    """Product of inertia Jxz [kg m^2] (1331.4), Stevens & Lewis sign convention."""
    s_m2: float = 300.0 * FT_TO_M**2
    """Wing reference area S [m^2] (27.8709)."""
    b_m: float = 30.0 * FT_TO_M
    """Wing span b [m] (9.144)."""
    cbar_m: float = 11.32 * FT_TO_M
    """Mean aerodynamic chord cbar [m] (3.450)."""
    xcg_ref: float = 0.35
    """Moment reference point of the Morelli data [fraction of cbar]."""
    xcg: float = 0.35
    """Assumed centre-of-gravity position [fraction of cbar] (the paper flies 0.35)."""
    h_eng_kgm2_s: float = 160.0 * SLUG_FT2_TO_KG_M2
    """Engine angular momentum along body x [kg m^2/s] (S&L he = 160 slug ft^2/s); enters
    the moment equations as a gyroscopic term (ERRATA, Eq. 2 note)."""
    g_mps2: float = G0_MPS2
    """Gravitational acceleration [m/s^2]."""
    elevator_max_rad: float = protocol.ELEVATOR_LIMIT_DEG * DEG_TO_RAD
    """Elevator position limit (symmetric) [rad]."""
    aileron_max_rad: float = protocol.AILERON_LIMIT_DEG * DEG_TO_RAD
    """Aileron position limit (symmetric) [rad]."""
    rudder_max_rad: float = protocol.RUDDER_LIMIT_DEG * DEG_TO_RAD
    """Rudder position limit (symmetric) [rad]."""
    elevator_rate_max_rps: float = 60.0 * DEG_TO_RAD
    """Elevator rate limit [rad/s]."""
    aileron_rate_max_rps: float = 80.0 * DEG_TO_RAD
    """Aileron rate limit [rad/s]."""
    rudder_rate_max_rps: float = 120.0 * DEG_TO_RAD
    """Rudder rate limit [rad/s]."""

    def inertia_constants(self) -> tuple[float, ...]:
        """Stevens & Lewis inertia constants c1..c9 (S&L Eq. 3.3-8; the paper's I1..I9)."""
        jx, jy, jz, jxz = self.jx_kgm2, self.jy_kgm2, self.jz_kgm2, self.jxz_kgm2
        gam = jx * jz - jxz**2
        return (
            ((jy - jz) * jz - jxz**2) / gam,
            (jx - jy + jz) * jxz / gam,
            jz / gam,
            jxz / gam,
            (jz - jx) / jy,
            jxz / jy,
            1.0 / jy,
            (jx * (jx - jy) + jxz**2) / gam,
            jx / gam,
        )

    def to_array(self) -> np.ndarray:
        """Packed float64 array for the numba kernels (layout ``AC_*``), read-only."""
        a = np.empty(AC_N)
        a[AC_MASS] = self.mass_kg
        a[AC_S] = self.s_m2
        a[AC_B] = self.b_m
        a[AC_CBAR] = self.cbar_m
        a[AC_XCG_REF] = self.xcg_ref
        a[AC_XCG] = self.xcg
        a[AC_C1 : AC_C1 + 9] = self.inertia_constants()
        a[AC_HENG] = self.h_eng_kgm2_s
        a[AC_G] = self.g_mps2
        a[AC_UMAX : AC_UMAX + 3] = (self.elevator_max_rad, self.aileron_max_rad,
                                    self.rudder_max_rad)
        a[AC_RATEMAX : AC_RATEMAX + 3] = (self.elevator_rate_max_rps,
                                          self.aileron_rate_max_rps, self.rudder_rate_max_rps)
        a.flags.writeable = False
        return a


# Layout of AircraftConstants.to_array().
AC_MASS = 0
AC_S = 1
AC_B = 2
AC_CBAR = 3
AC_XCG_REF = 4
AC_XCG = 5
AC_C1 = 6  # c1..c9 at 6..14
AC_HENG = 15
AC_G = 16
AC_UMAX = 17  # elevator, aileron, rudder position limits at 17..19
AC_RATEMAX = 20  # rate limits at 20..22
AC_N = 23

# ----------------------------------------------------------------------------------------
# Morelli (1998) polynomials
# ----------------------------------------------------------------------------------------

# Term letters of the data file, their meaning, and the regressors this code evaluates, in
# order. The loader checks the file against this list so a changed file cannot silently
# reorder coefficients.
MORELLI_TERMS: tuple[tuple[str, str, tuple[str, ...]], ...] = (
    ("a", "CX0", ("1", "alpha", "de^2", "de", "alpha*de", "alpha^2", "alpha^3")),
    ("b", "CXq", ("1", "alpha", "alpha^2", "alpha^3", "alpha^4")),
    ("c", "CY0", ("beta", "da", "dr")),
    ("d", "CYp", ("1", "alpha", "alpha^2", "alpha^3")),
    ("e", "CYr", ("1", "alpha", "alpha^2", "alpha^3")),
    ("f", "CZ0", ("1*(1-beta^2)", "alpha*(1-beta^2)", "alpha^2*(1-beta^2)",
                  "alpha^3*(1-beta^2)", "alpha^4*(1-beta^2)", "de")),
    ("g", "CZq", ("1", "alpha", "alpha^2", "alpha^3", "alpha^4")),
    ("h", "Cl0", ("beta", "alpha*beta", "alpha^2*beta", "beta^2", "alpha*beta^2",
                  "alpha^3*beta", "alpha^4*beta", "alpha^2*beta^2")),
    ("i", "Clp", ("1", "alpha", "alpha^2", "alpha^3")),
    ("j", "Clr", ("1", "alpha", "alpha^2", "alpha^3", "alpha^4")),
    ("k", "Clda", ("1", "alpha", "beta", "alpha^2", "alpha*beta", "alpha^2*beta", "alpha^3")),
    ("l", "Cldr", ("1", "alpha", "beta", "alpha*beta", "alpha^2*beta", "alpha^3*beta",
                   "beta^2")),
    ("m", "Cm0", ("1", "alpha", "de", "alpha*de", "de^2", "alpha^2*de", "de^3",
                  "alpha*de^2")),
    ("n", "Cmq", ("1", "alpha", "alpha^2", "alpha^3", "alpha^4", "alpha^5")),
    ("o", "Cn0", ("beta", "alpha*beta", "beta^2", "alpha*beta^2", "alpha^2*beta",
                  "alpha^2*beta^2", "alpha^3*beta")),
    ("p", "Cnp", ("1", "alpha", "alpha^2", "alpha^3", "alpha^4")),
    ("q", "Cnr", ("1", "alpha", "alpha^2")),
    ("r", "Cnda", ("1", "alpha", "beta", "alpha*beta", "alpha^2*beta", "alpha^3*beta",
                   "alpha^2", "alpha^3", "beta^3", "alpha*beta^3")),
    ("s", "Cndr", ("1", "alpha", "beta", "alpha*beta", "alpha^2*beta", "alpha^2")),
)

# Offsets of each term's first coefficient in the flat array (sum of the lengths above).
_A, _B, _C, _D, _E, _F, _G, _H, _I, _J = 0, 7, 12, 15, 19, 23, 29, 34, 42, 46
_K, _L, _M, _N, _O, _P, _Q, _R, _S = 51, 58, 65, 73, 79, 86, 91, 94, 104
MORELLI_N_COEF = 110

MORELLI_DATA_FILE = "morelli1998_polynomials.json"
ENGINE_DATA_FILE = "f100_engine.json"


def _read_json(name: str) -> dict:
    with resources.files("autopilot").joinpath("data", name).open("r", encoding="utf-8") as f:
        return json.load(f)


@cache
def load_morelli() -> np.ndarray:
    """The 110 Morelli coefficients a0..s5 as a flat read-only float64 array.

    Read from ``autopilot/data/morelli1998_polynomials.json`` (majority-of-transcriptions
    values; its ``disagreements`` list names the digits in doubt: h0, k1, n0 differ in the
    AeroBench lineage, g3, g4, j2, h7, o6 in single transcriptions; the majority is used).
    Memoised: the data are immutable and read once per process.
    """
    data = _read_json(MORELLI_DATA_FILE)["coefficients"]
    values: list[float] = []
    for letter, term, regressors in MORELLI_TERMS:
        entry = data[letter]
        if entry["term"] != term or tuple(entry["regressors"]) != regressors:
            raise ValueError(f"Morelli data term {letter!r} does not match the code's layout")
        values.extend(float(v) for v in entry["values"])
    arr = np.array(values, dtype=np.float64)
    if arr.shape != (MORELLI_N_COEF,):
        raise ValueError("Morelli data: unexpected number of coefficients")
    arr.flags.writeable = False
    return arr


@njit(cache=True)
def morelli_core(c, alpha, beta, p, q, r, de, da, dr, airspeed, xcg, b, cbar, xcg_ref):
    """Morelli (1998) total coefficients (CX, CY, CZ, Cl, Cm, Cn), body axes, moments about
    ``xcg``. Angles [rad], rates [rad/s], airspeed [m/s], lengths [m]; ``c`` from
    :func:`load_morelli`."""
    a = alpha
    a2 = a * a
    a3 = a2 * a
    a4 = a3 * a
    a5 = a4 * a
    bt = beta
    b2 = bt * bt
    v2 = 2.0 * max(airspeed, 1e-3)
    ph = p * b / v2
    qh = q * cbar / v2
    rh = r * b / v2

    cx0 = (c[_A] + c[_A + 1] * a + c[_A + 2] * de * de + c[_A + 3] * de + c[_A + 4] * a * de
           + c[_A + 5] * a2 + c[_A + 6] * a3)
    cxq = c[_B] + c[_B + 1] * a + c[_B + 2] * a2 + c[_B + 3] * a3 + c[_B + 4] * a4
    cy0 = c[_C] * bt + c[_C + 1] * da + c[_C + 2] * dr
    cyp = c[_D] + c[_D + 1] * a + c[_D + 2] * a2 + c[_D + 3] * a3
    cyr = c[_E] + c[_E + 1] * a + c[_E + 2] * a2 + c[_E + 3] * a3
    cz0 = ((c[_F] + c[_F + 1] * a + c[_F + 2] * a2 + c[_F + 3] * a3 + c[_F + 4] * a4)
           * (1.0 - b2) + c[_F + 5] * de)
    czq = c[_G] + c[_G + 1] * a + c[_G + 2] * a2 + c[_G + 3] * a3 + c[_G + 4] * a4
    cl0 = (c[_H] * bt + c[_H + 1] * a * bt + c[_H + 2] * a2 * bt + c[_H + 3] * b2
           + c[_H + 4] * a * b2 + c[_H + 5] * a3 * bt + c[_H + 6] * a4 * bt
           + c[_H + 7] * a2 * b2)
    clp = c[_I] + c[_I + 1] * a + c[_I + 2] * a2 + c[_I + 3] * a3
    clr = c[_J] + c[_J + 1] * a + c[_J + 2] * a2 + c[_J + 3] * a3 + c[_J + 4] * a4
    clda = (c[_K] + c[_K + 1] * a + c[_K + 2] * bt + c[_K + 3] * a2 + c[_K + 4] * a * bt
            + c[_K + 5] * a2 * bt + c[_K + 6] * a3)
    cldr = (c[_L] + c[_L + 1] * a + c[_L + 2] * bt + c[_L + 3] * a * bt + c[_L + 4] * a2 * bt
            + c[_L + 5] * a3 * bt + c[_L + 6] * b2)
    cm0 = (c[_M] + c[_M + 1] * a + c[_M + 2] * de + c[_M + 3] * a * de + c[_M + 4] * de * de
           + c[_M + 5] * a2 * de + c[_M + 6] * de * de * de + c[_M + 7] * a * de * de)
    cmq = (c[_N] + c[_N + 1] * a + c[_N + 2] * a2 + c[_N + 3] * a3 + c[_N + 4] * a4
           + c[_N + 5] * a5)
    cn0 = (c[_O] * bt + c[_O + 1] * a * bt + c[_O + 2] * b2 + c[_O + 3] * a * b2
           + c[_O + 4] * a2 * bt + c[_O + 5] * a2 * b2 + c[_O + 6] * a3 * bt)
    cnp = c[_P] + c[_P + 1] * a + c[_P + 2] * a2 + c[_P + 3] * a3 + c[_P + 4] * a4
    cnr = c[_Q] + c[_Q + 1] * a + c[_Q + 2] * a2
    cnda = (c[_R] + c[_R + 1] * a + c[_R + 2] * bt + c[_R + 3] * a * bt + c[_R + 4] * a2 * bt
            + c[_R + 5] * a3 * bt + c[_R + 6] * a2 + c[_R + 7] * a3 + c[_R + 8] * b2 * bt
            + c[_R + 9] * a * b2 * bt)
    cndr = (c[_S] + c[_S + 1] * a + c[_S + 2] * bt + c[_S + 3] * a * bt + c[_S + 4] * a2 * bt
            + c[_S + 5] * a2)

    cx = cx0 + cxq * qh
    cy = cy0 + cyp * ph + cyr * rh
    cz = cz0 + czq * qh
    cl = cl0 + clp * ph + clr * rh + clda * da + cldr * dr
    dx = xcg_ref - xcg
    # Moment transfer from the data's reference point to the CG (README of f16-data).
    cm = cm0 + cmq * qh + cz * dx
    cn = cn0 + cnp * ph + cnr * rh + cnda * da + cndr * dr - cy * dx * cbar / b
    return cx, cy, cz, cl, cm, cn


@njit(cache=True)
def model_forces(c, ac, alpha, beta, p, q, r, airspeed, rho, u0, bias, thrust):
    """Body-axis force (X, Y, Z) [N] of the on-board model: Morelli coefficients at the
    surfaces ``u0`` plus the estimated coefficient ``bias`` (CX, CY, CZ), and ``thrust`` [N]
    along body x. The one force build-up of the design model and the speed law."""
    v = max(airspeed, 1.0)
    qs = 0.5 * rho * v * v * ac[AC_S]
    cx, cy, cz, _, _, _ = morelli_core(c, alpha, beta, p, q, r, u0[0], u0[1], u0[2], v,
                                       ac[AC_XCG], ac[AC_B], ac[AC_CBAR], ac[AC_XCG_REF])
    return qs * (cx + bias[0]) + thrust, qs * (cy + bias[1]), qs * (cz + bias[2])


@njit(cache=True)
def morelli_rate_derivatives(c, alpha):
    """Force rate derivatives (CXq, CYp, CYr, CZq) [per unit qhat, phat, rhat] at ``alpha``:
    the coefficients of the paper's ``g1a`` (Eq. 1, third matrix)."""
    a = alpha
    a2 = a * a
    a3 = a2 * a
    a4 = a3 * a
    cxq = c[_B] + c[_B + 1] * a + c[_B + 2] * a2 + c[_B + 3] * a3 + c[_B + 4] * a4
    cyp = c[_D] + c[_D + 1] * a + c[_D + 2] * a2 + c[_D + 3] * a3
    cyr = c[_E] + c[_E + 1] * a + c[_E + 2] * a2 + c[_E + 3] * a3
    czq = c[_G] + c[_G + 1] * a + c[_G + 2] * a2 + c[_G + 3] * a3 + c[_G + 4] * a4
    return cxq, cyp, cyr, czq


@njit(cache=True)
def morelli_control_derivatives(c, alpha, beta, de, xcg, b, cbar, xcg_ref):
    """Analytic surface derivatives of the Morelli coefficients [per rad], moments about
    ``xcg``: (dCX/dde, dCZ/dde, dCm/dde, dCY/dda, dCY/ddr, dCl/dda, dCl/ddr, dCn/dda,
    dCn/ddr). The polynomials have no other surface dependence (dCl/dde = dCm/dda = ... = 0).
    These build the control effectiveness ``g2`` (Eq. 2, third matrix)."""
    a = alpha
    a2 = a * a
    a3 = a2 * a
    bt = beta
    b2 = bt * bt
    dx = xcg_ref - xcg
    dcx_de = 2.0 * c[_A + 2] * de + c[_A + 3] + c[_A + 4] * a
    dcz_de = c[_F + 5]
    dcm_de = (c[_M + 2] + c[_M + 3] * a + 2.0 * c[_M + 4] * de + c[_M + 5] * a2
              + 3.0 * c[_M + 6] * de * de + 2.0 * c[_M + 7] * a * de + dcz_de * dx)
    dcy_da = c[_C + 1]
    dcy_dr = c[_C + 2]
    dcl_da = (c[_K] + c[_K + 1] * a + c[_K + 2] * bt + c[_K + 3] * a2 + c[_K + 4] * a * bt
              + c[_K + 5] * a2 * bt + c[_K + 6] * a3)
    dcl_dr = (c[_L] + c[_L + 1] * a + c[_L + 2] * bt + c[_L + 3] * a * bt
              + c[_L + 4] * a2 * bt + c[_L + 5] * a3 * bt + c[_L + 6] * b2)
    cnda = (c[_R] + c[_R + 1] * a + c[_R + 2] * bt + c[_R + 3] * a * bt + c[_R + 4] * a2 * bt
            + c[_R + 5] * a3 * bt + c[_R + 6] * a2 + c[_R + 7] * a3 + c[_R + 8] * b2 * bt
            + c[_R + 9] * a * b2 * bt)
    cndr = (c[_S] + c[_S + 1] * a + c[_S + 2] * bt + c[_S + 3] * a * bt + c[_S + 4] * a2 * bt
            + c[_S + 5] * a2)
    dcn_da = cnda - dcy_da * dx * cbar / b
    dcn_dr = cndr - dcy_dr * dx * cbar / b
    return dcx_de, dcz_de, dcm_de, dcy_da, dcy_dr, dcl_da, dcl_dr, dcn_da, dcn_dr


@njit(cache=True)
def morelli_cz_alpha(c, alpha, beta, q, de, airspeed, cbar):
    """C_Z and dC_Z/dalpha of the polynomial model (for the n_z -> alpha inversion, Eq. 18)."""
    a = alpha
    a2 = a * a
    a3 = a2 * a
    a4 = a3 * a
    w = 1.0 - beta * beta
    qh = q * cbar / (2.0 * max(airspeed, 1e-3))
    cz0 = (c[_F] + c[_F + 1] * a + c[_F + 2] * a2 + c[_F + 3] * a3 + c[_F + 4] * a4) * w
    cz0 += c[_F + 5] * de
    czq = c[_G] + c[_G + 1] * a + c[_G + 2] * a2 + c[_G + 3] * a3 + c[_G + 4] * a4
    dcz0 = (c[_F + 1] + 2.0 * c[_F + 2] * a + 3.0 * c[_F + 3] * a2 + 4.0 * c[_F + 4] * a3) * w
    dczq = c[_G + 1] + 2.0 * c[_G + 2] * a + 3.0 * c[_G + 3] * a2 + 4.0 * c[_G + 4] * a3
    return cz0 + czq * qh, dcz0 + dczq * qh


def morelli_coefficients(
    alpha: float,
    beta: float,
    p: float,
    q: float,
    r: float,
    de: float,
    da: float,
    dr: float,
    airspeed: float,
    xcg: float = 0.35,
    constants: AircraftConstants | None = None,
) -> dict[str, float]:
    """Morelli (1998) coefficients as a dict with keys CX, CY, CZ, Cl, Cm, Cn.

    Inputs in rad, rad/s and m/s; body axes; moments about ``xcg`` (fraction of cbar):
    ``Cm += CZ*(0.35 - xcg)``, ``Cn -= CY*(0.35 - xcg)*cbar/b``. Geometry from ``constants``
    (default: nominal F-16, b = 9.144 m, cbar = 3.450 m).
    """
    k = constants if constants is not None else AircraftConstants()
    vals = morelli_core(load_morelli(), float(alpha), float(beta), float(p), float(q),
                        float(r), float(de), float(da), float(dr), float(airspeed), float(xcg),
                        k.b_m, k.cbar_m, k.xcg_ref)
    return dict(zip(("CX", "CY", "CZ", "Cl", "Cm", "Cn"), (float(v) for v in vals),
                    strict=True))


# ----------------------------------------------------------------------------------------
# Atmosphere (Stevens & Lewis ADC routine, converted to SI)
# ----------------------------------------------------------------------------------------

_RHO0_SI = 2.377e-3 * SLUG_FT3_TO_KG_M3
_T0_K = 519.0 * RANKINE_TO_K
_T_STRAT_K = 390.0 * RANKINE_TO_K
_LAPSE_PER_M = 0.703e-5 / FT_TO_M
_GAMMA_R_SI = 1.4 * 1716.3 * FT_TO_M**2 / RANKINE_TO_K  # gamma*R [m^2/(s^2 K)]
_TROPOPAUSE_M = 35000.0 * FT_TO_M


@njit(cache=True)
def atmosphere(altitude_m):
    """On-board atmosphere (S&L): returns (rho [kg/m^3], T [K], speed of sound [m/s]).

    rho = 2.377e-3 (1 - 0.703e-5 h_ft)^4.14 slug/ft^3; T = 519 (1 - 0.703e-5 h_ft) R, 390 R
    from 35000 ft; a = sqrt(1.4 * 1716.3 * T) ft/s.
    """
    tfac = 1.0 - _LAPSE_PER_M * altitude_m
    tfac = max(tfac, 0.05)  # keeps the law defined far outside the envelope
    temp = _T0_K * tfac
    if altitude_m >= _TROPOPAUSE_M:
        temp = _T_STRAT_K
    rho = _RHO0_SI * tfac**4.14
    return rho, temp, math.sqrt(_GAMMA_R_SI * temp)


# ----------------------------------------------------------------------------------------
# On-board F100 engine model (steady thrust map)
# ----------------------------------------------------------------------------------------


@cache
def load_engine() -> np.ndarray:
    """Steady thrust tables of the on-board engine model, [3, 6, 6] read-only array in N:
    index 0 idle, 1 military, 2 maximum; then Mach 0..1 (step 0.2), altitude 0..50000 ft
    (step 10000 ft). From ``autopilot/data/f100_engine.json`` (S&L F100 model, source cited
    in the file)."""
    d = _read_json(ENGINE_DATA_FILE)
    if (d["breakpoints"]["engine_mach"] != [0.0, 0.2, 0.4, 0.6, 0.8, 1.0]
            or d["breakpoints"]["engine_alt_ft"] != [0.0, 10000, 20000, 30000, 40000, 50000]):
        raise ValueError("engine data: unexpected breakpoints")
    arr = np.array([d["tables"][k]["data"] for k in ("THRUST_IDLE", "THRUST_MIL",
                                                      "THRUST_MAX")], dtype=np.float64)
    arr *= LBF_TO_N
    arr.flags.writeable = False
    return arr


@njit(cache=True)
def _table_bilinear(tab, level, mach, altitude_m):
    # S&L THRUST: alt index clamped to 0..4 and Mach index to 0..4, linear extrapolation
    # beyond the end cells. ``tab`` is [mach][alt].
    h = altitude_m / (10000.0 * FT_TO_M)
    i = min(max(int(math.floor(h)), 0), 4)
    dh = h - i
    rm = 5.0 * mach
    m = min(max(int(math.floor(rm)), 0), 4)
    dm = rm - m
    s = tab[level, m, i] * (1.0 - dh) + tab[level, m, i + 1] * dh
    t = tab[level, m + 1, i] * (1.0 - dh) + tab[level, m + 1, i + 1] * dh
    return s + (t - s) * dm


@njit(cache=True)
def thrust_levels(tab, mach, altitude_m):
    """(idle, military, maximum) steady thrust [N] at ``mach``, ``altitude_m``."""
    return (_table_bilinear(tab, 0, mach, altitude_m), _table_bilinear(tab, 1, mach, altitude_m),
            _table_bilinear(tab, 2, mach, altitude_m))


@njit(cache=True)
def thrust_from_power(tab, power_pct, mach, altitude_m):
    """Thrust [N] at engine power level ``power_pct`` [0..100]: idle..mil over 0..50,
    mil..max over 50..100 (S&L THRUST)."""
    tidl, tmil, tmax = thrust_levels(tab, mach, altitude_m)
    if power_pct < 50.0:
        return tidl + (tmil - tidl) * power_pct * 0.02
    return tmil + (tmax - tmil) * (power_pct - 50.0) * 0.02


@njit(cache=True)
def power_from_thrust(tab, thrust_n, mach, altitude_m):
    """Inverse of :func:`thrust_from_power` [percent], clipped to 0..100."""
    tidl, tmil, tmax = thrust_levels(tab, mach, altitude_m)
    if thrust_n < tmil:
        p = 50.0 * (thrust_n - tidl) / max(tmil - tidl, 1.0)
    else:
        p = 50.0 + 50.0 * (thrust_n - tmil) / max(tmax - tmil, 1.0)
    return min(max(p, 0.0), 100.0)


@njit(cache=True)
def tgear(throttle):
    """Commanded power [percent] for throttle lever ``throttle`` [0..1] (S&L TGEAR)."""
    if throttle <= 0.77:
        return 64.94 * throttle
    return 217.38 * throttle - 117.38


@njit(cache=True)
def tgear_inverse(power_pct):
    """Throttle lever [0..1] whose commanded power is ``power_pct`` (inverse of TGEAR)."""
    if power_pct <= 64.94 * 0.77:
        thr = power_pct / 64.94
    else:
        thr = (power_pct + 117.38) / 217.38
    return min(max(thr, 0.0), 1.0)


@njit(cache=True)
def steady_thrust(tab, throttle, mach, altitude_m):
    """Steady thrust [N] the engine settles to at lever ``throttle`` (power = TGEAR)."""
    return thrust_from_power(tab, tgear(throttle), mach, altitude_m)


@njit(cache=True)
def thrust_gain(tab, throttle, mach, altitude_m):
    """Local engine gain C_T = dT_ss/dthrottle [N per unit lever] of the steady map
    (ERRATA, Eq. 25 note), one-sided in the direction of increasing throttle."""
    tidl, tmil, tmax = thrust_levels(tab, mach, altitude_m)
    if throttle < 0.77:
        return (tmil - tidl) * 0.02 * 64.94
    return (tmax - tmil) * 0.02 * 217.38


@njit(cache=True)
def power_rate(power_pct, throttle):
    """Power-lag law of the F100 model, dP/dt [percent/s] (S&L PDOT/RTAU); available to
    the laws as the engine's known dynamics."""
    cpow = tgear(throttle)
    if cpow >= 50.0:
        if power_pct >= 50.0:
            tinv = 5.0
            p2 = cpow
        else:
            p2 = 60.0
            tinv = _rtau(p2 - power_pct)
    else:
        if power_pct >= 50.0:
            tinv = 5.0
            p2 = 40.0
        else:
            p2 = cpow
            tinv = _rtau(p2 - power_pct)
    return tinv * (p2 - power_pct)


@njit(cache=True)
def _rtau(dp):
    if dp <= 25.0:
        return 1.0
    if dp >= 50.0:
        return 0.1
    return 1.9 - 0.036 * dp
