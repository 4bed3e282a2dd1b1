"""NASA TP-1538 high-fidelity F-16 aerodynamics, built up exactly as UMN nlplant.c does.

Data: ``sitl/data/nasa_tr1538_hifi_tables.json`` (the 44 nlplant ``.dat`` tables, transcribed
from WindLX/pyf16@babc245 ``f16_model/data``; see ``../shared/f16-data/README.md``).
Build-up: nlplant.c "Compute Cx_tot ... Cl_tot" (NASA TP-1538 pp. 37-40), with one fix: the
pitch-rate damping of C_Z uses ``delta_Czq_lef`` (the distributed nlplant uses
``delta_Cz_lef`` there, an evident slip). Coefficients are returned about the reference CG
(0.35 c_bar); the plant applies the CG transfer, common to both models.

Outside the breakpoints (alpha -20..90 deg, the LEF tables only to 45 deg; beta +-30 deg;
elevator +-25 deg) the inputs are clamped to the table edge and the out-of-range flag is set
(nlplant aborts there).
"""

from __future__ import annotations

import json
from functools import cache
from importlib import resources

import numpy as np

from autopilot.protocol import jit as nb
from sitl.aero.tables import (
    CLAMP,
    axis_len,
    lerp1_at,
    lerp2_at,
    lerp3_at,
    locate,
    pack_tables,
    table_start,
)

AXES = ("ALPHA1", "ALPHA2", "BETA1", "DH1", "DH2")
A_ALPHA1, A_ALPHA2, A_BETA1, A_DH1, A_DH2 = range(5)

TABLES = (
    "Cx", "Cz", "Cm", "Cy", "Cn", "Cl",
    "Cx_lef", "Cz_lef", "Cm_lef", "Cy_lef", "Cn_lef", "Cl_lef",
    "CXq", "CZq", "CMq", "CYp", "CYr", "CNr", "CNp", "CLp", "CLr",
    "delta_CXq_lef", "delta_CYr_lef", "delta_CYp_lef", "delta_CZq_lef", "delta_CLr_lef",
    "delta_CLp_lef", "delta_CMq_lef", "delta_CNr_lef", "delta_CNp_lef",
    "Cy_r30", "Cn_r30", "Cl_r30",
    "Cy_a20", "Cy_a20_lef", "Cn_a20", "Cn_a20_lef", "Cl_a20", "Cl_a20_lef",
    "delta_CNbeta", "delta_CLbeta", "delta_Cm", "eta_el",
)  # fmt: skip
(
    T_CX, T_CZ, T_CM, T_CY, T_CN, T_CL,
    T_CX_LEF, T_CZ_LEF, T_CM_LEF, T_CY_LEF, T_CN_LEF, T_CL_LEF,
    T_CXQ, T_CZQ, T_CMQ, T_CYP, T_CYR, T_CNR, T_CNP, T_CLP, T_CLR,
    T_DCXQ_LEF, T_DCYR_LEF, T_DCYP_LEF, T_DCZQ_LEF, T_DCLR_LEF,
    T_DCLP_LEF, T_DCMQ_LEF, T_DCNR_LEF, T_DCNP_LEF,
    T_CY_R30, T_CN_R30, T_CL_R30,
    T_CY_A20, T_CY_A20_LEF, T_CN_A20, T_CN_A20_LEF, T_CL_A20, T_CL_A20_LEF,
    T_DCNBETA, T_DCLBETA, T_DCM, T_ETA_EL,
) = range(len(TABLES))  # fmt: skip


_A1B = ("ALPHA1", "BETA1")
_A2B = ("ALPHA2", "BETA1")
TABLE_AXES = (
    (*_A1B, "DH1"), (*_A1B, "DH1"), (*_A1B, "DH1"), _A1B, (*_A1B, "DH2"), (*_A1B, "DH2"),
    _A2B, _A2B, _A2B, _A2B, _A2B, _A2B,
    *((("ALPHA1",),) * 9), *((("ALPHA2",),) * 9),
    _A1B, _A1B, _A1B,
    _A1B, _A2B, _A1B, _A2B, _A1B, _A2B,
    ("ALPHA1",), ("ALPHA1",), ("ALPHA1",), ("DH1",),
)  # fmt: skip
"""The axes of each table of ``TABLES``, as ``hifi_coefficients`` indexes them (tables of the
same axes share their interpolation cell); the data file must agree."""


def load_hifi_tables() -> np.ndarray:
    """:func:`_load_hifi_tables`'s array, read once per process (a campaign worker builds the
    parameters of every run's plant: ~20 ms of JSON each time otherwise); a fresh copy."""
    return _load_hifi_tables().copy()


@cache
def _load_hifi_tables() -> np.ndarray:
    """Read the packaged TP-1538 data file and pack it in ``TABLES`` order."""
    text = resources.files("sitl").joinpath("data/nasa_tr1538_hifi_tables.json").read_text()
    raw = json.loads(text)
    axes = {name: raw["breakpoints"][name] for name in AXES}
    tables: list[tuple[tuple[str, ...], np.ndarray]] = []
    for name in TABLES:
        entry = raw["tables"][name]
        values = np.asarray(entry["data"], dtype=float)
        if list(values.shape) != list(entry["shape"]):
            raise ValueError(f"hifi table {name}: shape {values.shape} != {entry['shape']}")
        if tuple(entry["axes"]) != TABLE_AXES[len(tables)]:
            raise ValueError(f"hifi table {name}: axes {entry['axes']}, the build-up expects "
                             f"{list(TABLE_AXES[len(tables)])}")
        tables.append((tuple(entry["axes"]), values))
    return pack_tables(axes, tables)


@nb.njit(cache=True)
def hifi_coefficients(blob, base, alpha_deg, beta_deg, el_deg, ail_deg, rud_deg, lef_deg,
                      p_hat, q_hat, r_hat):
    """Total body-axis coefficients about x_cg_ref = 0.35 c_bar.

    ``blob[base:]`` holds the tables packed by ``load_hifi_tables``. Angles [deg];
    ``p_hat = p b / 2V``, ``q_hat = q c_bar / 2V``, ``r_hat = r b / 2V`` [-].
    Returns (CX, CY, CZ, Cl, Cm, Cn, out_of_range).
    """
    ia, fa, oa = locate(blob, base, A_ALPHA1, alpha_deg, CLAMP)
    ja, ga, ol = locate(blob, base, A_ALPHA2, alpha_deg, CLAMP)
    ib, fb, ob = locate(blob, base, A_BETA1, beta_deg, CLAMP)
    ie, fe, oe = locate(blob, base, A_DH1, el_deg, CLAMP)
    ie2, fe2, oe2 = locate(blob, base, A_DH2, el_deg, CLAMP)
    # Elevator 0 deg lies on a breakpoint of both DH axes (index 2 of DH1, 1 of DH2).
    i0, f0, _ = locate(blob, base, A_DH1, 0.0, CLAMP)
    i02, f02, _ = locate(blob, base, A_DH2, 0.0, CLAMP)
    # The LEF tables end at 45 deg alpha: above it they are held at their edge and flagged.
    out = max(max(max(oa, ol), ob), max(oe, oe2))

    dail = ail_deg / 21.5
    drud = rud_deg / 30.0
    dlef = 1.0 - lef_deg / 25.0

    # The interpolation cells, shared by the tables of the same axes (TABLE_AXES): the index
    # of the cell's first value from a table's start, as lerp1/2/3 compute it.
    nb1 = axis_len(blob, base, A_BETA1)
    nd1 = axis_len(blob, base, A_DH1)
    nd2 = axis_len(blob, base, A_DH2)
    ab = ia * nb1 + ib  # (ALPHA1, BETA1)
    lb = ja * nb1 + ib  # (ALPHA2, BETA1)
    abe = ab * nd1 + ie  # (ALPHA1, BETA1, DH1)
    abe2 = ab * nd2 + ie2  # (ALPHA1, BETA1, DH2)
    ab0 = ab * nd1 + i0  # elevator 0 on DH1
    ab02 = ab * nd2 + i02  # elevator 0 on DH2

    # hifi_C
    cx = lerp3_at(blob, table_start(blob, base, T_CX) + abe, nb1, nd1, fa, fb, fe)
    cz = lerp3_at(blob, table_start(blob, base, T_CZ) + abe, nb1, nd1, fa, fb, fe)
    cm = lerp3_at(blob, table_start(blob, base, T_CM) + abe, nb1, nd1, fa, fb, fe)
    cy = lerp2_at(blob, table_start(blob, base, T_CY) + ab, nb1, fa, fb)
    cn = lerp3_at(blob, table_start(blob, base, T_CN) + abe2, nb1, nd2, fa, fb, fe2)
    cl = lerp3_at(blob, table_start(blob, base, T_CL) + abe2, nb1, nd2, fa, fb, fe2)
    # The basic tables at elevator 0, used by the increments below.
    cx0 = lerp3_at(blob, table_start(blob, base, T_CX) + ab0, nb1, nd1, fa, fb, f0)
    cz0 = lerp3_at(blob, table_start(blob, base, T_CZ) + ab0, nb1, nd1, fa, fb, f0)
    cm0 = lerp3_at(blob, table_start(blob, base, T_CM) + ab0, nb1, nd1, fa, fb, f0)
    cn0 = lerp3_at(blob, table_start(blob, base, T_CN) + ab02, nb1, nd2, fa, fb, f02)
    cl0 = lerp3_at(blob, table_start(blob, base, T_CL) + ab02, nb1, nd2, fa, fb, f02)

    # hifi_damping
    cxq = lerp1_at(blob, table_start(blob, base, T_CXQ) + ia, fa)
    cyr = lerp1_at(blob, table_start(blob, base, T_CYR) + ia, fa)
    cyp = lerp1_at(blob, table_start(blob, base, T_CYP) + ia, fa)
    czq = lerp1_at(blob, table_start(blob, base, T_CZQ) + ia, fa)
    clr = lerp1_at(blob, table_start(blob, base, T_CLR) + ia, fa)
    clp = lerp1_at(blob, table_start(blob, base, T_CLP) + ia, fa)
    cmq = lerp1_at(blob, table_start(blob, base, T_CMQ) + ia, fa)
    cnr = lerp1_at(blob, table_start(blob, base, T_CNR) + ia, fa)
    cnp = lerp1_at(blob, table_start(blob, base, T_CNP) + ia, fa)

    # hifi_C_lef: the LEF tables minus the basic ones at elevator 0.
    cy_lef = lerp2_at(blob, table_start(blob, base, T_CY_LEF) + lb, nb1, ga, fb)
    cn_lef = lerp2_at(blob, table_start(blob, base, T_CN_LEF) + lb, nb1, ga, fb)
    cl_lef = lerp2_at(blob, table_start(blob, base, T_CL_LEF) + lb, nb1, ga, fb)
    d_cx_lef = lerp2_at(blob, table_start(blob, base, T_CX_LEF) + lb, nb1, ga, fb) - cx0
    d_cz_lef = lerp2_at(blob, table_start(blob, base, T_CZ_LEF) + lb, nb1, ga, fb) - cz0
    d_cm_lef = lerp2_at(blob, table_start(blob, base, T_CM_LEF) + lb, nb1, ga, fb) - cm0
    d_cy_lef = cy_lef - cy
    d_cn_lef = cn_lef - cn0
    d_cl_lef = cl_lef - cl0

    # hifi_damping_lef
    d_cxq_lef = lerp1_at(blob, table_start(blob, base, T_DCXQ_LEF) + ja, ga)
    d_cyr_lef = lerp1_at(blob, table_start(blob, base, T_DCYR_LEF) + ja, ga)
    d_cyp_lef = lerp1_at(blob, table_start(blob, base, T_DCYP_LEF) + ja, ga)
    d_czq_lef = lerp1_at(blob, table_start(blob, base, T_DCZQ_LEF) + ja, ga)
    d_clr_lef = lerp1_at(blob, table_start(blob, base, T_DCLR_LEF) + ja, ga)
    d_clp_lef = lerp1_at(blob, table_start(blob, base, T_DCLP_LEF) + ja, ga)
    d_cmq_lef = lerp1_at(blob, table_start(blob, base, T_DCMQ_LEF) + ja, ga)
    d_cnr_lef = lerp1_at(blob, table_start(blob, base, T_DCNR_LEF) + ja, ga)
    d_cnp_lef = lerp1_at(blob, table_start(blob, base, T_DCNP_LEF) + ja, ga)

    # hifi_rudder
    d_cy_r30 = lerp2_at(blob, table_start(blob, base, T_CY_R30) + ab, nb1, fa, fb) - cy
    d_cn_r30 = lerp2_at(blob, table_start(blob, base, T_CN_R30) + ab, nb1, fa, fb) - cn0
    d_cl_r30 = lerp2_at(blob, table_start(blob, base, T_CL_R30) + ab, nb1, fa, fb) - cl0

    # hifi_ailerons
    d_cy_a20 = lerp2_at(blob, table_start(blob, base, T_CY_A20) + ab, nb1, fa, fb) - cy
    d_cy_a20_lef = (lerp2_at(blob, table_start(blob, base, T_CY_A20_LEF) + lb, nb1, ga, fb)
                    - cy_lef - d_cy_a20)
    d_cn_a20 = lerp2_at(blob, table_start(blob, base, T_CN_A20) + ab, nb1, fa, fb) - cn0
    d_cn_a20_lef = (lerp2_at(blob, table_start(blob, base, T_CN_A20_LEF) + lb, nb1, ga, fb)
                    - cn_lef - d_cn_a20)
    d_cl_a20 = lerp2_at(blob, table_start(blob, base, T_CL_A20) + ab, nb1, fa, fb) - cl0
    d_cl_a20_lef = (lerp2_at(blob, table_start(blob, base, T_CL_A20_LEF) + lb, nb1, ga, fb)
                    - cl_lef - d_cl_a20)

    # hifi_other_coeffs (deep-stall delta_Cm_ds = 0, as nlplant)
    d_cnbeta = lerp1_at(blob, table_start(blob, base, T_DCNBETA) + ia, fa)
    d_clbeta = lerp1_at(blob, table_start(blob, base, T_DCLBETA) + ia, fa)
    d_cm = lerp1_at(blob, table_start(blob, base, T_DCM) + ia, fa)
    eta_el = lerp1_at(blob, table_start(blob, base, T_ETA_EL) + ie, fe)

    # Totals (nlplant.c; TP-1538 pp. 37-40).
    cx_tot = cx + d_cx_lef * dlef + (cxq + d_cxq_lef * dlef) * q_hat
    cz_tot = cz + d_cz_lef * dlef + (czq + d_czq_lef * dlef) * q_hat
    cm_tot = cm * eta_el + d_cm_lef * dlef + (cmq + d_cmq_lef * dlef) * q_hat + d_cm
    cy_tot = (cy + d_cy_lef * dlef + (d_cy_a20 + d_cy_a20_lef * dlef) * dail + d_cy_r30 * drud
              + (cyr + d_cyr_lef * dlef) * r_hat + (cyp + d_cyp_lef * dlef) * p_hat)
    cn_tot = (cn + d_cn_lef * dlef + (d_cn_a20 + d_cn_a20_lef * dlef) * dail + d_cn_r30 * drud
              + (cnr + d_cnr_lef * dlef) * r_hat + (cnp + d_cnp_lef * dlef) * p_hat
              + d_cnbeta * beta_deg)
    cl_tot = (cl + d_cl_lef * dlef + (d_cl_a20 + d_cl_a20_lef * dlef) * dail + d_cl_r30 * drud
              + (clr + d_clr_lef * dlef) * r_hat + (clp + d_clp_lef * dlef) * p_hat
              + d_clbeta * beta_deg)
    return cx_tot, cy_tot, cz_tot, cl_tot, cm_tot, cn_tot, out
