"""The compiled loop's shortcuts are the plain computations bit for bit (issue 12: per-step
speed): the table cell from a guess is the linear scan's, the plant's shared loads give the
derivative and outputs they replace, RK4 in place (with its first derivative given) is
``plant_advance``."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sitl.aero.hifi import AXES as HIFI_AXES
from sitl.aero.tables import CLAMP, EXTRAPOLATE, HEADER, locate
from sitl.plant import (
    C_AERO_BASE,
    DEFAULT_PLANT_DT_S,
    PlantConfig,
    build_params,
    plant_advance,
    plant_advance_in_place_k1,
    plant_loads,
    plant_outputs,
    plant_outputs_from_loads,
    plant_xdot,
    plant_xdot_from_loads,
)
from sitl.state import N_STATE


def _scan(axis: np.ndarray, x: float, mode: int) -> tuple[int, float, float]:
    """The linear scan ``locate`` replaced (the reference)."""
    lo, hi = axis[0], axis[-1]
    out = 0.0
    if x < lo or x > hi:
        out = 1.0
        if mode == CLAMP:
            x = lo if x < lo else hi
    i = 0
    while i < len(axis) - 2 and x >= axis[i + 1]:
        i += 1
    return i, (x - axis[i]) / (axis[i + 1] - axis[i]), out


def _same(a: float, b: float) -> bool:
    return (math.isnan(a) and math.isnan(b)) or (a == b and math.copysign(1, a) ==
                                                 math.copysign(1, b))


@pytest.mark.parametrize("mode", [CLAMP, EXTRAPOLATE])
def test_located_cell_is_the_linear_scans(mode: int) -> None:
    params = build_params()
    base = int(params[C_AERO_BASE])
    max_len = int(params[base + 2])
    rng = np.random.default_rng(12)
    for k in range(len(HIFI_AXES)):
        n = int(params[base + HEADER + len(HIFI_AXES) * max_len + k])
        axis = params[base + HEADER + k * max_len:base + HEADER + k * max_len + n]
        xs = [math.nan, math.inf, -math.inf, 0.0, -0.0, *rng.uniform(-120.0, 120.0, 300)]
        for b in axis:  # on, just below and just above every breakpoint
            xs += [b, math.nextafter(b, -math.inf), math.nextafter(b, math.inf)]
        for x in xs:
            got = locate(params, base, k, float(x), mode)
            want = _scan(axis, float(x), mode)
            assert got[0] == want[0] and _same(got[1], want[1]) and got[2] == want[2], (k, x)


@pytest.mark.parametrize("aero", ["hifi", "lofi"])
def test_shared_loads_and_in_place_rk4_are_the_plant_bit_for_bit(aero: str) -> None:
    params = build_params(PlantConfig(aero=aero))
    rng = np.random.default_rng(1538)
    work = np.empty((5, N_STATE))
    for _ in range(200):
        x = np.zeros(N_STATE)
        x[0:3] = rng.normal(size=3) * 100.0 - np.array([0.0, 0.0, 4000.0])
        x[3:6] = (rng.uniform(80.0, 300.0), rng.normal() * 15.0, rng.normal() * 30.0)
        q = rng.normal(size=4)
        x[6:10] = q / np.linalg.norm(q) * rng.uniform(0.99, 1.01)
        x[10:13] = rng.normal(size=3)
        x[13] = rng.uniform(0.0, 100.0)
        x[14:19] = rng.uniform(-0.4, 0.4, 5)
        u_then = np.array([rng.uniform(0.0, 1.0), *rng.uniform(-0.4, 0.4, 3)])
        u_now = np.array([rng.uniform(-0.1, 1.1), *rng.uniform(-0.5, 0.5, 3)])
        loads = plant_loads(x, u_then, params)  # the controls do not enter the loads
        y = np.empty_like(plant_outputs(x, u_then, params))
        plant_outputs_from_loads(x, params, loads, y)
        assert y.tobytes() == plant_outputs(x, u_then, params).tobytes()
        plant_xdot_from_loads(x, u_now, params, loads, work[0])
        assert work[0].tobytes() == plant_xdot(0.0, x, u_now, params).tobytes()
        want = plant_advance(x, u_now, DEFAULT_PLANT_DT_S, 2, params)
        plant_advance_in_place_k1(x, u_now, DEFAULT_PLANT_DT_S, 2, params, work)
        assert x.tobytes() == want.tobytes()
