"""The figures' line decimation (``gcs_tools.flight.figures.envelope``): every bucket's
extremes kept in time order, gaps kept, short records untouched."""

from __future__ import annotations

import numpy as np

from gcs_tools.flight.figures import envelope


def test_envelope_keeps_each_runs_extremes_in_order() -> None:
    rng = np.random.default_rng(7)
    t = np.arange(30_001) * 0.01
    y = np.cumsum(rng.normal(size=t.size))
    y[12_345] = 1e3  # a one-sample spike must survive
    te, ye = envelope(t, y, buckets=1500)
    k = -(-t.size // 1500)  # samples per run
    runs = t.size // k
    assert ye.size <= 2 * runs + t.size % k and np.all(np.diff(te) > 0)
    assert ye.max() == 1e3 and ye.min() == y.min()
    for b in range(0, runs, 97):  # each run's minimum and maximum are drawn
        run = y[b * k:(b + 1) * k]
        inside = ye[(te >= t[b * k]) & (te <= t[(b + 1) * k - 1])]
        assert run.min() in inside and run.max() in inside
    assert np.all(np.isin(ye, y)) and np.array_equal(te, t[np.isin(t, te)])


def test_envelope_keeps_gaps_and_short_records() -> None:
    t = np.arange(10_000) * 0.01
    y = np.where(t < 50.0, np.nan, 2.0)  # a command target: NaN before its first command
    te, ye = envelope(t, y, buckets=1000)
    assert np.isnan(ye[te < 49.9]).all() and (ye[te >= 50.0] == 2.0).all()
    assert np.isnan(ye).any() and ye.size < y.size
    short_t, short_y = np.arange(100.0), np.arange(100.0) ** 2
    same_t, same_y = envelope(short_t, short_y, buckets=1000)
    assert same_t is short_t and same_y is short_y
