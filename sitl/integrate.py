"""Fixed-step fourth-order Runge-Kutta over any ``f(t, x, u, params) -> xdot``.

Knows nothing of the plant. ``make_rk4(f)`` compiles the integrator for a compiled ``f``
(numba dispatcher) as a closure, which numba can cache and inline (a dispatcher passed as a
run-time argument cannot be cached and costs ~10 us a call to dispatch). ``rk4_step_py`` is
the plain-Python twin for any Python callable. Controls are held constant over a step
(zero-order hold): no step straddles a command change.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from autopilot.protocol import jit as nb


def make_rk4(f: Any) -> tuple[Any, Any]:
    """Compiled ``(step, steps)`` for ``x_dot = f(t, x, u, params)``.

    ``step(t, x, u, dt, params)`` advances one RK4 step; ``steps(t, x, u, dt, n, params)``
    advances ``n`` steps with ``u`` held and returns the final state.
    """

    @nb.njit(cache=True)
    def step(t, x, u, dt, params):
        k1 = f(t, x, u, params)
        k2 = f(t + 0.5 * dt, x + (0.5 * dt) * k1, u, params)
        k3 = f(t + 0.5 * dt, x + (0.5 * dt) * k2, u, params)
        k4 = f(t + dt, x + dt * k3, u, params)
        return x + (dt / 6.0) * (k1 + 2.0 * (k2 + k3) + k4)

    @nb.njit(cache=True)
    def steps(t, x, u, dt, n, params):
        for i in range(n):
            x = step(t + i * dt, x, u, dt, params)
        return x

    return step, steps


def make_rk4_into(f_into: Any, in_place: Any = None) -> Any:
    """Compiled ``steps(t, x, u, dt, n, params)`` for an in-place ``f_into(t, x, u, params,
    out)``: the same RK4 as ``make_rk4`` but with five work vectors allocated once per call
    instead of ~ten temporaries per step (allocation dominates a 2 us plant step). It is
    :func:`make_rk4_in_place`'s steps (``in_place``, if the caller has them already) on a
    copy of ``x``: one RK4 body for both."""
    if in_place is None:
        in_place = make_rk4_in_place(f_into)

    @nb.njit(cache=True)
    def steps(t, x, u, dt, n, params):
        y = x.copy()
        in_place(t, y, u, dt, n, params, np.empty((5, x.size)))
        return y

    return steps


def make_rk4_in_place(f_into: Any, k1_given: bool = False) -> Any:
    """Compiled ``steps(t, x, u, dt, n, params, work)``: RK4 (``make_rk4``'s arithmetic)
    advancing ``x`` itself, with the caller's work vectors ``work`` (5 rows of ``x.size``), so a
    loop that integrates every period allocates nothing. The arithmetic is the same, operation
    for operation: the same state comes out bit for bit. With ``k1_given`` the caller has put
    ``f(t, x, u)`` in ``work[0]`` (a derivative it had computed anyway) and the first step
    does not evaluate it again."""

    @nb.njit(cache=True)
    def steps(t, x, u, dt, n, params, work):
        m = x.size
        k1, k2, k3, k4, tmp = work[0], work[1], work[2], work[3], work[4]
        h = 0.5 * dt
        for i in range(n):
            ti = t + i * dt
            if i > 0 or not k1_given:
                f_into(ti, x, u, params, k1)
            for j in range(m):
                tmp[j] = x[j] + h * k1[j]
            f_into(ti + h, tmp, u, params, k2)
            for j in range(m):
                tmp[j] = x[j] + h * k2[j]
            f_into(ti + h, tmp, u, params, k3)
            for j in range(m):
                tmp[j] = x[j] + dt * k3[j]
            f_into(ti + dt, tmp, u, params, k4)
            for j in range(m):
                x[j] = x[j] + (dt / 6.0) * (k1[j] + 2.0 * (k2[j] + k3[j]) + k4[j])

    return steps


def rk4_step_py(
    f: Callable[[float, np.ndarray, np.ndarray, Any], np.ndarray],
    t: float,
    x: np.ndarray,
    u: np.ndarray,
    dt: float,
    params: Any,
) -> np.ndarray:
    """Plain-Python RK4 step for any callable ``f``."""
    k1 = f(t, x, u, params)
    k2 = f(t + 0.5 * dt, x + 0.5 * dt * k1, u, params)
    k3 = f(t + 0.5 * dt, x + 0.5 * dt * k2, u, params)
    k4 = f(t + dt, x + dt * k3, u, params)
    return x + (dt / 6.0) * (k1 + 2.0 * (k2 + k3) + k4)
