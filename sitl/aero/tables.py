"""Packed lookup tables and multilinear interpolation, compiled with numba.

A set of tables is packed into one flat float64 vector (a "blob") so that the compiled plant
takes a single parameter array (cheap to dispatch, usable in parallel loops, cacheable).
Blob layout from its start ``base``: a header [n_axes, n_tables, max_len], the axes
(n_axes x max_len, padded), the axis lengths, one meta row per table [ndim, data offset,
axis id 0, 1, 2], then the data of every table flattened in C order (first axis slowest).
Integers are stored exactly as floats (all are far below 2**53).

Interpolation is multilinear (the same as nlplant's mexndinterp ``interpn`` inside the
breakpoints). Outside the breakpoints two behaviours are offered, chosen per model:
``CLAMP`` holds the edge value (nlplant aborts instead; the plant keeps flying and raises the
out-of-range flag) and ``EXTRAPOLATE`` extends the end cell linearly, exactly as the Stevens &
Lewis Fortran does (cell index clamped, fraction not). Both report whether the point was out of
range so the plant can flag it.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np

from autopilot.protocol import jit as nb

CLAMP = 0
EXTRAPOLATE = 1
HEADER = 3
META_WIDTH = 5


def pack_tables(
    axes: Mapping[str, Sequence[float]],
    tables: Sequence[tuple[Sequence[str], np.ndarray]],
) -> np.ndarray:
    """Pack ``tables`` (axis names, n-d array) in the given order into one blob.

    Raises ValueError when a table's shape does not match its axes, an axis is not strictly
    increasing or a value is not finite (a broken data file must fail loudly).
    """
    axis_names = tuple(axes)
    n_axes = len(axis_names)
    max_len = max(len(a) for a in axes.values())
    ax_arr = np.zeros((n_axes, max_len))
    ax_len = np.zeros(n_axes)
    for k, name in enumerate(axis_names):
        a = np.asarray(axes[name], dtype=float)
        if a.ndim != 1 or len(a) < 2 or not np.all(np.diff(a) > 0):
            raise ValueError(f"axis {name!r} must be strictly increasing with >= 2 points")
        ax_arr[k, : len(a)] = a
        ax_len[k] = len(a)
    meta = np.zeros((len(tables), META_WIDTH))
    data_start = HEADER + ax_arr.size + n_axes + meta.size
    chunks = []
    offset = data_start
    for t, (names, values) in enumerate(tables):
        v = np.asarray(values, dtype=float)
        if v.ndim != len(names) or not 1 <= v.ndim <= 3:
            raise ValueError(f"table {t}: {v.ndim} dimensions for axes {names}")
        for d, name in enumerate(names):
            k = axis_names.index(name)
            if v.shape[d] != ax_len[k]:
                raise ValueError(f"table {t}: dimension {d} has {v.shape[d]} points, axis "
                                 f"{name!r} has {int(ax_len[k])}")
            meta[t, 2 + d] = k
        if not np.all(np.isfinite(v)):
            raise ValueError(f"table {t} contains non-finite values")
        meta[t, 0] = v.ndim
        meta[t, 1] = offset
        chunks.append(v.ravel(order="C"))
        offset += v.size
    header = np.array([n_axes, len(tables), max_len], dtype=float)
    return np.concatenate([header, ax_arr.ravel(), ax_len, meta.ravel(), *chunks])


@nb.njit(cache=True, inline="always")
def _axis_len(blob, base, axis):
    n_axes = int(blob[base])
    max_len = int(blob[base + 2])
    return int(blob[base + HEADER + n_axes * max_len + axis])


@nb.njit(cache=True, inline="always")
def _meta(blob, base, t, k):
    n_axes = int(blob[base])
    max_len = int(blob[base + 2])
    return int(blob[base + HEADER + n_axes * max_len + n_axes + t * META_WIDTH + k])


@nb.njit(cache=True, inline="always")
def locate(blob, base, axis, x, mode):
    """Cell index ``i`` and fraction ``f`` of ``x`` on an axis, and 1.0 if ``x`` is outside.

    Inside, ``axis[i] <= x <= axis[i+1]`` and 0 <= f <= 1.
    """
    n = _axis_len(blob, base, axis)
    a0 = base + HEADER + axis * int(blob[base + 2])
    lo = blob[a0]
    hi = blob[a0 + n - 1]
    out = 0.0
    if x < lo or x > hi:
        out = 1.0
        if mode == CLAMP:
            x = lo if x < lo else hi
    # The cell is the first i with x < axis[i + 1] (n - 2 at the top; 0 for NaN). It is
    # found from a guess made as if the axis were uniform (the TP-1538 alpha axes are, in
    # 5 deg steps, up to 60 deg), corrected by stepping: down while x < axis[i], up while
    # x >= axis[i + 1]. On any increasing axis that is the same cell as the linear scan
    # from 0 (the conditions "i = 0 or x >= axis[i]" and "i = n - 2 or x < axis[i + 1]"
    # hold for one i only), in one or two steps instead of up to n - 2.
    i = 0
    guess = (x - lo) * ((n - 1) / (hi - lo))
    if guess > 0.0:  # False for NaN: the scan's 0
        i = n - 2 if guess >= n - 2 else int(guess)
        while i > 0 and x < blob[a0 + i]:
            i -= 1
    while i < n - 2 and x >= blob[a0 + i + 1]:
        i += 1
    x0 = blob[a0 + i]
    f = (x - x0) / (blob[a0 + i + 1] - x0)
    return i, f, out


@nb.njit(cache=True, inline="always")
def lerp1(blob, base, t, i, f):
    return lerp1_at(blob, base + _meta(blob, base, t, 1) + i, f)


@nb.njit(cache=True, inline="always")
def lerp2(blob, base, t, i, f, j, g):
    n1 = _axis_len(blob, base, _meta(blob, base, t, 3))
    return lerp2_at(blob, base + _meta(blob, base, t, 1) + i * n1 + j, n1, f, g)


@nb.njit(cache=True, inline="always")
def lerp3(blob, base, t, i, f, j, g, k, h):
    n1 = _axis_len(blob, base, _meta(blob, base, t, 3))
    n2 = _axis_len(blob, base, _meta(blob, base, t, 4))
    return lerp3_at(blob, base + _meta(blob, base, t, 1) + (i * n1 + j) * n2 + k, n1, n2,
                    f, g, h)


@nb.njit(cache=True, inline="always")
def axis_len(blob, base, axis):
    """Number of breakpoints of ``axis``."""
    return _axis_len(blob, base, axis)


@nb.njit(cache=True, inline="always")
def table_start(blob, base, t):
    """Index in ``blob`` of table ``t``'s first value (its data in C order from there)."""
    return base + _meta(blob, base, t, 1)


@nb.njit(cache=True, inline="always")
def lerp1_at(blob, o, f):
    """:func:`lerp1` with the cell's index ``o`` in ``blob`` (``table_start + i``)."""
    return blob[o] + f * (blob[o + 1] - blob[o])


@nb.njit(cache=True, inline="always")
def lerp2_at(blob, a, n1, f, g):
    """:func:`lerp2` with the cell's index ``a = table_start + i n1 + j``, ``n1`` the second
    axis' length: the same arithmetic, for tables that share a cell."""
    b = a + n1
    v0 = blob[a] + g * (blob[a + 1] - blob[a])
    v1 = blob[b] + g * (blob[b + 1] - blob[b])
    return v0 + f * (v1 - v0)


@nb.njit(cache=True, inline="always")
def lerp3_at(blob, a, n1, n2, f, g, h):
    """:func:`lerp3` with the cell's index ``a = table_start + (i n1 + j) n2 + k``."""
    b = a + n2  # j + 1
    c = a + n1 * n2  # i + 1
    d = c + n2  # i + 1, j + 1
    v00 = blob[a] + h * (blob[a + 1] - blob[a])
    v01 = blob[b] + h * (blob[b + 1] - blob[b])
    v10 = blob[c] + h * (blob[c + 1] - blob[c])
    v11 = blob[d] + h * (blob[d + 1] - blob[d])
    v0 = v00 + g * (v01 - v00)
    v1 = v10 + g * (v11 - v10)
    return v0 + f * (v1 - v0)


@nb.njit(cache=True)
def interpolate(blob, base, t, x0, x1, x2, mode):
    """Value of table ``t`` at (x0[, x1[, x2]]) and the out-of-range flag (generic path)."""
    ndim = _meta(blob, base, t, 0)
    i, f, o0 = locate(blob, base, _meta(blob, base, t, 2), x0, mode)
    if ndim == 1:
        return lerp1(blob, base, t, i, f), o0
    j, g, o1 = locate(blob, base, _meta(blob, base, t, 3), x1, mode)
    if ndim == 2:
        return lerp2(blob, base, t, i, f, j, g), max(o0, o1)
    k, h, o2 = locate(blob, base, _meta(blob, base, t, 4), x2, mode)
    return lerp3(blob, base, t, i, f, j, g, k, h), max(o0, max(o1, o2))
