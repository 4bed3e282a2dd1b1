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

Speed (~47 ns a number of a 300 s flight's record, against ~100 ns for the first version
of this module and ~1.3 us for ``csv.writer`` with ``repr``): :func:`_mul_shift64` is an
LLVM intrinsic on ``i128`` (numba has no 128-bit integer type; the ``HAS_UINT128`` form of
``ryu/d2s.c``), the common case removes two digits at a time (``d2s.c``), integers below
2^53 skip Ryu (``d2d_small_int``), digits are made eight at a time in one 64-bit word
(:func:`_eight_digits`) and stored as one word (:func:`_store_word`), and everything is
inlined into the row loop (a call would pass, as struct members, four arrays per number).
Every integer here is ``uint64`` on purpose (numba, as NumPy, turns ``uint64`` mixed with
``int64`` into ``float64``).
"""

from __future__ import annotations

from collections.abc import Sequence
from functools import cache
from typing import Any, BinaryIO

import numpy as np

from autopilot.protocol import jit as nb

POW5_INV_BITCOUNT = 125
POW5_BITCOUNT = 125
POW5_INV_TABLE_SIZE = 342
POW5_TABLE_SIZE = 326
MAX_REPR_BYTES = 24
"""The longest ``repr`` of a double, e.g. ``-2.2250738585072014e-308``."""
WORD_ROOM = 8
"""Bytes an output buffer keeps past its last number: a word store of :func:`_put_digits`
may write 8 bytes from where the number's digits start."""

_U0 = np.uint64(0)
_U1 = np.uint64(1)
_U2 = np.uint64(2)
_U4 = np.uint64(4)
_U5 = np.uint64(5)
_U10 = np.uint64(10)
_U50 = np.uint64(50)
_U100 = np.uint64(100)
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


@nb.intrinsic
def _mul_shift64(typingctx, m, mul_lo, mul_hi, j):  # noqa: ARG001 - numba's intrinsic signature
    """``(m * mul) >> j`` for the 128-bit ``mul = mul_hi 2^64 + mul_lo`` and
    ``64 < j < 128``, truncated to 64 bits (``mulShift64`` of ``ryu/d2s.c`` with
    ``HAS_UINT128``): ``((m mul_lo >> 64) + m mul_hi) >> (j - 64)`` in LLVM's ``i128``, two
    64 x 64 -> 128 multiplications (numba has no 128-bit integer type)."""
    from llvmlite import ir  # typing time only (numba is imported then)
    from numba.core import types

    sig = types.uint64(types.uint64, types.uint64, types.uint64, types.int64)

    def codegen(context, builder, signature, args):  # noqa: ARG001
        i128 = ir.IntType(128)
        m128 = builder.zext(args[0], i128)
        b0 = builder.mul(m128, builder.zext(args[1], i128))
        b2 = builder.mul(m128, builder.zext(args[2], i128))
        total = builder.add(builder.lshr(b0, ir.Constant(i128, 64)), b2)
        dist = builder.zext(builder.sub(args[3], ir.Constant(args[3].type, 64)), i128)
        return builder.trunc(builder.lshr(total, dist), ir.IntType(64))

    return sig, codegen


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


@nb.njit(cache=True, inline="always")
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
    else:  # the common case: two digits at a time while two fit, then one (d2s.c)
        round_up = False
        while vp // _U100 > vm // _U100:
            vr_div = vr // _U100
            round_up = vr - vr_div * _U100 >= _U50
            vr = vr_div
            vp //= _U100
            vm //= _U100
            removed += 2
        if vp // _U10 > vm // _U10:
            vr_div = vr // _U10
            round_up = vr - vr_div * _U10 >= _U5
            vr = vr_div
            removed += 1
        up = vr == vm or round_up
    return vr + (_U1 if up else _U0), e10 + removed


@nb.njit(cache=True, inline="always")
def _small_integer(bits: np.uint64) -> np.uint64:
    """The value of the double of IEEE ``bits`` when it is an integer in ``[1, 2^53)``,
    else 0 (Ryu's ``d2d_small_int``: there ``repr`` is its decimal digits and ``.0``, since
    every other integer of at most as many digits is another double)."""
    exponent = int((bits >> np.uint64(_MANTISSA_BITS)) & _EXPONENT_MASK)
    shift = _BIAS + _MANTISSA_BITS - exponent  # x = m2 / 2^shift
    if exponent == 0 or shift < 0 or shift > _MANTISSA_BITS:
        return _U0
    m2 = _HIDDEN_BIT | (bits & _MANTISSA_MASK)
    if m2 & ((_U1 << np.uint64(shift)) - _U1):
        return _U0
    return m2 >> np.uint64(shift)


@nb.njit(cache=True, inline="always")
def _decimal_length(v: np.uint64) -> int:
    """The number of decimal digits of ``0 < v < 10^17`` (Ryu's ``decimalLength17``, as a
    binary search: four comparisons)."""
    if v >= np.uint64(10**8):
        if v >= np.uint64(10**12):
            if v >= np.uint64(10**14):
                if v >= np.uint64(10**16):
                    return 17
                return 16 if v >= np.uint64(10**15) else 15
            return 14 if v >= np.uint64(10**13) else 13
        if v >= np.uint64(10**10):
            return 12 if v >= np.uint64(10**11) else 11
        return 10 if v >= np.uint64(10**9) else 9
    if v >= np.uint64(10**4):
        if v >= np.uint64(10**6):
            return 8 if v >= np.uint64(10**7) else 7
        return 6 if v >= np.uint64(10**5) else 5
    if v >= np.uint64(100):
        return 4 if v >= np.uint64(1000) else 3
    return 2 if v >= _U10 else 1


@nb.intrinsic
def _store_word(typingctx, out, pos, word):  # noqa: ARG001 - numba's intrinsic signature
    """Store the 64-bit ``word`` at ``out[pos:pos+8]`` (a ``uint8`` array), unaligned, in the
    machine's byte order: little-endian on every platform numba targets (x86-64, AArch64,
    ppc64le), the low byte at ``out[pos]``."""
    from llvmlite import ir  # typing time only (numba is imported then)
    from numba.core import types

    sig = types.void(out, types.int64, types.uint64)

    def codegen(context, builder, signature, args):  # noqa: ARG001
        data = context.make_array(signature.args[0])(context, builder, args[0]).data
        where = builder.bitcast(builder.gep(data, [args[1]]), ir.IntType(64).as_pointer())
        builder.store(args[2], where, align=1)
        return context.get_dummy_value()

    return sig, codegen


@nb.njit(cache=True, inline="always")
def _eight_digits(v: np.uint64) -> np.uint64:
    """The eight ASCII decimal digits of ``v < 10^8`` (zero-padded) as one little-endian
    word, the first digit in the low byte: the digits of the two halves ``v // 10^4`` and
    ``v % 10^4`` in the 32-bit lanes, each split into ``// 100`` and ``% 100`` in 16-bit
    lanes, each into ``// 10`` and ``% 10`` in bytes, all lanes at once (SWAR: ``x // 100
    = (x 10486) >> 20`` for ``x < 10^4`` and ``x // 10 = (x 103) >> 10`` for ``x < 179``;
    no lane's product reaches the next lane)."""
    high = v // np.uint64(10000)
    w = high | ((v - high * np.uint64(10000)) << np.uint64(32))
    hundreds = ((w * np.uint64(10486)) >> np.uint64(20)) & np.uint64(0x0000007F0000007F)
    w = hundreds | ((w - hundreds * _U100) << np.uint64(16))
    tens = ((w * np.uint64(103)) >> np.uint64(10)) & np.uint64(0x000F000F000F000F)
    w = tens | ((w - tens * _U10) << np.uint64(8))
    return w + np.uint64(0x3030303030303030)


@nb.njit(cache=True, inline="always")
def _put_digits(v: np.uint64, n: int, out: np.ndarray, pos: int) -> None:
    """The ``n <= 17`` decimal digits of ``v < 10^n`` (zero-padded on the left) at
    ``out[pos:pos+n]``, eight at a time (:func:`_eight_digits`). For ``n < 8`` the word's
    store also writes ``out[pos+n:pos+8]``: the caller writes those bytes afterwards or
    leaves them past its output (the buffers keep 8 bytes of room at their end)."""
    if n == 17:
        top = v // np.uint64(10**16)
        out[pos] = np.uint8(48) + np.uint8(top)
        v -= top * np.uint64(10**16)
        pos += 1
        n = 16
    if n > 8:
        high = v // np.uint64(10**8)
        _store_word(out, pos, _eight_digits(high) >> np.uint64(8 * (16 - n)))
        _store_word(out, pos + n - 8, _eight_digits(v - high * np.uint64(10**8)))
    else:
        _store_word(out, pos, _eight_digits(v) >> np.uint64(8 * (8 - n)))


@nb.njit(cache=True, inline="always")
def write_repr(bits: np.uint64, out: np.ndarray, pos: int, inv_table: np.ndarray,
               table: np.ndarray) -> int:
    """Write ``repr(x)`` of the double of IEEE ``bits`` as ASCII into ``out[pos:]`` (room
    for :data:`MAX_REPR_BYTES`); returns the position after it. Inlined into its callers:
    a call would pass (and count references to) four arrays per number."""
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
    integer = _small_integer(bits)
    if integer != _U0:  # ddd.0 (at most 16 digits: positional)
        n = _decimal_length(integer)
        _put_digits(integer, n, out, pos)
        out[pos + n] = 46
        out[pos + n + 1] = 48
        return pos + n + 2
    digits, exp10 = shortest_digits(bits, inv_table, table)
    n = _decimal_length(digits)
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
        # ddd.ddd: the digits one place right, then the integer part back over the gap
        _put_digits(digits, n, out, pos + 1)
        for k in range(decpt):
            out[pos + k] = out[pos + k + 1]
        out[pos + decpt] = 46
        return pos + n + 1
    # d.ddde+XX
    if n > 1:
        _put_digits(digits, n, out, pos + 1)
        out[pos] = out[pos + 1]
        out[pos + 1] = 46
        pos += n + 1
    else:
        out[pos] = np.uint8(48) + np.uint8(digits)
        pos += 1
    out[pos] = 101  # e
    e = decpt - 1
    out[pos + 1] = 45 if e < 0 else 43
    e = -e if e < 0 else e
    width = 3 if e >= 100 else 2
    _put_digits(np.uint64(e), width, out, pos + 2)
    return pos + 2 + width


@nb.njit(cache=True)
def csv_rows(bits: np.ndarray, rows: int, text_col: int, text_codes: np.ndarray,
             texts: np.ndarray, text_starts: np.ndarray, inv_table: np.ndarray,
             table: np.ndarray, out: np.ndarray) -> int:
    """The first ``rows`` CSV rows of the doubles of IEEE ``bits`` (numeric columns x at
    least ``rows``: a column's values are contiguous), each as its ``repr``, with a text
    field at field index ``text_col`` (``texts[text_starts[c]:text_starts[c + 1]]`` for the
    row's code ``c = text_codes[r]``), ``,`` between fields and ``\\n`` after each row,
    into ``out``; returns the number of bytes."""
    cols = bits.shape[0]
    pos = 0
    for r in range(rows):
        for c in range(cols):
            if c == text_col:
                pos = _put_text(text_codes[r], texts, text_starts, out, pos)
                out[pos] = 44  # ,
                pos += 1
            pos = write_repr(bits[c, r], out, pos, inv_table, table)
            out[pos] = 44
            pos += 1
        if text_col == cols:
            pos = _put_text(text_codes[r], texts, text_starts, out, pos)
        else:
            pos -= 1  # no comma after the last field
        out[pos] = 10  # \n
        pos += 1
    return pos


@nb.njit(cache=True, inline="always")
def _put_text(code: int, texts: np.ndarray, text_starts: np.ndarray, out: np.ndarray,
              pos: int) -> int:
    for b in range(text_starts[code], text_starts[code + 1]):
        out[pos] = texts[b]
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
    out = np.empty(bits.size * MAX_REPR_BYTES + WORD_ROOM, dtype=np.uint8)
    ends = np.zeros(bits.size, dtype=np.int64)
    _repr_each(bits, *pow5_tables(), out, ends)
    text = out[:ends[-1] if bits.size else 0].tobytes()
    starts = [0, *ends[:-1].tolist()]
    return [text[a:b] for a, b in zip(starts, ends.tolist(), strict=True)]


CHUNK_ROWS = 1024
"""Rows formatted per call of :func:`csv_rows` by :func:`write_csv_rows` (~0.7 MB of text
for the house record: the buffer stays in cache and is written while warm, instead of one
whole-file buffer of fresh pages copied once more into a ``bytes``)."""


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
    """The arguments of :func:`csv_rows` for all rows of ``values`` (rows x columns) in one
    call, as :func:`csv_text` passes them (the output buffer last)."""
    values = np.asarray(values, dtype=np.float64)
    rows, cols = values.shape
    codes, blob, starts, longest = text_table(texts, rows, text_col, cols)
    out = np.empty(rows * row_bytes(cols, longest) + WORD_ROOM, dtype=np.uint8)
    columns = np.ascontiguousarray(values.T).view(np.uint64)
    inv, fwd = pow5_tables()
    return columns, rows, text_col, codes, blob, starts, inv, fwd, out


def write_csv_rows(f: BinaryIO, columns: Sequence[np.ndarray], text_col: int,
                   texts: Sequence[str], chunk_rows: int = CHUNK_ROWS) -> None:
    """Write to ``f`` the bytes of :func:`csv_text` of the float ``columns`` (each one
    row per text) and ``texts``, :data:`CHUNK_ROWS` rows at a time: the columns' chunk
    gathered into one reused array, formatted into one reused buffer, written from it."""
    from gcs_tools.flight.aot.loader import aot_or

    rows = len(texts)
    cols = len(columns)
    if any(len(c) != rows for c in columns):
        raise ValueError(f"write_csv_rows: columns of {sorted({len(c) for c in columns})} "
                         f"rows for {rows} texts")
    codes, blob, starts, longest = text_table(texts, rows, text_col, cols)
    width = max(1, min(chunk_rows, rows))
    chunk = np.empty((cols, width), dtype=np.float64)
    out = np.empty(width * row_bytes(cols, longest) + WORD_ROOM, dtype=np.uint8)
    view = out.data
    inv, fwd = pow5_tables()
    rows_fn = aot_or("csv_rows", csv_rows)
    bits = chunk.view(np.uint64)
    for first in range(0, rows, width):
        n_rows = min(width, rows - first)
        for j, column in enumerate(columns):
            chunk[j, :n_rows] = column[first:first + n_rows]
        n = rows_fn(bits, n_rows, text_col, codes[first:first + n_rows], blob, starts, inv,
                    fwd, out)
        f.write(view[:n])


def row_bytes(cols: int, longest_text: int) -> int:
    """The most bytes a row of ``cols`` numbers and a text of ``longest_text`` bytes takes."""
    return (MAX_REPR_BYTES + 1) * cols + longest_text + 2


def text_table(texts: Sequence[str], rows: int, text_col: int, cols: int
               ) -> tuple[np.ndarray, np.ndarray, np.ndarray, int]:
    """``(codes, blob, starts, longest)`` of :func:`csv_rows`' text field: each row's code
    into the sorted distinct texts, their UTF-8 bytes end to end, where each starts (and
    the end), the longest's length; a text that would need quoting is refused."""
    if len(texts) != rows or not 0 <= text_col <= cols:
        raise ValueError(f"csv_text: {len(texts)} texts for {rows} rows, text column "
                         f"{text_col} of {cols + 1}")
    names = sorted(set(texts))
    index = {s: i for i, s in enumerate(names)}
    encoded = [s.encode("utf-8") for s in names]
    if any(b in e for e in encoded for b in (b",", b'"', b"\n", b"\r")):
        raise ValueError("csv_text: a text field would need quoting")
    codes = np.fromiter(map(index.__getitem__, texts), dtype=np.int64, count=rows)
    starts = np.zeros(len(names) + 1, dtype=np.int64)
    starts[1:] = np.cumsum([len(e) for e in encoded])
    blob = np.frombuffer(b"".join(encoded) or b"\0", dtype=np.uint8)
    return codes, blob, starts, max((len(e) for e in encoded), default=0)
