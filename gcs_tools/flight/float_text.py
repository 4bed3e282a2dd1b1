"""Python's ``repr`` of a float, compiled: the text of ``timeseries.csv`` without a million
calls into Python.

``repr(x)`` of a double is the SHORTEST decimal string that reads back as ``x``, the one
nearest ``x`` when several are equally short (David Gay's ``dtoa`` in mode 0, CPython's
``Python/dtoa.c``), laid out by ``PyOS_double_to_string(x, 'r', 0, Py_DTSF_ADD_DOT_0)``
(``Python/pystrtod.c``, ``format_float_short``): positional for decimal exponents
``-4 < decpt <= 16`` (``0.0001``, ``1234.5``, ``1e+16`` is the first exponent form) with
``.0`` added to integers, otherwise ``d[.ddd]e[+-]XX`` with at least two exponent digits;
``nan`` (never signed), ``inf``, ``-inf``, ``0.0``, ``-0.0``.

The shortest digits come from Ryu (Ulf Adams, "Ryu: fast float-to-string conversion",
PLDI 2018, reference code ``ryu/d2s.c``: ``d2d`` with the full 128-bit tables
``DOUBLE_POW5_INV_SPLIT``/``DOUBLE_POW5_SPLIT``, generated here from their definition with
Python integers), which is proven to give that same shortest-nearest string (round-half-even
on exact ties, bounds included for even mantissas, as ``dtoa`` mode 0). The tests hold every
byte equal to ``repr`` on edge values (zeros, subnormals, the largest double, powers of ten
and two around the layout switches at 1e-4 and 1e16) and on random bit patterns.

Numba has no 128-bit integer: :func:`_umul128` is the portable 64 x 64 -> 128 product of
``ryu/d2s_intrinsics.h``. Every integer here is ``uint64`` on purpose (numba, as NumPy,
turns ``uint64`` mixed with ``int64`` into ``float64``).
"""

from __future__ import annotations

from functools import cache
from typing import Any

import numpy as np

from autopilot.protocol import jit as nb

POW5_INV_BITCOUNT = 125
POW5_BITCOUNT = 125
POW5_INV_TABLE_SIZE = 342
POW5_TABLE_SIZE = 326
MAX_REPR_BYTES = 24
"""The longest ``repr`` of a double, e.g. ``-2.2250738585072014e-308``."""

_U0 = np.uint64(0)
_U1 = np.uint64(1)
_U2 = np.uint64(2)
_U4 = np.uint64(4)
_U5 = np.uint64(5)
_U10 = np.uint64(10)
_U32 = np.uint64(32)
_U64 = np.uint64(64)
_MASK32 = np.uint64(0xFFFFFFFF)
_MANTISSA_MASK = np.uint64((1 << 52) - 1)
_HIDDEN_BIT = np.uint64(1 << 52)
_EXPONENT_MASK = np.uint64(0x7FF)
_ABS_MASK = np.uint64((1 << 63) - 1)
_BIAS = 1023
_MANTISSA_BITS = 52


@cache
def pow5_tables() -> tuple[np.ndarray, np.ndarray]:
    """``(DOUBLE_POW5_INV_SPLIT, DOUBLE_POW5_SPLIT)`` as ``(n, 2)`` uint64 arrays of
    ``[low, high]`` 64-bit halves, from their definition (Ryu's table generator):
    ``floor(2^(bitlen(5^i) - 1 + 125) / 5^i) + 1`` and ``5^i`` scaled to 125 bits."""
    inv = np.zeros((POW5_INV_TABLE_SIZE, 2), dtype=np.uint64)
    for i in range(POW5_INV_TABLE_SIZE):
        p = 5**i
        v = (1 << (p.bit_length() - 1 + POW5_INV_BITCOUNT)) // p + 1
        inv[i] = (v & 0xFFFFFFFFFFFFFFFF, v >> 64)
    fwd = np.zeros((POW5_TABLE_SIZE, 2), dtype=np.uint64)
    for i in range(POW5_TABLE_SIZE):
        p = 5**i
        shift = p.bit_length() - POW5_BITCOUNT
        v = p >> shift if shift >= 0 else p << -shift
        fwd[i] = (v & 0xFFFFFFFFFFFFFFFF, v >> 64)
    return inv, fwd


@nb.njit(cache=True, inline="always")
def _umul128(a: np.uint64, b: np.uint64) -> tuple[np.uint64, np.uint64]:
    """``(low, high)`` 64-bit halves of the 128-bit product ``a * b``."""
    a_lo = a & _MASK32
    a_hi = a >> _U32
    b_lo = b & _MASK32
    b_hi = b >> _U32
    b00 = a_lo * b_lo
    b01 = a_lo * b_hi
    b10 = a_hi * b_lo
    b11 = a_hi * b_hi
    mid1 = b10 + (b00 >> _U32)
    mid2 = b01 + (mid1 & _MASK32)
    high = b11 + (mid1 >> _U32) + (mid2 >> _U32)
    low = (mid2 << _U32) | (b00 & _MASK32)
    return low, high


@nb.njit(cache=True, inline="always")
def _mul_shift64(m: np.uint64, mul_lo: np.uint64, mul_hi: np.uint64, j: int) -> np.uint64:
    """``(m * mul) >> j`` for the 128-bit ``mul`` and ``64 < j < 128`` (``mulShift64``)."""
    low1, high1 = _umul128(m, mul_hi)
    _low0, high0 = _umul128(m, mul_lo)
    s = high0 + low1
    if s < high0:
        high1 += _U1
    dist = np.uint64(j - 64)
    return (high1 << (_U64 - dist)) | (s >> dist)


@nb.njit(cache=True, inline="always")
def _pow5_factor(v: np.uint64) -> int:
    count = 0
    while v % _U5 == _U0:
        v = v // _U5
        count += 1
    return count


@nb.njit(cache=True, inline="always")
def _log10_pow2(e: int) -> int:
    return (e * 78913) >> 18


@nb.njit(cache=True, inline="always")
def _log10_pow5(e: int) -> int:
    return (e * 732923) >> 20


@nb.njit(cache=True, inline="always")
def _pow5_bits(e: int) -> int:
    return ((e * 1217359) >> 19) + 1


@nb.njit(cache=True)
def shortest_digits(bits: np.uint64, inv_table: np.ndarray, table: np.ndarray
                    ) -> tuple[np.uint64, int]:
    """``(digits, exponent)`` with ``|x| = digits * 10^exponent`` the shortest nearest
    decimal of the finite, non-zero double of IEEE ``bits`` (Ryu's ``d2d``, the
    general path)."""
    mantissa = bits & _MANTISSA_MASK
    exponent = int((bits >> np.uint64(_MANTISSA_BITS)) & _EXPONENT_MASK)
    if exponent == 0:
        e2 = 1 - _BIAS - _MANTISSA_BITS - 2
        m2 = mantissa
    else:
        e2 = exponent - _BIAS - _MANTISSA_BITS - 2
        m2 = _HIDDEN_BIT | mantissa
    accept_bounds = (m2 & _U1) == _U0
    # step 2: the interval of decimals that read back as x, scaled by 4
    mv = _U4 * m2
    mm_shift = _U1 if (mantissa != _U0 or exponent <= 1) else _U0
    # step 3: to a decimal power base with 128-bit arithmetic
    vm_trailing_zeros = False
    vr_trailing_zeros = False
    if e2 >= 0:
        q = _log10_pow2(e2) - (1 if e2 > 3 else 0)
        e10 = q
        k = POW5_INV_BITCOUNT + _pow5_bits(q) - 1
        i = -e2 + q + k
        lo, hi = inv_table[q, 0], inv_table[q, 1]
        vr = _mul_shift64(mv, lo, hi, i)
        vp = _mul_shift64(mv + _U2, lo, hi, i)
        vm = _mul_shift64(mv - _U1 - mm_shift, lo, hi, i)
        if q <= 21:  # only one of mp, mv, mm can be a multiple of 5, if any
            if mv % _U5 == _U0:
                vr_trailing_zeros = _pow5_factor(mv) >= q
            elif accept_bounds:
                vm_trailing_zeros = _pow5_factor(mv - _U1 - mm_shift) >= q
            elif _pow5_factor(mv + _U2) >= q:
                vp -= _U1
    else:
        q = _log10_pow5(-e2) - (1 if -e2 > 1 else 0)
        e10 = q + e2
        i = -e2 - q
        k = _pow5_bits(i) - POW5_BITCOUNT
        j = q - k
        lo, hi = table[i, 0], table[i, 1]
        vr = _mul_shift64(mv, lo, hi, j)
        vp = _mul_shift64(mv + _U2, lo, hi, j)
        vm = _mul_shift64(mv - _U1 - mm_shift, lo, hi, j)
        if q <= 1:  # mv = 4 m2 has at least two trailing zero bits
            vr_trailing_zeros = True
            if accept_bounds:
                vm_trailing_zeros = mm_shift == _U1
            else:
                vp -= _U1
        elif q < 63:  # at least q trailing zeros of the full product: p2(mv) >= q
            vr_trailing_zeros = (mv & ((_U1 << np.uint64(q)) - _U1)) == _U0
    # step 4: the shortest decimal in the interval
    removed = 0
    last_removed = _U0
    if vm_trailing_zeros or vr_trailing_zeros:  # the general case (~0.7 %)
        while vp // _U10 > vm // _U10:
            vm_trailing_zeros &= vm % _U10 == _U0
            vr_trailing_zeros &= last_removed == _U0
            last_removed = vr % _U10
            vr //= _U10
            vp //= _U10
            vm //= _U10
            removed += 1
        if vm_trailing_zeros:
            while vm % _U10 == _U0:
                vr_trailing_zeros &= last_removed == _U0
                last_removed = vr % _U10
                vr //= _U10
                vp //= _U10
                vm //= _U10
                removed += 1
        if vr_trailing_zeros and last_removed == _U5 and vr % _U2 == _U0:
            last_removed = _U4  # round half to even: the exact value is ...50..0
        up = bool((vr == vm and (not accept_bounds or not vm_trailing_zeros))
                  or last_removed >= _U5)
    else:  # the common case
        round_up = False
        while vp // _U10 > vm // _U10:
            round_up = bool(vr % _U10 >= _U5)
            vr //= _U10
            vp //= _U10
            vm //= _U10
            removed += 1
        up = bool(vr == vm or round_up)
    return vr + (_U1 if up else _U0), e10 + removed


@nb.njit(cache=True)
def write_repr(bits: np.uint64, out: np.ndarray, pos: int, inv_table: np.ndarray,
               table: np.ndarray) -> int:
    """Write ``repr(x)`` of the double of IEEE ``bits`` as ASCII into ``out[pos:]`` (room
    for :data:`MAX_REPR_BYTES`); returns the position after it."""
    exponent = (bits >> np.uint64(_MANTISSA_BITS)) & _EXPONENT_MASK
    if exponent == _EXPONENT_MASK and bits & _MANTISSA_MASK:
        out[pos] = 110  # nan, never signed
        out[pos + 1] = 97
        out[pos + 2] = 110
        return pos + 3
    if bits >> np.uint64(63):
        out[pos] = 45  # -
        pos += 1
    if exponent == _EXPONENT_MASK:
        out[pos] = 105  # inf
        out[pos + 1] = 110
        out[pos + 2] = 102
        return pos + 3
    if bits & _ABS_MASK == _U0:
        out[pos] = 48  # 0.0
        out[pos + 1] = 46
        out[pos + 2] = 48
        return pos + 3
    digits, exp10 = shortest_digits(bits, inv_table, table)
    n = 1
    p10 = _U10
    while n < 17 and digits >= p10:
        n += 1
        p10 *= _U10
    decpt = n + exp10  # x = 0.d1d2...dn * 10^decpt, dtoa's convention
    if -4 < decpt <= 16:
        if decpt <= 0:  # 0.000ddd
            out[pos] = 48
            out[pos + 1] = 46
            pos += 2
            for _ in range(-decpt):
                out[pos] = 48
                pos += 1
            _put_digits(digits, n, out, pos)
            return pos + n
        if decpt >= n:  # ddd000.0
            _put_digits(digits, n, out, pos)
            pos += n
            for _ in range(decpt - n):
                out[pos] = 48
                pos += 1
            out[pos] = 46
            out[pos + 1] = 48
            return pos + 2
        _put_digits(digits // _pow10(n - decpt), decpt, out, pos)  # ddd.ddd
        out[pos + decpt] = 46
        _put_digits(digits % _pow10(n - decpt), n - decpt, out, pos + decpt + 1)
        return pos + n + 1
    _put_digits(digits // _pow10(n - 1), 1, out, pos)  # d.ddde+XX
    pos += 1
    if n > 1:
        out[pos] = 46
        _put_digits(digits % _pow10(n - 1), n - 1, out, pos + 1)
        pos += n
    out[pos] = 101  # e
    e = decpt - 1
    out[pos + 1] = 45 if e < 0 else 43
    e = -e if e < 0 else e
    width = 3 if e >= 100 else 2
    _put_digits(np.uint64(e), width, out, pos + 2)
    return pos + 2 + width


@nb.njit(cache=True, inline="always")
def _pow10(n: int) -> np.uint64:
    p = _U1
    for _ in range(n):
        p *= _U10
    return p


@nb.njit(cache=True, inline="always")
def _put_digits(v: np.uint64, n: int, out: np.ndarray, pos: int) -> None:
    """The ``n`` decimal digits of ``v`` (zero-padded on the left) at ``out[pos:pos+n]``."""
    for k in range(n - 1, -1, -1):
        out[pos + k] = 48 + np.uint8(v % _U10)
        v //= _U10


@nb.njit(cache=True)
def csv_rows(bits: np.ndarray, text_col: int, text_codes: np.ndarray, texts: np.ndarray,
             text_starts: np.ndarray, inv_table: np.ndarray, table: np.ndarray,
             out: np.ndarray) -> int:
    """The CSV rows of the doubles of IEEE ``bits`` (rows x numeric columns), each as its
    ``repr``, with a text field at field index ``text_col`` (``texts[text_starts[c]:
    text_starts[c + 1]]`` for the row's code ``c``), ``,`` between fields and ``\\n`` after
    each row, into ``out``; returns the number of bytes."""
    rows, cols = bits.shape
    pos = 0
    for r in range(rows):
        for f in range(cols + 1):
            if f > 0:
                out[pos] = 44  # ,
                pos += 1
            if f == text_col:
                code = text_codes[r]
                for b in range(text_starts[code], text_starts[code + 1]):
                    out[pos] = texts[b]
                    pos += 1
            else:
                pos = write_repr(bits[r, f if f < text_col else f - 1], out, pos, inv_table,
                                 table)
        out[pos] = 10  # \n
        pos += 1
    return pos


@nb.njit(cache=True)
def _repr_each(bits: np.ndarray, inv_table: np.ndarray, table: np.ndarray, out: np.ndarray,
               ends: np.ndarray) -> None:
    pos = 0
    for i in range(bits.size):
        pos = write_repr(bits[i], out, pos, inv_table, table)
        ends[i] = pos


def repr_bytes(values: np.ndarray) -> list[bytes]:
    """``[repr(v).encode() for v in values]`` computed by :func:`write_repr` (the tests'
    handle on the compiled formatter)."""
    bits = np.ascontiguousarray(values, dtype=np.float64).ravel().view(np.uint64)
    out = np.empty(bits.size * MAX_REPR_BYTES + 1, dtype=np.uint8)
    ends = np.zeros(bits.size, dtype=np.int64)
    _repr_each(bits, *pow5_tables(), out, ends)
    text = out[:ends[-1] if bits.size else 0].tobytes()
    starts = [0, *ends[:-1].tolist()]
    return [text[a:b] for a, b in zip(starts, ends.tolist(), strict=True)]


def csv_text(values: np.ndarray, text_col: int, texts: list[str]) -> bytes:
    """The rows of a CSV (no header) of the float columns ``values`` (rows x columns), each
    as ``repr``, with the strings ``texts`` (one per row, no comma/quote/newline) as a column
    before numeric column ``text_col`` (``values.shape[1]``: last): byte for byte
    ``csv.writer``'s ``\\n``-terminated rows of ``[*floats[:text_col], text, *floats[text_col:]]``.
    :func:`csv_rows` from the ahead-of-time build when there is a current one
    (:mod:`gcs_tools.flight.aot`), else numba's dispatcher.
    """
    from gcs_tools.flight.aot.loader import aot_or

    args = csv_rows_arguments(values, text_col, texts)
    n = aot_or("csv_rows", csv_rows)(*args)
    return args[-1][:n].tobytes()


def csv_rows_arguments(values: np.ndarray, text_col: int, texts: list[str]) -> tuple[Any, ...]:
    """The arguments of :func:`csv_rows` for :func:`csv_text` (the output buffer last)."""
    values = np.ascontiguousarray(values, dtype=np.float64)
    rows, cols = values.shape
    if len(texts) != rows or not 0 <= text_col <= cols:
        raise ValueError(f"csv_text: {len(texts)} texts for {rows} rows, text column "
                         f"{text_col} of {cols + 1}")
    names = sorted(set(texts))
    index = {s: i for i, s in enumerate(names)}
    encoded = [s.encode("utf-8") for s in names]
    if any(b in e for e in encoded for b in (b",", b'"', b"\n", b"\r")):
        raise ValueError("csv_text: a text field would need quoting")
    codes = np.fromiter((index[s] for s in texts), dtype=np.int64, count=rows)
    starts = np.zeros(len(names) + 1, dtype=np.int64)
    starts[1:] = np.cumsum([len(e) for e in encoded])
    blob = np.frombuffer(b"".join(encoded) or b"\0", dtype=np.uint8)
    longest = max((len(e) for e in encoded), default=0)
    out = np.empty(rows * ((MAX_REPR_BYTES + 1) * cols + longest + 2) + 1, dtype=np.uint8)
    inv, fwd = pow5_tables()
    return values.view(np.uint64), text_col, codes, blob, starts, inv, fwd, out
