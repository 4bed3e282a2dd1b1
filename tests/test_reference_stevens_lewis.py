"""sitl.reference.stevens_lewis_xdot against an independent implementation of the Stevens & Lewis
(3rd ed.) F-16 model (AeroBenchVVPython, tables patched to the project's primary values),
and against the published check case of S&L Table 3.5-2.

Fixture: tests/data/stevens_lewis_reference_points.json (see its "source" and "how" fields).
"""

from __future__ import annotations

import json
import pathlib

import numpy as np
import pytest

DATA = pathlib.Path(__file__).parent / "data" / "stevens_lewis_reference_points.json"
FIXTURE = json.loads(DATA.read_text())
POINTS = FIXTURE["points"]
CHECK = FIXTURE["check_case"]
RTOL = 1e-9
CHECK_RTOL = 5e-7  # the book's printed values are single-precision results, 7 significant digits

STATE_NAMES = [
    "VT_dot",
    "alpha_dot",
    "beta_dot",
    "phi_dot",
    "theta_dot",
    "psi_dot",
    "P_dot",
    "Q_dot",
    "R_dot",
    "north_dot",
    "east_dot",
    "alt_dot",
    "power_dot",
]

# book constants, used only to translate a derivative mismatch into coefficient terms
_RM, _S, _B, _CBAR = 1.57e-3, 300.0, 30.0, 11.32
_C3, _C4, _C7, _C9 = 1.055e-4, 1.642e-6, 1.792e-5, 1.587e-5


@pytest.fixture(scope="module")
def stevens_lewis_xdot():
    from sitl.reference import stevens_lewis_xdot  # the implementation under test

    return stevens_lewis_xdot


def _implied_coefficient_errors(p: dict, diff: np.ndarray) -> dict[str, float]:
    """Coefficient-total errors explaining the mismatch (ours - ref); assumes equal qbar/thrust."""
    x = np.asarray(p["x"], dtype=float)
    vt, a, b = x[0], x[1], x[2]
    dvt, da, db = diff[0], diff[1], diff[2]
    ca, sa, cb, sb = np.cos(a), np.sin(a), np.cos(b), np.sin(b)
    du = dvt * ca * cb - vt * sa * cb * da - vt * ca * sb * db
    dv = dvt * sb + vt * cb * db
    dw = dvt * sa * cb + vt * ca * cb * da - vt * sa * sb * db
    qs = p["qbar"] * _S
    dl, dn = np.linalg.solve(
        np.array([[_C3, _C4], [_C4, _C9]]), np.array([diff[6], diff[8]]) / (qs * _B)
    )
    return {
        "Cx_tot": du / (_RM * qs),
        "Cy_tot": dv / (_RM * qs),
        "Cz_tot": dw / (_RM * qs),
        "Cl_tot": dl,
        "Cm_tot": diff[7] / (qs * _CBAR * _C7),
        "Cn_tot": dn,
    }


def _describe(label: str, p: dict, ours: np.ndarray, ref: np.ndarray, allowed: np.ndarray) -> str:
    diff = ours - ref
    lines = [
        f"{label}: x={p['x']}",
        f"  u={p['u']} xcg={p['xcg']!r}",
        f"  {'component':<10} {'ours':>24} {'reference':>24} {'diff':>11} {'allowed':>9}",
    ]
    for k, name in enumerate(STATE_NAMES):
        flag = "  <-- FAIL" if abs(diff[k]) > allowed[k] else ""
        lines.append(
            f"  {name:<10} {ours[k]:>24.16e} {ref[k]:>24.16e} "
            f"{diff[k]:>11.3e} {allowed[k]:>9.1e}{flag}"
        )
    if "qbar" in p and np.all(np.isfinite(diff)):
        lines.append(
            "  coefficient-total errors implied by the mismatch (ours - ref), vs reference totals:"
        )
        for name, err in _implied_coefficient_errors(p, diff).items():
            lines.append(f"    {name:<7} implied error {err: .3e}   reference {p[name]: .16e}")
        lines.append(
            f"  reference qbar={p['qbar']!r} mach={p['mach']!r} thrust={p['thrust_lbf']!r} "
            f"cpow={p['cpow']!r}  (power_dot -> engine lag/tgear; all forces -> qbar/thrust)"
        )
    return "\n".join(lines)


def _call(fn, p):
    x = np.array(p["x"], dtype=float)
    u = np.array(p["u"], dtype=float)
    x0, u0 = x.copy(), u.copy()
    out = np.asarray(fn(x, u, p["xcg"]), dtype=float)
    assert out.shape == (13,)
    assert np.array_equal(x, x0) and np.array_equal(u, u0), (
        "stevens_lewis_xdot must not modify its inputs"
    )
    return out


def test_fixture_is_well_formed():
    assert len(POINTS) >= 25
    for p in POINTS:
        assert len(p["x"]) == 13 and len(p["u"]) == 4 and len(p["xdot"]) == 13
    # the fixture's implementation itself reproduces the published check case
    np.testing.assert_allclose(
        CHECK["xdot_this_implementation"], CHECK["xdot_published"], rtol=CHECK_RTOL
    )


@pytest.mark.parametrize("i", range(len(POINTS)), ids=[f"p{i:02d}" for i in range(len(POINTS))])
def test_stevens_lewis_xdot_matches_reference(stevens_lewis_xdot, i):
    p = POINTS[i]
    ours = _call(stevens_lewis_xdot, p)
    ref = np.array(p["xdot"], dtype=float)
    allowed = RTOL * np.maximum(1.0, np.abs(ref))
    assert (np.abs(ours - ref) <= allowed).all(), _describe(
        f"point {i} ({p.get('tag', '')})", p, ours, ref, allowed
    )


def test_stevens_lewis_published_check_case(stevens_lewis_xdot):
    """S&L 3rd ed. Table 3.5-2: xcg = 0.4, u = [0.9, 20, -15, -20]."""
    p = {"x": CHECK["x"], "u": CHECK["u"], "xcg": CHECK["xcg"]}
    ours = _call(stevens_lewis_xdot, p)
    ref = np.array(CHECK["xdot_published"], dtype=float)
    allowed = CHECK_RTOL * np.abs(ref)
    assert (np.abs(ours - ref) <= allowed).all(), _describe(
        "S&L Table 3.5-2 check case", p, ours, ref, allowed
    )
