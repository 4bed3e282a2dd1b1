"""F100 engine of Stevens & Lewis (Sect. 3.4 / App. A: TGEAR, PDOT, RTAU, THRUST).

Throttle gearing maps the lever (0..1) to commanded power (0..100 %, military at 50 %); the
power level is a first-order lag whose rate depends on the power change (afterburner light-up
is slower); thrust interpolates the idle, military and maximum tables in altitude and Mach
(tables from ``sitl/data/stevens_lewis_lofi_tables.json``, S&L via AlexS12/F16SimStevens
``src/f16_engine.f``), linearly extended beyond 50,000 ft and Mach 1 as the book's code does.
"""

from __future__ import annotations

import json
from functools import cache
from importlib import resources

import numpy as np

from autopilot.protocol import jit as nb
from sitl.aero.tables import EXTRAPOLATE, lerp2, locate, pack_tables

AXES = ("engine_mach", "engine_alt_ft")
TABLES = ("THRUST_IDLE", "THRUST_MIL", "THRUST_MAX")
T_IDLE, T_MIL, T_MAX = range(3)


def load_engine_tables() -> np.ndarray:
    """:func:`_load_engine_tables`'s array, read once per process (a campaign worker builds the
    parameters of every run's plant: ~20 ms of JSON each time otherwise); a fresh copy."""
    return _load_engine_tables().copy()


@cache
def _load_engine_tables() -> np.ndarray:
    text = resources.files("sitl").joinpath("data/stevens_lewis_lofi_tables.json").read_text()
    raw = json.loads(text)
    axes = {name: raw["breakpoints"][name] for name in AXES}
    tables = [(tuple(raw["tables"][n]["axes"]), np.asarray(raw["tables"][n]["data"], float))
              for n in TABLES]
    return pack_tables(axes, tables)


@nb.njit(cache=True)
def tgear(throttle):
    """Commanded power [%] for a throttle lever position [0..1] (S&L TGEAR)."""
    if throttle <= 0.77:
        return 64.94 * throttle
    return 217.38 * throttle - 117.38


@nb.njit(cache=True)
def rtau(dp):
    """Reciprocal time constant [1/s] of the power lag for a power change dp [%] (S&L RTAU)."""
    if dp <= 25.0:
        return 1.0
    if dp >= 50.0:
        return 0.1
    return 1.9 - 0.036 * dp


@nb.njit(cache=True)
def power_rate(power, commanded_power):
    """d(power)/dt [%/s] (S&L PDOT)."""
    if commanded_power >= 50.0:
        if power >= 50.0:
            target = commanded_power
            inv_tau = 5.0
        else:
            target = 60.0
            inv_tau = rtau(target - power)
    else:
        if power >= 50.0:
            target = 40.0
            inv_tau = 5.0
        else:
            target = commanded_power
            inv_tau = rtau(target - power)
    return inv_tau * (target - power)


@nb.njit(cache=True)
def thrust_lbf(blob, base, power, alt_ft, mach):
    """Thrust [lbf] at power level [%], altitude [ft] and Mach (S&L THRUST)."""
    im, fm, _ = locate(blob, base, 0, mach, EXTRAPOLATE)
    ih, fh, _ = locate(blob, base, 1, alt_ft, EXTRAPOLATE)
    t_mil = lerp2(blob, base, T_MIL, im, fm, ih, fh)
    if power < 50.0:
        t_idle = lerp2(blob, base, T_IDLE, im, fm, ih, fh)
        return t_idle + (t_mil - t_idle) * power * 0.02
    t_max = lerp2(blob, base, T_MAX, im, fm, ih, fh)
    return t_mil + (t_max - t_mil) * (power - 50.0) * 0.02
