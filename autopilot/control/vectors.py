"""The compiled control step's vector layouts: the nav, target, memory and output vectors
(``N_*``, ``T_*``, ``M_*``, ``O_*``), the mode and inner-law numbers. Plain integers, so
every kernel (:mod:`autopilot.control.law`, :mod:`autopilot.control.lqr`, ...) and the
Python side index the same slots; :mod:`autopilot.control.law` re-exports them."""

from __future__ import annotations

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
T_P_RATE = 10  # PILOT with PILOT_ROLL_MODE 1: roll rate about the velocity vector [rad/s]
T_N = 11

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
M_LAW = 45  # inner law that computed the last step (P_CTRL_LAW; a change is a hand-over)
M_XI = 46  # 46..48 PI-LQR integrators [rad s] (autopilot.control.lqr)
M_VV = 49  # 1 while the roll axis is the velocity-vector roll sigma (PILOT/ATTITUDE edges)
M_SIGMA = 50  # sigma: roll angle about the velocity vector, integrated p_s [rad]
M_SIGMA_CMD = 51  # sigma command (the bank target's capture, held where it is undefined) [rad]
M_VHAT = 52  # complementary-filter airspeed estimate [m/s] (the measurement while off)
M_VINT = 53  # integral of the airspeed error z_V [m] (0 while off)
M_MU_HOLD = 54  # PILOT roll-rate stick: the bank of the velocity vector held at zero rate [rad]
M_MU_HOLD_SET = 55  # 1 while M_MU_HOLD holds (0: rolling, or the bank undefined since)
M_N = 56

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

# Inner laws (P_CTRL_LAW; = autopilot.control.params.CTRL_LAW_*).
LAW_BACKSTEPPING = 0
LAW_LQR = 1
LAW_NDI = 2
