"""Stevens & Lewis low-fidelity F-16 aerodynamics (Aircraft Control and Simulation, App. A).

Data: ``sitl/data/stevens_lewis_lofi_tables.json`` (transcribed from AlexS12/F16SimStevens
@82af9ad ``src/f16_aero.f``, the book's Fortran; variants between sources listed in the file).
Build-up: the book's subroutine F (S&L 3rd ed. Sect. 3.5): CXT, CYT, CZT, ClT, CmT, CnT.
Interpolation: as the book's Fortran, linear with the end cells extended linearly beyond the
breakpoints (alpha -10..45 deg, elevator +-24 deg, beta +-30 deg); the out-of-range flag is
set there. Coefficients are about x_cg_ref = 0.35 c_bar; the plant applies the CG transfer.
"""

from __future__ import annotations

import json
from functools import cache
from importlib import resources

import numpy as np

from autopilot.protocol import jit as nb
from sitl.aero.tables import EXTRAPOLATE, lerp1, lerp2, locate, pack_tables

AXES = ("alpha_deg", "el_deg", "beta_abs_deg", "beta_deg")
A_ALPHA, A_EL, A_BETA_ABS, A_BETA = range(4)

TABLES = ("CX", "CM", "CZ0", "CL", "CN", "DLDA", "DLDR", "DNDA", "DNDR",
          "CXq", "CYr", "CYp", "CZq", "Clr", "Clp", "Cmq", "Cnr", "Cnp")
(T_CX, T_CM, T_CZ0, T_CL, T_CN, T_DLDA, T_DLDR, T_DNDA, T_DNDR,
 T_CXQ, T_CYR, T_CYP, T_CZQ, T_CLR, T_CLP, T_CMQ, T_CNR, T_CNP) = range(len(TABLES))
DAMPING_ORDER = ("CXq", "CYr", "CYp", "CZq", "Clr", "Clp", "Cmq", "Cnr", "Cnp")


def load_lofi_tables() -> np.ndarray:
    """:func:`_load_lofi_tables`'s array, read once per process (a campaign worker builds the
    parameters of every run's plant: ~20 ms of JSON each time otherwise); a fresh copy."""
    return _load_lofi_tables().copy()


@cache
def _load_lofi_tables() -> np.ndarray:
    """Read the packaged S&L data file and pack it in ``TABLES`` order."""
    text = resources.files("sitl").joinpath("data/stevens_lewis_lofi_tables.json").read_text()
    raw = json.loads(text)
    axes = {name: raw["breakpoints"][name] for name in AXES}
    t = raw["tables"]
    tables = []
    for name in TABLES[:9]:
        tables.append((tuple(t[name]["axes"]), np.asarray(t[name]["data"], dtype=float)))
    damp = t["DAMP"]["data"]  # {coefficient name: values over alpha}
    for name in DAMPING_ORDER:
        tables.append((("alpha_deg",), np.asarray(damp[name], dtype=float)))
    return pack_tables(axes, tables)


@nb.njit(cache=True)
def lofi_coefficients(blob, base, alpha_deg, beta_deg, el_deg, ail_deg, rud_deg, p_hat, q_hat,
                      r_hat):
    """Total body-axis coefficients about x_cg_ref = 0.35 c_bar (S&L subroutine F).

    Angles [deg]; ``p_hat = p b / 2V``, ``q_hat = q c_bar / 2V``, ``r_hat = r b / 2V`` [-].
    Returns (CX, CY, CZ, Cl, Cm, Cn, out_of_range).
    """
    ia, fa, oa = locate(blob, base, A_ALPHA, alpha_deg, EXTRAPOLATE)
    ie, fe, oe = locate(blob, base, A_EL, el_deg, EXTRAPOLATE)
    ib, fb, ob = locate(blob, base, A_BETA_ABS, abs(beta_deg), EXTRAPOLATE)
    jb, gb, _ = locate(blob, base, A_BETA, beta_deg, EXTRAPOLATE)
    out = max(max(oa, oe), ob)
    dail = ail_deg / 20.0
    drdr = rud_deg / 30.0
    sign_beta = 1.0 if beta_deg >= 0.0 else -1.0  # Fortran SIGN(1.0, 0.0) = +1

    cxq = lerp1(blob, base, T_CXQ, ia, fa)
    cyr = lerp1(blob, base, T_CYR, ia, fa)
    cyp = lerp1(blob, base, T_CYP, ia, fa)
    czq = lerp1(blob, base, T_CZQ, ia, fa)
    clr = lerp1(blob, base, T_CLR, ia, fa)
    clp = lerp1(blob, base, T_CLP, ia, fa)
    cmq = lerp1(blob, base, T_CMQ, ia, fa)
    cnr = lerp1(blob, base, T_CNR, ia, fa)
    cnp = lerp1(blob, base, T_CNP, ia, fa)

    cxt = lerp2(blob, base, T_CX, ia, fa, ie, fe) + q_hat * cxq
    cyt = -0.02 * beta_deg + 0.021 * dail + 0.086 * drdr + (cyr * r_hat + cyp * p_hat)
    cz = (lerp1(blob, base, T_CZ0, ia, fa) * (1.0 - (beta_deg / 57.3) ** 2)
          - 0.19 * (el_deg / 25.0))
    czt = cz + q_hat * czq
    cl = sign_beta * lerp2(blob, base, T_CL, ia, fa, ib, fb)
    dlda = lerp2(blob, base, T_DLDA, ia, fa, jb, gb)
    dldr = lerp2(blob, base, T_DLDR, ia, fa, jb, gb)
    clt = cl + dlda * dail + dldr * drdr + (clr * r_hat + clp * p_hat)
    cmt = lerp2(blob, base, T_CM, ia, fa, ie, fe) + q_hat * cmq
    cn = sign_beta * lerp2(blob, base, T_CN, ia, fa, ib, fb)
    dnda = lerp2(blob, base, T_DNDA, ia, fa, jb, gb)
    dndr = lerp2(blob, base, T_DNDR, ia, fa, jb, gb)
    cnt = cn + dnda * dail + dndr * drdr + (cnr * r_hat + cnp * p_hat)
    return cxt, cyt, czt, clt, cmt, cnt, out
