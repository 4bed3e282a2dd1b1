"""Atmosphere and air data as Stevens & Lewis (subroutine ADC) and nlplant (atmos) compute them.

rho = 2.377e-3 (1 - 0.703e-5 h)^4.14 slug/ft^3, T = 519 (1 - 0.703e-5 h) R (390 R from
35,000 ft), a = sqrt(1.4 * 1716.3 * T), ps = 1715 rho T. The law is the book's fit of the
1976 standard atmosphere to about 100,000 ft; the plant clamps its altitude input to
``ALTITUDE_MIN_FT..ALTITUDE_MAX_FT`` (and flags it) because the density fit turns complex
above about 142,000 ft.
"""

from __future__ import annotations

import math

from autopilot.protocol import jit as nb
from sitl.units import FT_TO_M, LBF_FT2_TO_PA, M_TO_FT, SLUG_FT3_TO_KG_M3

ALTITUDE_MIN_FT = -2000.0
ALTITUDE_MAX_FT = 100000.0
RANKINE_TO_KELVIN = 5.0 / 9.0


@nb.njit(cache=True)
def adc_ft(alt_ft, vt_fps):
    """Book units: returns (mach, qbar [lbf/ft^2], ps [lbf/ft^2], rho [slug/ft^3], T [R])."""
    tfac = 1.0 - 0.703e-5 * alt_ft
    temp = 390.0 if alt_ft >= 35000.0 else 519.0 * tfac
    rho = 2.377e-3 * tfac**4.14
    mach = vt_fps / math.sqrt(1.4 * 1716.3 * temp)
    qbar = 0.5 * rho * vt_fps * vt_fps
    ps = 1715.0 * rho * temp
    return mach, qbar, ps, rho, temp


@nb.njit(cache=True)
def air_data(altitude_m, airspeed_mps):
    """SI air data: (mach, qbar [Pa], static pressure [Pa], density [kg/m^3], T [K], flag).

    ``flag`` is 1.0 when the altitude was outside the clamped range of the fit.
    """
    alt_ft = altitude_m * M_TO_FT
    flag = 0.0
    if alt_ft < ALTITUDE_MIN_FT or alt_ft > ALTITUDE_MAX_FT:
        flag = 1.0
        alt_ft = min(max(alt_ft, ALTITUDE_MIN_FT), ALTITUDE_MAX_FT)
    mach, qbar, ps, rho, temp = adc_ft(alt_ft, airspeed_mps * M_TO_FT)
    return (mach, qbar * LBF_FT2_TO_PA, ps * LBF_FT2_TO_PA, rho * SLUG_FT3_TO_KG_M3,
            temp * RANKINE_TO_KELVIN, flag)


def speed_of_sound_mps(altitude_m: float) -> float:
    """Speed of sound of the same law [m/s]."""
    mach, _, _, _, _, _ = air_data(altitude_m, 1.0)
    return 1.0 / mach


__all__ = ["adc_ft", "air_data", "speed_of_sound_mps", "FT_TO_M"]
