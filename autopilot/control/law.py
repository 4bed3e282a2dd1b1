"""One control step of the whole autopilot, composed in a single compiled kernel.

Pure: ``control_step(P, c, ac, eng, mem, nav, tgt, dt) -> (mem_next, out)``. Every dynamic
element of the controller (prefilters, integrators, bias estimates, low-passes, the last
command for hedging) lives in the flat ``mem`` vector; the caller keeps it between steps.
The flat layouts below are used only at this boundary (``autopilot.core`` names them).

Order inside a step (all at the nav time t_k, then advanced to t_k + dt):
 1. low-passed q and elevator for the n_z inversion; force-coefficient biases
    ``b = lowpass(C_measured - C_model)`` with C_measured from the accelerometer; the
    angular-acceleration (moment) bias ``d2 = lowpass(x2_dot_measured - F2(x, u_measured))``
    with x2_dot_measured the difference of this frame's and the last frame's body rates over
    their time stamps (:func:`autopilot.control.backstepping.moment_bias_step`);
 2. airspeed prefilter (hedged against throttle saturation; in a speed increase beyond
    ``speed_boost_min_mps`` its rate limit is a share of the full engine's acceleration,
    military and afterburner) and throttle law (Eq. 30);
 3. outer longitudinal loop of the mode -> alpha command (ATTITUDE: the target, held
    within the alphas of the n_z limits; PILOT: prefiltered n_z -> C_Z inversion;
    AUTOPILOT: altitude -> flight path -> n_z (limited to the AUTOPILOT band) ->
    inversion; below ``inversion_steady_qbar_pa`` the inversion takes the steady
    manoeuvre's pitch rate and elevator, :func:`autopilot.control.envelope.inversion_inputs`),
    lateral commands (roll target or heading hold, beta 0 outside ATTITUDE);
    the roll axis: the paper's Euler roll angle, or in PILOT/ATTITUDE at high alpha (of
    the state, the command or PILOT's n_z target) and steep pitch the roll about the
    velocity vector sigma (:func:`autopilot.control.backstepping.backstepping_law_vv`),
    whose command captures the roll target as a bank of the velocity vector and holds the
    wings where that bank is undefined (near gamma = +-90 deg) or out of reach (inverted);
    with PILOT's roll-rate stick (``pilot_roll_mode`` 1) always sigma, commanded as a rate;
 4. hedge ``H G1 g2 (u_cmd(k-1) - u_measured(k))`` (bounded at 3x each reference's
    acceleration limit) and the alpha/beta/phi (sigma) prefilters; after a mode entry or
    a switch of the roll axis the last fed-forward reference acceleration is handed over
    as a decaying offset; on the Euler axis beyond |theta| = 80 deg the roll reference
    follows the aircraft (Assumption 3);
 5. the inner law selected by ``CTRL_LAW``: backstepping (cancelling ``d2`` as a known
    disturbance; the default), the gain-scheduled PI-LQR (:mod:`autopilot.control.lqr`) or
    the two-time-scale NDI (:mod:`autopilot.control.ndi`), on the same references, hedge,
    estimates and limits (the baselines fly the paper's Euler roll axis: the velocity-vector
    roll of step 3 is backstepping's); a change of law is handed over bumplessly at the step
    that sees it (:func:`_baseline_law`); surface commands clipped to the position limits
    (the hedge, not the clip, is what keeps the loop consistent with the limits);
 6. integrators ``chi += dt z1`` on axes whose error is inside the integration zone and
    whose surface was not saturated (frozen otherwise), bounded.
"""

from __future__ import annotations

import math

import numpy as np

from autopilot.control.backstepping import (
    backstepping_law,
    backstepping_law_from,
    backstepping_law_vv_from,
    design_x1,
    design_x1_vv,
    design_x2,
    gravity_direction,
    moment_bias_rows,
    solve3,
)
from autopilot.control.envelope import (
    VV_SIGMA_LIMIT_RAD,
    inversion_inputs,
    inversion_tau_s,
    load_factor_limits,
    roll_axis,
    switch_roll_axis,
    vv_roll_command,
    vv_roll_limits,
)
from autopilot.control.lqr import lqr_law, lqr_schedule
from autopilot.control.lyapunov import lyapunov_model_rates, lyapunov_values
from autopilot.control.ndi import ndi_law
from autopilot.control.outer import (
    airspeed_filter_step,
    along_path_acceleration,
    altitude_law,
    heading_to_bank,
    nz_to_alpha,
    speed_dynamics,
    velocity_law,
    wrap_pi,
)
from autopilot.control.param_layout import (
    P_AIRSPEED_FILTER_TAU_S,
    P_AIRSPEED_MAX_MPS,
    P_AIRSPEED_MIN_MPS,
    P_ALPHA_MAX_RAD,
    P_ALPHA_MIN_RAD,
    P_ALPHA_OMEGA,
    P_ALT_OMEGA,
    P_ALTITUDE_MAX_M,
    P_ALTITUDE_MIN_M,
    P_AUTOPILOT_NZ_MAX_G,
    P_AUTOPILOT_NZ_MIN_G,
    P_BANK_MAX_RAD,
    P_BETA_MAX_RAD,
    P_BETA_OMEGA,
    P_BIAS_GAIN,
    P_BIAS_TAU_S,
    P_CLIMB_RATE_MAX_MPS,
    P_CONTROL_RATE_HZ,
    P_CTRL_LAW,
    P_HEADING_GAIN,
    P_HEDGE_ALPHA,
    P_HEDGE_SPEED,
    P_INTEGRAL_LIMIT_RAD_S,
    P_INTEGRAL_ZONE_RAD,
    P_INVERSION_QBAR_REF_PA,
    P_INVERSION_TAU_S,
    P_K1,
    P_K2,
    P_K_GAMMA,
    P_K_H,
    P_K_V,
    P_KI_ALPHA,
    P_KI_V,
    P_LQR_INTEGRAL_LIMIT_RAD_S,
    P_MISSION_BANK_MAX_RAD,
    P_MODE_TRANSFER_TAU_S,
    P_MOMENT_BIAS_GAIN,
    P_MOMENT_BIAS_TAU_S,
    P_N,
    P_NDI_K_FAST,
    P_NDI_K_SLOW,
    P_NZ_OMEGA,
    P_PHI_OMEGA,
    P_PREFILTER_SUBSTEPS,
    P_ROLL_MAX_RAD,
    P_SPEED_BOOST_MIN_MPS,
    P_SPEED_OMEGA,
    P_SPEED_THRUST_SHARE,
    P_THROTTLE_MAX,
    P_THROTTLE_MIN,
    P_X2D_DOT_STEP_S,
)
from autopilot.control.prefilter import prefilter_accel, prefilter_step
from autopilot.control.vectors import *  # noqa: F403 - the layouts, re-exported
from autopilot.onboard_model import (
    AC_B,
    AC_CBAR,
    AC_G,
    AC_MASS,
    AC_S,
    AC_UMAX,
    AC_XCG,
    AC_XCG_REF,
    atmosphere,
    morelli_core,
    steady_thrust,
    thrust_from_power,
)
from autopilot.protocol.jit import njit

SPEED_INTEGRAL_MAX_MPS2 = 1.0
"""Bound on the speed law's integral term |k_I,V int z_V| [m/s^2] (a tenth of g: trims out
a mean error, never flies the aircraft)."""

HEDGE_MAX_FACTOR = 3.0
"""The hedge on each x1 reference is bounded by this multiple of its acceleration limit."""
COS_THETA_GUARD = math.cos(80.0 * math.pi / 180.0)
"""Beyond |theta| = 80 deg the roll reference is slaved to the aircraft."""

SPEED_RISING_MARGIN_MPS2 = 0.01
"""The airspeed reference counts as still rising from a large increase while its rate exceeds
``speed_rate_max`` by more than this [m/s^2] (a reference on its ordinary rate limit lands
on it to rounding)."""

MOMENT_BIAS_MAX_GAP_PERIODS = 10.0
"""Frames further apart than this many control periods do not update d2 (the difference
quotient would not be the acceleration at the present state); the estimate is re-anchored."""
MOMENT_BIAS_MIN_DT_S = 1e-7
"""Frames closer than this [s] (the same frame seen twice) do not update d2."""

# Which surface serves which x1 axis (alpha: elevator, beta: rudder, phi: aileron).
_AXIS_SURFACE = (0, 2, 1)


@njit(cache=True)
def _lp_gain(dt, tau):
    if tau <= 1e-9:
        return 1.0
    return 1.0 - math.exp(-dt / tau)


@njit(cache=True)
def _model_rate_derivative(c, ac, nav):
    """On-board model x2_dot = F2 at the measured state and surfaces, and the frame's x2."""
    v = max(nav[N_V], 1.0)
    rho, _, _ = atmosphere(nav[N_ALT])
    u0 = np.array((nav[N_DE], nav[N_DA], nav[N_DR]))
    a, _ = design_x2(c, ac, nav[N_ALPHA], nav[N_BETA], nav[N_P], nav[N_Q], nav[N_R], v, rho, u0)
    return a, np.array((nav[N_P], nav[N_Q], nav[N_R]))


@njit(cache=True)
def _anchor_moment_bias(mem, nav, a, x2):
    for i in range(3):
        mem[M_X2PREV + i] = x2[i]
        mem[M_A2PREV + i] = a[i]
    mem[M_TPREV] = nav[N_TIME]


@njit(cache=True)
def init_moment_bias(c, ac, mem, nav):
    """Fresh-start value of the moment bias (in place), ASSUMING STEADY FLIGHT (x2_dot = 0):
    ``d2 = 0 - F2(x, u_measured)``, so that at trim the law's first command is the measured
    surfaces (no engagement transient); the frame becomes the estimator's anchor. If the
    aircraft is in fact accelerating in rotation, the error decays with ``moment_bias_tau_s``.
    """
    a, x2 = _model_rate_derivative(c, ac, nav)
    for i in range(3):
        mem[M_D2 + i] = -a[i]
    _anchor_moment_bias(mem, nav, a, x2)


@njit(cache=True)
def update_estimates(c, ac, eng, mem, nav, dt, tau_bias, tau_inv, tau_moment, max_gap):
    """Low-passes of the n_z inversion, the force-coefficient bias estimates and the moment
    bias estimate (in place).

    ``C_meas = m f / (qbar S)`` from the accelerometer (x: minus the on-board thrust at the
    measured power); ``bias = lowpass(C_meas - C_model)``, over ``dt`` [s].

    ``d2`` (:func:`autopilot.control.backstepping.moment_bias_step`, time constant
    ``tau_moment`` [s]) over the interval between this frame's time stamp ``nav[N_TIME]`` and
    the anchor frame's, never an assumed period: a frame seen again (interval below
    ``MOMENT_BIAS_MIN_DT_S``) changes nothing; an interval longer than ``max_gap`` [s] or a
    time stamp going backwards only re-anchors (d2 held).
    """
    a_now, x2 = _model_rate_derivative(c, ac, nav)
    rho, _, a_snd = atmosphere(nav[N_ALT])
    _update_estimates_at(c, ac, eng, mem, nav, dt, tau_bias, tau_inv, tau_moment, max_gap,
                         a_now, x2, rho, a_snd)


@njit(cache=True)
def _update_estimates_at(c, ac, eng, mem, nav, dt, tau_bias, tau_inv, tau_moment, max_gap,
                         a_now, x2, rho, a_snd):
    """:func:`update_estimates` given ``(a_now, x2) = _model_rate_derivative(c, ac, nav)`` and
    ``(rho, _, a_snd) = atmosphere(nav[N_ALT])`` (the control step has them already)."""
    dtm = nav[N_TIME] - mem[M_TPREV]
    if dtm >= MOMENT_BIAS_MIN_DT_S:
        if dtm <= max_gap:
            d2 = moment_bias_rows(mem[M_D2:M_D2 + 3], mem[M_X2PREV:M_X2PREV + 3],
                                  mem[M_A2PREV:M_A2PREV + 3], x2, a_now, dtm, tau_moment)
            for i in range(3):
                mem[M_D2 + i] = d2[i]
        _anchor_moment_bias(mem, nav, a_now, x2)
    elif dtm < 0.0:
        _anchor_moment_bias(mem, nav, a_now, x2)

    alpha, beta, v = nav[N_ALPHA], nav[N_BETA], max(nav[N_V], 1.0)
    qs = max(0.5 * rho * v * v * ac[AC_S], 1.0)
    m = ac[AC_MASS]
    thrust = thrust_from_power(eng, nav[N_POWER], v / a_snd, nav[N_ALT])
    cx, cy, cz, _, _, _ = morelli_core(c, alpha, beta, nav[N_P], nav[N_Q], nav[N_R], nav[N_DE],
                                       nav[N_DA], nav[N_DR], v, ac[AC_XCG], ac[AC_B],
                                       ac[AC_CBAR], ac[AC_XCG_REF])
    meas0 = (m * nav[N_FX] - thrust) / qs
    meas1 = m * nav[N_FY] / qs
    meas2 = m * nav[N_FZ] / qs
    kb = _lp_gain(dt, tau_bias)
    mem[M_BIAS] += kb * (meas0 - cx - mem[M_BIAS])
    mem[M_BIAS + 1] += kb * (meas1 - cy - mem[M_BIAS + 1])
    mem[M_BIAS + 2] += kb * (meas2 - cz - mem[M_BIAS + 2])
    ki = _lp_gain(dt, tau_inv)
    mem[M_QLP] += ki * (nav[N_Q] - mem[M_QLP])
    mem[M_DELP] += ki * (nav[N_DE] - mem[M_DELP])


@njit(cache=True)
def enter_mode(P, c, ac, eng, mem_in, nav):
    """Bumpless re-initialisation of the prefilters at the current state (mode entry).

    alpha/beta/phi: x_d = x1 (z1 = 0) and x_d_dot = f1 + G1 x2 + K_I chi, the rate that makes
    x2d = x2 (z2 = 0); n_z at the measured load factor, altitude at the present altitude and
    climb rate. The next step hands the last fed-forward reference acceleration over to the
    new references as a decaying offset (``mode_transfer_tau_s``): a second-order prefilter's
    acceleration jumps with its input, and that acceleration goes straight into the surface
    command through x2d_dot, so without the hand-over "hold the present state" would still
    step the surfaces. The integrators, the force and moment bias estimates and the airspeed
    prefilter (active in every mode) are kept.
    """
    mem = mem_in.copy()
    v = max(nav[N_V], 1.0)
    rho, _, a_snd = atmosphere(nav[N_ALT])
    thrust = thrust_from_power(eng, nav[N_POWER], v / a_snd, nav[N_ALT])
    u0 = np.array((nav[N_DE], nav[N_DA], nav[N_DR]))
    bias = P[P_BIAS_GAIN] * mem[M_BIAS:M_BIAS + 3]
    f1, g1 = design_x1(c, ac, nav[N_ALPHA], nav[N_BETA], nav[N_PHI], nav[N_THETA], v, rho,
                       thrust, u0, bias)
    x1 = (nav[N_ALPHA], nav[N_BETA], nav[N_PHI])
    x2 = (nav[N_P], nav[N_Q], nav[N_R])
    slot = (M_ALPHA, M_BETA, M_PHI)
    for i in range(3):
        xdot = f1[i] + g1[i, 0] * x2[0] + g1[i, 1] * x2[1] + g1[i, 2] * x2[2]
        # at the state even beyond the prefilter's limits: it returns within them smoothly
        mem[slot[i]] = x1[i]
        mem[slot[i] + 1] = xdot + P[P_KI_ALPHA + i] * mem[M_CHI + i]
    nz = -nav[N_FZ] / ac[AC_G]
    nz_lo, nz_hi = load_factor_limits(P, ac)
    mem[M_NZ] = min(max(nz, nz_lo), nz_hi)
    mem[M_NZ + 1] = 0.0
    mem[M_ALT] = nav[N_ALT]
    mem[M_ALT + 1] = nav[N_HDOT]  # beyond the rate limit it decays at the acc. limit
    mem[M_ALPHA_INV] = nav[N_ALPHA]
    mem[M_ENTRY] = 1.0
    mem[M_VV] = 0.0  # a mode starts on the Euler roll axis; the next step may switch
    return mem


@njit(cache=True)
def reset_memory(P, c, ac, eng, nav):
    """Controller memory for a fresh start at the state ``nav``: force-coefficient biases at
    their instantaneous values (no estimator transient), the moment bias for steady flight
    (:func:`init_moment_bias`: x2_dot = 0 assumed), low-passes at the measurements, zero
    integrators, last command = measured surfaces, airspeed reference at the airspeed, the
    prefilters entered as by :func:`enter_mode` with a zero previous reference acceleration.
    At a trimmed state the first commands are then the measured surfaces."""
    mem = np.zeros(M_N)
    init_moment_bias(c, ac, mem, nav)
    update_estimates(c, ac, eng, mem, nav, 1.0, 0.0, 0.0, 1.0, 0.0)
    mem[M_UDES] = nav[N_DE]
    mem[M_UDES + 1] = nav[N_DA]
    mem[M_UDES + 2] = nav[N_DR]
    mem[M_SPEED] = nav[N_V]
    mem[M_SPEED + 1] = 0.0
    mem[M_VHAT] = max(nav[N_V], 1.0)
    mem[M_VINT] = 0.0
    # entry as for a mode switch, with no reference acceleration fed forward before (steady
    # flight, as for d2): the first step hands over minus the prefilters' initial
    # acceleration (e.g. beta from its trim value towards the 0 target), decaying, so that the
    # first command is the measured surfaces
    mem = enter_mode(P, c, ac, eng, mem, nav)
    return mem


@njit(cache=True)
def _speed_rate_limit(P, c, ac, eng, mem, nav, tgt, v, rho, mach, u0, bias):
    """Rate limit [m/s^2] of the airspeed reference: ``speed_rate_max``, except in a speed
    increase larger than ``speed_boost_min_mps`` (or while the reference is still rising
    faster than ``speed_rate_max`` from one), where it is ``speed_thrust_share`` of the
    acceleration the engine gives at full throttle: Eq. (26)'s ``f`` at the present thrust
    plus ``cos a cos b (T_max - T) / m``, ``T_max`` from the on-board map (military and
    afterburner) at the present Mach number and altitude. Decelerations are unchanged."""
    rate = P[P_SPEED_OMEGA + 2]
    share = P[P_SPEED_THRUST_SHARE]
    rising = mem[M_SPEED + 1] > rate + SPEED_RISING_MARGIN_MPS2
    if share <= 0.0 or not (tgt[T_V] - mem[M_SPEED] > P[P_SPEED_BOOST_MIN_MPS] or rising):
        return rate
    alt = nav[N_ALT]
    f, thrust = speed_dynamics(c, ac, eng, nav[N_ALPHA], nav[N_BETA], nav[N_PHI], nav[N_THETA],
                               nav[N_P], nav[N_Q], nav[N_R], v, rho, mach, alt, nav[N_POWER],
                               u0, bias)
    t_full = steady_thrust(eng, P[P_THROTTLE_MAX], mach, alt)
    a_full = f + math.cos(nav[N_ALPHA]) * math.cos(nav[N_BETA]) * (t_full - thrust) / ac[AC_MASS]
    return max(rate, share * a_full)


@njit(cache=True)
def _speed_and_throttle(P, c, ac, eng, mem, nav, tgt, dt, nsub, rho, mach, u0, bias):
    """Step 2: airspeed prefilter (hedged against throttle saturation) and the throttle law
    (Eq. 30), in every mode; updates ``mem``. Returns ``(thr, v_d, z_v, thrust, c_t)``.

    Two additions, off by default (0: Eq. 30 bit for bit): with ``airspeed_filter_tau_s`` the
    law regulates the complementary filter's airspeed, not the measured one; with ``ki_v``
    it adds an integral of z_V (frozen while the lever is on the limit it would push
    further, bounded at ``SPEED_INTEGRAL_MAX_MPS2``)."""
    o = P_SPEED_OMEGA
    v = max(nav[N_V], 1.0)
    rate_max = _speed_rate_limit(P, c, ac, eng, mem, nav, tgt, v, rho, mach, u0, bias)
    v_d, v_d_dot, _, xn, vn = prefilter_step(
        mem[M_SPEED], mem[M_SPEED + 1], tgt[T_V], P[P_HEDGE_SPEED] * mem[M_VHEDGE], dt, nsub,
        P[o], P[o + 1], P[P_AIRSPEED_MIN_MPS], P[P_AIRSPEED_MAX_MPS], rate_max, P[o + 3])
    mem[M_SPEED] = xn
    mem[M_SPEED + 1] = vn
    tau = P[P_AIRSPEED_FILTER_TAU_S]
    ki_v = P[P_KI_V]
    v_est = mem[M_VHAT] if tau > 0.0 else v
    a_integral = ki_v * mem[M_VINT] if ki_v > 0.0 else 0.0
    thr, vhedge, z_v, _, thrust, c_t = velocity_law(
        c, ac, eng, nav[N_ALPHA], nav[N_BETA], nav[N_PHI], nav[N_THETA], nav[N_P], nav[N_Q],
        nav[N_R], v, rho, mach, nav[N_ALT], nav[N_POWER], u0, bias, v_d, v_d_dot, P[P_K_V],
        P[P_THROTTLE_MIN], P[P_THROTTLE_MAX], v_est, a_integral)
    mem[M_VHEDGE] = vhedge
    if tau > 0.0:
        a_along = along_path_acceleration(nav[N_ALPHA], nav[N_BETA], nav[N_PHI], nav[N_THETA],
                                          nav[N_FX], nav[N_FY], nav[N_FZ], ac[AC_G])
        mem[M_VHAT] = airspeed_filter_step(v_est, v, a_along, dt, tau)
    else:
        mem[M_VHAT] = v  # ready for a filter switched on in flight
    if ki_v > 0.0:
        pushing = ((thr >= P[P_THROTTLE_MAX] and z_v < 0.0)
                   or (thr <= P[P_THROTTLE_MIN] and z_v > 0.0))
        if not pushing:
            lim = SPEED_INTEGRAL_MAX_MPS2 / ki_v
            mem[M_VINT] = min(max(mem[M_VINT] + dt * z_v, -lim), lim)
    return thr, v_d, z_v, thrust, c_t


@njit(cache=True)
def _alpha_within_load_limits(P, c, ac, mem, nav, alpha_cmd, rho, bias):
    """Envelope protection of ATTITUDE's alpha target: limited to the alphas at which the
    on-board C_Z inversion (Eq. 18, the same low-passed q and elevator) gives the load-factor
    limits (:func:`autopilot.control.envelope.load_factor_limits`), so an alpha target never
    asks for more load than PILOT may (at high speed 25 deg of alpha would be far beyond
    9 g). The inversions start from the alpha limits (the PILOT Newton start in ``mem`` is
    left alone). Inside the band the target passes unchanged (the paper's ATTITUDE law)."""
    v = max(nav[N_V], 1.0)
    nz_lo, nz_hi = load_factor_limits(P, ac)
    a_hi = nz_to_alpha(c, ac, nz_hi, nav[N_BETA], mem[M_QLP], mem[M_DELP], v, rho,
                       bias[2], P[P_ALPHA_MAX_RAD], P[P_ALPHA_MIN_RAD], P[P_ALPHA_MAX_RAD])
    a_lo = nz_to_alpha(c, ac, nz_lo, nav[N_BETA], mem[M_QLP], mem[M_DELP], v, rho,
                       bias[2], P[P_ALPHA_MIN_RAD], P[P_ALPHA_MIN_RAD], P[P_ALPHA_MAX_RAD])
    return min(max(alpha_cmd, a_lo), a_hi)


@njit(cache=True)
def _longitudinal_command(P, c, ac, mem, nav, tgt, dt, nsub, rho, bias, out):
    """Step 3, longitudinal: the mode's outer loop -> alpha command (ATTITUDE: the target;
    PILOT: prefiltered n_z -> C_Z inversion; AUTOPILOT/MISSION: altitude -> flight path ->
    n_z, limited to the AUTOPILOT band -> inversion); updates ``mem`` and the outer-loop
    entries of ``out``. Returns ``(alpha_cmd, nz_d)``."""
    mode = int(tgt[T_MODE])
    v = max(nav[N_V], 1.0)
    nz_d = 1.0  # ATTITUDE has no load-factor loop
    if mode == MODE_ATTITUDE:
        return _alpha_within_load_limits(P, c, ac, mem, nav, tgt[T_ALPHA], rho, bias), nz_d
    nz_lo, nz_hi = load_factor_limits(P, ac)
    if mode == MODE_PILOT:
        o = P_NZ_OMEGA
        nz_d, _, _, xn, vn = prefilter_step(
            mem[M_NZ], mem[M_NZ + 1], tgt[T_NZ], 0.0, dt, nsub, P[o], P[o + 1],
            nz_lo, nz_hi, P[o + 2], P[o + 3])
        mem[M_NZ] = xn
        mem[M_NZ + 1] = vn
    else:
        o = P_ALT_OMEGA
        climb = min(max(tgt[T_CLIMB], 0.1), P[P_CLIMB_RATE_MAX_MPS])
        h_d, h_d_dot, h_d_ddot, xn, vn = prefilter_step(
            mem[M_ALT], mem[M_ALT + 1], tgt[T_ALT], 0.0, dt, nsub, P[o], P[o + 1],
            P[P_ALTITUDE_MIN_M], P[P_ALTITUDE_MAX_M], climb, P[o + 2])
        mem[M_ALT] = xn
        mem[M_ALT + 1] = vn
        nz_d, gamma_d, _, z_h = altitude_law(nav[N_ALT], nav[N_HDOT], v, nav[N_PHI], h_d,
                                             h_d_dot, h_d_ddot, P[P_K_H], P[P_K_GAMMA],
                                             P[P_CLIMB_RATE_MAX_MPS], ac[AC_G])
        nz_d = min(max(nz_d, max(P[P_AUTOPILOT_NZ_MIN_G], nz_lo)),
                   min(P[P_AUTOPILOT_NZ_MAX_G], nz_hi))
        mem[M_NZ] = nz_d  # the n_z prefilter follows, for a bumpless PILOT entry
        mem[M_NZ + 1] = 0.0
        out[O_ALT_REF] = h_d
        out[O_HDOT_REF] = h_d_dot
        out[O_ZH] = z_h
        out[O_GAMMA_D] = gamma_d
    out[O_NZ_REF] = nz_d
    q_inv, de_inv = inversion_inputs(P, c, ac, mem, nav, nz_d, rho)
    alpha_cmd = nz_to_alpha(c, ac, nz_d, nav[N_BETA], q_inv, de_inv, v, rho, bias[2],
                            mem[M_ALPHA_INV], P[P_ALPHA_MIN_RAD], P[P_ALPHA_MAX_RAD])
    mem[M_ALPHA_INV] = alpha_cmd
    return alpha_cmd, nz_d


@njit(cache=True)
def _lateral_commands(P, ac, nav, tgt, nz_d, out):
    """Step 3, lateral: (beta, phi) commands -- the roll target or heading hold, beta 0
    outside ATTITUDE."""
    mode = int(tgt[T_MODE])
    if mode == MODE_ATTITUDE:
        return tgt[T_BETA], min(max(tgt[T_PHI], -P[P_ROLL_MAX_RAD]), P[P_ROLL_MAX_RAD])
    if mode == MODE_PILOT:
        return 0.0, min(max(tgt[T_PHI], -P[P_ROLL_MAX_RAD]), P[P_ROLL_MAX_RAD])
    if int(tgt[T_LAT]) == LAT_HEADING:
        v = max(nav[N_V], 1.0)
        phi_cmd = heading_to_bank(nav[N_PSI], tgt[T_HDG], v, P[P_HEADING_GAIN], P[P_BANK_MAX_RAD],
                                  ac[AC_G], nz_d)
        out[O_HDG_REF] = tgt[T_HDG]
        return 0.0, phi_cmd
    lim = P[P_MISSION_BANK_MAX_RAD] if mode == MODE_MISSION else P[P_BANK_MAX_RAD]
    return 0.0, min(max(tgt[T_PHI], -lim), lim)


@njit(cache=True)
def _hedge(P, mem, u0, g1, g2):
    """Step 4a: pseudo-control hedge ``H G1 g2 (u_cmd(k-1) - u_meas(k))``, unbounded."""
    du = (mem[M_UDES] - u0[0], mem[M_UDES + 1] - u0[1], mem[M_UDES + 2] - u0[2])
    w = (g2[0, 0] * du[0] + g2[0, 1] * du[1] + g2[0, 2] * du[2],
         g2[1, 0] * du[0] + g2[1, 1] * du[1] + g2[1, 2] * du[2],
         g2[2, 0] * du[0] + g2[2, 1] * du[1] + g2[2, 2] * du[2])
    hedge = np.empty(3)
    for i in range(3):
        hedge[i] = P[P_HEDGE_ALPHA + i] * (g1[i, 0] * w[0] + g1[i, 1] * w[1] + g1[i, 2] * w[2])
    return hedge


@njit(cache=True)
def _x1_references(P, mem, nav, tgt, dt, nsub, cmd, hedge, f1, g1, x2, vv, switched):
    """Step 4b: the alpha/beta/phi prefilters, each hedged (bounded at HEDGE_MAX_FACTOR times
    its acceleration limit, ``hedge`` clipped in place); after a mode entry (or a switch of
    the roll axis, ``switched``) the last fed-forward reference acceleration is handed over as
    a decaying offset; with the Euler roll axis, beyond |theta| = 80 deg the roll reference
    follows the aircraft (Assumption 3); with the velocity-vector roll axis (``vv``) the third
    reference is sigma's, unbounded, at its own rate and acceleration limits. Updates ``mem``;
    returns ``(x1d, x1d_dot, x1d_ddot)``."""
    phi, theta = nav[N_PHI], nav[N_THETA]
    near_vertical = math.cos(theta) < COS_THETA_GUARD and not vv
    lo2 = -VV_SIGMA_LIMIT_RAD if vv else -P[P_ROLL_MAX_RAD]
    hi2 = VV_SIGMA_LIMIT_RAD if vv else P[P_ROLL_MAX_RAD]
    lo = (P[P_ALPHA_MIN_RAD], -P[P_BETA_MAX_RAD], lo2)
    hi = (P[P_ALPHA_MAX_RAD], P[P_BETA_MAX_RAD], hi2)
    pf = (P_ALPHA_OMEGA, P_BETA_OMEGA, P_PHI_OMEGA)
    slot = (M_ALPHA, M_BETA, M_PHI)
    x1d = np.empty(3)
    x1d_dot = np.empty(3)
    x1d_ddot = np.empty(3)
    entry = mem[M_ENTRY] > 0.5
    decay = math.exp(-dt / max(P[P_MODE_TRANSFER_TAU_S], 1e-6))
    for i in range(3):
        o = pf[i]
        rate = P[o + 2]
        acc = P[o + 3]
        if i == 2 and vv:
            rate, acc = vv_roll_limits(P, tgt)
        # pseudo-control hedging, bounded: beyond a few times the reference's own acceleration
        # limit the deficit is saturation, which the hedge cannot usefully absorb
        hmax = HEDGE_MAX_FACTOR * acc
        hedge[i] = min(max(hedge[i], -hmax), hmax)
        if i == 2 and near_vertical:
            # near the vertical the roll angle is ill-defined (Assumption 3, Eq. 7): the roll
            # reference follows the aircraft passively (z1_phi = 0, no reference acceleration)
            # until |theta| < 80 deg, then returns to the target within its limits
            phi_dot = f1[2] + g1[2, 0] * x2[0] + g1[2, 1] * x2[1] + g1[2, 2] * x2[2]
            x1d[2] = phi
            x1d_dot[2] = phi_dot
            x1d_ddot[2] = 0.0
            mem[M_PHI] = phi
            mem[M_PHI + 1] = phi_dot
            mem[M_APREV + 2] = 0.0
            mem[M_XFER + 2] = 0.0
            continue
        if entry or (i == 2 and switched):
            a_new = prefilter_accel(mem[slot[i]], mem[slot[i] + 1], cmd[i], P[o], P[o + 1],
                                    lo[i], hi[i], rate, acc)
            mem[M_XFER + i] = mem[M_APREV + i] - a_new
        xd, vd, ad, xn, vn = prefilter_step(mem[slot[i]], mem[slot[i] + 1], cmd[i], hedge[i],
                                            dt, nsub, P[o], P[o + 1], lo[i], hi[i], rate,
                                            acc, mem[M_XFER + i])
        x1d[i] = xd
        x1d_dot[i] = vd
        x1d_ddot[i] = ad
        mem[slot[i]] = xn
        mem[slot[i] + 1] = vn
        mem[M_APREV + i] = ad
        mem[M_XFER + i] *= decay
    mem[M_ENTRY] = 0.0
    return x1d, x1d_dot, x1d_ddot


@njit(cache=True)
def _inversion_tau_s(P, nav, rho):
    """:func:`autopilot.control.envelope.inversion_tau_s` at the present dynamic pressure."""
    v = max(nav[N_V], 1.0)
    return inversion_tau_s(P[P_INVERSION_TAU_S], P[P_INVERSION_QBAR_REF_PA], 0.5 * rho * v * v)


@njit(cache=True)
def _alpha_for_gate(P, c, ac, mem, nav, tgt, rho, bias, alpha_cmd):
    """The alpha command, and in PILOT the alpha the load-factor TARGET needs (Eq. 18 at the
    present state), so a roll into a hard pull starts on the velocity-vector axis before the
    load-factor reference has ramped up [rad]."""
    if int(tgt[T_MODE]) != MODE_PILOT:
        return alpha_cmd
    v = max(nav[N_V], 1.0)
    nz_lo, nz_hi = load_factor_limits(P, ac)
    a_t = nz_to_alpha(c, ac, min(max(tgt[T_NZ], nz_lo), nz_hi), nav[N_BETA],
                      mem[M_QLP], mem[M_DELP], v, rho, bias[2], P[P_ALPHA_MAX_RAD],
                      P[P_ALPHA_MIN_RAD], P[P_ALPHA_MAX_RAD])
    return max(alpha_cmd, a_t)


@njit(cache=True)
def _integrator_gates(P, mem, x1, x1d):
    """Step 5a: 1 on axes whose error is inside the integration zone and whose surface was
    not saturated at the last step, 0 (frozen) otherwise."""
    gate = np.zeros(3)
    for i in range(3):
        if (P[P_KI_ALPHA + i] > 0.0 and abs(x1[i] - x1d[i]) < P[P_INTEGRAL_ZONE_RAD]
                and mem[M_SAT + _AXIS_SURFACE[i]] < 0.5):
            gate[i] = 1.0
    return gate


@njit(cache=True)
def _clip_surfaces(ac, mem, u):
    """Step 5b: surface commands clipped to the position limits; saturation flags and the
    unclipped command kept for the next step's gates and hedge."""
    u_cmd = np.empty(3)
    for j in range(3):
        umax = ac[AC_UMAX + j]
        u_cmd[j] = min(max(u[j], -umax), umax)
        mem[M_SAT + j] = 1.0 if abs(u[j]) >= umax else 0.0
        mem[M_UDES + j] = u[j]
    return u_cmd


@njit(cache=True)
def _integrate(P, mem, dt, chi, gate, z1):
    """Step 6: integrators ``chi += dt z1`` (frozen axes keep their value), bounded; returns
    chi_dot."""
    chi_dot = np.empty(3)
    for i in range(3):
        chi_dot[i] = gate[i] * z1[i]
        lim = P[P_INTEGRAL_LIMIT_RAD_S]
        mem[M_CHI + i] = min(max(chi[i] + dt * chi_dot[i], -lim), lim)
    return chi_dot


@njit(cache=True)
def _selected_law(P):
    """The inner law P selects (backstepping if the LQR's gain table is missing)."""
    law_id = int(P[P_CTRL_LAW])
    if law_id == LAW_LQR and P.size <= P_N + 2:
        return LAW_BACKSTEPPING
    return law_id


@njit(cache=True)
def _baseline_law(P, c, ac, mem, nav, dt, law_id, x1, x2, chi, gate, x1d, x1d_dot, x1d_ddot,
                  ki, v, rho, thrust, u0, bias, d2):
    """Steps 5-6 with a baseline law (or the first backstepping step after one): the law's
    command and its integrators (in place). A change of law is a hand-over at this step:
    the PI-LQR's integrators are back-calculated so that its first command is the last
    command (``u_noint - Ki xi = u_des(k-1)``: the classic bumpless transfer of a PI law);
    the backstepping and NDI laws, whose command at a steady state is the measured surfaces
    through the moment bias estimate, share the integrators ``chi`` (the same integral of
    z1 in the same x1 loop) and start them from zero after the LQR. Returns ``(u, z1, z2,
    x2d, chi, v1, v2)``, ``x2d`` the law's rate reference."""
    switched = int(mem[M_LAW]) != law_id
    if switched and int(mem[M_LAW]) == LAW_LQR:
        for i in range(3):
            mem[M_CHI + i] = 0.0
            chi[i] = 0.0
    mem[M_LAW] = law_id
    theta = nav[N_THETA]
    if law_id == LAW_LQR:
        blk = lqr_schedule(P[P_N:], nav[N_ALT], 0.5 * rho * v * v)
        xi = mem[M_XI:M_XI + 3].copy()
        u, u_noint, k_i, z1, z2, x2d = lqr_law(blk, x1, x2, x1d, x1d_dot, x1d_ddot, xi)
        lim = P[P_LQR_INTEGRAL_LIMIT_RAD_S]
        if switched:
            xi = solve3(k_i, u_noint - mem[M_UDES:M_UDES + 3])
            for i in range(3):
                xi[i] = min(max(xi[i], -lim), lim)
            for i in range(3):
                u[i] = u_noint[i] - (k_i[i, 0] * xi[0] + k_i[i, 1] * xi[1]
                                     + k_i[i, 2] * xi[2])
        for i in range(3):
            mem[M_XI + i] = min(max(xi[i] + dt * gate[i] * z1[i], -lim), lim)
        chi_out = mem[M_XI:M_XI + 3]
        v1, v2 = lyapunov_values(z1, z2, xi, np.zeros(3))
        return u, z1, z2, x2d, chi_out, v1, v2
    if law_id == LAW_NDI:
        u, z1, z2, x2d, _, _ = ndi_law(c, ac, x1, x2, theta, chi, x1d, x1d_dot, x1d_ddot,
                                       P[P_NDI_K_SLOW], P[P_NDI_K_FAST], ki, v, rho, thrust,
                                       u0, bias, d2)
    else:
        u, z1, z2, x2d, _, _, _, _, _, _, _, _, _ = backstepping_law(
            c, ac, x1, x2, theta, chi, gate, x1d, x1d_dot, x1d_ddot, P[P_K1], P[P_K2], ki, v,
            rho, thrust, u0, bias, d2, P[P_X2D_DOT_STEP_S])
    _integrate(P, mem, dt, chi, gate, z1)
    v1, v2 = lyapunov_values(z1, z2, chi, ki)
    return u, z1, z2, x2d, mem[M_CHI:M_CHI + 3], v1, v2


@njit(cache=True)
def control_step(P, c, ac, eng, mem_in, nav, tgt, dt):
    """One control step; returns ``(mem_next, out)`` (layouts ``M_*``, ``O_*``). The numbered
    steps are those of the module docstring."""
    mem = mem_in.copy()
    out = np.full(O_N, np.nan)
    alpha, beta, phi, theta = nav[N_ALPHA], nav[N_BETA], nav[N_PHI], nav[N_THETA]
    p, q, r = nav[N_P], nav[N_Q], nav[N_R]
    v = max(nav[N_V], 1.0)
    nsub = int(P[P_PREFILTER_SUBSTEPS])
    rho, _, a_snd = atmosphere(nav[N_ALT])
    mach = v / a_snd
    u0 = np.array((nav[N_DE], nav[N_DA], nav[N_DR]))
    x1 = np.array((alpha, beta, phi))
    x2 = np.array((p, q, r))

    # the model's body-rate derivative and control effectiveness at the measured state and
    # surfaces: the moment bias's model term (step 1), the hedge (4) and the law (5)
    f2, g2 = design_x2(c, ac, alpha, beta, p, q, r, v, rho, u0)

    # 1. estimates
    _update_estimates_at(c, ac, eng, mem, nav, dt, P[P_BIAS_TAU_S],
                         _inversion_tau_s(P, nav, rho), P[P_MOMENT_BIAS_TAU_S],
                         MOMENT_BIAS_MAX_GAP_PERIODS / P[P_CONTROL_RATE_HZ], f2, x2, rho, a_snd)
    bias = P[P_BIAS_GAIN] * mem[M_BIAS:M_BIAS + 3]
    d2 = P[P_MOMENT_BIAS_GAIN] * mem[M_D2:M_D2 + 3]
    # 2. airspeed reference and throttle (every mode)
    thr, v_d, z_v, thrust, c_t = _speed_and_throttle(P, c, ac, eng, mem, nav, tgt, dt, nsub,
                                                     rho, mach, u0, bias)
    # 3. outer loops -> alpha, beta, phi commands
    alpha_cmd, nz_d = _longitudinal_command(P, c, ac, mem, nav, tgt, dt, nsub, rho, bias, out)
    beta_cmd, phi_cmd = _lateral_commands(P, ac, nav, tgt, nz_d, out)
    out[O_ALPHA_CMD] = alpha_cmd
    law_id = _selected_law(P)
    if law_id == LAW_BACKSTEPPING:
        vv, switched = roll_axis(P, mem, nav, tgt, _alpha_for_gate(P, c, ac, mem, nav, tgt,
                                                                   rho, bias, alpha_cmd))
    else:  # the baselines fly the paper's Euler roll axis
        vv, switched = False, mem[M_VV] > 0.5
        mem[M_VV] = 0.0
    gb = gravity_direction(phi, theta)
    if vv:
        phi_cmd = vv_roll_command(P, mem, tgt, alpha, beta, gb, phi_cmd, switched, dt)
        x1[2] = mem[M_SIGMA]
    # 4. hedge and the x1 prefilters
    if vv:
        f1, g1 = design_x1_vv(c, ac, alpha, beta, gb, v, rho, thrust, u0, bias)
    else:
        f1, g1 = design_x1(c, ac, alpha, beta, phi, theta, v, rho, thrust, u0, bias)
    if switched:
        switch_roll_axis(P, mem, nav, vv, f1, g1, x2)
    hedge = _hedge(P, mem, u0, g1, g2)
    x1d, x1d_dot, x1d_ddot = _x1_references(P, mem, nav, tgt, dt, nsub,
                                            (alpha_cmd, beta_cmd, phi_cmd), hedge, f1, g1, x2,
                                            vv, switched)
    # 5. integrator gates, then the inner law (backstepping unless CTRL_LAW selects a baseline)
    ki = np.array((P[P_KI_ALPHA], P[P_KI_ALPHA + 1], P[P_KI_ALPHA + 2]))
    chi = mem[M_CHI:M_CHI + 3].copy()
    gate = _integrator_gates(P, mem, x1, x1d)
    if law_id != LAW_BACKSTEPPING or mem[M_LAW] != LAW_BACKSTEPPING:
        u, z1, z2, x2d, chi_out, v1, v2 = _baseline_law(
            P, c, ac, mem, nav, dt, law_id, x1, x2, chi, gate, x1d, x1d_dot, x1d_ddot, ki, v,
            rho, thrust, u0, bias, d2)
        u_cmd = _clip_surfaces(ac, mem, u)
        v1_dot = v2_dot = v1m = v2m = math.nan  # no Lyapunov function is designed
    else:
        if vv:
            (u, z1, z2, x2d, x2d_dot, x1_dot, g1b, g2b, f2b, v1, v2, v1_dot,
             v2_dot) = backstepping_law_vv_from(f1, g1, f2, g2, c, ac, x1, x2, gb, chi, gate,
                                                x1d, x1d_dot, x1d_ddot, P[P_K1], P[P_K2], ki,
                                                v, rho, thrust, u0, bias, d2,
                                                P[P_X2D_DOT_STEP_S])
            # sigma integrates the stability-axis roll rate (forward, over this period)
            mem[M_SIGMA] += dt * (p * math.cos(alpha) + r * math.sin(alpha))
        else:
            (u, z1, z2, x2d, x2d_dot, x1_dot, g1b, g2b, f2b, v1, v2, v1_dot,
             v2_dot) = backstepping_law_from(f1, g1, f2, g2, c, ac, x1, x2, theta, chi, gate,
                                             x1d, x1d_dot, x1d_ddot, P[P_K1], P[P_K2], ki, v,
                                             rho, thrust, u0, bias, d2, P[P_X2D_DOT_STEP_S])
        u_cmd = _clip_surfaces(ac, mem, u)
        # 6. integrators
        chi_dot = _integrate(P, mem, dt, chi, gate, z1)
        chi_out = mem[M_CHI:M_CHI + 3]

        # Lyapunov rates along the model (with the moment bias d2 it cancels) with the
        # surfaces where they are (not where commanded)
        z1_dot = (x1_dot[0] - x1d_dot[0], x1_dot[1] - x1d_dot[1], x1_dot[2] - x1d_dot[2])
        z2_dot = (f2b[0] + d2[0] - x2d_dot[0], f2b[1] + d2[1] - x2d_dot[1],
                  f2b[2] + d2[2] - x2d_dot[2])
        v1m, v2m = lyapunov_model_rates(z1, z2, chi, chi_dot, ki, z1_dot, z2_dot)

    out[O_DE] = u_cmd[0]
    out[O_DA] = u_cmd[1]
    out[O_DR] = u_cmd[2]
    out[O_THR] = thr
    out[O_ALPHA_REF] = x1d[0]
    out[O_BETA_REF] = x1d[1]
    # with the velocity-vector roll axis: the roll plus sigma's reference error
    out[O_PHI_REF] = wrap_pi(phi + x1d[2] - x1[2]) if vv else x1d[2]
    out[O_V_REF] = v_d
    out[O_V1] = v1
    out[O_V2] = v2
    out[O_V1DOT] = v1_dot
    out[O_V2DOT] = v2_dot
    out[O_V1DOT_MODEL] = v1m
    out[O_V2DOT_MODEL] = v2m
    for i in range(3):
        out[O_Z1 + i] = z1[i]
        out[O_Z2 + i] = z2[i]
        out[O_HEDGE + i] = hedge[i]
        out[O_CHI + i] = chi_out[i]
        out[O_BIAS + i] = mem[M_BIAS + i]
        out[O_UDES + i] = u[i]
        out[O_X2D + i] = x2d[i]
        out[O_D2 + i] = mem[M_D2 + i]
    out[O_ZV] = z_v
    out[O_CT] = c_t
    out[O_THRUST] = thrust
    return mem, out
