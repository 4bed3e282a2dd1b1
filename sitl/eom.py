"""Rigid-body 6-DOF equations of motion over a flat, non-rotating earth (Stevens & Lewis 1.7).

Knows nothing of aircraft: forces and moments in body axes come in, state derivatives come
out. Attitude is a quaternion ``quat_nb`` (scalar first) rotating body vectors into NED, so
there is no singularity at theta = +-90 deg; Euler angles are outputs only.
Inertia tensor J = [[Jx, 0, -Jxz], [0, Jy, 0], [-Jxz, 0, Jz]] (S&L sign convention), with an
optional spinning-rotor angular momentum ``h_eng`` along body x (S&L eq. 3.3-8 with ``he``).
"""

from __future__ import annotations

import math

from autopilot.protocol import jit as nb

# Gain [1/s] of the term that pulls |q| back to 1 (S&L 1.8-17 style); small against the
# dynamics, large enough that integration round-off never accumulates.
QUAT_NORM_GAIN = 1.0


@nb.njit(cache=True, inline="always")
def dcm_nb(q0, q1, q2, q3):
    """Direction cosines body -> NED of a unit quaternion, as nine scalars (row major)."""
    return (
        q0 * q0 + q1 * q1 - q2 * q2 - q3 * q3, 2.0 * (q1 * q2 - q0 * q3), 2.0 * (q1 * q3 + q0 * q2),
        2.0 * (q1 * q2 + q0 * q3), q0 * q0 - q1 * q1 + q2 * q2 - q3 * q3, 2.0 * (q2 * q3 - q0 * q1),
        2.0 * (q1 * q3 - q0 * q2), 2.0 * (q2 * q3 + q0 * q1), q0 * q0 - q1 * q1 - q2 * q2 + q3 * q3,
    )  # fmt: skip


@nb.njit(cache=True)
def euler_from_quat(q0, q1, q2, q3):
    """(phi, theta, psi) [rad], Z-Y-X order, of a quaternion (normalised here)."""
    n = math.sqrt(q0 * q0 + q1 * q1 + q2 * q2 + q3 * q3)
    q0, q1, q2, q3 = q0 / n, q1 / n, q2 / n, q3 / n
    phi = math.atan2(2.0 * (q0 * q1 + q2 * q3), 1.0 - 2.0 * (q1 * q1 + q2 * q2))
    s = 2.0 * (q0 * q2 - q1 * q3)
    theta = math.asin(min(1.0, max(-1.0, s)))
    psi = math.atan2(2.0 * (q0 * q3 + q1 * q2), 1.0 - 2.0 * (q2 * q2 + q3 * q3))
    return phi, theta, psi


@nb.njit(cache=True)
def quat_from_euler(phi, theta, psi):
    """Quaternion body -> NED (scalar first) of Z-Y-X Euler angles [rad]."""
    cr, sr = math.cos(0.5 * phi), math.sin(0.5 * phi)
    cp, sp = math.cos(0.5 * theta), math.sin(0.5 * theta)
    cy, sy = math.cos(0.5 * psi), math.sin(0.5 * psi)
    return (cr * cp * cy + sr * sp * sy, sr * cp * cy - cr * sp * sy,
            cr * sp * cy + sr * cp * sy, cr * cp * sy - sr * sp * cy)


@nb.njit(cache=True)
def rigid_body_derivatives(x, fx, fy, fz, ml, mm, mn, mass, jx, jy, jz, jxz, h_eng, g, out):
    """Write d/dt of [pos_n(3), vel_b(3), quat_nb(4), omega_b(3)] into ``out[0:13]``.

    ``x[0:13]`` holds that state; the force (fx, fy, fz) [N] excludes gravity (added here,
    NED down); the moment (ml, mm, mn) [N m] is about the CG; both in body axes. Scalars, not
    arrays, so the hot path allocates nothing.
    """
    u, v, w = x[3], x[4], x[5]
    q0, q1, q2, q3 = x[6], x[7], x[8], x[9]
    p, q, r = x[10], x[11], x[12]
    n2 = q0 * q0 + q1 * q1 + q2 * q2 + q3 * q3
    inv_n = 1.0 / math.sqrt(n2)
    c = dcm_nb(q0 * inv_n, q1 * inv_n, q2 * inv_n, q3 * inv_n)
    # Navigation: NED velocity = C_nb v_b.
    out[0] = c[0] * u + c[1] * v + c[2] * w
    out[1] = c[3] * u + c[4] * v + c[5] * w
    out[2] = c[6] * u + c[7] * v + c[8] * w
    # Force equation in body axes: v_dot = F/m + C_bn [0 0 g] - omega x v.
    out[3] = fx / mass + g * c[6] + r * v - q * w
    out[4] = fy / mass + g * c[7] + p * w - r * u
    out[5] = fz / mass + g * c[8] + q * u - p * v
    # Attitude kinematics q_dot = q (x) [0, omega] / 2, plus the norm-keeping term.
    k = QUAT_NORM_GAIN * (1.0 - n2)
    out[6] = 0.5 * (-q1 * p - q2 * q - q3 * r) + k * q0
    out[7] = 0.5 * (q0 * p + q2 * r - q3 * q) + k * q1
    out[8] = 0.5 * (q0 * q - q1 * r + q3 * p) + k * q2
    out[9] = 0.5 * (q0 * r + q1 * q - q2 * p) + k * q3
    # Moment equation J omega_dot = M - omega x (J omega + h), h = [h_eng, 0, 0].
    hx = jx * p - jxz * r + h_eng
    hy = jy * q
    hz = jz * r - jxz * p
    mx = ml - (q * hz - r * hy)
    my = mm - (r * hx - p * hz)
    mz = mn - (p * hy - q * hx)
    det = jx * jz - jxz * jxz
    out[10] = (jz * mx + jxz * mz) / det
    out[11] = my / jy
    out[12] = (jxz * mx + jx * mz) / det
