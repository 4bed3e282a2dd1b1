"""Autopilot modes: the enum (``protocol.CustomMode``), the transition table, the guards and
the targets a mode takes from the aircraft's state on entry (bumpless switching).

- ATTITUDE  tracks alpha, beta, roll targets;
- PILOT     tracks a load factor and a roll angle (the paper's pilot-in-the-loop CAS);
- AUTOPILOT holds altitude (ramping at a climb rate) and a roll angle or a heading;
- MISSION   flies AUTOPILOT's altitude and airspeed laws with the roll reference from the
            waypoint guidance (``autopilot.guidance``), which sets its targets every frame.
The airspeed target is held by the autothrottle in every mode.

On entry a mode takes its references from the present state: alpha/roll/load factor/heading
targets are the current values, the altitude target is where the present climb rate stops
(beta goes to 0 through its prefilter, except when ATTITUDE takes over a turn: see
:func:`entry_sideslip`), and the prefilters restart at the current state with
the last reference acceleration handed over (``autopilot.control.law.enter_mode``), so the
surface commands continue from where they are.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, replace
from enum import IntEnum
from types import MappingProxyType

import numpy as np

from autopilot.control import law
from autopilot.control.params import ControlParams
from autopilot.control.prefilter import BRAKE_FRACTION
from autopilot.nav import NavState
from autopilot.protocol import CustomMode

ACTIVE_MODES: tuple[CustomMode, ...] = (CustomMode.ATTITUDE, CustomMode.PILOT,
                                        CustomMode.AUTOPILOT, CustomMode.MISSION)
"""Modes these laws can fly."""

TRANSITIONS: Mapping[CustomMode, frozenset[CustomMode]] = MappingProxyType({
    CustomMode.ATTITUDE: frozenset({CustomMode.PILOT, CustomMode.AUTOPILOT, CustomMode.MISSION}),
    CustomMode.PILOT: frozenset({CustomMode.ATTITUDE, CustomMode.AUTOPILOT, CustomMode.MISSION}),
    CustomMode.AUTOPILOT: frozenset({CustomMode.ATTITUDE, CustomMode.PILOT, CustomMode.MISSION}),
    CustomMode.MISSION: frozenset({CustomMode.ATTITUDE, CustomMode.PILOT, CustomMode.AUTOPILOT}),
})
"""Allowed mode changes (each subject to :func:`guard`). Re-selecting the current mode is a
no-op (accepted, references kept). Whether a mission is loaded is the MAVLink layer's check
(``autopilot.mavlink.gcs``), not this table's."""

MODEL_ALPHA_MIN_RAD = -10.0 * math.pi / 180.0
"""Lower edge of the Morelli fit box (alpha -10..45 deg): no mode engages outside it."""
MODEL_ALPHA_MAX_RAD = 45.0 * math.pi / 180.0
"""Upper edge of the Morelli fit box [rad]."""
MODEL_BETA_MAX_RAD = 30.0 * math.pi / 180.0
"""|beta| edge of the Morelli fit box [rad]."""
THETA_MAX_RAD = 80.0 * math.pi / 180.0
"""Assumption 3 (|theta| < pi/2) with margin: no mode engages beyond it [rad]."""
TURN_HOLD_RATE_MIN_RAD_S = 0.5 * math.pi / 180.0
"""Heading rate [rad/s] from which ATTITUDE's entry holds the present sideslip instead of
driving it to 0 (:func:`entry_sideslip`): a sixth of a standard-rate (3 deg/s) turn; a
wings-level state (the paper's trims: heading rate 0) keeps the 0 target."""


class LateralMode(IntEnum):
    """Roll reference source of AUTOPILOT mode."""

    ROLL_HOLD = law.LAT_ROLL
    HEADING_HOLD = law.LAT_HEADING


@dataclass(frozen=True)
class Targets:
    """What the autopilot is asked to hold (SI, radians)."""

    mode: CustomMode = CustomMode.ATTITUDE
    """Active mode."""
    alpha_rad: float = 0.0
    """ATTITUDE: angle-of-attack target [rad]."""
    beta_rad: float = 0.0
    """ATTITUDE: sideslip target [rad] (0 in the other modes)."""
    roll_rad: float = 0.0
    """ATTITUDE, PILOT, AUTOPILOT roll hold: roll-angle target [rad]."""
    roll_rate_rad_s: float = 0.0
    """PILOT with PILOT_ROLL_MODE 1: roll rate about the velocity vector [rad/s] (0: the
    wings held)."""
    nz_g: float = 1.0
    """PILOT: load-factor target [g]."""
    altitude_m: float = 0.0
    """AUTOPILOT: altitude target [m]."""
    climb_rate_mps: float = 20.0
    """AUTOPILOT: climb/descent rate magnitude used to reach the altitude target [m/s]."""
    airspeed_mps: float = 150.0
    """Every mode: airspeed target of the autothrottle [m/s]."""
    heading_rad: float = 0.0
    """AUTOPILOT heading hold: heading target [rad]."""
    lateral: LateralMode = LateralMode.HEADING_HOLD
    """AUTOPILOT: roll-hold or heading-hold."""

    def to_array(self) -> np.ndarray:
        """Packed target vector for the control kernel (layout ``law.T_*``)."""
        a = np.empty(law.T_N)
        a[law.T_MODE] = int(self.mode)
        a[law.T_ALPHA] = self.alpha_rad
        a[law.T_BETA] = self.beta_rad
        a[law.T_PHI] = self.roll_rad
        a[law.T_P_RATE] = self.roll_rate_rad_s
        a[law.T_NZ] = self.nz_g
        a[law.T_ALT] = self.altitude_m
        a[law.T_CLIMB] = self.climb_rate_mps
        a[law.T_V] = self.airspeed_mps
        a[law.T_HDG] = self.heading_rad
        a[law.T_LAT] = int(self.lateral)
        return a


def guard(target: CustomMode, nav: NavState, params: ControlParams,
          current: CustomMode | None = None) -> str | None:
    """Why ``target`` cannot engage in the state ``nav`` now, or ``None`` if it can.

    The laws are only trusted where their on-board model is: alpha and beta inside the Morelli
    fit box, |theta| below 80 deg (Assumption 3), airspeed at or above the lowest airspeed
    target. AUTOPILOT also needs |roll| within 2x its bank limit (it levels from there). From
    MISSION (``current``), whose turns reach its own bank limit (60 deg by default, beyond
    2x AUTOPILOT's 30), AUTOPILOT engages wherever MISSION could: within 2x the larger of
    the two limits; its entry holds the present heading, so it rolls out of the turn.
    """
    checks = (
        (MODEL_ALPHA_MIN_RAD <= nav.alpha_rad <= MODEL_ALPHA_MAX_RAD,
         f"alpha {math.degrees(nav.alpha_rad):.1f} deg outside the on-board model (-10..45)"),
        (abs(nav.beta_rad) <= MODEL_BETA_MAX_RAD,
         f"|beta| {math.degrees(abs(nav.beta_rad)):.1f} deg beyond the on-board model (30)"),
        (abs(nav.theta_rad) <= THETA_MAX_RAD,
         f"|pitch| {math.degrees(abs(nav.theta_rad)):.1f} deg beyond 80 deg"),
        (nav.airspeed_mps >= params.airspeed_min_mps,
         f"airspeed {nav.airspeed_mps:.1f} m/s below {params.airspeed_min_mps:g} m/s"),
    )
    for ok, reason in checks:
        if not ok:
            return reason
    if target in (CustomMode.AUTOPILOT, CustomMode.MISSION):
        bank = params.bank_max_rad if target == CustomMode.AUTOPILOT \
            else params.mission_bank_max_rad
        if target == CustomMode.AUTOPILOT and current == CustomMode.MISSION:
            bank = max(bank, params.mission_bank_max_rad)
        if abs(nav.phi_rad) > min(2.0 * bank, params.roll_max_rad):
            return (f"|roll| {math.degrees(abs(nav.phi_rad)):.1f} deg too large to engage "
                    f"{target.name} (bank limit {math.degrees(bank):.0f} deg)")
    return None


def transition_allowed(current: CustomMode, target: CustomMode) -> bool:
    """Whether the table allows ``current -> target`` (guards aside)."""
    return target == current or target in TRANSITIONS.get(current, frozenset())


def stopping_altitude(altitude_m: float, climb_rate_mps: float, params: ControlParams,
                      climb_rate_cmd_mps: float | None = None) -> float:
    """Where the altitude prefilter, started at the present altitude and climb rate, comes
    to rest without reversing: decelerating at its acceleration limit to the commanded rate,
    then braking at ``BRAKE_FRACTION`` of it (``autopilot.control.prefilter``)."""
    acc = params.alt_acc_max
    rate = params.climb_rate_default_mps if climb_rate_cmd_mps is None else climb_rate_cmd_mps
    v0 = abs(climb_rate_mps)
    if v0 > rate:
        d = (v0 * v0 - rate * rate) / (2.0 * acc) + rate * rate / (2.0 * BRAKE_FRACTION * acc)
    else:
        d = v0 * v0 / (2.0 * BRAKE_FRACTION * acc)
    return altitude_m + math.copysign(d, climb_rate_mps)


def heading_rate_rad_s(nav: NavState) -> float:
    """Heading rate psi_dot [rad/s] of the state ``nav``: the Euler kinematic equation
    psi_dot = (q sin(phi) + r cos(phi)) / cos(theta) (S&L eq. 1.4-4; |theta| < 90 deg,
    which every mode's guard keeps)."""
    return ((nav.q_rps * math.sin(nav.phi_rad) + nav.r_rps * math.cos(nav.phi_rad))
            / math.cos(nav.theta_rad))


def entry_sideslip(mode: CustomMode, nav: NavState, params: ControlParams) -> float:
    """The sideslip target [rad] a mode takes on entry: 0 (the paper's coordination, and
    PILOT's and AUTOPILOT's only sideslip), except ATTITUDE entered in a turn (heading rate
    at least :data:`TURN_HOLD_RATE_MIN_RAD_S`), which holds the present sideslip (limited
    to +-``beta_max_rad``) as it holds the present alpha and roll.

    Why: a turn is coordinated when the lateral specific force is zero (S&L Sect. 3.6, the
    coordinated-turn constraint eq. 3.6-5: gravity and the centripetal acceleration in the
    plane of symmetry; ``sitl.trim`` solves the roll angle and sideslip for it), not when
    beta is zero. The hi-fi tables' side force is not zero at beta = 0 (C_Y, and the rudder
    the yaw rate needs), so a 3 deg/s turn at 4500 m, 175 m/s trims at beta -0.34 deg; a
    hold that drove it to 0 with alpha and roll held left a lateral specific force and
    turned at 2.85 deg/s for the first 2 s, 2.96 after (tests/test_turn_hold.py). Level
    flight keeps the 0 target (its trim sideslip, e.g. -0.04 deg at 900 m / 250 m/s, is
    the paper runs' start: their records stay as they were)."""
    if mode != CustomMode.ATTITUDE or abs(heading_rate_rad_s(nav)) < TURN_HOLD_RATE_MIN_RAD_S:
        return 0.0
    return min(max(nav.beta_rad, -params.beta_max_rad), params.beta_max_rad)


def entry_targets(mode: CustomMode, nav: NavState, previous: Targets,
                  params: ControlParams) -> Targets:
    """Targets of ``mode`` taken from the present state (the airspeed target is kept).

    AUTOPILOT holds the altitude where the present climb rate can be stopped without
    reversing (level flight: the present altitude) and the present heading. MISSION starts
    the same way but in roll hold at the present (limited) bank: the guidance replaces these
    targets from the next frame on. The sideslip target: :func:`entry_sideslip`."""
    alpha = min(max(nav.alpha_rad, params.alpha_min_rad), params.alpha_max_rad)
    roll_lim = params.bank_max_rad if mode == CustomMode.AUTOPILOT else \
        params.mission_bank_max_rad if mode == CustomMode.MISSION else params.roll_max_rad
    roll = min(max(nav.phi_rad, -roll_lim), roll_lim)
    nz = min(max(nav.nz_g, params.nz_min_g), params.nz_max_g)
    alt = stopping_altitude(nav.altitude_m, nav.climb_rate_mps, params)
    alt = min(max(alt, params.altitude_min_m), params.altitude_max_m)
    return replace(
        previous, mode=mode, alpha_rad=alpha, beta_rad=entry_sideslip(mode, nav, params),
        roll_rad=roll, roll_rate_rad_s=0.0, nz_g=nz,
        altitude_m=alt, climb_rate_mps=params.climb_rate_default_mps,
        heading_rad=nav.psi_rad,
        lateral=LateralMode.ROLL_HOLD if mode == CustomMode.MISSION else LateralMode.HEADING_HOLD)
