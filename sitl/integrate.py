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

import numba as nb
import numpy as np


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
