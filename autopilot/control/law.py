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
 2. airspeed prefilter (hedged against throttle saturation) and throttle law (Eq. 30);
 3. outer longitudinal loop of the mode -> alpha command (ATTITUDE: the target; PILOT:
    prefiltered n_z -> C_Z inversion; AUTOPILOT: altitude -> flight path -> n_z (limited
    to the AUTOPILOT band) -> inversion), lateral commands (roll target or heading hold,
    beta 0 outside ATTITUDE);
 4. hedge ``H G1 g2 (u_cmd(k-1) - u_measured(k))`` (bounded at 3x each reference's
    acceleration limit) and the alpha/beta/phi prefilters; after a mode entry the last
    fed-forward reference acceleration is handed over as a decaying offset; beyond
    |theta| = 80 deg the roll reference follows the aircraft (Assumption 3);
 5. backstepping law (cancelling ``d2`` as a known disturbance); surface commands clipped
    to the position limits (the hedge, not the clip, is what keeps the loop consistent with
    the limits);
 6. integrators ``chi += dt z1`` on axes whose error is inside the integration zone and
    whose surface was not saturated (frozen otherwise), bounded.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from autopilot.control.backstepping import (
    backstepping_law,
    design_x1,
    design_x2,
    moment_bias_step,
)
from autopilot.control.lyapunov import lyapunov_model_rates
from autopilot.control.outer import (
    airspeed_filter_step,
    along_path_acceleration,
    altitude_law,
    heading_to_bank,
    nz_to_alpha,
    velocity_law,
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
    P_HEADING_GAIN,
    P_HEDGE_ALPHA,
    P_HEDGE_SPEED,
    P_INTEGRAL_LIMIT_RAD_S,
    P_INTEGRAL_ZONE_RAD,
    P_INVERSION_TAU_S,
    P_K1,
    P_K2,
    P_K_GAMMA,
    P_K_H,
    P_K_V,
    P_KI_ALPHA,
    P_KI_V,
    P_MISSION_BANK_MAX_RAD,
    P_MODE_TRANSFER_TAU_S,
    P_MOMENT_BIAS_GAIN,
    P_MOMENT_BIAS_TAU_S,
    P_NZ_MAX_G,
    P_NZ_MIN_G,
    P_NZ_OMEGA,
    P_PHI_OMEGA,
    P_PREFILTER_SUBSTEPS,
    P_ROLL_MAX_RAD,
    P_SPEED_OMEGA,
    P_THROTTLE_MAX,
    P_THROTTLE_MIN,
    P_X2D_DOT_STEP_S,
)
from autopilot.control.prefilter import prefilter_accel, prefilter_step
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
    thrust_from_power,
)

# Mode numbers (= autopilot.protocol.CustomMode; repeated as ints for the kernel).
MODE_ATTITUDE = 1
MODE_PILOT = 2
MODE_AUTOPILOT = 3
MODE_MISSION = 4  # AUTOPILOT's longitudinal laws, roll reference from the guidance

# Lateral sub-modes of AUTOPILOT.
LAT_ROLL = 0
LAT_HEADING = 1

# Nav vector.
N_ALPHA, N_BETA, N_V, N_PHI, N_THETA, N_PSI = 0, 1, 2, 3, 4, 5
N_P, N_Q, N_R, N_ALT, N_HDOT = 6, 7, 8, 9, 10
N_FX, N_FY, N_FZ = 11, 12, 13  # accelerometer, body [m/s^2]
N_DE, N_DA, N_DR, N_THR, N_POWER = 14, 15, 16, 17, 18
N_TIME = 19  # frame time stamp [s] (the plant's simulation time)
N_N = 20

# Target vector (set by autopilot.commands through the core).
T_MODE, T_ALPHA, T_BETA, T_PHI, T_NZ, T_ALT, T_CLIMB, T_V, T_HDG, T_LAT = range(10)
T_N = 10

# Memory vector.
M_ALPHA = 0  # prefilter (x, v) pairs: alpha 0-1, beta 2-3, phi 4-5, nz 6-7, alt 8-9, speed 10-11
M_BETA = 2
M_PHI = 4
M_NZ = 6
M_ALT = 8
M_SPEED = 10
M_CHI = 12  # 12..14 integrators [rad s]
M_BIAS = 15  # 15..17 CX, CY, CZ biases [-]
M_QLP = 18  # low-passed q [rad/s]
M_DELP = 19  # low-passed elevator [rad]
M_UDES = 20  # 20..22 last unclipped surface command [rad]
M_SAT = 23  # 23..25 last saturation flags (elevator, aileron, rudder)
M_VHEDGE = 26  # airspeed hedge for the next step [m/s^2]
M_ALPHA_INV = 27  # last alpha from the n_z inversion [rad] (Newton start)
M_XFER = 28  # 28..30 acceleration handed over at a mode switch, decaying [rad/s^2]
M_APREV = 31  # 31..33 last x1d_ddot fed forward [rad/s^2]
M_ENTRY = 34  # 1 after a mode entry until the next step has computed the hand-over
M_D2 = 35  # 35..37 angular-acceleration (moment) bias estimate d2 (p, q, r) [rad/s^2]
M_X2PREV = 38  # 38..40 body rates of the frame that last updated d2 [rad/s]
M_A2PREV = 41  # 41..43 on-board model x2_dot at that frame (measured surfaces) [rad/s^2]
M_TPREV = 44  # time stamp of that frame [s]
M_VHAT = 45  # complementary-filter airspeed estimate [m/s] (the measurement while off)
M_VINT = 46  # integral of the airspeed error z_V [m] (0 while off)
M_N = 47

# Output vector.
O_DE, O_DA, O_DR, O_THR = 0, 1, 2, 3
O_ALPHA_REF, O_BETA_REF, O_PHI_REF, O_NZ_REF = 4, 5, 6, 7
O_ALT_REF, O_V_REF, O_HDOT_REF, O_HDG_REF = 8, 9, 10, 11
O_V1, O_V2, O_V1DOT, O_V2DOT, O_V1DOT_MODEL, O_V2DOT_MODEL = 12, 13, 14, 15, 16, 17
O_Z1 = 18  # 18..20
O_Z2 = 21  # 21..23
O_HEDGE = 24  # 24..26
O_CHI = 27  # 27..29
O_BIAS = 30  # 30..32
O_UDES = 33  # 33..35
O_ALPHA_CMD = 36  # alpha command entering the prefilter [rad]
O_ZV = 37
O_ZH = 38
O_GAMMA_D = 39
O_CT = 40
O_THRUST = 41
O_X2D = 42  # 42..44
O_D2 = 45  # 45..47 moment bias estimate d2 [rad/s^2] (before the gain)
O_N = 48

SPEED_INTEGRAL_MAX_MPS2 = 1.0
"""Bound on the speed law's integral term |k_I,V int z_V| [m/s^2] (a tenth of g: trims out
a mean error, never flies the aircraft)."""
HEDGE_MAX_FACTOR = 3.0
"""The hedge on each x1 reference is bounded by this multiple of its acceleration limit."""
COS_THETA_GUARD = math.cos(80.0 * math.pi / 180.0)
"""Beyond |theta| = 80 deg the roll reference is slaved to the aircraft."""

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
    dtm = nav[N_TIME] - mem[M_TPREV]
    if dtm >= MOMENT_BIAS_MIN_DT_S:
        if dtm <= max_gap:
            d2 = moment_bias_step(mem[M_D2:M_D2 + 3], mem[M_X2PREV:M_X2PREV + 3],
                                  mem[M_A2PREV:M_A2PREV + 3], x2, a_now, dtm, tau_moment)
            for i in range(3):
                mem[M_D2 + i] = d2[i]
        _anchor_moment_bias(mem, nav, a_now, x2)
    elif dtm < 0.0:
        _anchor_moment_bias(mem, nav, a_now, x2)

    alpha, beta, v = nav[N_ALPHA], nav[N_BETA], max(nav[N_V], 1.0)
    rho, _, a_snd = atmosphere(nav[N_ALT])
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
    mem[M_NZ] = min(max(nz, P[P_NZ_MIN_G]), P[P_NZ_MAX_G])
    mem[M_NZ + 1] = 0.0
    mem[M_ALT] = nav[N_ALT]
    mem[M_ALT + 1] = nav[N_HDOT]  # beyond the rate limit it decays at the acc. limit
    mem[M_ALPHA_INV] = nav[N_ALPHA]
    mem[M_ENTRY] = 1.0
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
def _speed_and_throttle(P, c, ac, eng, mem, nav, tgt, dt, nsub, rho, mach, u0, bias):
    """Step 2: airspeed prefilter (hedged against throttle saturation) and the throttle law
    (Eq. 30), in every mode; updates ``mem``. Returns ``(thr, v_d, z_v, thrust, c_t)``.

    Two additions, off by default (0: Eq. 30 bit for bit): with ``airspeed_filter_tau_s`` the
    law regulates the complementary filter's airspeed, not the measured one; with ``ki_v``
    it adds an integral of z_V (frozen while the lever is on the limit it would push
    further, bounded at ``SPEED_INTEGRAL_MAX_MPS2``)."""
    o = P_SPEED_OMEGA
    v_d, v_d_dot, _, xn, vn = prefilter_step(
        mem[M_SPEED], mem[M_SPEED + 1], tgt[T_V], P[P_HEDGE_SPEED] * mem[M_VHEDGE], dt, nsub,
        P[o], P[o + 1], P[P_AIRSPEED_MIN_MPS], P[P_AIRSPEED_MAX_MPS], P[o + 2], P[o + 3])
    mem[M_SPEED] = xn
    mem[M_SPEED + 1] = vn
    v = max(nav[N_V], 1.0)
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
def _longitudinal_command(P, c, ac, mem, nav, tgt, dt, nsub, rho, bias, out):
    """Step 3, longitudinal: the mode's outer loop -> alpha command (ATTITUDE: the target;
    PILOT: prefiltered n_z -> C_Z inversion; AUTOPILOT/MISSION: altitude -> flight path ->
    n_z, limited to the AUTOPILOT band -> inversion); updates ``mem`` and the outer-loop
    entries of ``out``. Returns ``(alpha_cmd, nz_d)``."""
    mode = int(tgt[T_MODE])
    v = max(nav[N_V], 1.0)
    nz_d = 1.0  # ATTITUDE has no load-factor loop
    if mode == MODE_ATTITUDE:
        return tgt[T_ALPHA], nz_d
    if mode == MODE_PILOT:
        o = P_NZ_OMEGA
        nz_d, _, _, xn, vn = prefilter_step(
            mem[M_NZ], mem[M_NZ + 1], tgt[T_NZ], 0.0, dt, nsub, P[o], P[o + 1],
            P[P_NZ_MIN_G], P[P_NZ_MAX_G], P[o + 2], P[o + 3])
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
        nz_d = min(max(nz_d, P[P_AUTOPILOT_NZ_MIN_G]), P[P_AUTOPILOT_NZ_MAX_G])
        mem[M_NZ] = nz_d  # the n_z prefilter follows, for a bumpless PILOT entry
        mem[M_NZ + 1] = 0.0
        out[O_ALT_REF] = h_d
        out[O_HDOT_REF] = h_d_dot
        out[O_ZH] = z_h
        out[O_GAMMA_D] = gamma_d
    out[O_NZ_REF] = nz_d
    alpha_cmd = nz_to_alpha(c, ac, nz_d, nav[N_BETA], mem[M_QLP], mem[M_DELP], v, rho,
                            bias[2], mem[M_ALPHA_INV], P[P_ALPHA_MIN_RAD], P[P_ALPHA_MAX_RAD])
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
    du = mem[M_UDES:M_UDES + 3] - u0
    w = np.empty(3)
    for i in range(3):
        w[i] = g2[i, 0] * du[0] + g2[i, 1] * du[1] + g2[i, 2] * du[2]
    hedge = np.empty(3)
    for i in range(3):
        hedge[i] = P[P_HEDGE_ALPHA + i] * (g1[i, 0] * w[0] + g1[i, 1] * w[1] + g1[i, 2] * w[2])
    return hedge


@njit(cache=True)
def _x1_references(P, mem, nav, dt, nsub, cmd, hedge, f1, g1, x2):
    """Step 4b: the alpha/beta/phi prefilters, each hedged (bounded at HEDGE_MAX_FACTOR times
    its acceleration limit, ``hedge`` clipped in place); after a mode entry the last
    fed-forward reference acceleration is handed over as a decaying offset; beyond |theta| =
    80 deg the roll reference follows the aircraft (Assumption 3). Updates ``mem``; returns
    ``(x1d, x1d_dot, x1d_ddot)``."""
    phi, theta = nav[N_PHI], nav[N_THETA]
    near_vertical = math.cos(theta) < COS_THETA_GUARD
    lo = (P[P_ALPHA_MIN_RAD], -P[P_BETA_MAX_RAD], -P[P_ROLL_MAX_RAD])
    hi = (P[P_ALPHA_MAX_RAD], P[P_BETA_MAX_RAD], P[P_ROLL_MAX_RAD])
    pf = (P_ALPHA_OMEGA, P_BETA_OMEGA, P_PHI_OMEGA)
    slot = (M_ALPHA, M_BETA, M_PHI)
    x1d = np.empty(3)
    x1d_dot = np.empty(3)
    x1d_ddot = np.empty(3)
    entry = mem[M_ENTRY] > 0.5
    decay = math.exp(-dt / max(P[P_MODE_TRANSFER_TAU_S], 1e-6))
    for i in range(3):
        o = pf[i]
        # pseudo-control hedging, bounded: beyond a few times the reference's own acceleration
        # limit the deficit is saturation, which the hedge cannot usefully absorb
        hmax = HEDGE_MAX_FACTOR * P[o + 3]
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
        if entry:
            a_new = prefilter_accel(mem[slot[i]], mem[slot[i] + 1], cmd[i], P[o], P[o + 1],
                                    lo[i], hi[i], P[o + 2], P[o + 3])
            mem[M_XFER + i] = mem[M_APREV + i] - a_new
        xd, vd, ad, xn, vn = prefilter_step(mem[slot[i]], mem[slot[i] + 1], cmd[i], hedge[i],
                                            dt, nsub, P[o], P[o + 1], lo[i], hi[i], P[o + 2],
                                            P[o + 3], mem[M_XFER + i])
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

    # 1. estimates
    update_estimates(c, ac, eng, mem, nav, dt, P[P_BIAS_TAU_S], P[P_INVERSION_TAU_S],
                     P[P_MOMENT_BIAS_TAU_S], MOMENT_BIAS_MAX_GAP_PERIODS / P[P_CONTROL_RATE_HZ])
    bias = P[P_BIAS_GAIN] * mem[M_BIAS:M_BIAS + 3]
    d2 = P[P_MOMENT_BIAS_GAIN] * mem[M_D2:M_D2 + 3]
    # 2. airspeed reference and throttle (every mode)
    thr, v_d, z_v, thrust, c_t = _speed_and_throttle(P, c, ac, eng, mem, nav, tgt, dt, nsub,
                                                     rho, mach, u0, bias)
    # 3. outer loops -> alpha, beta, phi commands
    alpha_cmd, nz_d = _longitudinal_command(P, c, ac, mem, nav, tgt, dt, nsub, rho, bias, out)
    beta_cmd, phi_cmd = _lateral_commands(P, ac, nav, tgt, nz_d, out)
    out[O_ALPHA_CMD] = alpha_cmd
    # 4. hedge and the x1 prefilters
    f1, g1 = design_x1(c, ac, alpha, beta, phi, theta, v, rho, thrust, u0, bias)
    _, g2 = design_x2(c, ac, alpha, beta, p, q, r, v, rho, u0)
    hedge = _hedge(P, mem, u0, g1, g2)
    x1d, x1d_dot, x1d_ddot = _x1_references(P, mem, nav, dt, nsub,
                                            (alpha_cmd, beta_cmd, phi_cmd), hedge, f1, g1, x2)
    # 5. integrator gates, then the backstepping law
    ki = np.array((P[P_KI_ALPHA], P[P_KI_ALPHA + 1], P[P_KI_ALPHA + 2]))
    chi = mem[M_CHI:M_CHI + 3].copy()
    gate = _integrator_gates(P, mem, x1, x1d)
    (u, z1, z2, x2d, x2d_dot, x1_dot, g1b, g2b, f2b, v1, v2, v1_dot,
     v2_dot) = backstepping_law(c, ac, x1, x2, theta, chi, gate, x1d, x1d_dot, x1d_ddot, P[P_K1],
                                P[P_K2], ki, v, rho, thrust, u0, bias, d2, P[P_X2D_DOT_STEP_S])
    u_cmd = _clip_surfaces(ac, mem, u)
    # 6. integrators
    chi_dot = _integrate(P, mem, dt, chi, gate, z1)

    # Lyapunov rates along the model (with the moment bias d2 it cancels) with the surfaces
    # where they are (not where commanded)
    z1_dot = x1_dot - x1d_dot
    z2_dot = f2b + d2 - x2d_dot
    v1m, v2m = lyapunov_model_rates(z1, z2, chi, chi_dot, ki, z1_dot, z2_dot)

    out[O_DE] = u_cmd[0]
    out[O_DA] = u_cmd[1]
    out[O_DR] = u_cmd[2]
    out[O_THR] = thr
    out[O_ALPHA_REF] = x1d[0]
    out[O_BETA_REF] = x1d[1]
    out[O_PHI_REF] = x1d[2]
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
        out[O_CHI + i] = mem[M_CHI + i]
        out[O_BIAS + i] = mem[M_BIAS + i]
        out[O_UDES + i] = u[i]
        out[O_X2D + i] = x2d[i]
        out[O_D2 + i] = mem[M_D2 + i]
    out[O_ZV] = z_v
    out[O_CT] = c_t
    out[O_THRUST] = thrust
    return mem, out
