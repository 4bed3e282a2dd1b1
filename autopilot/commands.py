"""THE command handler: the one path by which ground-station input changes autopilot state.

Commands are typed dataclasses in boundary units (degrees where a human types them, as on
the wire); :func:`handle` validates them, converts to SI and applies them to the core. It
never raises: anything it cannot use is answered with a result and a reason.

Results (values = MAV_RESULT, so the MAVLink layer can forward them unchanged):
- ``ACCEPTED``: applied.
- ``DENIED``: the value itself is unusable (NaN, inf, non-number, outside the envelope or the
  parameter range, unknown parameter name, unknown mode number).
- ``TEMPORARILY_REJECTED``: a valid command the present state does not allow: a target that
  belongs to another mode (the mode is never switched implicitly: select the mode first,
  it takes its references from the state, then send targets), a mode change whose guard fails
  (e.g. alpha outside the on-board model), or any target before the core has seen a state.
- ``UNSUPPORTED``: a command these laws do not implement (unknown types).

Mode/target table (anything else is TEMPORARILY_REJECTED):

================== ========== ======================== =============================== ========
command            ATTITUDE   PILOT                    AUTOPILOT                       MISSION
================== ========== ======================== =============================== ========
SetAttitudeTarget  all fields roll only (alpha/beta    roll only (switches to roll hold, --
                              None)                    limited to the bank limit)
SetLoadFactor      --         n_z (+ roll; roll rate   --                              --
                              with PILOT_ROLL_MODE 1)
SetAltitude        --         --                       altitude (+ climb rate)         --
SetHeading         --         --                       heading (switches to heading    --
                                                       hold)
SetMissionTargets  --         --                       --                              yes
SetAirspeed        yes        yes                      yes                             yes
SetParam           yes        yes                      yes (also before reset)         yes
================== ========== ======================== =============================== ========

SetParam("CTRL_LAW", n) (the inner law: 0 backstepping, 1 PI-LQR, 2 NDI) is
TEMPORARILY_REJECTED while a transient is in progress (tracking errors or a reference still
moving, :data:`LAW_SWITCH_MAX_ERROR_RAD` and the two bounds after it); otherwise the
compiled step hands over bumplessly (``autopilot.control.law``).

MISSION's targets belong to the waypoint guidance (``autopilot.guidance``, driven by the
MAVLink layer's mission runner), which sends SetMissionTargets every frame; a ground station
changes them through the mission (or DO_CHANGE_SPEED, which is SetAirspeed).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields, replace
from enum import IntEnum
from typing import Any

import numpy as np

from autopilot.control.params import PARAM_TABLE, ControlParams
from autopilot.core import AutopilotCore
from autopilot.modes import (
    ACTIVE_MODES,
    LateralMode,
    guard,
    transition_allowed,
)
from autopilot.protocol import CustomMode
from autopilot.units import DEG_TO_RAD


class Result(IntEnum):
    """Outcome of a command (numerically equal to MAVLink MAV_RESULT)."""

    ACCEPTED = 0
    TEMPORARILY_REJECTED = 1
    DENIED = 2
    UNSUPPORTED = 3


@dataclass(frozen=True)
class CommandResult:
    """The answer to one command."""

    accepted: bool
    """True only for ACCEPTED."""
    result: Result
    """Outcome."""
    reason: str
    """Human-readable explanation (empty when accepted without remark)."""


@dataclass(frozen=True)
class SetMode:
    """Select a custom mode (``protocol.CustomMode`` number)."""

    mode: int
    """Custom mode number."""


@dataclass(frozen=True)
class SetAttitudeTarget:
    """Alpha / beta / roll targets; ``None`` keeps the present target."""

    alpha_deg: float | None = None
    """Angle-of-attack target [deg] (ATTITUDE)."""
    beta_deg: float | None = None
    """Sideslip target [deg] (ATTITUDE)."""
    roll_deg: float | None = None
    """Roll-angle target [deg]."""


@dataclass(frozen=True, repr=False)
class SetLoadFactor:
    """PILOT mode: load factor and optionally roll angle (PILOT_ROLL_MODE 0) or roll rate
    (PILOT_ROLL_MODE 1)."""

    nz_g: float
    """Load-factor target [g]."""
    roll_deg: float | None = None
    """Roll-angle target [deg]; ``None`` keeps the present one."""
    roll_rate_dps: float | None = None
    """Roll rate about the velocity vector [deg/s] (0: hold the wings where they are);
    ``None`` keeps the present one."""

    def __repr__(self) -> str:
        # the rate only when given: records of the roll-angle commands read as they did
        rate = "" if self.roll_rate_dps is None else f", roll_rate_dps={self.roll_rate_dps!r}"
        return f"SetLoadFactor(nz_g={self.nz_g!r}, roll_deg={self.roll_deg!r}{rate})"


@dataclass(frozen=True)
class SetAltitude:
    """AUTOPILOT mode: altitude target, reached at a climb/descent rate."""

    altitude_m: float
    """Altitude target above MSL [m]."""
    climb_rate_mps: float | None = None
    """Rate magnitude to climb or descend at [m/s] (sign ignored); ``None``: the default."""


@dataclass(frozen=True)
class SetAirspeed:
    """Airspeed target of the autothrottle (every mode)."""

    airspeed_mps: float
    """True airspeed target [m/s]."""


@dataclass(frozen=True)
class SetHeading:
    """AUTOPILOT mode: heading hold."""

    heading_deg: float
    """Heading target [deg] (any value, wrapped)."""


@dataclass(frozen=True)
class SetParam:
    """Set one parameter by its MAVLink name (``control.params.PARAM_TABLE``)."""

    name: str
    """Parameter name (<= 16 characters)."""
    value: float
    """New value, in the field's unit."""


@dataclass(frozen=True)
class SetMissionTargets:
    """MISSION mode: the guidance's references (SI: it is machine-generated, not typed by a
    human); ``None`` keeps the present target."""

    roll_rad: float | None = None
    """Bank reference [rad], limited to the mission bank limit."""
    altitude_m: float | None = None
    """Altitude target above MSL [m]."""
    climb_rate_mps: float | None = None
    """Climb/descent rate magnitude toward the altitude target [m/s]."""
    airspeed_mps: float | None = None
    """Airspeed target [m/s]."""


Command = SetMode | SetAttitudeTarget | SetLoadFactor | SetAltitude | SetAirspeed | SetHeading \
    | SetParam | SetMissionTargets


def _ok(reason: str = "") -> CommandResult:
    return CommandResult(True, Result.ACCEPTED, reason)


def _deny(reason: str) -> CommandResult:
    return CommandResult(False, Result.DENIED, reason)


def _later(reason: str) -> CommandResult:
    return CommandResult(False, Result.TEMPORARILY_REJECTED, reason)


def _unsupported(reason: str) -> CommandResult:
    return CommandResult(False, Result.UNSUPPORTED, reason)


class _Invalid(Exception):
    """A field value that cannot be used (becomes DENIED)."""


def _number(name: str, value: Any, optional: bool = False) -> float | None:
    """A finite float from ``value`` or ``_Invalid`` naming the field."""
    if value is None:
        if optional:
            return None
        raise _Invalid(f"{name}: a value is required")
    if isinstance(value, (np.integer, np.floating)):
        value = value.item()  # numpy scalars are fine
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise _Invalid(f"{name}: not a number ({type(value).__name__})")
    if isinstance(value, complex):
        raise _Invalid(f"{name}: not a real number")
    try:
        v = float(value)
    except (OverflowError, ValueError, TypeError):
        raise _Invalid(f"{name}: not representable as a float") from None
    if not math.isfinite(v):
        raise _Invalid(f"{name}: must be finite, got {v}")
    return v


def _within(name: str, v: float, lo: float, hi: float, unit: str) -> None:
    if not lo <= v <= hi:
        raise _Invalid(f"{name}: {v:g} outside the envelope [{lo:g}, {hi:g}] {unit}")


def handle(core: AutopilotCore, command: object) -> CommandResult:
    """Validate and apply ``command`` to ``core``; never raises."""
    try:
        return _dispatch(core, command)
    except _Invalid as e:
        return _deny(str(e))
    except Exception as e:  # noqa: BLE001 - the handler must answer every input
        return _deny(f"command could not be applied: {type(e).__name__}: {e}")


def _dispatch(core: AutopilotCore, command: object) -> CommandResult:
    if isinstance(command, SetParam):
        return _set_param(core, command)
    if isinstance(command, SetMode):
        return _set_mode(core, command)
    if isinstance(command, SetMissionTargets):
        return _set_mission_targets(core, command)
    if not isinstance(command, (SetAttitudeTarget, SetLoadFactor, SetAltitude, SetAirspeed,
                                SetHeading)):
        return _unsupported(f"unknown command type {type(command).__name__}")
    p = core.params
    mode = core.mode
    # validate values first (garbage is DENIED whatever the mode), then the mode
    if isinstance(command, SetAttitudeTarget):
        alpha = _number("alpha_deg", command.alpha_deg, optional=True)
        beta = _number("beta_deg", command.beta_deg, optional=True)
        roll = _number("roll_deg", command.roll_deg, optional=True)
        if alpha is None and beta is None and roll is None:
            return _deny("no target given (alpha_deg, beta_deg and roll_deg are all None)")
        if alpha is not None:
            _within("alpha_deg", alpha, p.alpha_min_rad / DEG_TO_RAD,
                    p.alpha_max_rad / DEG_TO_RAD, "deg")
        if beta is not None:
            _within("beta_deg", beta, -p.beta_max_rad / DEG_TO_RAD,
                    p.beta_max_rad / DEG_TO_RAD, "deg")
        if roll is not None:
            lim = p.bank_max_rad if mode == CustomMode.AUTOPILOT else p.roll_max_rad
            _within("roll_deg", roll, -lim / DEG_TO_RAD, lim / DEG_TO_RAD, "deg")
        if not core.is_reset:
            return _later("no navigation state received yet")
        if mode == CustomMode.MISSION:
            return _later("MISSION mode: the guidance sets the roll reference")
        if mode != CustomMode.ATTITUDE and (alpha is not None or beta is not None):
            return _later(f"alpha/beta targets need ATTITUDE mode (now {mode.name})")
        if mode == CustomMode.PILOT and p.pilot_roll_mode == 1:
            return _deny("roll_deg: PILOT_ROLL_MODE 1 takes the lateral input as a roll rate "
                         "(roll_rate_dps)")
        t = core.targets
        t = replace(t, alpha_rad=t.alpha_rad if alpha is None else alpha * DEG_TO_RAD,
                    beta_rad=t.beta_rad if beta is None else beta * DEG_TO_RAD,
                    roll_rad=t.roll_rad if roll is None else roll * DEG_TO_RAD)
        if mode == CustomMode.AUTOPILOT:
            t = replace(t, lateral=LateralMode.ROLL_HOLD)
        core.set_targets(t)
        return _ok()
    if isinstance(command, SetLoadFactor):
        nz = _number("nz_g", command.nz_g)
        roll = _number("roll_deg", command.roll_deg, optional=True)
        rate = _number("roll_rate_dps", command.roll_rate_dps, optional=True)
        assert nz is not None
        _within("nz_g", nz, p.nz_min_g, p.nz_max_g, "g")
        if roll is not None:
            _within("roll_deg", roll, -p.roll_max_rad / DEG_TO_RAD,
                    p.roll_max_rad / DEG_TO_RAD, "deg")
        if rate is not None:
            _within("roll_rate_dps", rate, -p.pilot_roll_rate_max_rad_s / DEG_TO_RAD,
                    p.pilot_roll_rate_max_rad_s / DEG_TO_RAD, "deg/s")
        if roll is not None and p.pilot_roll_mode == 1:
            return _deny("roll_deg: PILOT_ROLL_MODE 1 takes the lateral input as a roll rate "
                         "(roll_rate_dps)")
        if rate is not None and p.pilot_roll_mode != 1:
            return _deny("roll_rate_dps: needs PILOT_ROLL_MODE 1 (0 takes a roll angle)")
        if not core.is_reset:
            return _later("no navigation state received yet")
        if mode != CustomMode.PILOT:
            return _later(f"load-factor targets need PILOT mode (now {mode.name})")
        t = core.targets
        core.set_targets(replace(
            t, nz_g=nz, roll_rad=t.roll_rad if roll is None else roll * DEG_TO_RAD,
            roll_rate_rad_s=t.roll_rate_rad_s if rate is None else rate * DEG_TO_RAD))
        return _ok()
    if isinstance(command, SetAltitude):
        alt = _number("altitude_m", command.altitude_m)
        rate = _number("climb_rate_mps", command.climb_rate_mps, optional=True)
        assert alt is not None
        _within("altitude_m", alt, p.altitude_min_m, p.altitude_max_m, "m")
        if rate is not None:
            rate = abs(rate)
            if rate == 0.0:
                return _deny("climb_rate_mps: must be non-zero")
            _within("climb_rate_mps", rate, 0.0, p.climb_rate_max_mps, "m/s")
        if not core.is_reset:
            return _later("no navigation state received yet")
        if mode != CustomMode.AUTOPILOT:
            return _later(f"altitude targets need AUTOPILOT mode (now {mode.name})")
        core.set_targets(replace(core.targets, altitude_m=alt,
                                  climb_rate_mps=(p.climb_rate_default_mps if rate is None
                                                  else rate)))
        return _ok()
    if isinstance(command, SetHeading):
        hdg = _number("heading_deg", command.heading_deg)
        assert hdg is not None
        if abs(hdg) > 1e6:
            return _deny("heading_deg: implausibly large")
        if not core.is_reset:
            return _later("no navigation state received yet")
        if mode != CustomMode.AUTOPILOT:
            return _later(f"heading targets need AUTOPILOT mode (now {mode.name})")
        wrapped = math.remainder(hdg * DEG_TO_RAD, 2.0 * math.pi)
        core.set_targets(replace(core.targets, heading_rad=wrapped,
                                  lateral=LateralMode.HEADING_HOLD))
        return _ok()
    # SetAirspeed
    assert isinstance(command, SetAirspeed)
    v = _number("airspeed_mps", command.airspeed_mps)
    assert v is not None
    _within("airspeed_mps", v, p.airspeed_min_mps, p.airspeed_max_mps, "m/s")
    if not core.is_reset:
        return _later("no navigation state received yet")
    core.set_targets(replace(core.targets, airspeed_mps=v))
    return _ok()


def _set_mission_targets(core: AutopilotCore, command: SetMissionTargets) -> CommandResult:
    p = core.params
    roll = _number("roll_rad", command.roll_rad, optional=True)
    alt = _number("altitude_m", command.altitude_m, optional=True)
    rate = _number("climb_rate_mps", command.climb_rate_mps, optional=True)
    v = _number("airspeed_mps", command.airspeed_mps, optional=True)
    if roll is not None:
        lim = p.mission_bank_max_rad
        roll = min(max(roll, -lim), lim)
    if alt is not None:
        _within("altitude_m", alt, p.altitude_min_m, p.altitude_max_m, "m")
    if rate is not None:
        rate = abs(rate)
        if rate == 0.0:
            return _deny("climb_rate_mps: must be non-zero")
        _within("climb_rate_mps", rate, 0.0, p.climb_rate_max_mps, "m/s")
    if v is not None:
        _within("airspeed_mps", v, p.airspeed_min_mps, p.airspeed_max_mps, "m/s")
    if not core.is_reset:
        return _later("no navigation state received yet")
    if core.mode != CustomMode.MISSION:
        return _later(f"mission targets need MISSION mode (now {core.mode.name})")
    t = core.targets
    core.set_targets(replace(
        t, roll_rad=t.roll_rad if roll is None else roll,
        altitude_m=t.altitude_m if alt is None else alt,
        climb_rate_mps=t.climb_rate_mps if rate is None else rate,
        airspeed_mps=t.airspeed_mps if v is None else v, lateral=LateralMode.ROLL_HOLD))
    return _ok()


def _set_mode(core: AutopilotCore, command: SetMode) -> CommandResult:
    raw = command.mode
    if isinstance(raw, bool):
        return _deny("mode: not a mode number")
    n = _number("mode", raw)
    assert n is not None
    if n != int(n):
        return _deny(f"mode: {n:g} is not an integer")
    try:
        target = CustomMode(int(n))
    except ValueError:
        return _deny(f"mode: {int(n)} is not a custom mode of this autopilot")
    if target not in ACTIVE_MODES:
        return _unsupported(f"{target.name} mode is not supported by these laws")
    if not core.is_reset or core.last_nav is None:
        return _later("no navigation state received yet")
    current = core.mode
    if target == current:
        return _ok(f"already in {current.name}")
    if not transition_allowed(current, target):
        return _later(f"{current.name} -> {target.name} is not an allowed transition")
    why = guard(target, core.last_nav, core.params, current)
    if why is not None:
        return _later(f"cannot engage {target.name}: {why}")
    core.enter_mode(target)
    return _ok()


def _set_param(core: AutopilotCore, command: SetParam) -> CommandResult:
    name = command.name
    if not isinstance(name, str):
        return _deny("name: not a string")
    key = name.strip().upper()
    spec = PARAM_TABLE.get(key)
    if spec is None:
        return _deny(f"unknown parameter {name[:32]!r}")
    v = _number(key, command.value)
    assert v is not None
    in_range = spec.accepted(v)
    if in_range is None:
        _within(key, v, spec.min_value, spec.max_value, spec.unit)
    v = float(in_range if in_range is not None else v)
    ftype = {f.name: f.type for f in fields(ControlParams)}[spec.field]
    if ftype in (int, "int"):
        if v != int(v):
            return _deny(f"{key}: must be an integer")
        value: Any = int(v)
    else:
        value = v
    try:
        new = replace(core.params, **{spec.field: value}).validate()
    except ValueError as e:
        return _deny(f"{key}: {e}")
    if (spec.field == "pilot_roll_mode" and value != core.params.pilot_roll_mode
            and core.mode == CustomMode.PILOT):
        return _later(f"{key}: change it outside PILOT (the lateral input would change "
                      f"meaning in flight)")
    if spec.field == "ctrl_law" and value != core.params.ctrl_law:
        why = _law_switch_blocker(core)
        if why is not None:
            return _later(f"{key}: cannot switch the inner law now: {why}")
    core.set_params(new)
    return _ok()


LAW_SWITCH_MAX_ERROR_RAD = (0.5 * DEG_TO_RAD, 0.5 * DEG_TO_RAD, 1.0 * DEG_TO_RAD)
"""A switch of the inner law (CTRL_LAW) is refused while |x1 - x1d| (alpha, beta, phi)
exceeds these [rad] ..."""
LAW_SWITCH_MAX_RATE_ERROR_RPS = 2.0 * DEG_TO_RAD
"""... or any |x2 - x2d| (p, q, r) exceeds this [rad/s] ..."""
LAW_SWITCH_MAX_REFERENCE_LAG_RAD = (0.5 * DEG_TO_RAD, 1.0 * DEG_TO_RAD)
"""... or the alpha reference is this far from its command or (ATTITUDE, PILOT) the roll
reference from its target [rad]: a reference still moving is a transient in progress."""


def _law_switch_blocker(core: AutopilotCore) -> str | None:
    """Why the inner law cannot be switched bumplessly now (None: it can). Before the first
    control step (nothing flown yet) it always can; during a transient it cannot: the new
    law would take over errors the old one was in the middle of removing."""
    diag = core.last_diagnostics
    if not core.is_reset or diag is None:
        return None
    d: dict[str, Any] = diag.as_dict()  # generated properties: read them by name
    for name, z, lim in zip(("alpha", "beta", "roll"), d["z1"], LAW_SWITCH_MAX_ERROR_RAD,
                            strict=True):
        if not abs(z) <= lim:
            return (f"transient in progress ({name} error {z / DEG_TO_RAD:.2f} deg, limit "
                    f"{lim / DEG_TO_RAD:g} deg)")
    for name, z in zip("pqr", d["z2"], strict=True):
        if not abs(z) <= LAW_SWITCH_MAX_RATE_ERROR_RPS:
            return (f"transient in progress ({name} rate error {z / DEG_TO_RAD:.2f} deg/s, "
                    f"limit {LAW_SWITCH_MAX_RATE_ERROR_RPS / DEG_TO_RAD:g} deg/s)")
    lag_alpha = float(d["alpha_cmd_rad"]) - float(d["alpha_ref_rad"])
    if not abs(lag_alpha) <= LAW_SWITCH_MAX_REFERENCE_LAG_RAD[0]:
        return (f"transient in progress (alpha reference {lag_alpha / DEG_TO_RAD:.2f} deg "
                f"from its command)")
    if core.mode in (CustomMode.ATTITUDE, CustomMode.PILOT):
        lag_roll = core.targets.roll_rad - float(d["phi_ref_rad"])
        if not abs(lag_roll) <= LAW_SWITCH_MAX_REFERENCE_LAG_RAD[1]:
            return (f"transient in progress (roll reference {lag_roll / DEG_TO_RAD:.2f} deg "
                    f"from its target)")
    return None
