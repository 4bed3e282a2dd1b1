"""Reference prefilters: limits respected, derivatives consistent, linear response exact,
braking without overshoot, hedging only on the state."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from autopilot.control.prefilter import prefilter_step

D = math.pi / 180.0
DT = 0.01


def run(commands, omega=5.0, zeta=1.0, lo=-1.0, hi=1.0, rate=20 * D, acc=60 * D, n_sub=4,
        x0=0.0, v0=0.0, hedge=0.0, dt=DT):
    x, v = x0, v0
    out = []
    for r in commands:
        xd, vd, ad, x, v = prefilter_step(x, v, r, hedge, dt, n_sub, omega, zeta, lo, hi, rate,
                                          acc)
        out.append((xd, vd, ad))
    return np.array(out)


@settings(max_examples=60, deadline=None)
@given(st.lists(st.floats(-3.0, 3.0), min_size=1, max_size=8),
       st.floats(0.5, 20.0), st.floats(0.5, 2.0), st.floats(0.05, 3.0), st.floats(0.1, 20.0),
       st.integers(1, 8))
def test_limits_respected(levels, omega, zeta, rate, acc, n_sub):
    cmds = np.repeat(levels, 80)
    y = run(cmds, omega=omega, zeta=zeta, lo=-1.0, hi=1.5, rate=rate, acc=acc, n_sub=n_sub)
    assert np.all(y[:, 0] >= -1.0 - 1e-12) and np.all(y[:, 0] <= 1.5 + 1e-12)
    assert np.all(np.abs(y[:, 1]) <= rate * (1 + 1e-12))
    assert np.all(np.abs(y[:, 2]) <= acc * (1 + 1e-12))


def test_derivatives_are_consistent():
    """The reference is piecewise quadratic: with one sub-step x and v advance exactly by
    the returned derivatives; with several, by the trapezoid of v and within A dt."""
    cmds = np.concatenate([np.full(100, 0.1), np.full(150, -0.05), np.full(100, 0.02)])
    y = run(cmds, n_sub=1)
    x, v, a = y[:, 0], y[:, 1], y[:, 2]
    assert np.allclose(x[1:], x[:-1] + v[:-1] * DT + 0.5 * a[:-1] * DT**2, atol=1e-15)
    assert np.allclose(v[1:], v[:-1] + a[:-1] * DT, atol=1e-15)
    acc = 60 * D
    y = run(cmds, n_sub=4)
    x, v, a = y[:, 0], y[:, 1], y[:, 2]
    trap = x[:-1] + 0.5 * DT * (v[:-1] + v[1:])
    assert np.max(np.abs(x[1:] - trap)) <= 0.25 * acc * DT**2
    dv = np.diff(v) / DT
    assert np.all(np.abs(dv) <= acc * (1 + 1e-12))
    # where the acceleration is smooth, the mean acceleration over a step is a_k to O(dt)
    smooth = np.abs(np.diff(a)) < 0.02 * acc
    assert np.max(np.abs(dv - a[:-1])[smooth]) < 0.05 * acc


def test_linear_region_is_the_second_order_filter():
    """Small step: no limit binds and x follows r (1 - (1 + w t) exp(-w t)) (zeta = 1)."""
    w, r = 5.0, 0.01
    y = run(np.full(200, r), omega=w, rate=10.0, acc=100.0, n_sub=8)
    t = np.arange(200) * DT
    exact = r * (1 - (1 + w * t) * np.exp(-w * t))
    assert np.max(np.abs(y[:, 0] - exact)) < 2e-3 * r  # first-order sub-stepping
    exact_v = r * w * w * t * np.exp(-w * t)
    assert np.max(np.abs(y[:, 1] - exact_v)) < 2e-3 * r * w


def test_large_step_with_small_acceleration_limit_brakes_without_overshoot():
    """The altitude ramp: 500 m at 20 m/s with 2.5 m/s^2 (omega 1.5 would overshoot by ~70 m
    with a linear rate command)."""
    y = run(np.full(6000, -500.0), omega=1.5, lo=-1e4, hi=1e4, rate=20.0, acc=2.5)
    # a few cm where the braking parabola hands over to the linear approach (0.02 % of the step)
    assert y[:, 0].min() >= -500.0 - 0.1
    assert y[-1, 0] == pytest.approx(-500.0, abs=1e-3)
    assert np.min(y[:, 1]) == pytest.approx(-20.0, abs=1e-9)  # the ramp reaches the rate
    assert np.all(np.abs(y[:, 2]) <= 2.5 + 1e-12)


def test_magnitude_limit_clips_the_command():
    y = run(np.full(600, 5.0), lo=-0.2, hi=0.3, rate=1.0, acc=10.0)
    assert y[-1, 0] == pytest.approx(0.3, abs=1e-6)
    assert np.all(y[:, 0] <= 0.3 + 1e-12)


def test_hedge_slows_the_state_but_not_the_feedforward():
    x, v = 0.0, 0.0
    xd, vd, ad, x1, v1 = prefilter_step(x, v, 0.05, 0.0, DT, 1, 5.0, 1.0, -1, 1, 1.0, 10.0)
    xh, vh, ah, x2, v2 = prefilter_step(x, v, 0.05, 0.3, DT, 1, 5.0, 1.0, -1, 1, 1.0, 10.0)
    assert ah == ad  # the returned acceleration is the unhedged one (PCH)
    assert v2 == pytest.approx(v1 - 0.3 * DT)
    assert x2 == pytest.approx(x1 - 0.5 * 0.3 * DT**2)


def test_hedge_never_pushes_the_rate_beyond_its_limit():
    y = run(np.full(300, 1.0), rate=0.2, acc=1.0, hedge=-5.0)
    assert np.all(np.abs(y[:, 1]) <= 0.2 + 1e-12)


def test_deterministic():
    cmds = np.sin(np.arange(500) * 0.03)
    assert np.array_equal(run(cmds), run(cmds))
