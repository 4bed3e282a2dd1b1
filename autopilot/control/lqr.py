"""Gain-scheduled PI-LQR (LQ servo) on alpha, beta, phi: the gain-scheduling baseline.

The design (:mod:`autopilot.control.lqr_design`, run offline) linearises the ON-BOARD Morelli
model (not the plant) at level trims on a grid of altitude x airspeed,

    dx_dot = A dx + B du,    x = [alpha, beta, phi, p, q, r],  u = [de, da, dr],

(airspeed, density, thrust and theta frozen at the trim, as the backstepping design freezes
them, Assumption 2), augments it with the integrators ``xi_dot = x1 - x1d`` and solves the
discrete Riccati equation at the control rate for ``u = -K [dx; xi]`` (``K = [Kx, Ki]``).

In flight (this module, compiled) the table is interpolated at the present altitude and
dynamic pressure (:func:`lqr_schedule`) and the law is the LQ servo with the command-
generator feed-forward of the linear model (Franklin, Powell & Emami-Naeini, Sect. 7.9 /
Stevens, Lewis & Johnson 2016, Sect. 5.7 "command generator tracker"): from the prefiltered
reference ``(x1d, x1d_dot, x1d_ddot)`` (the same prefilters and hedge as every law)

    x2r     = A12^-1 (x1d_dot - A11 (x1d - x1*))              rates that move x1 along x1d
    x2r_dot = A12^-1 (x1d_ddot - A11 x1d_dot)
    u_ff    = u* + B2^-1 (x2r_dot - A21 (x1d - x1*) - A22 x2r)
    u       = u_ff - Kx [x1 - x1d; x2 - x2r] - Ki xi

(the elevator's small direct lift ``B1`` is left out of the feed-forward; the integrators take
up what the linear model gets wrong, including the on-board model's own error against the
aircraft). Nothing nonlinear is inverted in flight: that is the difference from NDI and
backstepping.

The flattened table (:func:`load_lqr_table`) travels at the end of the parameter array
(``ControlParams.to_array`` appends it when ``ctrl_law == 1``): ``[n_h, n_v, h grid [m],
V grid [m/s], blocks]`` with one block of ``LQR_BLOCK`` values per grid point (altitude
major), laid out by the ``B_*`` offsets below.
"""

from __future__ import annotations

import json
from functools import cache
from importlib import resources

import numpy as np

from autopilot.control.backstepping import solve3
from autopilot.protocol.jit import njit

LQR_DATA_FILE = "lqr_gains.json"
"""The design's output in ``autopilot/data`` (written by ``python -m
autopilot.control.lqr_design``)."""

# Block layout of one grid point.
B_QBAR = 0  # dynamic pressure of the trim [Pa]
B_X1 = 1  # 1..3 trim alpha, beta, phi [rad]
B_U = 4  # 4..6 trim elevator, aileron, rudder [rad]
B_A = 7  # 7..42 A (6x6, row major) [1/s]
B_B = 43  # 43..60 B (6x3, row major)
B_K = 61  # 61..87 K (3x9, row major): [Kx (3x6), Ki (3x3)]
LQR_BLOCK = 88


def flatten_table(altitudes_m: list[float], airspeeds_mps: list[float],
                  blocks: list[list[float]]) -> np.ndarray:
    """The flat table of the kernels from the grid and the per-point blocks (altitude major)."""
    n_h, n_v = len(altitudes_m), len(airspeeds_mps)
    if len(blocks) != n_h * n_v or any(len(b) != LQR_BLOCK for b in blocks):
        raise ValueError("LQR table: one block of LQR_BLOCK values per grid point expected")
    if n_h < 2 or n_v < 2:
        raise ValueError("LQR table: at least a 2 x 2 grid expected")
    flat = [float(n_h), float(n_v), *map(float, altitudes_m), *map(float, airspeeds_mps)]
    for b in blocks:
        flat.extend(float(v) for v in b)
    arr = np.array(flat, dtype=np.float64)
    if not np.all(np.isfinite(arr)):
        raise ValueError("LQR table: non-finite entries")
    return arr


@cache
def load_lqr_table() -> np.ndarray:
    """The LQR gain table as a flat read-only float64 array (read once per process from
    ``autopilot/data/lqr_gains.json``; nothing is read at import)."""
    with resources.files("autopilot").joinpath("data", LQR_DATA_FILE).open(
            "r", encoding="utf-8") as f:
        data = json.load(f)
    arr = flatten_table(data["altitudes_m"], data["airspeeds_mps"], data["blocks"])
    arr.flags.writeable = False
    return arr


@njit(cache=True)
def _bracket(grid, x):
    """Index ``i`` and weight ``w`` with ``x ~ (1 - w) grid[i] + w grid[i+1]``, clamped."""
    n = grid.size
    if x <= grid[0]:
        return 0, 0.0
    if x >= grid[n - 1]:
        return n - 2, 1.0
    i = 0
    while i < n - 2 and x > grid[i + 1]:
        i += 1
    return i, (x - grid[i]) / (grid[i + 1] - grid[i])


@njit(cache=True)
def lqr_schedule(table, altitude_m, qbar_pa):
    """The block (``LQR_BLOCK``,) interpolated at ``altitude_m`` [m] (linear between the
    altitude rows) and dynamic pressure ``qbar_pa`` [Pa] (linear along each row's trims),
    clamped to the grid. ``table`` is the flat table (:func:`load_lqr_table`)."""
    n_h = int(table[0])
    n_v = int(table[1])
    hs = table[2:2 + n_h]
    base = 2 + n_h + n_v
    ih, wh = _bracket(hs, altitude_m)
    out = np.zeros(LQR_BLOCK)
    for row, wr in ((ih, 1.0 - wh), (ih + 1, wh)):
        if wr == 0.0:
            continue
        q = np.empty(n_v)
        for j in range(n_v):
            q[j] = table[base + (row * n_v + j) * LQR_BLOCK + B_QBAR]
        jv, wv = _bracket(q, qbar_pa)
        a0 = base + (row * n_v + jv) * LQR_BLOCK
        a1 = a0 + LQR_BLOCK
        for k in range(LQR_BLOCK):
            out[k] += wr * ((1.0 - wv) * table[a0 + k] + wv * table[a1 + k])
    return out


@njit(cache=True)
def _mat3(blk, start, ncols, r0, c0):
    """The 3x3 sub-matrix at rows r0.., columns c0.. of the row-major matrix at ``start``."""
    m = np.empty((3, 3))
    for i in range(3):
        for j in range(3):
            m[i, j] = blk[start + (r0 + i) * ncols + c0 + j]
    return m


@njit(cache=True)
def _mv(m, v):
    """``m @ v`` for 3x3 ``m`` (plain loops: no BLAS call for a 3-vector)."""
    out = np.empty(3)
    for i in range(3):
        out[i] = m[i, 0] * v[0] + m[i, 1] * v[1] + m[i, 2] * v[2]
    return out


@njit(cache=True)
def lqr_law(blk, x1, x2, x1d, x1d_dot, x1d_ddot, xi):
    """The PI-LQR servo at the scheduled block ``blk`` (:func:`lqr_schedule`).

    ``x1 = [alpha, beta, phi]`` [rad], ``x2 = [p, q, r]`` [rad/s], the prefiltered reference
    and its derivatives, integrators ``xi`` [rad s]. Returns ``(u, u_noint, ki, z1, z2,
    x2r)``: the surface command [rad], the same without the integral term (for the bumpless
    hand-over), ``Ki`` (3, 3), the errors ``x1 - x1d`` and ``x2 - x2r`` and the rate
    reference ``x2r`` [rad/s].
    """
    a11 = _mat3(blk, B_A, 6, 0, 0)
    a12 = _mat3(blk, B_A, 6, 0, 3)
    a21 = _mat3(blk, B_A, 6, 3, 0)
    a22 = _mat3(blk, B_A, 6, 3, 3)
    b2 = _mat3(blk, B_B, 3, 3, 0)
    kx1 = _mat3(blk, B_K, 9, 0, 0)
    kx2 = _mat3(blk, B_K, 9, 0, 3)
    ki = _mat3(blk, B_K, 9, 0, 6)
    dx1d = np.empty(3)
    for i in range(3):
        dx1d[i] = x1d[i] - blk[B_X1 + i]
    x2r = solve3(a12, x1d_dot - _mv(a11, dx1d))
    x2r_dot = solve3(a12, x1d_ddot - _mv(a11, x1d_dot))
    du_ff = solve3(b2, x2r_dot - _mv(a21, dx1d) - _mv(a22, x2r))
    z1 = x1 - x1d
    z2 = x2 - x2r
    fb = _mv(kx1, z1) + _mv(kx2, z2)
    u_noint = np.empty(3)
    for i in range(3):
        u_noint[i] = blk[B_U + i] + du_ff[i] - fb[i]
    u = u_noint - _mv(ki, xi)
    return u, u_noint, ki, z1, z2, x2r
