"""Every gain, prefilter and limit of the control laws, in one frozen dataclass.

Values are SI and radians (the MAVLink name table below exposes the same units). The defaults
are one set of gains for every mode and flight condition: the paper's K1 = 5, K2 = 11,
k_H = 1.5, k_V = 0.9, the ERRATA prototype's prefilters, hedging and force-coefficient bias
estimation, and an on-line angular-acceleration (moment) bias estimate.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, fields
from types import MappingProxyType

import numpy as np

from autopilot.units import DEG_TO_RAD, SLUG_TO_KG

CTRL_LAW_BACKSTEPPING = 0
CTRL_LAW_LQR = 1
CTRL_LAW_NDI = 2
CTRL_LAW_NAMES: Mapping[str, int] = MappingProxyType(
    {"backstepping": CTRL_LAW_BACKSTEPPING, "lqr": CTRL_LAW_LQR, "ndi": CTRL_LAW_NDI})
"""The inner laws by the name the scenario key ``controller`` and ``--controller`` use."""


@dataclass(frozen=True)
class ControlParams:
    """Configuration of the backstepping laws (frozen; check with :meth:`validate`)."""

    control_rate_hz: float = 100.0
    """Rate at which the laws run on the plant's simulation time [Hz]."""

    # --- backstepping (Eqs. 9-17 as corrected in the ERRATA) --------------------------
    k1: float = 5.0
    """First backstepping gain K1 = k1 I (alpha, beta, phi errors) [1/s]."""
    k2: float = 11.0
    """Second backstepping gain K2 = k2 I (p, q, r errors) [1/s]."""
    ki_alpha: float = 4.0
    """Integral gain on the alpha error, z1_dot gets -ki*chi [1/s^2]."""
    ki_beta: float = 2.0
    """Integral gain on the beta error [1/s^2]."""
    ki_phi: float = 2.0
    """Integral gain on the roll-angle error [1/s^2]."""
    integral_limit_rad_s: float = 0.05
    """Bound on each integrator state |chi_i| [rad s]."""
    integral_zone_rad: float = 2.0 * DEG_TO_RAD
    """An axis integrates only while its |z1_i| is below this [rad] (no wind-up in steps)."""
    bias_tau_s: float = 0.5
    """Time constant of the low-passed force-coefficient bias estimates
    (accelerometer minus on-board model) [s] (0.05 in the robustness option of
    docs/robustness.md: f1 then follows the measured force)."""
    bias_gain: float = 1.0
    """Share of the estimated force-coefficient biases the laws apply (0 disables) [-]."""
    moment_bias_tau_s: float = 0.4
    """Time constant of the low-passed angular-acceleration (moment) bias estimate
    d2 = lowpass(x2_dot measured - on-board x2_dot at the measured surfaces), x2 = [p, q, r];
    x2_dot measured from the difference of successive frames' body rates [s] (0.03 in the
    robustness option of docs/robustness.md: incremental backstepping, the law then uses the
    measured angular acceleration instead of the on-board pitching moment)."""
    moment_bias_gain: float = 1.0
    """Share of the estimated angular-acceleration bias d2 the law cancels as a known
    disturbance (0 disables; the estimate still runs) [-]."""
    hedge_alpha: float = 1.0
    """Pseudo-control-hedging gain on the alpha reference (1 = full hedge) [-]."""
    hedge_beta: float = 0.0
    """Pseudo-control-hedging gain on the beta reference [-]."""
    hedge_phi: float = 1.0
    """Pseudo-control-hedging gain on the roll reference [-]."""
    x2d_dot_step_s: float = 1e-4
    """Time step of the central difference that gives x2d_dot along the model flow [s]."""

    # --- reference prefilters (second order, magnitude/rate/acceleration limits) -------
    alpha_omega: float = 5.5
    """Alpha prefilter natural frequency [rad/s]."""
    alpha_zeta: float = 1.0
    """Alpha prefilter damping ratio [-]."""
    alpha_rate_max: float = 20.0 * DEG_TO_RAD
    """Alpha reference rate limit [rad/s]."""
    alpha_acc_max: float = 60.0 * DEG_TO_RAD
    """Alpha reference acceleration limit [rad/s^2]."""
    beta_omega: float = 5.0
    """Beta prefilter natural frequency [rad/s]."""
    beta_zeta: float = 1.0
    """Beta prefilter damping ratio [-]."""
    beta_rate_max: float = 20.0 * DEG_TO_RAD
    """Beta reference rate limit [rad/s]."""
    beta_acc_max: float = 60.0 * DEG_TO_RAD
    """Beta reference acceleration limit [rad/s^2]."""
    phi_omega: float = 5.0
    """Roll prefilter natural frequency [rad/s]."""
    phi_zeta: float = 1.0
    """Roll prefilter damping ratio [-]."""
    phi_rate_max: float = 150.0 * DEG_TO_RAD
    """Roll reference rate limit [rad/s]."""
    phi_acc_max: float = 400.0 * DEG_TO_RAD
    """Roll reference acceleration limit [rad/s^2]."""
    nz_omega: float = 8.0
    """Load-factor prefilter natural frequency [rad/s]."""
    nz_zeta: float = 1.0
    """Load-factor prefilter damping ratio [-]."""
    nz_rate_max: float = 10.0
    """Load-factor reference rate limit [g/s] (5 in the robustness option of
    docs/robustness.md: the elevator's rate margin for an aft-CG aircraft)."""
    nz_acc_max: float = 300.0
    """Load-factor reference acceleration limit [g/s^2]."""
    alt_omega: float = 1.5
    """Altitude prefilter natural frequency [rad/s]."""
    alt_zeta: float = 1.0
    """Altitude prefilter damping ratio [-]."""
    alt_acc_max: float = 4.0
    """Altitude reference acceleration limit (its rate limit is the commanded climb rate)
    [m/s^2]."""
    speed_omega: float = 0.6
    """Airspeed prefilter natural frequency [rad/s]."""
    speed_zeta: float = 1.0
    """Airspeed prefilter damping ratio [-]."""
    speed_rate_max: float = 2.0
    """Airspeed reference rate limit [m/s^2]."""
    speed_acc_max: float = 1.0
    """Airspeed reference acceleration limit [m/s^3]."""
    mode_transfer_tau_s: float = 0.2
    """Decay time of the reference acceleration handed over at a mode switch (keeps the
    surface commands continuous) [s]."""
    prefilter_substeps: int = 4
    """Sub-steps per control period of the prefilter integration [-]."""

    # --- outer loops ----------------------------------------------------------------
    inversion_tau_s: float = 0.3
    """Low-pass time constant of q and elevator inside the n_z -> alpha inversion (breaks
    the algebraic loop elevator -> alpha_d -> elevator, ERRATA) [s]."""
    k_h: float = 1.5
    """Altitude error gain k_H (z_h_dot = -k_H z_h) [1/s]."""
    k_gamma: float = 1.2
    """Flight-path error gain k_gamma [1/s]."""
    k_v: float = 0.9
    """Airspeed error gain k_V (z_V_dot = -k_V z_V, Eq. 30 corrected) [1/s]."""
    hedge_speed: float = 1.0
    """Hedging gain of the airspeed reference against throttle saturation [-]."""
    heading_gain: float = 0.3
    """Heading hold: desired turn rate per heading error, bank = atan(V k e / g) [1/s]."""

    # --- limits ----------------------------------------------------------------------
    alpha_min_rad: float = -5.0 * DEG_TO_RAD
    """Lowest alpha reference [rad]."""
    alpha_max_rad: float = 25.0 * DEG_TO_RAD
    """Highest alpha reference [rad]."""
    beta_max_rad: float = 10.0 * DEG_TO_RAD
    """Largest |beta| reference [rad]."""
    roll_max_rad: float = 80.0 * DEG_TO_RAD
    """Largest |roll| reference in ATTITUDE and PILOT modes [rad]."""
    bank_max_rad: float = 30.0 * DEG_TO_RAD
    """Largest |bank| reference in AUTOPILOT mode (roll or heading hold) [rad]."""
    nz_min_g: float = -3.0
    """Lowest load-factor reference [g]."""
    nz_max_g: float = 9.0
    """Highest load-factor reference [g] (at or below ``nz_design_mass_kg``)."""
    nz_design_mass_kg: float = 636.94 * SLUG_TO_KG
    """Basic flight design mass [kg]: up to it the load-factor references span
    ``nz_min_g..nz_max_g``; at an on-board mass m above it both limits scale by
    ``nz_design_mass_kg / m``, keeping the structural load n_z W of the design weight
    (MIL-A-8861B(AS) 3.1.1: above the basic flight design gross weight the limit load
    factors keep n W constant; the F-16's 9 g, e.g., becomes 7.33 g at 1.23 times that
    weight). Default: the on-board model's nominal mass (Stevens & Lewis' 20,490 lb F-16),
    so the nominal autopilot keeps -3..+9 g [kg]."""
    autopilot_nz_min_g: float = -0.5
    """Lowest load factor the AUTOPILOT altitude loop may demand [g]."""
    autopilot_nz_max_g: float = 3.0
    """Highest load factor the AUTOPILOT altitude loop may demand [g]."""
    climb_rate_default_mps: float = 20.0
    """Climb/descent rate used when an altitude command gives none [m/s]."""
    climb_rate_max_mps: float = 60.0
    """Largest climb/descent rate, commanded or corrective [m/s]."""
    altitude_min_m: float = 100.0
    """Lowest altitude target accepted [m]."""
    altitude_max_m: float = 15000.0
    """Highest altitude target accepted [m]."""
    airspeed_min_mps: float = 90.0
    """Lowest airspeed target accepted, and the lowest speed at which a mode engages [m/s]."""
    airspeed_max_mps: float = 400.0
    """Highest airspeed target accepted [m/s]."""
    throttle_min: float = 0.0
    """Lowest throttle lever command [0..1]."""
    throttle_max: float = 1.0
    """Highest throttle lever command [0..1]."""

    # --- roll about the velocity vector at the edges of the envelope (issue 13) ---------
    roll_vv_alpha_rad: float = 15.0 * DEG_TO_RAD
    """PILOT and ATTITUDE roll about the velocity vector (stability-axis roll rate, rudder
    coordinating, no Euler angle) from this alpha [rad] (back to the paper's Euler roll law
    3 deg below it, with |theta| and |roll| small again)."""
    roll_vv_theta_rad: float = 60.0 * DEG_TO_RAD
    """... or from this |theta| [rad] (back 15 deg below it, upright): through the vertical
    the wings are held and a bank target is captured only where the bank of the velocity
    vector is defined (|gamma| < 60 deg) and within 100 deg of it."""
    roll_vv_rate_max_rad_s: float = 45.0 * DEG_TO_RAD
    """Rate limit of the velocity-vector roll reference [rad/s]."""
    roll_vv_acc_max_rad_s2: float = 60.0 * DEG_TO_RAD
    """Acceleration limit of the velocity-vector roll reference [rad/s^2]."""

    inversion_qbar_ref_pa: float = 9000.0
    """Below this dynamic pressure [Pa] the inversion's low-pass time constant grows as
    ``inversion_tau_s * qbar_ref / qbar`` (its loop through the elevator keeps its gain at
    low speed); above it (the paper's conditions) it is ``inversion_tau_s``."""

    # --- the whole engine in the speed law (issue 13) ----------------------------------
    speed_boost_min_mps: float = 30.0
    """Speed increases larger than this (target minus airspeed reference) [m/s] are flown at
    the acceleration the engine gives (``speed_thrust_share``); smaller ones, and every
    deceleration, at ``speed_rate_max`` as before."""
    speed_thrust_share: float = 0.7
    """Share of the acceleration at full throttle (military and afterburner, on-board thrust
    map, at the present drag and flight path) the airspeed reference may use in a large
    increase (0: always ``speed_rate_max``) [-]."""

    # --- MISSION mode guidance (autopilot.guidance) -----------------------------------
    mission_acceptance_radius_m: float = 1500.0
    """Acceptance radius of a NAV_WAYPOINT whose param2 is 0 [m]."""
    mission_bank_max_rad: float = 60.0 * DEG_TO_RAD
    """Largest |bank| the MISSION guidance commands (2 g in a level turn) [rad]."""
    mission_xtrack_gain: float = 1.0 / 1500.0
    """Cross-track gain k of the straight-line vector field (Beard & McLain 2012, Eq. 10.8):
    the desired course departs from the track by chi_inf * (2/pi) * atan(k e) [1/m]."""
    mission_approach_rad: float = 60.0 * DEG_TO_RAD
    """chi_inf: course offset toward the track far from it (< 90 deg) [rad]."""
    mission_course_gain: float = 0.4
    """Course error -> turn rate gain, chi_dot = k (chi_d - chi) [1/s]."""
    mission_climb_rate_mps: float = 20.0
    """Climb/descent rate toward a mission item's altitude (<= climb_rate_max_mps) [m/s]."""
    mission_loiter_radius_m: float = 3000.0
    """Orbit radius of NAV_LOITER_UNLIM with param3 = 0 and after RTL [m]."""

    # --- ground-station loss failsafe (autopilot.mavlink.gcs.failsafe; PX4 NAV_DLL_ACT) --
    gcs_timeout_s: float = 0.0
    """Simulation time without a message from any ground station after which the failsafe
    acts (0: off) [s]."""
    gcs_loss_action: int = 0
    """What it does: 0 continue, 1 hold altitude, heading and speed in AUTOPILOT, 2 return
    to launch in MISSION [-]."""

    # --- the inner law (issue 14: baselines beside backstepping) -----------------------
    ctrl_law: int = 0
    """Inner alpha/beta/phi law: 0 backstepping (the paper's), 1 gain-scheduled PI-LQR
    (``autopilot.control.lqr``, tables from ``lqr_design``), 2 two-time-scale nonlinear
    dynamic inversion (``autopilot.control.ndi``); switched bumplessly in flight [-]."""
    ndi_k_slow: float = 4.0
    """NDI slow loop: desired first-order dynamics of the alpha/beta/phi errors,
    z1_dot = -k z1 [1/s] (tuned on the paper's attitude experiment and its variants: 3 gave
    alpha rise times of 0.61 s and 5.2 % overshoot at x_cg 0.38, 4 meets the paper's
    0.6 s / 5 % everywhere but at x_cg 0.30, like backstepping)."""
    ndi_k_fast: float = 16.0
    """NDI fast loop: desired first-order dynamics of the body-rate errors, 4x the slow loop
    (time-scale separation) and below the 20 rad/s actuator bandwidth [1/s]."""
    lqr_integral_limit_rad_s: float = 0.5
    """Bound on each PI-LQR integrator state [rad s] (the LQR's integrators carry the trim
    mismatch between the on-board model and the aircraft, so they need more room than the
    backstepping law's)."""
    # --- the speed law in a turbulent sky (issue 11; both off by default) ---------------
    airspeed_filter_tau_s: float = 0.0
    """Time constant of the complementary airspeed filter feeding the speed law (0: off, the
    law uses the measured airspeed): the along-path acceleration from the accelerometer,
    integrated, corrected toward the measured airspeed with this time constant, so that
    gusts faster than it do not drive the throttle (TECS-style) [s]."""
    ki_v: float = 0.0
    """Integral gain on the airspeed error of the speed law, frozen while the throttle is on
    a limit it would push further (0: off, Eq. 30 as printed) [1/s^2]."""
    # --- the n_z inversion at low dynamic pressure (issue 13) --------------------------
    inversion_steady_qbar_pa: float = 9000.0
    """Below this dynamic pressure [Pa] the n_z -> alpha inversion (Eq. 18) takes the pitch
    rate and elevator of the steady manoeuvre at the load-factor reference instead of the
    measured, low-passed ones (blended in linearly down to 3/4 of it, fully below): the
    measured ones close a loop through the aircraft whose gain grows as 1/qbar, and after a
    roll-out at ~112 m/s it rang (alpha 2.9-11.7 deg for 5 s). At and above it (the paper's
    runs: 10.9 kPa and more) the inversion is the paper's; 0: off everywhere."""
    # --- PILOT's lateral input as a roll-rate stick (issue 13; off by default) ----------
    pilot_roll_mode: int = 0
    """PILOT's lateral input: 0 a roll-angle target (the paper's CAS), 1 a roll rate about
    the velocity vector, as the F-16 FLCS's stick commands roll rate (NASA TP-1538's
    control-system description), the wings held where they are when it is zero (a bank of
    the velocity vector, the roll about it held where that bank is undefined: no Euler angle
    through the vertical); MANUAL_CONTROL y and the scenarios' ``roll_rate_dps`` then give
    the rate. Changed only outside PILOT."""
    pilot_roll_rate_max_rad_s: float = 180.0 * DEG_TO_RAD
    """Roll rate at full lateral stick with ``pilot_roll_mode`` 1, and the roll reference's
    rate limit there [rad/s]."""
    pilot_roll_acc_max_rad_s2: float = 360.0 * DEG_TO_RAD
    """Acceleration limit of the roll reference with ``pilot_roll_mode`` 1 (full rate in
    0.5 s) [rad/s^2]."""

    def validate(self) -> ControlParams:
        """Raise ``ValueError`` naming the first invalid field; return ``self`` if valid."""
        for f in fields(self):
            v = getattr(self, f.name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
                raise ValueError(f"{f.name}: must be a finite number, got {v!r}")
        positive = ("control_rate_hz", "k1", "k2", "bias_tau_s", "moment_bias_tau_s",
                    "x2d_dot_step_s", "inversion_tau_s", "k_h", "k_gamma", "k_v", "heading_gain",
                    "integral_limit_rad_s", "integral_zone_rad", "climb_rate_default_mps",
                    "climb_rate_max_mps", "beta_max_rad", "roll_max_rad", "bank_max_rad",
                    "alt_acc_max", "mode_transfer_tau_s")
        for name in positive:
            if getattr(self, name) <= 0.0:
                raise ValueError(f"{name}: must be > 0, got {getattr(self, name)!r}")
        for name in ("ki_alpha", "ki_beta", "ki_phi"):
            if getattr(self, name) < 0.0:
                raise ValueError(f"{name}: must be >= 0, got {getattr(self, name)!r}")
        for name in ("bias_gain", "moment_bias_gain", "hedge_alpha", "hedge_beta", "hedge_phi",
                     "hedge_speed", "speed_thrust_share"):
            if not 0.0 <= getattr(self, name) <= 1.0:
                raise ValueError(f"{name}: must be in [0, 1], got {getattr(self, name)!r}")
        for axis in ("alpha", "beta", "phi", "nz", "alt", "speed"):
            for part in ("omega", "zeta", "acc_max"):
                name = f"{axis}_{part}"
                if getattr(self, name) <= 0.0:
                    raise ValueError(f"{name}: must be > 0, got {getattr(self, name)!r}")
            if axis not in ("alt",) and getattr(self, f"{axis}_rate_max") <= 0.0:
                raise ValueError(f"{axis}_rate_max: must be > 0")
        for name in ("airspeed_filter_tau_s", "ki_v"):
            if getattr(self, name) < 0.0:
                raise ValueError(f"{name}: must be >= 0 (0: off), got {getattr(self, name)!r}")
        if not isinstance(self.prefilter_substeps, int) or not 1 <= self.prefilter_substeps <= 64:
            raise ValueError("prefilter_substeps: must be an integer in 1..64")
        if not 10.0 <= self.control_rate_hz <= 1000.0:
            raise ValueError("control_rate_hz: must be in 10..1000")
        if self.x2d_dot_step_s > 0.1 / self.control_rate_hz:
            raise ValueError("x2d_dot_step_s: must be well below the control period")
        pairs = (("alpha_min_rad", "alpha_max_rad"), ("nz_min_g", "nz_max_g"),
                 ("altitude_min_m", "altitude_max_m"), ("airspeed_min_mps", "airspeed_max_mps"),
                 ("throttle_min", "throttle_max"))
        for lo, hi in pairs:
            if getattr(self, lo) >= getattr(self, hi):
                raise ValueError(f"{lo}: must be below {hi}")
        if not -15.0 * DEG_TO_RAD <= self.alpha_min_rad < 0.0:
            raise ValueError("alpha_min_rad: must be in [-15 deg, 0)")
        if not 5.0 * DEG_TO_RAD < self.alpha_max_rad <= 40.0 * DEG_TO_RAD:
            raise ValueError("alpha_max_rad: must be in (5 deg, 40 deg] (Morelli fit box)")
        if not self.nz_min_g < 1.0 < self.nz_max_g:
            raise ValueError("nz_min_g: the load-factor range must contain 1 g")
        if not self.nz_min_g <= self.autopilot_nz_min_g < 1.0 < self.autopilot_nz_max_g \
                <= self.nz_max_g:
            raise ValueError("autopilot_nz_min_g: the AUTOPILOT load-factor range must "
                             "contain 1 g and lie within nz_min_g..nz_max_g")
        if self.roll_max_rad > 89.0 * DEG_TO_RAD or self.bank_max_rad > self.roll_max_rad:
            raise ValueError("bank_max_rad: must be <= roll_max_rad <= 89 deg")
        if self.beta_max_rad > 20.0 * DEG_TO_RAD:
            raise ValueError("beta_max_rad: must be <= 20 deg")
        if self.climb_rate_default_mps > self.climb_rate_max_mps:
            raise ValueError("climb_rate_default_mps: must not exceed climb_rate_max_mps")
        if self.throttle_min < 0.0 or self.throttle_max > 1.0:
            raise ValueError("throttle_min: the throttle range must lie in [0, 1]")
        if self.altitude_min_m < 0.0:
            raise ValueError("altitude_min_m: must be >= 0")
        for name in ("mission_acceptance_radius_m", "mission_bank_max_rad",
                     "mission_xtrack_gain", "mission_approach_rad", "mission_course_gain",
                     "mission_climb_rate_mps", "mission_loiter_radius_m"):
            if getattr(self, name) <= 0.0:
                raise ValueError(f"{name}: must be > 0, got {getattr(self, name)!r}")
        if self.mission_bank_max_rad > self.roll_max_rad:
            raise ValueError("mission_bank_max_rad: must be <= roll_max_rad")
        if self.mission_approach_rad >= 90.0 * DEG_TO_RAD:
            raise ValueError("mission_approach_rad: must be below 90 deg")
        if self.mission_climb_rate_mps > self.climb_rate_max_mps:
            raise ValueError("mission_climb_rate_mps: must not exceed climb_rate_max_mps")
        if not 5.0 * DEG_TO_RAD <= self.roll_vv_alpha_rad <= self.alpha_max_rad + DEG_TO_RAD:
            raise ValueError("roll_vv_alpha_rad: must be in [5 deg, alpha_max_rad + 1 deg]")
        if not 30.0 * DEG_TO_RAD <= self.roll_vv_theta_rad <= 80.0 * DEG_TO_RAD:
            raise ValueError("roll_vv_theta_rad: must be in [30, 80] deg")
        if self.roll_vv_rate_max_rad_s <= 0.0 or self.roll_vv_acc_max_rad_s2 <= 0.0:
            raise ValueError("roll_vv_rate_max_rad_s: the velocity-vector roll limits must "
                             "be > 0")
        if self.nz_design_mass_kg <= 0.0:
            raise ValueError("nz_design_mass_kg: must be > 0")
        if self.inversion_qbar_ref_pa <= 0.0:
            raise ValueError("inversion_qbar_ref_pa: must be > 0")
        if self.pilot_roll_mode not in (0, 1):
            raise ValueError("pilot_roll_mode: must be 0 (roll angle) or 1 (roll rate)")
        if self.pilot_roll_rate_max_rad_s <= 0.0 or self.pilot_roll_acc_max_rad_s2 <= 0.0:
            raise ValueError("pilot_roll_rate_max_rad_s: the roll-rate stick's limits must "
                             "be > 0")
        if self.inversion_steady_qbar_pa < 0.0:
            raise ValueError("inversion_steady_qbar_pa: must be >= 0 (0: off)")
        if self.speed_boost_min_mps <= 0.0:
            raise ValueError("speed_boost_min_mps: must be > 0")
        if self.airspeed_min_mps < 30.0:
            raise ValueError("airspeed_min_mps: must be >= 30 m/s")
        if self.gcs_timeout_s < 0.0:
            raise ValueError("gcs_timeout_s: must be >= 0 (0: off)")
        if self.ctrl_law not in (0, 1, 2):
            raise ValueError("ctrl_law: must be 0 (backstepping), 1 (lqr) or 2 (ndi)")
        if self.ndi_k_slow <= 0.0 or self.ndi_k_fast < 2.0 * self.ndi_k_slow:
            raise ValueError("ndi_k_fast: must be >= 2 x ndi_k_slow > 0 (time-scale separation)")
        if self.lqr_integral_limit_rad_s <= 0.0:
            raise ValueError("lqr_integral_limit_rad_s: must be > 0")
        if self.gcs_loss_action not in (0, 1, 2):
            raise ValueError("gcs_loss_action: must be 0 (continue), 1 (hold in AUTOPILOT) "
                             "or 2 (return to launch in MISSION)")
        return self

    @property
    def dt_s(self) -> float:
        """Control period [s]."""
        return 1.0 / self.control_rate_hz

    def to_array(self) -> np.ndarray:
        """Packed float64 array for the numba kernels (layout ``P_*``), read-only.

        With ``ctrl_law == 1`` the flattened LQR gain table
        (:func:`autopilot.control.lqr.load_lqr_table`, read from ``autopilot/data`` on first
        use) follows at slot ``P_N``: the gains travel with the other gains, so the compiled
        step keeps its signature, and the table is loaded only when the LQR is selected."""
        a = np.empty(P_N)
        for name, idx in _P_INDEX.items():
            a[idx] = float(getattr(self, name))
        if self.ctrl_law == CTRL_LAW_LQR:
            from autopilot.control.lqr import load_lqr_table

            a = np.concatenate((a, load_lqr_table()))
        a.flags.writeable = False
        return a


# Layout of ControlParams.to_array(): one slot per field, in declaration order (every field
# is a PARAM_TABLE entry). The kernels index it with the slot constants P_<FIELD> of
# ``autopilot.control.param_layout``, GENERATED from these fields (numba needs module-level
# ints): ``python -m autopilot.control.params > autopilot/control/param_layout.py``; a test
# checks that the file is current.
_P_FIELDS = tuple(f.name for f in fields(ControlParams))
_P_INDEX = {name: i for i, name in enumerate(_P_FIELDS)}
P_N = len(_P_FIELDS)

@dataclass(frozen=True)
class ParamSpec:
    """One MAVLink-visible parameter: the field it sets and the range accepted."""

    field: str
    """Name of the ControlParams field."""
    min_value: float
    """Smallest value accepted (field units)."""
    max_value: float
    """Largest value accepted (field units)."""
    unit: str
    """Unit of the value, for ground-station display."""

    def accepted(self, value: float) -> float | None:
        """``value`` if it is in range, the bound itself if ``value`` is that bound as
        PARAM_SET's float32 carries it (0.02 arrives as 0.019999999552965164), else None.

        A ground station that types a range's end gets that end, offline and over UDP."""
        if self.min_value <= value <= self.max_value:
            return value
        as_sent = float(np.float32(value))
        for bound in (self.min_value, self.max_value):
            if as_sent == float(np.float32(bound)):
                return bound
        return None


def _p(field_name: str, lo: float, hi: float, unit: str) -> ParamSpec:
    return ParamSpec(field_name, lo, hi, unit)


PARAM_TABLE: Mapping[str, ParamSpec] = MappingProxyType({
    # name (<= 16 chars, MAVLink PARAM_ID)  -> field, min, max, unit
    "CTL_RATE_HZ": _p("control_rate_hz", 50.0, 400.0, "Hz"),
    "BS_K1": _p("k1", 0.5, 20.0, "1/s"),
    "BS_K2": _p("k2", 1.0, 40.0, "1/s"),
    "BS_KI_A": _p("ki_alpha", 0.0, 20.0, "1/s^2"),
    "BS_KI_B": _p("ki_beta", 0.0, 20.0, "1/s^2"),
    "BS_KI_P": _p("ki_phi", 0.0, 20.0, "1/s^2"),
    "BS_I_LIM": _p("integral_limit_rad_s", 1e-4, 1.0, "rad s"),
    "BS_I_ZONE": _p("integral_zone_rad", 1e-3, 0.5, "rad"),
    "BS_BIAS_TAU": _p("bias_tau_s", 0.02, 20.0, "s"),
    "BS_BIAS_GAIN": _p("bias_gain", 0.0, 1.0, "-"),
    "BS_MBIAS_TAU": _p("moment_bias_tau_s", 0.02, 20.0, "s"),
    "BS_MBIAS_GAIN": _p("moment_bias_gain", 0.0, 1.0, "-"),
    "BS_HEDGE_A": _p("hedge_alpha", 0.0, 1.0, "-"),
    "BS_HEDGE_B": _p("hedge_beta", 0.0, 1.0, "-"),
    "BS_HEDGE_P": _p("hedge_phi", 0.0, 1.0, "-"),
    "BS_FD_STEP": _p("x2d_dot_step_s", 1e-6, 1e-3, "s"),
    "APF_OMEGA": _p("alpha_omega", 0.5, 30.0, "rad/s"),
    "APF_ZETA": _p("alpha_zeta", 0.3, 3.0, "-"),
    "APF_RATE": _p("alpha_rate_max", 0.01, 2.0, "rad/s"),
    "APF_ACC": _p("alpha_acc_max", 0.01, 20.0, "rad/s^2"),
    "BPF_OMEGA": _p("beta_omega", 0.5, 30.0, "rad/s"),
    "BPF_ZETA": _p("beta_zeta", 0.3, 3.0, "-"),
    "BPF_RATE": _p("beta_rate_max", 0.01, 2.0, "rad/s"),
    "BPF_ACC": _p("beta_acc_max", 0.01, 20.0, "rad/s^2"),
    "RPF_OMEGA": _p("phi_omega", 0.5, 30.0, "rad/s"),
    "RPF_ZETA": _p("phi_zeta", 0.3, 3.0, "-"),
    "RPF_RATE": _p("phi_rate_max", 0.01, 6.0, "rad/s"),
    "RPF_ACC": _p("phi_acc_max", 0.01, 40.0, "rad/s^2"),
    "NZPF_OMEGA": _p("nz_omega", 0.5, 50.0, "rad/s"),
    "NZPF_ZETA": _p("nz_zeta", 0.3, 3.0, "-"),
    "NZPF_RATE": _p("nz_rate_max", 0.1, 100.0, "g/s"),
    "NZPF_ACC": _p("nz_acc_max", 0.1, 2000.0, "g/s^2"),
    "HPF_OMEGA": _p("alt_omega", 0.1, 10.0, "rad/s"),
    "HPF_ZETA": _p("alt_zeta", 0.3, 3.0, "-"),
    "HPF_ACC": _p("alt_acc_max", 0.1, 30.0, "m/s^2"),
    "VPF_OMEGA": _p("speed_omega", 0.05, 5.0, "rad/s"),
    "VPF_ZETA": _p("speed_zeta", 0.3, 3.0, "-"),
    "VPF_RATE": _p("speed_rate_max", 0.1, 20.0, "m/s^2"),
    "VPF_ACC": _p("speed_acc_max", 0.05, 20.0, "m/s^3"),
    "NZI_QBAR_REF": _p("inversion_qbar_ref_pa", 100.0, 100000.0, "Pa"),
    "VV_ALPHA": _p("roll_vv_alpha_rad", 5.0 * DEG_TO_RAD, 41.0 * DEG_TO_RAD, "rad"),
    "VV_THETA": _p("roll_vv_theta_rad", 30.0 * DEG_TO_RAD, 80.0 * DEG_TO_RAD, "rad"),
    "VV_RATE": _p("roll_vv_rate_max_rad_s", 0.05, 5.0, "rad/s"),
    "VV_ACC": _p("roll_vv_acc_max_rad_s2", 0.1, 20.0, "rad/s^2"),
    "VPF_BOOST_MIN": _p("speed_boost_min_mps", 1.0, 300.0, "m/s"),
    "VPF_THR_SHARE": _p("speed_thrust_share", 0.0, 1.0, "-"),
    "MODE_XFER_TAU": _p("mode_transfer_tau_s", 0.005, 2.0, "s"),
    "PF_SUBSTEPS": _p("prefilter_substeps", 1, 64, "-"),
    "NZ_INV_TAU": _p("inversion_tau_s", 0.0, 5.0, "s"),
    "ALT_KH": _p("k_h", 0.05, 10.0, "1/s"),
    "ALT_KGAM": _p("k_gamma", 0.05, 10.0, "1/s"),
    "SPD_KV": _p("k_v", 0.05, 10.0, "1/s"),
    "SPD_HEDGE": _p("hedge_speed", 0.0, 1.0, "-"),
    "SPD_FILT_S": _p("airspeed_filter_tau_s", 0.0, 60.0, "s"),
    "SPD_KI": _p("ki_v", 0.0, 2.0, "1/s^2"),
    "HDG_K": _p("heading_gain", 0.01, 5.0, "1/s"),
    "LIM_ALPHA_MIN": _p("alpha_min_rad", -15.0 * DEG_TO_RAD, -0.1 * DEG_TO_RAD, "rad"),
    "LIM_ALPHA_MAX": _p("alpha_max_rad", 5.1 * DEG_TO_RAD, 40.0 * DEG_TO_RAD, "rad"),
    "LIM_BETA": _p("beta_max_rad", 0.1 * DEG_TO_RAD, 20.0 * DEG_TO_RAD, "rad"),
    "LIM_ROLL": _p("roll_max_rad", 1.0 * DEG_TO_RAD, 89.0 * DEG_TO_RAD, "rad"),
    "LIM_BANK": _p("bank_max_rad", 1.0 * DEG_TO_RAD, 89.0 * DEG_TO_RAD, "rad"),
    "LIM_NZ_MIN": _p("nz_min_g", -5.0, 0.9, "g"),
    "LIM_NZ_MAX": _p("nz_max_g", 1.1, 9.5, "g"),
    "LIM_NZ_MASS": _p("nz_design_mass_kg", 1000.0, 50000.0, "kg"),
    "LIM_AP_NZ_MIN": _p("autopilot_nz_min_g", -5.0, 0.9, "g"),
    "LIM_AP_NZ_MAX": _p("autopilot_nz_max_g", 1.1, 9.5, "g"),
    "LIM_CLIMB_DEF": _p("climb_rate_default_mps", 0.1, 150.0, "m/s"),
    "LIM_CLIMB": _p("climb_rate_max_mps", 0.1, 150.0, "m/s"),
    "LIM_ALT_MIN": _p("altitude_min_m", 0.0, 20000.0, "m"),
    "LIM_ALT_MAX": _p("altitude_max_m", 100.0, 20000.0, "m"),
    "LIM_SPD_MIN": _p("airspeed_min_mps", 30.0, 300.0, "m/s"),
    "LIM_SPD_MAX": _p("airspeed_max_mps", 100.0, 600.0, "m/s"),
    "LIM_THR_MIN": _p("throttle_min", 0.0, 0.99, "-"),
    "LIM_THR_MAX": _p("throttle_max", 0.01, 1.0, "-"),
    "MIS_ACC_RAD": _p("mission_acceptance_radius_m", 10.0, 50000.0, "m"),
    "MIS_BANK": _p("mission_bank_max_rad", 5.0 * DEG_TO_RAD, 80.0 * DEG_TO_RAD, "rad"),
    "MIS_XTRK_K": _p("mission_xtrack_gain", 1e-5, 0.1, "1/m"),
    "MIS_XTRK_ANG": _p("mission_approach_rad", 5.0 * DEG_TO_RAD, 85.0 * DEG_TO_RAD, "rad"),
    "MIS_CRS_K": _p("mission_course_gain", 0.01, 5.0, "1/s"),
    "MIS_CLIMB": _p("mission_climb_rate_mps", 0.1, 150.0, "m/s"),
    "MIS_LOIT_RAD": _p("mission_loiter_radius_m", 100.0, 50000.0, "m"),
    "FS_GCS_TIMEOUT": _p("gcs_timeout_s", 0.0, 3600.0, "s"),
    "FS_GCS_ACTION": _p("gcs_loss_action", 0, 2, "-"),
    "CTRL_LAW": _p("ctrl_law", 0, 2, "-"),
    "NDI_K_SLOW": _p("ndi_k_slow", 0.5, 20.0, "1/s"),
    "NDI_K_FAST": _p("ndi_k_fast", 1.0, 60.0, "1/s"),
    "LQR_I_LIM": _p("lqr_integral_limit_rad_s", 1e-3, 5.0, "rad s"),
    "NZI_STEADY_QBAR": _p("inversion_steady_qbar_pa", 0.0, 100000.0, "Pa"),
    "PILOT_ROLL_MODE": _p("pilot_roll_mode", 0, 1, "-"),
    "PILOT_ROLL_RATE": _p("pilot_roll_rate_max_rad_s", 10.0 * DEG_TO_RAD, 360.0 * DEG_TO_RAD,
                          "rad/s"),
    "PILOT_ROLL_ACC": _p("pilot_roll_acc_max_rad_s2", 30.0 * DEG_TO_RAD, 1440.0 * DEG_TO_RAD,
                         "rad/s^2"),
})
"""MAVLink parameter names -> ControlParams fields with the accepted range (field units)."""


def kernel_layout_source() -> str:
    """Source of ``autopilot/control/param_layout.py``: ``P_<FIELD> = slot`` for every field
    of :class:`ControlParams`, in ``to_array`` order."""
    lines = ['"""Slots of ``ControlParams.to_array()`` for the numba kernels: GENERATED by',
             '``python -m autopilot.control.params > autopilot/control/param_layout.py`` from the',
             'fields of :class:`autopilot.control.params.ControlParams`; do not edit."""', "",
             f"P_N = {P_N}"]
    lines += [f"P_{name.upper()} = {i}" for i, name in enumerate(_P_FIELDS)]
    return "\n".join(lines) + "\n"


if __name__ == "__main__":
    print(kernel_layout_source(), end="")
