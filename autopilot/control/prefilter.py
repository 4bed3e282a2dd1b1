"""Second-order reference prefilters with magnitude, rate and acceleration limits.

Assumption 1 of the paper needs bounded ``x_d, x_d_dot, x_d_ddot``; the ERRATA asks for the
derivatives to come from the filter, never from differencing steps. The filter is

    x_ddot = sat_A( 2 zeta omega (v_cmd - x_dot) ),
    v_cmd  = sign(e) min( R, omega/(2 zeta) |e|, sqrt(2 c_b A |e|) ),   e = sat_M(r) - x,

which is exactly ``x_ddot = omega^2 (r - x) - 2 zeta omega x_dot`` while no limit binds. The
square-root branch (c_b = 0.9) brakes within the acceleration limit, with the branch's own
deceleration fed forward, so a large step with a small acceleration limit (the altitude
ramp: 500 m at 20 m/s with 2.5 m/s^2, where a linear rate command would overshoot by ~70 m)
arrives without overshoot.

Discretisation: ``n_sub`` equal sub-steps per call, constant acceleration over each sub-step
(``x += v h + a h^2/2``, ``v += a h``), so the outputs are exactly consistent: the reference
is piecewise quadratic with ``x_d_dot = v`` and ``x_d_ddot = a`` (first-order accurate with
respect to the continuous filter: 0.1 % of a step at omega h = 0.006). Deterministic for a given
``dt``; rate clamping is applied by shortening the acceleration, never by editing ``v``.

Pseudo-control hedging (ERRATA): the caller passes ``hedge``, an acceleration the actuators
could not deliver; the filter *state* is integrated with ``a - hedge`` while the returned
feed-forward acceleration is the unhedged ``a`` (standard PCH: the hedge must not feed straight
back into the command, see ``backstepping`` for the Lyapunov consequence).
"""

from __future__ import annotations

import math

from autopilot.protocol.jit import njit

BRAKE_FRACTION = 0.9
"""Share of the acceleration limit the square-root braking branch plans with [-]."""


@njit(cache=True)
def prefilter_accel(x, v, r, omega, zeta, lo, hi, rate_max, acc_max):
    """Unhedged acceleration of the limited second-order filter at state (x, v), input r."""
    rc = min(max(r, lo), hi)
    e = rc - x
    ae = abs(e)
    v_lin = omega / (2.0 * zeta) * ae
    v_brake = math.sqrt(2.0 * BRAKE_FRACTION * acc_max * ae)
    vmag = min(rate_max, v_lin, v_brake)
    sgn = 1.0 if e >= 0.0 else -1.0
    vcmd = sgn * vmag
    a = 2.0 * zeta * omega * (vcmd - v)
    if v_brake < v_lin and v_brake < rate_max and vmag > 0.0:
        # on the braking branch v_cmd changes at -c_b A sign(e) (v / v_cmd): feed it forward
        # so the state follows the parabola instead of lagging it (which would overshoot)
        a -= BRAKE_FRACTION * acc_max * sgn * min(max(v / vcmd, 0.0), 1.0)
    return min(max(a, -acc_max), acc_max)


@njit(cache=True)
def prefilter_step(x, v, r, hedge, dt, n_sub, omega, zeta, lo, hi, rate_max, acc_max,
                   a_offset=0.0):
    """Advance the prefilter by ``dt``.

    Returns ``(x_d, x_d_dot, x_d_ddot, x_next, v_next)``: the reference and its derivatives
    at the start of the interval (the feed-forward acceleration unhedged) and the state at its
    end. ``lo``/``hi`` are the magnitude limits, ``rate_max`` [units/s], ``acc_max``
    [units/s^2], ``hedge`` [units/s^2] is subtracted from the state's acceleration only;
    ``a_offset`` [units/s^2] is added to both (the decaying acceleration handed over at a
    mode switch, see ``law``). A state outside its rate or magnitude limits (re-initialised at
    an aircraft beyond them, or a lowered limit) returns within them at the acceleration
    limit rather than jumping.
    """
    x0 = x
    v0 = v
    a_out = prefilter_accel(x, v, r, omega, zeta, lo, hi, rate_max, acc_max) + a_offset
    n = max(int(n_sub), 1)
    h = dt / n
    for _ in range(n):
        a = prefilter_accel(x, v, r, omega, zeta, lo, hi, rate_max, acc_max) + a_offset - hedge
        vn = v + a * h
        if abs(v) <= rate_max:
            # keep |v| <= rate_max: shorten the acceleration so v lands on the bound
            if vn > rate_max:
                a = (rate_max - v) / h
            elif vn < -rate_max:
                a = (-rate_max - v) / h
        elif (v > 0.0 and a > 0.0) or (v < 0.0 and a < 0.0):
            a = 0.0  # outside the rate limit: never speed up
        xn = x + v * h + 0.5 * a * h * h
        vn = v + a * h
        if lo <= x <= hi:
            # magnitude limit: stop at the bound (possible only through the hedge)
            if xn > hi:
                xn = hi
                vn = min(vn, 0.0)
            elif xn < lo:
                xn = lo
                vn = max(vn, 0.0)
        elif (x > hi and vn > 0.0) or (x < lo and vn < 0.0):
            # started outside (re-initialised at an aircraft beyond the limit): only return
            xn = x
            vn = 0.0
        x = xn
        v = vn
    return x0, v0, a_out, x, v
