"""sitl.reference.nlplant_xdot against the compiled UMN nlplant.c (HIFI, NASA TP-1538 tables).

The reference numbers in tests/data/nlplant_reference_points.json come from the original C code
(see the fixture's "source" and "how" fields), with dZdQ using delta_Czq_lef.
Tolerance: |ours - ref| <= 1e-9 * max(1, |ref|), elementwise.
"""

from __future__ import annotations

import json
import pathlib

import numpy as np
import pytest

DATA = pathlib.Path(__file__).parent / "data" / "nlplant_reference_points.json"
FIXTURE = json.loads(DATA.read_text())
POINTS = FIXTURE["points"]
RTOL = 1e-9

STATE_NAMES = [
    "north_dot",
    "east_dot",
    "alt_dot",
    "phi_dot",
    "theta_dot",
    "psi_dot",
    "VT_dot",
    "alpha_dot",
    "beta_dot",
    "P_dot",
    "Q_dot",
    "R_dot",
]

# nlplant constants, used only to translate a derivative mismatch into coefficient terms
_M, _S, _B, _CBAR = 636.94, 300.0, 30.0, 11.32
_JX, _JY, _JZ, _JXZ = 9496.0, 55814.0, 63100.0, 982.0


@pytest.fixture(scope="module")
def nlplant_xdot():
    from sitl.reference import nlplant_xdot  # the implementation under test

    return nlplant_xdot


def _implied_coefficient_errors(p: dict, diff: np.ndarray) -> dict[str, float]:
    """Coefficient-total errors that would explain the mismatch (ours - ref) in xdot[6:12].

    Assumes states, thrust and qbar agree; a mismatch in qbar shows up in all six at once.
    """
    x = np.asarray(p["x"], dtype=float)
    vt, a, b = x[6], x[7], x[8]
    dvt, da, db = diff[6], diff[7], diff[8]
    ca, sa, cb, sb = np.cos(a), np.sin(a), np.cos(b), np.sin(b)
    du = dvt * ca * cb - vt * sa * cb * da - vt * ca * sb * db
    dv = dvt * sb + vt * cb * db
    dw = dvt * sa * cb + vt * ca * cb * da - vt * sa * sb * db
    qs = p["qbar"] * _S
    # [Pdot, Rdot] * denom = [[Jz, Jxz], [Jxz, Jx]] @ [L, N]
    denom = _JX * _JZ - _JXZ * _JXZ
    dl, dn = np.linalg.solve(
        np.array([[_JZ, _JXZ], [_JXZ, _JX]]), denom * np.array([diff[9], diff[11]])
    )
    return {
        "Cx_tot": du * _M / qs,
        "Cy_tot": dv * _M / qs,
        "Cz_tot": dw * _M / qs,
        "Cl_tot": dl / (qs * _B),
        "Cm_tot": diff[10] * _JY / (qs * _CBAR),
        "Cn_tot": dn / (qs * _B),
    }


def _describe(i: int, p: dict, ours: np.ndarray, ref: np.ndarray) -> str:
    diff = ours - ref
    allowed = RTOL * np.maximum(1.0, np.abs(ref))
    lines = [
        f"point {i} ({p.get('tag', '')}): x={p['x']}",
        f"  thrust={p['thrust_lbf']!r} el={p['elevator_deg']!r} ail={p['aileron_deg']!r} "
        f"rud={p['rudder_deg']!r} lef={p['lef_deg']!r} xcg={p['xcg']!r} heng={p['heng']!r}",
        f"  {'component':<10} {'ours':>24} {'reference':>24} {'diff':>11} {'allowed':>9}",
    ]
    for k, name in enumerate(STATE_NAMES):
        flag = "  <-- FAIL" if abs(diff[k]) > allowed[k] else ""
        lines.append(
            f"  {name:<10} {ours[k]:>24.16e} {ref[k]:>24.16e} "
            f"{diff[k]:>11.3e} {allowed[k]:>9.1e}{flag}"
        )
    if np.all(np.isfinite(diff)):
        lines.append(
            "  coefficient-total errors implied by xdot[6:12] (ours - ref), vs reference totals:"
        )
        for name, err in _implied_coefficient_errors(p, diff).items():
            lines.append(f"    {name:<7} implied error {err: .3e}   reference {p[name]: .16e}")
    lines.append(f"  reference qbar={p['qbar']!r} mach={p['mach']!r} ps={p['ps']!r}")
    lines.append("  reference table components (see fixture 'components'):")
    lines += [f"    {k} = {v!r}" for k, v in p["components"].items()]
    return "\n".join(lines)


def test_fixture_is_well_formed():
    assert len(POINTS) >= 50
    for p in POINTS:
        assert len(p["x"]) == 12 and len(p["xdot"]) == 12
    assert {p["heng"] for p in POINTS} == {0.0, 160.0}


@pytest.mark.parametrize("i", range(len(POINTS)), ids=[f"p{i:02d}" for i in range(len(POINTS))])
def test_nlplant_xdot_matches_c_reference(nlplant_xdot, i):
    p = POINTS[i]
    x = np.array(p["x"], dtype=float)
    x_before = x.copy()
    ours = np.asarray(
        nlplant_xdot(
            x,
            p["thrust_lbf"],
            p["elevator_deg"],
            p["aileron_deg"],
            p["rudder_deg"],
            p["lef_deg"],
            p["xcg"],
            heng=p["heng"],
        ),
        dtype=float,
    )
    ref = np.array(p["xdot"], dtype=float)
    assert ours.shape == (12,)
    assert np.array_equal(x, x_before), "nlplant_xdot must not modify its input state"
    ok = np.abs(ours - ref) <= RTOL * np.maximum(1.0, np.abs(ref))
    assert ok.all(), _describe(i, p, ours, ref)
