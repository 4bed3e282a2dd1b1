"""The laws' behaviour at the edges of the envelope (issue 13), as pure compiled pieces that
``law`` composes: the load-factor limits at the on-board mass, which roll axis the laws
use, the bank capture on the velocity-vector axis, PILOT's roll-rate stick, the n_z
inversion's low-pass and its steady-manoeuvre inputs at low dynamic pressure.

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

The roll-rate stick (``pilot_roll_mode`` 1, off by default): in PILOT the roll axis is always
sigma, the lateral input a roll rate about the velocity vector (the sigma command a ramp at
that rate, the reference at the stick's own rate and acceleration limits); at zero rate the
reference stops and the bank of the velocity vector there is held by the same capture (sigma
itself held where that bank is undefined): through the vertical no Euler angle is used.

The n_z inversion below ``inversion_steady_qbar_pa``: the pitch rate and elevator of the
steady manoeuvre at the n_z reference replace the measured ones (:func:`inversion_inputs`).
"""

from __future__ import annotations

import math

from autopilot.control.backstepping import gravity_direction, velocity_bank
from autopilot.control.outer import wrap_pi
from autopilot.control.param_layout import (
    P_INVERSION_STEADY_QBAR_PA,
    P_KI_ALPHA,
    P_MOMENT_BIAS_GAIN,
    P_NZ_DESIGN_MASS_KG,
    P_NZ_MAX_G,
    P_NZ_MIN_G,
    P_PILOT_ROLL_ACC_MAX_RAD_S2,
    P_PILOT_ROLL_MODE,
    P_PILOT_ROLL_RATE_MAX_RAD_S,
    P_ROLL_VV_ACC_MAX_RAD_S2,
    P_ROLL_VV_ALPHA_RAD,
    P_ROLL_VV_RATE_MAX_RAD_S,
    P_ROLL_VV_THETA_RAD,
)
from autopilot.control.prefilter import BRAKE_FRACTION
from autopilot.control.vectors import (
    M_ALPHA_INV,
    M_CHI,
    M_D2,
    M_DELP,
    M_MU_HOLD,
    M_MU_HOLD_SET,
    M_PHI,
    M_QLP,
    M_SIGMA,
    M_SIGMA_CMD,
    M_VV,
    MODE_ATTITUDE,
    MODE_PILOT,
    N_ALPHA,
    N_BETA,
    N_PHI,
    N_THETA,
    N_V,
    T_MODE,
    T_P_RATE,
)
from autopilot.onboard_model import (
    AC_B,
    AC_C1,
    AC_CBAR,
    AC_G,
    AC_MASS,
    AC_S,
    AC_UMAX,
    AC_XCG,
    AC_XCG_REF,
    morelli_control_derivatives,
    morelli_core,
)
from autopilot.protocol.jit import njit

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


STEADY_FULL_FRACTION = 0.75
"""The inversion's steady-manoeuvre inputs are blended in from ``inversion_steady_qbar_pa``
down to this fraction of it, and used alone below (continuous in the dynamic pressure)."""
STEADY_ELEVATOR_NEWTON_STEPS = 4
"""Newton steps on C_m(de) = 0 per control step, from the last low-passed elevator (C_m is
a cubic in de, nearly linear: the steady elevator moves slowly, so a few steps converge)."""


@njit(cache=True)
def steady_pitch_inputs(c, ac, alpha_t, alpha, beta, gb, nz_d, v, de_start, cm_bias):
    """Pitch rate [rad/s] and elevator [rad] of the steady symmetric manoeuvre at the
    load-factor reference ``nz_d`` [g] and airspeed ``v`` [m/s], for the n_z inversion
    (Eq. 18) in place of the measured ones. The pitch rate is the flight-path rate
    ``q = g (n_z - g_zs) / V`` (S&L Eq. 2.5-1 with alpha_dot = 0 in steady flight),
    ``g_zs = -sin(alpha) gb_x + cos(alpha) gb_z`` gravity's stability-axis z component
    (= cos(gamma) cos(mu): body-axis ``gb``, state ``alpha`` [rad], no Euler angle); the
    elevator trims the pitch moment at the target alpha ``alpha_t`` [rad], C_m(alpha_t, beta,
    q, de) + ``cm_bias`` = 0 with the on-board C_m and the estimated moment bias as a pitch
    coefficient (Newton from ``de_start``, clipped to the position limit)."""
    q_ss = ac[AC_G] * (nz_d - (-math.sin(alpha) * gb[0] + math.cos(alpha) * gb[2])) / v
    umax = ac[AC_UMAX]
    de = min(max(de_start, -umax), umax)
    for _ in range(STEADY_ELEVATOR_NEWTON_STEPS):
        cm = morelli_core(c, alpha_t, beta, 0.0, q_ss, 0.0, de, 0.0, 0.0, v, ac[AC_XCG],
                          ac[AC_B], ac[AC_CBAR], ac[AC_XCG_REF])[4] + cm_bias
        dcm = morelli_control_derivatives(c, alpha_t, beta, de, ac[AC_XCG], ac[AC_B],
                                          ac[AC_CBAR], ac[AC_XCG_REF])[2]
        if dcm >= -1e-6:  # no pitch authority in the model here: keep the last value
            break
        de = min(max(de - cm / dcm, -umax), umax)
    return q_ss, de


@njit(cache=True)
def inversion_inputs(P, c, ac, mem, nav, nz_d, rho):
    """The pitch rate [rad/s] and elevator [rad] the n_z inversion (Eq. 18) takes: the
    low-passed measurements (the paper's law: ERRATA), at and above
    ``inversion_steady_qbar_pa`` of dynamic pressure exactly; below it blended towards those
    of the steady manoeuvre at ``nz_d`` [g] (:func:`steady_pitch_inputs`; fully from
    ``STEADY_FULL_FRACTION`` of it). Why: through the measured q and elevator the alpha
    command follows the aircraft's own pitching (pushing over takes trailing-edge-down
    elevator, whose lift makes the inversion lower alpha further), a loop whose gain grows as
    1/qbar; the steady values depend on the reference only, so the command cannot ring with
    the aircraft. ``rho`` [kg/m^3]."""
    q_lp = mem[M_QLP]
    de_lp = mem[M_DELP]
    qbar_on = P[P_INVERSION_STEADY_QBAR_PA]
    v = max(nav[N_V], 1.0)
    qbar = 0.5 * rho * v * v
    if qbar >= qbar_on:
        return q_lp, de_lp
    w = min((qbar_on - qbar) / ((1.0 - STEADY_FULL_FRACTION) * qbar_on), 1.0)
    gb = gravity_direction(nav[N_PHI], nav[N_THETA])
    # the moment bias d2 (pitch, [rad/s^2]) as the coefficient it stands for: the steady
    # elevator is then the one the law flies at that state (q_dot = c7 M + d2 = 0, S&L 3.3-8)
    cm_bias = (P[P_MOMENT_BIAS_GAIN] * mem[M_D2 + 1]
               / (ac[AC_C1 + 6] * qbar * ac[AC_S] * ac[AC_CBAR]))
    q_ss, de_ss = steady_pitch_inputs(c, ac, mem[M_ALPHA_INV], nav[N_ALPHA], nav[N_BETA], gb,
                                      nz_d, v, de_lp, cm_bias)
    return q_lp + w * (q_ss - q_lp), de_lp + w * (de_ss - de_lp)


@njit(cache=True)
def roll_axis(P, mem, nav, tgt, alpha_gate):
    """Step 3a of the control step (:mod:`autopilot.control.law`): the roll axis
    (:func:`velocity_vector_axis`; always the velocity vector with the roll-rate stick);
    sigma restarts at 0 when it comes on. Returns ``(vv, switched)``; updates ``mem``."""
    mode = int(tgt[T_MODE])
    was = mem[M_VV] > 0.5
    vv = rate_stick(P, tgt) or velocity_vector_axis(
        was, mode == MODE_PILOT or mode == MODE_ATTITUDE, max(nav[N_ALPHA], alpha_gate),
        nav[N_THETA], nav[N_PHI], P[P_ROLL_VV_ALPHA_RAD], P[P_ROLL_VV_THETA_RAD])
    mem[M_VV] = 1.0 if vv else 0.0
    if vv and not was:
        mem[M_SIGMA] = 0.0
    return vv, vv != was


@njit(cache=True)
def rate_stick(P, tgt):
    """True in PILOT with ``pilot_roll_mode`` 1: the lateral input is a roll rate."""
    return int(tgt[T_MODE]) == MODE_PILOT and P[P_PILOT_ROLL_MODE] > 0.5


@njit(cache=True)
def vv_roll_limits(P, tgt):
    """Rate [rad/s] and acceleration [rad/s^2] limits of the velocity-vector roll
    reference: the roll-rate stick's in :func:`rate_stick`, else ``roll_vv_*``."""
    if rate_stick(P, tgt):
        return P[P_PILOT_ROLL_RATE_MAX_RAD_S], P[P_PILOT_ROLL_ACC_MAX_RAD_S2]
    return P[P_ROLL_VV_RATE_MAX_RAD_S], P[P_ROLL_VV_ACC_MAX_RAD_S2]


@njit(cache=True)
def rate_stick_sigma_command(P, mem, tgt, alpha, beta, gb, switched, dt):
    """The sigma command [rad] of the roll-rate stick (``tgt[T_P_RATE]`` [rad/s], limited
    to ``pilot_roll_rate_max_rad_s``): while the rate is not zero the command moves at it
    (the prefilter follows a ramp at that rate); when it returns to zero the command jumps
    to where the roll reference stops braking at its acceleration limit (the prefilter's
    braking branch, ``prefilter.BRAKE_FRACTION``: no overshoot of the reference), and that
    bank of the velocity vector is held (:func:`sigma_command`, which holds sigma itself
    where the bank is undefined). Released where the bank is undefined (|gamma| beyond
    45 deg), sigma is held until it is defined again, and that bank is held from then on."""
    rate_max = P[P_PILOT_ROLL_RATE_MAX_RAD_S]
    rate = min(max(tgt[T_P_RATE], -rate_max), rate_max)
    prev = mem[M_SIGMA] if switched else mem[M_SIGMA_CMD]
    if rate != 0.0 or switched:
        mem[M_MU_HOLD_SET] = 0.0
    if rate != 0.0:
        return prev + rate * dt
    if abs(mem[M_MU_HOLD_SET]) < 0.5:  # the first step at zero rate: stop
        if not switched:
            v_ref = mem[M_PHI + 1]
            prev = mem[M_PHI] + v_ref * abs(v_ref) / (
                2.0 * BRAKE_FRACTION * P[P_PILOT_ROLL_ACC_MAX_RAD_S2])
        mem[M_MU_HOLD_SET] = -1.0
    mu, cos_gamma = velocity_bank(alpha, beta, gb)
    if mem[M_MU_HOLD_SET] < 0.0:  # stopped: the bank to hold once it is defined
        if cos_gamma >= VV_COS_GAMMA_FULL:
            mem[M_MU_HOLD] = wrap_pi(mu + prev - mem[M_SIGMA])
            mem[M_MU_HOLD_SET] = 1.0
        return prev
    return sigma_command(mem[M_SIGMA], prev, alpha, beta, gb, mem[M_MU_HOLD], False, dt)


@njit(cache=True)
def vv_roll_command(P, mem, tgt, alpha, beta, gb, bank_cmd, switched, dt):
    """The sigma command [rad] on the velocity-vector roll axis: the roll-rate stick's
    (:func:`rate_stick_sigma_command`) or the capture of the bank target ``bank_cmd`` [rad]
    (:func:`sigma_command`); kept in ``mem``."""
    if rate_stick(P, tgt):
        cmd = rate_stick_sigma_command(P, mem, tgt, alpha, beta, gb, switched, dt)
    else:
        cmd = sigma_command(mem[M_SIGMA], mem[M_SIGMA_CMD], alpha, beta, gb, bank_cmd,
                            switched, dt)
    mem[M_SIGMA_CMD] = cmd
    return cmd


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
