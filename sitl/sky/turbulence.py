"""Dryden turbulence, MIL-F-8785C form (3.7.2.2, Table IV/V), exactly discretised.

The forming filters (V true airspeed, b span, s the Laplace variable in time; white noise of
unit one-sided spectral density, so that sigma^2 = integral_0^inf |H(j omega)|^2 d omega):

    H_u(s) = sigma_u sqrt(2 L_u / (pi V)) / (1 + (L_u / V) s)
    H_v(s) = sigma_v sqrt(L_v / (pi V)) (1 + sqrt(3) (L_v / V) s) / (1 + (L_v / V) s)^2
    H_w(s) = sigma_w sqrt(L_w / (pi V)) (1 + sqrt(3) (L_w / V) s) / (1 + (L_w / V) s)^2
    H_p(s) = sigma_w sqrt(0.8 / V) (pi / (4 b))^(1/6) / (L_w^(1/3) (1 + (4 b / (pi V)) s))
    H_q(s) = -(s / V) / (1 + (4 b / (pi V)) s) H_w(s)
    H_r(s) = +(s / V) / (1 + (3 b / (pi V)) s) H_v(s)

``model="1797"`` reads MIL-HDBK-1797 lengths (L_v, L_w half of MIL-F-8785C's) and uses its
spectra, which carry 2 L_v and 2 L_w: the same process (see ``sitl.sky.milspec``).

Sign convention. (u, v, w) is the velocity of the air mass and (p, q, r) its angular velocity,
both in body axes (the gust gradients as Etkin writes them, *Dynamics of Atmospheric Flight*:
p_g = dw_g/dy, q_g = -dw_g/dx, r_g = +dv_g/dx), so the aerodynamics sees the body velocity
minus (u, v, w) and the body rates minus (p, q, r), all three rates alike. MIL-F-8785C writes
H_q with +s/V and H_r with -s/V (its q_g = dw_g/dx, r_g = -dv_g/dx are the equivalent
*aircraft* rates, which add); JSBSim's Milspec model subtracts rates of the spec's sign. Only
the sign of q and r differs; their spectra are the spec's.

Discretisation. Taylor's frozen field: the gusts are functions of the distance flown x, and in
x every filter is fixed (s / V = d/dx; the V of the forming filters only converts spatial to
temporal spectra). One step of dt moves the aircraft dx = V dt through the field, so each step
uses the exact transition Phi = expm(A dx) of the spatial state space and the exact noise
covariance Q = P - Phi P Phi^T, P the stationary covariance (A P + P A^T + pi B B^T = 0; pi
because noise of unit one-sided spectral density is delta-correlated with strength pi): the
samples are exactly the continuous process at the distances flown, so variance and spectrum
do not depend on dt (holding the noise over the step would make them depend on it). Phi, P
and a Cholesky factor of Q are closed forms (lower-triangular 3x3 per channel: v with r, w
with q; scalar u and p), recomputed every step from the current V and L in a compiled
kernel, so a changing airspeed or altitude needs no cache and no tolerance. A changing V
changes only how far the aircraft moves through the field per step (the process in x stays
the spec's); a changing L re-scales the filter from that step on (the filters are built for
unit sigma, so a changing sigma only scales the output). At V = 0 the field is frozen (the
gust holds its value).

Random numbers come only from ``np.random.default_rng(seed)`` (PCG64), drawn in fixed blocks
of eight normals per step: bitwise reproducible from the seed. The state starts as a draw from
the stationary distribution at the first step's altitude (no start-up transient).

Read against: JSBSim ``FGWinds.cpp`` (ttMilspec: the same intensities and lengths, but a
first-order Euler recursion of Yeager's eqs. 30-35 whose variance depends on dt), Yeager,
NASA CR-1998-206937 (1998), MIL-F-8785C and MIL-HDBK-1797 (see ``sitl.sky.milspec``).
"""

from __future__ import annotations

import math

import numpy as np

from autopilot.protocol import jit as nb
from sitl.sky.milspec import (
    TurbulenceIntensity,
    check_model,
    intensity_si,
    level_tables,
    milspec_intensity,
)

__all__ = ["DrydenTurbulence", "TurbulenceIntensity", "milspec_intensity"]

SQRT3 = math.sqrt(3.0)
N_STATES = 8  # u, v-chain (3), w-chain (3), p
N_NOISE = 8  # one normal per state and step
NOISE_BLOCK = 1024  # steps of noise drawn at once
_SERIES_Z = 0.5  # |z| below which phi1, phi2 use their series


# ---------------------------------------------------------------------------------------------
# closed forms of the spatial state space


@nb.njit(cache=True)
def chain_parameters(length_m, lag_m):
    """(a, c, k1, k2) of a Dryden v/w filter of scale length ``length_m`` and its rate lag.

    States x1 = eta/(1 + L s), x2 = x1/(1 + L s), x3 = y/(1 + lag s) with the unit-variance
    output y = k1 x1 + k2 x2 = sqrt(L/pi) (1 + sqrt(3) L s)/(1 + L s)^2 eta; the angular gust
    is c (y - x3) = s/(1 + lag s) y. ``s`` = d/dx [1/m].
    """
    g = math.sqrt(length_m / math.pi)
    return 1.0 / length_m, 1.0 / lag_m, SQRT3 * g, (1.0 - SQRT3) * g


@nb.njit(cache=True)
def chain_matrix(a, c, k1, k2):
    """A of the chain: x1' = -a x1 + a eta, x2' = a x1 - a x2, x3' = c y - c x3 [1/m]."""
    m = np.zeros((3, 3))
    m[0, 0] = -a
    m[1, 0], m[1, 1] = a, -a
    m[2, 0], m[2, 1], m[2, 2] = c * k1, c * k2, -c
    return m


@nb.njit(cache=True)
def chain_stationary_cov(a, c, k1, k2):
    """P solving A P + P A^T + pi B B^T = 0 (B = [a, 0, 0]); A lower-triangular: substitution."""
    m = chain_matrix(a, c, k1, k2)
    p = np.zeros((3, 3))
    for i in range(3):
        for j in range(i + 1):
            rhs = -math.pi * a * a if (i == 0 and j == 0) else 0.0
            for k in range(i):
                rhs -= m[i, k] * p[k, j]
            for k in range(j):
                rhs -= m[j, k] * p[i, k]
            p[i, j] = rhs / (m[i, i] + m[j, j])
            p[j, i] = p[i, j]
    return p


@nb.njit(cache=True)
def _lag_integrals(a, c, dx):
    """i0 = int_0^dx e^{-c(dx-s)} e^{-a s} ds and i1 = int_0^dx s e^{-c(dx-s)} e^{-a s} ds.

    With z = (c - a) dx: i0 = e^{-a dx} dx phi1(z), i1 = e^{-a dx} dx^2 phi2(z), phi1 = (1 -
    e^-z)/z, phi2 = (z - 1 + e^-z)/z^2; their series near z = 0 (c close to a: low-altitude L
    near the rate lags), the closed forms (e^-a dx - e^-c dx)/(c - a) and
    ((z - 1) e^-a dx + e^-c dx)/(c - a)^2 elsewhere (bounded for either sign of z).
    """
    ea = math.exp(-a * dx)
    d = c - a
    z = d * dx
    if abs(z) < _SERIES_Z:
        # sum (-z)^n/(n+1)! and (-z)^n/(n+2)!; 20 terms reach round-off for |z| < 0.5
        phi1 = 0.0
        phi2 = 0.0
        term = 1.0  # (-z)^n / n!
        for n in range(20):
            phi1 += term / (n + 1)
            phi2 += term / ((n + 1) * (n + 2))
            term *= -z / (n + 1)
        return ea * dx * phi1, ea * dx * dx * phi2
    ec = math.exp(-c * dx)
    return (ea - ec) / d, ((z - 1.0) * ea + ec) / (d * d)


@nb.njit(cache=True)
def chain_transition(a, c, k1, k2, dx):
    """Phi = expm(A dx) of the chain in closed form (eigenvalues -a, -a, -c)."""
    ea = math.exp(-a * dx)
    i0, i1 = _lag_integrals(a, c, dx)
    f = np.zeros((3, 3))
    f[0, 0] = ea
    f[1, 0], f[1, 1] = a * dx * ea, ea
    f[2, 0], f[2, 1], f[2, 2] = c * (k1 * i0 + k2 * a * i1), c * k2 * i0, math.exp(-c * dx)
    return f


@nb.njit(cache=True)
def cholesky3(q):
    """Lower factor l with l l^T = q of a symmetric 3x3; pivots clamped at 0.

    Q = P - Phi P Phi^T of a one-input chain is positive definite but nearly singular for a
    short step (its smallest eigenvalue ~ dx^5); round-off can make a pivot slightly
    negative, and a zero there costs a variance of round-off size only.
    """
    lo = np.zeros((3, 3))
    for j in range(3):
        d = q[j, j]
        for k in range(j):
            d -= lo[j, k] * lo[j, k]
        if d <= 0.0:
            continue
        lo[j, j] = math.sqrt(d)
        for i in range(j + 1, 3):
            s = q[i, j]
            for k in range(j):
                s -= lo[i, k] * lo[j, k]
            lo[i, j] = s / lo[j, j]
    return lo


@nb.njit(cache=True)
def _chain_advance(x, i0, noise, a, c, k1, k2, dx, start):
    """x[i0:i0+3] <- Phi x + chol(Q) n; at ``start`` a draw from N(0, P) instead.

    Plain loops over 3x3 (no BLAS call, no temporaries beyond the four small matrices).
    """
    p = chain_stationary_cov(a, c, k1, k2)
    if start:  # Phi = 0: the whole stationary covariance
        f = np.zeros((3, 3))
        q = p
    else:
        f = chain_transition(a, c, k1, k2, dx)
        fp = np.zeros((3, 3))
        for i in range(3):
            for k in range(3):
                for m in range(3):
                    fp[i, m] += f[i, k] * p[k, m]
        q = np.empty((3, 3))
        for i in range(3):  # q = p - (f p) f^T
            for j in range(3):
                s = 0.0
                for m in range(3):
                    s += fp[i, m] * f[j, m]
                q[i, j] = p[i, j] - s
    lo = cholesky3(q)
    x0, x1, x2 = x[i0], x[i0 + 1], x[i0 + 2]
    n0, n1, n2 = noise[i0], noise[i0 + 1], noise[i0 + 2]
    for i in range(3):
        x[i0 + i] = (f[i, 0] * x0 + f[i, 1] * x1 + f[i, 2] * x2
                     + lo[i, 0] * n0 + lo[i, 1] * n1 + lo[i, 2] * n2)  # fmt: skip
    y = k1 * x[i0] + k2 * x[i0 + 1]
    return y, c * (y - x[i0 + 2])


@nb.njit(cache=True)
def _markov_advance(xk, n, dx, length, start):
    """Unit-variance first-order Gauss-Markov x <- e x + sqrt(1 - e^2) n, e = exp(-dx/L)."""
    if start:
        return n
    return math.exp(-dx / length) * xk + math.sqrt(-math.expm1(-2.0 * dx / length)) * n


@nb.njit(cache=True)
def roll_gust_sigma(sig_w, length_w, span_m):
    """RMS of p_g [rad/s]: H_p's sigma_w sqrt(0.8)(pi/4b)^(1/6)/L_w^(1/3) times 1/(1 + 4b/pi s)."""
    lag_p = 4.0 * span_m / math.pi
    gain = sig_w * math.sqrt(0.8) * (math.pi / (4.0 * span_m)) ** (1.0 / 6.0)
    gain /= length_w ** (1.0 / 3.0)
    return gain * math.sqrt(math.pi / (2.0 * lag_p))


@nb.njit(cache=True)
def dryden_advance(x, noise, dx, sig_u, sig_v, sig_w, len_u, len_v, len_w, span_m, start, out):
    """Advance state ``x`` (8, unit variance) by ``dx`` [m] flown; out = u,v,w [m/s], p,q,r [rad/s].

    Lengths are MIL-F-8785C's (the 1797 form passes 2 L_v, 2 L_w). q = -dw/dx, r = +dv/dx.
    """
    x[0] = _markov_advance(x[0], noise[0], dx, len_u, start)
    av, cv, k1v, k2v = chain_parameters(len_v, 3.0 * span_m / math.pi)
    yv, rv = _chain_advance(x, 1, noise, av, cv, k1v, k2v, dx, start)
    aw, cw, k1w, k2w = chain_parameters(len_w, 4.0 * span_m / math.pi)
    yw, qw = _chain_advance(x, 4, noise, aw, cw, k1w, k2w, dx, start)
    x[7] = _markov_advance(x[7], noise[7], dx, 4.0 * span_m / math.pi, start)
    out[0] = sig_u * x[0]
    out[1] = sig_v * yv
    out[2] = sig_w * yw
    out[3] = roll_gust_sigma(sig_w, len_w, span_m) * x[7]
    out[4] = -sig_w * qw
    out[5] = sig_v * rv


@nb.njit(cache=True)
def turbulence_step(x, noise, row, dx, altitude_m, use_level, poe_row_fps, w20_fps, hdbk1797,
                    fixed, span_m, start, out):  # fmt: skip
    """One step: the numbers at ``altitude_m`` (level) or ``fixed`` (6), then ``dryden_advance``.

    ``noise[row]`` drives the step (``noise[row + 1]`` too at ``start``); returns rows used.
    """
    if use_level:
        s_u, s_v, s_w, l_u, l_v, l_w = intensity_si(altitude_m, poe_row_fps, w20_fps, hdbk1797)
    else:
        s_u, s_v, s_w, l_u, l_v, l_w = fixed[0], fixed[1], fixed[2], fixed[3], fixed[4], fixed[5]
    if hdbk1797:  # the 1797 spectra carry 2 L_v and 2 L_w
        l_v, l_w = 2.0 * l_v, 2.0 * l_w
    used = 0
    if start:
        dryden_advance(x, noise[row], 0.0, s_u, s_v, s_w, l_u, l_v, l_w, span_m, True, out)
        used = 1
    dryden_advance(x, noise[row + used], dx, s_u, s_v, s_w, l_u, l_v, l_w, span_m, False, out)
    return used + 1


# ---------------------------------------------------------------------------------------------
# the stateful generator


class DrydenTurbulence:
    """Dryden gusts along the flight path, one step of ``dt_s`` at a time.

    Give exactly one of ``intensity`` (constant sigmas and lengths, read in ``model``'s form)
    or ``level`` (light / moderate / severe, sigmas and lengths of ``milspec_intensity`` at
    each step's altitude). ``span_m`` is the wing span b of the angular gust filters.
    """

    def __init__(
        self,
        dt_s: float,
        span_m: float,
        seed: int,
        intensity: TurbulenceIntensity | None = None,
        level: str | None = None,
        model: str = "8785c",
    ) -> None:
        if not (math.isfinite(dt_s) and dt_s > 0.0):
            raise ValueError(f"turbulence dt_s must be finite and > 0, got {dt_s!r}")
        if not (math.isfinite(span_m) and span_m > 0.0):
            raise ValueError(f"turbulence span_m must be finite and > 0, got {span_m!r}")
        if (intensity is None) == (level is None):
            raise ValueError("turbulence needs exactly one of intensity or level")
        self._hdbk1797 = check_model(model)
        self.dt_s = float(dt_s)
        self.span_m = float(span_m)
        self.level = level
        self.model = model
        self.intensity = intensity
        self._use_level = level is not None
        self._poe_row_fps, self._w20_fps = level_tables(level if level is not None else "moderate")
        if intensity is not None:
            i = intensity
            self._fixed = np.array([i.sigma_u_mps, i.sigma_v_mps, i.sigma_w_mps,
                                    i.length_u_m, i.length_v_m, i.length_w_m])  # fmt: skip
        else:
            self._fixed = np.zeros(6)
        self._rng = np.random.default_rng(seed)
        self._noise = np.empty((0, N_NOISE))
        self._next = 0
        self._x = np.zeros(N_STATES)
        self._out = np.zeros(6)
        self._started = False

    def intensity_at(self, altitude_m: float) -> TurbulenceIntensity:
        """The sigmas and lengths (in ``model``'s form) used at height ``altitude_m`` [m]."""
        if self.intensity is not None:
            return self.intensity
        assert self.level is not None
        return milspec_intensity(self.level, altitude_m, self.model)

    def step(self, airspeed_mps: float, altitude_m: float) -> tuple[np.ndarray, np.ndarray]:
        """Advance one step of dt_s; return (gust velocity, body axes u,v,w [m/s],
        gust angular rates p,q,r [rad/s]).

        ``airspeed_mps`` is the true airspeed (>= 0) over the step, ``altitude_m`` the height
        above ground; the rates are the air mass's (subtract them from the body rates).
        """
        if not (math.isfinite(airspeed_mps) and airspeed_mps >= 0.0):
            raise ValueError(
                f"turbulence airspeed_mps must be finite and >= 0, got {airspeed_mps!r}")
        if not math.isfinite(altitude_m):
            raise ValueError(f"turbulence altitude_m must be finite, got {altitude_m!r}")
        if self._next + 2 > len(self._noise):  # a whole block per draw keeps the stream fixed
            self._noise = np.concatenate(
                (self._noise[self._next:], self._rng.standard_normal((NOISE_BLOCK, N_NOISE))))
            self._next = 0
        self._next += turbulence_step(
            self._x, self._noise, self._next, float(airspeed_mps) * self.dt_s, float(altitude_m),
            self._use_level, self._poe_row_fps, self._w20_fps, self._hdbk1797, self._fixed,
            self.span_m, not self._started, self._out)
        self._started = True
        return self._out[:3].copy(), self._out[3:].copy()
