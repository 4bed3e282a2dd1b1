"""The laws' behaviour at the edges of the envelope (issue 13), as pure compiled pieces that
``law`` composes: the load-factor limits at the on-board mass, which roll axis the laws
use, the bank capture on the velocity-vector axis, the n_z inversion's low-pass at low
dynamic pressure.

The roll axis. The paper's roll angle is Euler's phi, singular at theta = +-90 deg
(Assumption 3) and, tracked at 25 deg of alpha, a roll about the body x axis that turns alpha
into sideslip. In PILOT and ATTITUDE, from ``roll_vv_alpha_rad`` of alpha (of the state, the
alpha command or PILOT's n_z target) or ``roll_vv_theta_rad`` of |theta| on, the laws track
sigma instead, the roll about the velocity vector integrated from the stability-axis roll
rate (:func:`autopilot.control.backstepping.backstepping_law_vv`): non-singular, and with beta
tracked at zero the rudder coordinates. Its command captures the roll target as a bank of the
velocity vector mu and holds the wings where they are where mu is undefined (|gamma| near
90 deg) or the target is out of reach (more than ~100 deg away: upside down over the top of a
loop, the target of a wings-level pull is 180 deg away, and rolling there while pulling
departs). The Euler law returns with alpha and |theta| below the thresholds by hystereses
and the aircraft upright; the paper's runs never leave it.
"""

from __future__ import annotations

import math

from numba import njit

from autopilot.control.backstepping import velocity_bank
from autopilot.control.outer import wrap_pi
from autopilot.control.param_layout import (
    P_KI_ALPHA,
    P_NZ_DESIGN_MASS_KG,
    P_NZ_MAX_G,
    P_NZ_MIN_G,
    P_ROLL_VV_ALPHA_RAD,
    P_ROLL_VV_THETA_RAD,
)
from autopilot.control.vectors import (
    M_CHI,
    M_PHI,
    M_SIGMA,
    M_VV,
    MODE_ATTITUDE,
    MODE_PILOT,
    N_ALPHA,
    N_PHI,
    N_THETA,
    T_MODE,
)
from autopilot.onboard_model import AC_MASS

VV_SIGMA_LIMIT_RAD = 1.0e3
"""sigma, the roll about the velocity vector, has no magnitude limit (a stand-in bound)."""
VV_ALPHA_HYSTERESIS_RAD = 3.0 * math.pi / 180.0
VV_THETA_HYSTERESIS_RAD = 15.0 * math.pi / 180.0
VV_UPRIGHT_RAD = 0.5 * math.pi
"""The Euler roll law returns only with |roll| below this (never inverted over a loop's top)."""
VV_COS_GAMMA_FULL = math.cos(45.0 * math.pi / 180.0)
VV_COS_GAMMA_ZERO = math.cos(60.0 * math.pi / 180.0)
"""The bank target is captured fully while cos(gamma) is above the first, not at all below
the second (the velocity vector's bank is undefined at gamma = +-90 deg): wings held there."""
VV_CAPTURE_FULL_RAD = 100.0 * math.pi / 180.0
VV_CAPTURE_ZERO_RAD = 120.0 * math.pi / 180.0
"""A bank target within the first of the velocity vector's bank is captured, beyond the
second it is not (the wings are held)."""
VV_CAPTURE_TAU_S = 0.5
"""Time constant of the bank capture's sigma command [s]: mu moves with beta at high alpha,
and an outer loop as fast as the inner one would feed the sideslip into the roll command."""


@njit(cache=True)
def load_factor_limits(P, ac):
    """The load-factor limits ``(n_z min, n_z max)`` [g] at the on-board mass ``ac[AC_MASS]``:
    ``nz_min_g``, ``nz_max_g`` up to ``nz_design_mass_kg``, above it both scaled by
    ``nz_design_mass_kg / mass`` (constant n_z W: MIL-A-8861B(AS) 3.1.1, the F-16 FLCS's
    lower g limit at heavy weight). At or below the design mass the scale is exactly 1."""
    scale = min(P[P_NZ_DESIGN_MASS_KG] / ac[AC_MASS], 1.0)
    return P[P_NZ_MIN_G] * scale, P[P_NZ_MAX_G] * scale


@njit(cache=True)
def velocity_vector_axis(was, eligible, alpha_gate, theta, phi, alpha_on, theta_on):
    """True while the laws roll about the velocity vector: ``eligible`` (PILOT or ATTITUDE)
    and, entering, ``alpha_gate > alpha_on`` or ``|theta| > theta_on``; once on (``was``)
    until ``alpha_gate``, ``|theta|`` are below them by the hystereses and ``|phi|`` below
    ``VV_UPRIGHT_RAD``. Angles [rad]."""
    if not eligible:
        return False
    if was:
        return not (alpha_gate < alpha_on - VV_ALPHA_HYSTERESIS_RAD
                    and abs(theta) < theta_on - VV_THETA_HYSTERESIS_RAD
                    and abs(phi) < VV_UPRIGHT_RAD)
    return alpha_gate > alpha_on or abs(theta) > theta_on


@njit(cache=True)
def sigma_command(sigma, last_cmd, alpha, beta, gb, bank_cmd, switched, dt):
    """The sigma command [rad] capturing the bank target ``bank_cmd`` [rad] as a bank of the
    velocity vector: a low-pass (``VV_CAPTURE_TAU_S``) towards ``sigma + wrap(bank_cmd -
    mu)``, weighted towards holding ``last_cmd`` (the wings where they are) where mu is
    undefined or the target out of reach (``VV_COS_GAMMA_*``, ``VV_CAPTURE_*``); on a switch
    of the axis the hold starts at ``sigma``. ``gb``: body-axis gravity direction."""
    mu, cos_gamma = velocity_bank(alpha, beta, gb)
    err = wrap_pi(bank_cmd - mu)
    w_gamma = (cos_gamma - VV_COS_GAMMA_ZERO) / (VV_COS_GAMMA_FULL - VV_COS_GAMMA_ZERO)
    w_err = (VV_CAPTURE_ZERO_RAD - abs(err)) / (VV_CAPTURE_ZERO_RAD - VV_CAPTURE_FULL_RAD)
    w = min(max(w_gamma, 0.0), 1.0) * min(max(w_err, 0.0), 1.0)
    prev = sigma if switched else last_cmd
    k = 1.0 - math.exp(-dt / VV_CAPTURE_TAU_S)
    return prev + w * k * (sigma + err - prev)


@njit(cache=True)
def inversion_tau_s(tau, qbar_ref, qbar):
    """Time constant [s] of the q and elevator low-passes inside the n_z inversion: ``tau``,
    lengthened in proportion below ``qbar_ref`` [Pa] of dynamic pressure ``qbar`` [Pa]. The
    elevator a pitch manoeuvre needs grows as 1/qbar, and through the inversion's
    C_Z(de_lp) it moves the alpha command: at low speed (after a max-performance turn) that
    feedback made the pitch loop oscillate (alpha 1-13 deg, n_z -0.3..2 g for 6 s); the
    longer low-pass keeps its loop gain as at ``qbar_ref``."""
    if qbar >= qbar_ref:
        return tau
    return tau * qbar_ref / max(qbar, 1.0)


@njit(cache=True)
def roll_axis(P, mem, nav, tgt, alpha_gate):
    """Step 3a of the control step (:mod:`autopilot.control.law`): the roll axis
    (:func:`velocity_vector_axis`);
    sigma restarts at 0 when it comes on. Returns ``(vv, switched)``; updates ``mem``."""
    mode = int(tgt[T_MODE])
    was = mem[M_VV] > 0.5
    vv = velocity_vector_axis(was, mode == MODE_PILOT or mode == MODE_ATTITUDE,
                              max(nav[N_ALPHA], alpha_gate), nav[N_THETA], nav[N_PHI],
                              P[P_ROLL_VV_ALPHA_RAD], P[P_ROLL_VV_THETA_RAD])
    mem[M_VV] = 1.0 if vv else 0.0
    if vv and not was:
        mem[M_SIGMA] = 0.0
    return vv, vv != was


@njit(cache=True)
def switch_roll_axis(P, mem, nav, vv, f1, g1, x2):
    """Bumpless re-initialisation of the roll prefilter at a switch of the roll axis: at the
    state (sigma = 0 or the Euler roll) with the rate that makes z2 = 0, as on a mode entry."""
    chi_term = P[P_KI_ALPHA + 2] * mem[M_CHI + 2]
    rate = f1[2] + g1[2, 0] * x2[0] + g1[2, 1] * x2[1] + g1[2, 2] * x2[2]
    if vv:
        mem[M_PHI] = mem[M_SIGMA]
    else:
        mem[M_PHI] = nav[N_PHI]
    mem[M_PHI + 1] = rate + chi_term
