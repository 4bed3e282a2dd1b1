"""Turbulence intensities and scale lengths of MIL-F-8785C (and the MIL-HDBK-1797 lengths).

Sources, read for this module:

- MIL-F-8785C, *Flying Qualities of Piloted Airplanes* (1980), 3.7.2.1-3.7.2.3: Fig. 7 (the
  high-altitude intensity sigma against altitude, one curve per probability of exceedance),
  Fig. 10 and 11 (the low-altitude scale lengths and intensities from W20, the wind 20 ft
  above ground), scale lengths 1750 ft above 2000 ft, linear interpolation between 1000 and
  2000 ft.
- JSBSim ``src/models/atmosphere/FGWinds.cpp`` (``POE_Table``, "Figure 7 from p. 49 of
  MIL-F-8785C", the same numbers as ``POE_TABLE_FPS`` below) and ``FGWinds.h``, whose
  documentation table fixes the levels: light = severity 3 with W20 = 15 kt, moderate = 4 with
  30 kt, severe = 6 with 45 kt. That settles the light = row 2 or row 3 question: the seven
  curves of Fig. 7 are 2e-1, 1e-1, 1e-2, 1e-3, 1e-4, 1e-5, 1e-6, so 1e-2 (light) is row 3,
  1e-3 (moderate) row 4 and 1e-5 (severe) row 6.
- MIL-HDBK-1797 (1997), the Dryden form: the same intensities, L_u = 1750 ft and
  L_v = L_w = 875 ft above 2000 ft, L_w = h / 2 and L_v = L_u / 2 below 1000 ft; its spectra
  carry 2 L_v and 2 L_w where MIL-F-8785C carries L_v and L_w, so the two forms describe the
  same random process (``DrydenTurbulence`` doubles the 1797 lengths back).

Between 1000 and 2000 ft each of the six numbers is interpolated linearly in altitude from its
low-altitude value at 1000 ft to its high-altitude value at 2000 ft, as the specification
says. (JSBSim interpolates the intensity towards the table value at the current altitude
rather than at 2000 ft; the two differ by the table's slope over at most 1000 ft.)

Heights are above the ground; the plant's flat earth puts the ground at altitude 0. Like
JSBSim the low-altitude formulas are clipped at 10 ft, where L_w = h would vanish.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from autopilot.protocol import jit as nb
from sitl.units import FT_TO_M, M_TO_FT

KT_TO_MPS = 1852.0 / 3600.0

# MIL-F-8785C Fig. 7: sigma [ft/s] (columns) at altitude [ft]; rows 1..7 are the probability of
# exceedance curves 2e-1, 1e-1, 1e-2, 1e-3, 1e-4, 1e-5, 1e-6 (JSBSim FGWinds POE_Table).
POE_ALTITUDES_FT = np.array(
    [500.0, 1750.0, 3750.0, 7500.0, 15000.0, 25000.0, 35000.0, 45000.0, 55000.0, 65000.0,
     75000.0, 80000.0])  # fmt: skip
POE_TABLE_FPS = np.array([
    [3.2, 2.2, 1.5, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
    [4.2, 3.6, 3.3, 1.6, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
    [6.6, 6.9, 7.4, 6.7, 4.6, 2.7, 0.4, 0.0, 0.0, 0.0, 0.0, 0.0],
    [8.6, 9.6, 10.6, 10.1, 8.0, 6.6, 5.0, 4.2, 2.7, 0.0, 0.0, 0.0],
    [11.8, 13.0, 16.0, 15.1, 11.6, 9.7, 8.1, 8.2, 7.9, 4.9, 3.2, 2.1],
    [15.6, 17.6, 23.0, 23.6, 22.1, 20.0, 16.0, 15.1, 12.1, 7.9, 6.2, 5.1],
    [18.7, 21.5, 28.4, 30.2, 30.7, 31.0, 25.2, 23.1, 17.5, 10.7, 8.4, 7.2],
])  # fmt: skip

LEVELS = ("light", "moderate", "severe")
# Row of POE_TABLE_FPS (1-based as in the spec and JSBSim) and W20 [kt] of each level.
LEVEL_POE_ROW = {"light": 3, "moderate": 4, "severe": 6}
LEVEL_W20_KT = {"light": 15.0, "moderate": 30.0, "severe": 45.0}
MODELS = ("8785c", "1797")

LOW_ALTITUDE_FT = 1000.0
HIGH_ALTITUDE_FT = 2000.0
HIGH_ALTITUDE_LENGTH_FT = 1750.0
MIN_HEIGHT_FT = 10.0


@dataclass(frozen=True)
class TurbulenceIntensity:
    """Dryden intensities and scale lengths in the form of the model that reads them.

    The lengths are the ones the chosen specification states (MIL-HDBK-1797 quotes half the
    MIL-F-8785C L_v and L_w for the same process).
    """

    sigma_u_mps: float
    """RMS of the longitudinal gust velocity u_g [m/s]."""
    sigma_v_mps: float
    """RMS of the lateral gust velocity v_g [m/s]."""
    sigma_w_mps: float
    """RMS of the vertical gust velocity w_g [m/s]."""
    length_u_m: float
    """Scale length L_u [m]."""
    length_v_m: float
    """Scale length L_v [m]."""
    length_w_m: float
    """Scale length L_w [m]."""

    def __post_init__(self) -> None:
        for name in ("sigma_u_mps", "sigma_v_mps", "sigma_w_mps"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0.0):
                raise ValueError(f"turbulence {name} must be finite and >= 0, got {value!r}")
        for name in ("length_u_m", "length_v_m", "length_w_m"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0.0):
                raise ValueError(f"turbulence {name} must be finite and > 0, got {value!r}")


def check_level(level: str) -> int:
    """The 1-based Fig. 7 row of ``level``; a clear error for anything else."""
    if level not in LEVEL_POE_ROW:
        raise ValueError(f"turbulence level must be one of {LEVELS}, got {level!r}")
    return LEVEL_POE_ROW[level]


def check_model(model: str) -> bool:
    """True for the MIL-HDBK-1797 form, False for MIL-F-8785C; a clear error otherwise."""
    if model not in MODELS:
        raise ValueError(f"turbulence model must be one of {MODELS}, got {model!r}")
    return model == "1797"


@nb.njit(cache=True)
def _low_altitude_ft(h_ft, w20_fps, hdbk1797):
    """MIL-F-8785C Fig. 10/11 at ``h_ft``: (sig_u, sig_v, sig_w [ft/s], L_u, L_v, L_w [ft])."""
    f = 0.177 + 0.000823 * h_ft
    sig_w = 0.1 * w20_fps
    sig_u = sig_w / f**0.4
    length_u = h_ft / f**1.2
    if hdbk1797:
        return sig_u, sig_u, sig_w, length_u, 0.5 * length_u, 0.5 * h_ft
    return sig_u, sig_u, sig_w, length_u, length_u, h_ft


@nb.njit(cache=True)
def _interp_table(h_ft, altitudes_ft, values):
    """Linear in altitude between the columns, clamped beyond them (np.interp's rule).

    A loop rather than np.interp: the same numbers, and a fraction of numba's compile time.
    """
    n = altitudes_ft.shape[0]
    if h_ft <= altitudes_ft[0]:
        return values[0]
    if h_ft >= altitudes_ft[n - 1]:
        return values[n - 1]
    i = 1
    while altitudes_ft[i] < h_ft:
        i += 1
    t = (h_ft - altitudes_ft[i - 1]) / (altitudes_ft[i] - altitudes_ft[i - 1])
    return values[i - 1] + t * (values[i] - values[i - 1])


@nb.njit(cache=True)
def _high_altitude_ft(h_ft, poe_row_fps, hdbk1797):
    """Fig. 7 row at ``h_ft`` (clamped to the table) and the lengths above 2000 ft [ft/s, ft]."""
    sig = _interp_table(h_ft, POE_ALTITUDES_FT, poe_row_fps)
    length_vw = 0.5 * HIGH_ALTITUDE_LENGTH_FT if hdbk1797 else HIGH_ALTITUDE_LENGTH_FT
    return sig, sig, sig, HIGH_ALTITUDE_LENGTH_FT, length_vw, length_vw


@nb.njit(cache=True)
def intensity_si(altitude_m, poe_row_fps, w20_fps, hdbk1797):
    """(sig_u, sig_v, sig_w [m/s], L_u, L_v, L_w [m]) of the spec at height ``altitude_m``.

    Low-altitude model up to 1000 ft, Fig. 7 from 2000 ft, linear in between (3.7.2.1-3).
    """
    h_ft = max(altitude_m * M_TO_FT, MIN_HEIGHT_FT)
    if h_ft <= LOW_ALTITUDE_FT:
        lo = _low_altitude_ft(h_ft, w20_fps, hdbk1797)
        return (lo[0] * FT_TO_M, lo[1] * FT_TO_M, lo[2] * FT_TO_M,
                lo[3] * FT_TO_M, lo[4] * FT_TO_M, lo[5] * FT_TO_M)  # fmt: skip
    if h_ft >= HIGH_ALTITUDE_FT:
        hi = _high_altitude_ft(h_ft, poe_row_fps, hdbk1797)
        return (hi[0] * FT_TO_M, hi[1] * FT_TO_M, hi[2] * FT_TO_M,
                hi[3] * FT_TO_M, hi[4] * FT_TO_M, hi[5] * FT_TO_M)  # fmt: skip
    lo = _low_altitude_ft(LOW_ALTITUDE_FT, w20_fps, hdbk1797)
    hi = _high_altitude_ft(HIGH_ALTITUDE_FT, poe_row_fps, hdbk1797)
    t = (h_ft - LOW_ALTITUDE_FT) / (HIGH_ALTITUDE_FT - LOW_ALTITUDE_FT)
    m = FT_TO_M
    return ((lo[0] + t * (hi[0] - lo[0])) * m, (lo[1] + t * (hi[1] - lo[1])) * m,
            (lo[2] + t * (hi[2] - lo[2])) * m, (lo[3] + t * (hi[3] - lo[3])) * m,
            (lo[4] + t * (hi[4] - lo[4])) * m, (lo[5] + t * (hi[5] - lo[5])) * m)  # fmt: skip


def level_tables(level: str) -> tuple[np.ndarray, float]:
    """The Fig. 7 row [ft/s] and W20 [ft/s] of ``level``."""
    row = check_level(level)
    return POE_TABLE_FPS[row - 1].copy(), LEVEL_W20_KT[level] * KT_TO_MPS * M_TO_FT


def milspec_intensity(level: str, altitude_m: float, model: str = "8785c") -> TurbulenceIntensity:
    """Intensities and scale lengths of ``level`` at height ``altitude_m`` [m] above ground.

    ``level`` is light / moderate / severe (probability of exceedance 1e-2 / 1e-3 / 1e-5 of
    MIL-F-8785C Fig. 7 above 2000 ft; W20 = 15 / 30 / 45 kt below 1000 ft); ``model`` picks
    the lengths of MIL-F-8785C (``"8785c"``) or MIL-HDBK-1797 (``"1797"``).
    """
    hdbk1797 = check_model(model)
    if not math.isfinite(altitude_m):
        raise ValueError(f"turbulence altitude_m must be finite, got {altitude_m!r}")
    poe_row_fps, w20_fps = level_tables(level)
    s_u, s_v, s_w, l_u, l_v, l_w = intensity_si(float(altitude_m), poe_row_fps, w20_fps, hdbk1797)
    return TurbulenceIntensity(s_u, s_v, s_w, l_u, l_v, l_w)
