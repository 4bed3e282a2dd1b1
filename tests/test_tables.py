"""Table packing and interpolation: at and between breakpoints, and beyond them."""

from __future__ import annotations

import json
from importlib import resources

import numpy as np
import pytest

from sitl.aero.hifi import TABLES as HIFI_TABLES
from sitl.aero.hifi import hifi_coefficients, load_hifi_tables
from sitl.aero.lofi import TABLES as LOFI_TABLES
from sitl.aero.lofi import load_lofi_tables, lofi_coefficients
from sitl.aero.tables import CLAMP, EXTRAPOLATE, interpolate, pack_tables


def _raw(name):
    return json.loads(resources.files("sitl").joinpath(f"data/{name}").read_text())


def test_every_hifi_table_reproduces_its_data_at_the_breakpoints():
    raw = _raw("nasa_tr1538_hifi_tables.json")
    blob = load_hifi_tables()
    for t, name in enumerate(HIFI_TABLES):
        entry = raw["tables"][name]
        data = np.asarray(entry["data"])
        axes = [raw["breakpoints"][a] for a in entry["axes"]]
        for idx in np.ndindex(*data.shape):
            pt = [axes[d][idx[d]] for d in range(len(idx))] + [0.0] * (3 - len(idx))
            v, out = interpolate(blob, 0, t, pt[0], pt[1], pt[2], CLAMP)
            assert v == pytest.approx(data[idx], rel=1e-14, abs=1e-16) and out == 0.0, (name, idx)


def test_lofi_tables_at_breakpoints_and_midpoints():
    raw = _raw("stevens_lewis_lofi_tables.json")
    blob = load_lofi_tables()
    t = LOFI_TABLES.index("CX")
    cx = np.asarray(raw["tables"]["CX"]["data"])
    alpha = raw["breakpoints"]["alpha_deg"]
    el = raw["breakpoints"]["el_deg"]
    for i in range(len(alpha) - 1):
        for j in range(len(el) - 1):
            v, _ = interpolate(blob, 0, t, alpha[i], el[j], 0.0, EXTRAPOLATE)
            assert v == cx[i, j]
            mid, _ = interpolate(blob, 0, t, 0.5 * (alpha[i] + alpha[i + 1]),
                                 0.5 * (el[j] + el[j + 1]), 0.0, EXTRAPOLATE)
            assert mid == pytest.approx(cx[i:i + 2, j:j + 2].mean(), abs=1e-15)


def test_out_of_range_clamps_or_extrapolates_and_flags():
    blob = pack_tables({"a": [0.0, 1.0, 3.0]}, [(("a",), np.array([1.0, 2.0, 6.0]))])
    assert interpolate(blob, 0, 0, 2.0, 0, 0, CLAMP) == (4.0, 0.0)
    assert interpolate(blob, 0, 0, 5.0, 0, 0, CLAMP) == (6.0, 1.0)
    assert interpolate(blob, 0, 0, -1.0, 0, 0, CLAMP) == (1.0, 1.0)
    assert interpolate(blob, 0, 0, 5.0, 0, 0, EXTRAPOLATE) == (10.0, 1.0)  # slope 2 cell
    assert interpolate(blob, 0, 0, -1.0, 0, 0, EXTRAPOLATE) == (0.0, 1.0)
    # NaN in, NaN out: never a silent number (the plant rejects NaN states before this).
    v, _ = interpolate(blob, 0, 0, float("nan"), 0, 0, CLAMP)
    assert np.isnan(v)


def test_hifi_beyond_alpha_90_is_clamped_and_flagged():
    blob = load_hifi_tables()
    at_edge = hifi_coefficients(blob, 0, 90.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    beyond = hifi_coefficients(blob, 0, 100.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    assert beyond[:6] == at_edge[:6]
    assert beyond[6] == 1.0
    # Alpha 50 lies beyond the LEF tables (ALPHA2 ends at 45): flagged, finite.
    c = hifi_coefficients(blob, 0, 50.0, 5.0, 3.0, 2.0, 1.0, 10.0, 0.01, 0.02, 0.01)
    assert c[6] == 1.0 and np.all(np.isfinite(c[:6]))
    inside = hifi_coefficients(blob, 0, 20.0, 5.0, 3.0, 2.0, 1.0, 10.0, 0.01, 0.02, 0.01)
    assert inside[6] == 0.0


def test_lofi_extrapolates_like_the_book():
    blob = load_lofi_tables()
    # Linear in alpha beyond 45 deg: the second difference across the end cell is zero.
    vals = [lofi_coefficients(blob, 0, a, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)[0]
            for a in (46.0, 48.0, 50.0)]
    assert vals[0] - 2 * vals[1] + vals[2] == pytest.approx(0.0, abs=1e-14)
    assert lofi_coefficients(blob, 0, 50.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)[6] == 1.0
    # Cl and Cn are odd in beta.
    cp = lofi_coefficients(blob, 0, 10.0, 7.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    cm = lofi_coefficients(blob, 0, 10.0, -7.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    assert cp[3] == -cm[3] and cp[5] == -cm[5] and cp[1] == -cm[1]


def test_broken_tables_are_refused():
    with pytest.raises(ValueError, match="strictly increasing"):
        pack_tables({"a": [0.0, 0.0, 1.0]}, [(("a",), np.zeros(3))])
    with pytest.raises(ValueError, match="points"):
        pack_tables({"a": [0.0, 1.0]}, [(("a",), np.zeros(3))])
    with pytest.raises(ValueError, match="non-finite"):
        pack_tables({"a": [0.0, 1.0]}, [(("a",), np.array([0.0, np.nan]))])
