"""The compiled ``repr`` of ``timeseries.csv`` (``gcs_tools.flight.float_text``) against
Python's own ``repr``, byte for byte, and the CSV it writes against ``csv.writer``."""

from __future__ import annotations

import csv
import io
import math

import numpy as np
import pytest

from gcs_tools.flight.float_text import (
    MAX_REPR_BYTES,
    csv_text,
    pow5_tables,
    repr_bytes,
    write_csv_rows,
)


def _edge_values() -> np.ndarray:
    """Zeros, NaN/inf, subnormals, the normal/subnormal boundary, the extremes, every power
    of ten and of two, and their neighbours around the layout switches (1e-4, 1e16)."""
    v = [0.0, -0.0, math.inf, -math.inf, math.nan, -math.nan, 5e-324, -5e-324, 1e-323,
         2.2250738585072014e-308, 2.225073858507201e-308, 4.9406564584124654e-324 * 3,
         1.7976931348623157e308, -1.7976931348623157e308, 1e16, 9999999999999998.0, 1e15,
         1e-4, 1e-5, 0.00011, 9.999999999999999e-05, 1.0, 0.1, 0.2, 0.3, 2 / 3, 1e22, 1e23,
         123456789012345678.0, 2.0**53, 2.0**53 + 2, 2.0**53 - 1, 9007199254740993.0,
         5e-310, 0.5, 1.5, 2.5, 1e100, 1.2345e-100]
    v += [10.0**k for k in range(-323, 309)]
    v += [float(f"1e{k}") for k in range(-323, 309)]
    v += [2.0**k for k in range(-1074, 1024)]
    v += [math.nextafter(x, d) for x in (1e16, 1e-4, 1e-5, 1e15, 1.0, 1e-3, 1e17)
          for d in (0.0, math.inf)]
    a = np.array(v, dtype=np.float64)
    return np.concatenate([a, -a])


def _assert_repr(values: np.ndarray) -> None:
    got = repr_bytes(values)
    wrong = [(v, g) for v, g in zip(values.tolist(), got, strict=True)
             if repr(v).encode() != g]
    assert not wrong, f"{len(wrong)} differ from repr, e.g. {wrong[:5]}"
    assert max(len(g) for g in got) <= MAX_REPR_BYTES


def test_edge_values_are_repr() -> None:
    _assert_repr(_edge_values())


def test_random_doubles_are_repr() -> None:
    """Random bit patterns (every exponent, NaN payloads, subnormals), and the kinds of
    numbers a flight record holds: normal samples, integers, float32 values, rounded
    decimals."""
    rng = np.random.default_rng(20261217)
    _assert_repr(rng.integers(0, 2**64, 300_000, dtype=np.uint64, endpoint=False)
                 .view(np.float64))
    _assert_repr(rng.normal(0.0, 100.0, 100_000))
    _assert_repr(rng.integers(-10**7, 10**7, 20_000).astype(np.float64))
    _assert_repr(rng.normal(0.0, 1.0, 50_000).astype(np.float32).astype(np.float64))
    _assert_repr(np.round(rng.normal(0.0, 1000.0, 50_000), 3))
    _assert_repr(rng.uniform(0, 2**-1022, 20_000))  # subnormals


def test_pow5_tables_match_ryu() -> None:
    """The first entries of ``d2s_full_table.h`` (ryu), as published."""
    inv, fwd = pow5_tables()
    assert inv[0].tolist() == [1, 2305843009213693952]
    assert inv[1].tolist() == [11068046444225730970, 1844674407370955161]
    assert fwd[0].tolist() == [0, 1152921504606846976]
    assert fwd[1].tolist() == [0, 1441151880758558720]


def _csv_writer(values: np.ndarray, text_col: int, texts: list[str]) -> bytes:
    buf = io.StringIO(newline="")
    w = csv.writer(buf, lineterminator="\n")
    for row, t in zip(values.tolist(), texts, strict=True):
        w.writerow([repr(x) for x in row[:text_col]] + [t] + [repr(x) for x in row[text_col:]])
    return buf.getvalue().encode()


@pytest.mark.parametrize("text_col", [0, 1, 3])
def test_csv_text_is_csv_writer(text_col: int) -> None:
    rng = np.random.default_rng(text_col)
    values = rng.normal(0.0, 50.0, (200, 3))
    values[5] = (math.nan, -0.0, math.inf)
    texts = [("AUTOPILOT", "PILOT", "ATTITUDE")[i % 3] for i in range(200)]
    assert csv_text(values, text_col, texts) == _csv_writer(values, text_col, texts)


@pytest.mark.parametrize("chunk_rows", [1, 7, 50, 1000])
def test_chunked_rows_are_csv_text(chunk_rows: int) -> None:
    """The file writer's chunks (a last one shorter) join to :func:`csv_text`'s bytes, on
    values of every kind and length (short decimals, integers, 1- to 17-digit mantissas,
    exponent forms) so that each number's word stores are overwritten by what follows."""
    rng = np.random.default_rng(chunk_rows)
    values = np.concatenate([
        rng.normal(0.0, 50.0, (43, 2)), np.round(rng.normal(0.0, 10.0, (43, 2)), 2),
        rng.integers(-10**6, 10**6, (43, 2)).astype(np.float64),
        rng.integers(0, 2**64, (43, 2), dtype=np.uint64).view(np.float64)], axis=1)
    values[3] = math.nan
    texts = [("AUTOPILOT", "PILOT", "ATTITUDE")[i % 3] for i in range(43)]
    buf = io.BytesIO()
    write_csv_rows(buf, list(values.T), 3, texts, chunk_rows=chunk_rows)
    assert buf.getvalue() == csv_text(values, 3, texts) == _csv_writer(values, 3, texts)


def test_csv_text_edges_and_refusals() -> None:
    assert csv_text(np.zeros((0, 4)), 1, []) == b""
    assert csv_text(np.ones((1, 0)), 0, ["X"]) == b"X\n"
    with pytest.raises(ValueError, match="2 texts for 1 rows"):
        csv_text(np.ones((1, 2)), 1, ["A", "B"])
    with pytest.raises(ValueError, match="needs? quoting"):
        csv_text(np.ones((1, 2)), 1, ["A,B"])
    with pytest.raises(ValueError, match="columns of"):
        write_csv_rows(io.BytesIO(), [np.ones(2), np.ones(3)], 1, ["A", "B"])
    empty = io.BytesIO()
    write_csv_rows(empty, [np.ones(0)], 0, [])
    assert empty.getvalue() == b""
