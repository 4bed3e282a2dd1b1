"""Scenario files: what to fly offline (``f16-gcs simulate``), as validated pydantic models.

A scenario is YAML::

    name: paper-altitude
    aircraft: {aero: hifi, xcg: 0.35}       # hifi | lofi; CG as a fraction of the MAC
    trim: {altitude_m: 4500, airspeed_mps: 175}
    duration_s: 60
    commands:                               # applied at simulation time at_s; keys may combine
      - {at_s: 0, mode: AUTOPILOT}
      - {at_s: 5, altitude_m: 4000, climb_rate_mps: -20}

Command keys: ``mode`` (ATTITUDE | PILOT | AUTOPILOT), ``alpha_deg`` or ``alpha_delta_deg``
(the same target given relative to the trim angle of attack, which is only known once the
aircraft is trimmed: resolved by :func:`resolve_alpha`), ``beta_deg``, ``roll_deg``,
``nz_g``, ``altitude_m`` (optionally ``climb_rate_mps``, magnitude used, sign ignored as the
command handler does), ``airspeed_mps``, ``heading_deg``. Keys in one entry combine; the
entry is translated into typed commands of :mod:`autopilot.commands` (mode first) by the
simulator, so a scenario goes through the same handler as MAVLink commands.

Everything is checked before anything flies: unknown keys, wrong types, NaN/inf, targets
outside the envelope below, an entry earlier than the one before it, or after the end of the
run. Errors are raised as :class:`ScenarioError` naming the file, the entry index and the
field (``commands[1].alpha_deg: ...``).

The envelope here is the scenario format's, deliberately a little wider than the autopilot's
own limits (``ControlParams``): a target the present autopilot parameters refuse is the
command handler's to reject, at run time, with its reason.

Extending: a future step kind (``wait``, ``expect``) is another model with its own keys;
``Step`` then becomes a union discriminated by the key that names the kind.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Annotated, Any, Literal

from pydantic import BaseModel, ConfigDict, Field, ValidationError, model_validator

# Envelope of the scenario format (boundary units, as the file is written).
ALPHA_MIN_DEG, ALPHA_MAX_DEG = -10.0, 30.0
BETA_MAX_DEG = 10.0
ROLL_MAX_DEG = 80.0
NZ_MIN_G, NZ_MAX_G = -3.0, 9.0
ALTITUDE_MIN_M, ALTITUDE_MAX_M = 100.0, 15000.0
AIRSPEED_MIN_MPS, AIRSPEED_MAX_MPS = 80.0, 400.0
CLIMB_RATE_MAX_MPS = 100.0
DURATION_MAX_S = 3600.0
"""Longest offline run [s] (an hour at 100 Hz is 360k rows: anything longer is a typo)."""

MODE_NAMES = ("ATTITUDE", "PILOT", "AUTOPILOT")
"""Modes a scenario may select (``autopilot.protocol.CustomMode`` names)."""


class ScenarioError(ValueError):
    """A scenario that cannot be flown; the message names the entry and the field."""


_STRICT = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False, strict=True)
"""Strict: a quoted "5" or a `true` where a number belongs is a mistake, not a number."""


def _f(lo: float | None = None, hi: float | None = None, **kw: Any) -> Any:
    return Field(default=None, ge=lo, le=hi, **kw)


class Aircraft(BaseModel):
    """Which plant to fly."""

    model_config = _STRICT

    aero: Literal["hifi", "lofi"] = "hifi"
    """Aerodynamic model of the plant."""
    xcg: float = Field(default=0.35, ge=0.2, le=0.5)
    """Centre of gravity [fraction of the mean aerodynamic chord]."""


class TrimCondition(BaseModel):
    """Wings-level, straight and level trim the run starts from."""

    model_config = _STRICT

    altitude_m: float = Field(ge=ALTITUDE_MIN_M, le=ALTITUDE_MAX_M)
    """Trim altitude above MSL [m]."""
    airspeed_mps: float = Field(ge=AIRSPEED_MIN_MPS, le=AIRSPEED_MAX_MPS)
    """Trim true airspeed [m/s]."""


class CommandStep(BaseModel):
    """Ground-station input applied when the simulation time reaches ``at_s``."""

    model_config = _STRICT

    at_s: float = Field(ge=0.0)
    """Simulation time at which the command is sent [s]."""
    mode: Literal["ATTITUDE", "PILOT", "AUTOPILOT"] | None = None
    """Mode to select (applied before the targets of the same entry)."""
    alpha_deg: float | None = _f(ALPHA_MIN_DEG, ALPHA_MAX_DEG)
    """Angle-of-attack target [deg] (ATTITUDE)."""
    alpha_delta_deg: float | None = _f(ALPHA_MIN_DEG - ALPHA_MAX_DEG,
                                       ALPHA_MAX_DEG - ALPHA_MIN_DEG)
    """Angle-of-attack target relative to the trim alpha [deg] (ATTITUDE)."""
    beta_deg: float | None = _f(-BETA_MAX_DEG, BETA_MAX_DEG)
    """Sideslip target [deg] (ATTITUDE)."""
    roll_deg: float | None = _f(-ROLL_MAX_DEG, ROLL_MAX_DEG)
    """Roll-angle target [deg]."""
    nz_g: float | None = _f(NZ_MIN_G, NZ_MAX_G)
    """Load-factor target [g] (PILOT)."""
    altitude_m: float | None = _f(ALTITUDE_MIN_M, ALTITUDE_MAX_M)
    """Altitude target [m] (AUTOPILOT)."""
    climb_rate_mps: float | None = _f(-CLIMB_RATE_MAX_MPS, CLIMB_RATE_MAX_MPS)
    """Climb/descent rate to reach ``altitude_m`` at [m/s] (magnitude used)."""
    airspeed_mps: float | None = _f(AIRSPEED_MIN_MPS, AIRSPEED_MAX_MPS)
    """Airspeed target [m/s] (every mode)."""
    heading_deg: float | None = _f(-360.0, 360.0)
    """Heading target [deg] (AUTOPILOT heading hold)."""

    @model_validator(mode="after")
    def _consistent(self) -> CommandStep:
        if all(getattr(self, k) is None for k in TARGET_KEYS + ("mode",)):
            raise ValueError("an entry needs a mode or at least one target key")
        if self.alpha_deg is not None and self.alpha_delta_deg is not None:
            raise ValueError("give alpha_deg or alpha_delta_deg, not both")
        if self.climb_rate_mps is not None and self.altitude_m is None:
            raise ValueError("climb_rate_mps needs altitude_m in the same entry")
        if self.climb_rate_mps == 0.0:
            raise ValueError("climb_rate_mps: must be non-zero")
        if self.nz_g is not None and (self.alpha_deg is not None or self.beta_deg is not None
                                      or self.alpha_delta_deg is not None):
            raise ValueError("nz_g (PILOT) and alpha/beta (ATTITUDE) cannot combine")
        return self


TARGET_KEYS: tuple[str, ...] = ("alpha_deg", "alpha_delta_deg", "beta_deg", "roll_deg", "nz_g",
                                "altitude_m", "climb_rate_mps", "airspeed_mps", "heading_deg")
"""Keys of :class:`CommandStep` that set a target."""

Step = CommandStep
"""One entry of ``commands`` (a union of step kinds once ``wait``/``expect`` arrive)."""


class Scenario(BaseModel):
    """A complete offline experiment."""

    model_config = _STRICT

    name: Annotated[str, Field(min_length=1, max_length=100, pattern=r"^[A-Za-z0-9_.-]+$")]
    """Identifier (used for output directories)."""
    aircraft: Aircraft = Field(default_factory=Aircraft)
    """Plant configuration."""
    trim: TrimCondition
    """Initial condition."""
    duration_s: float = Field(gt=0.0, le=DURATION_MAX_S)
    """Simulated time [s]."""
    commands: list[Step] = Field(default_factory=list)
    """Time-ordered ground-station input."""

    @model_validator(mode="after")
    def _ordered(self) -> Scenario:
        problems = []
        prev = 0.0
        for i, c in enumerate(self.commands):
            if c.at_s < prev:
                problems.append(f"commands[{i}].at_s: {c.at_s:g} s is earlier than the "
                                f"previous entry's {prev:g} s (time must not go backwards)")
            if c.at_s > self.duration_s:
                problems.append(f"commands[{i}].at_s: {c.at_s:g} s is after the end of the "
                                f"run (duration_s {self.duration_s:g} s)")
            prev = max(prev, c.at_s)
        if problems:
            raise ValueError("; ".join(problems))
        return self


def _loc(loc: tuple[int | str, ...]) -> str:
    out = ""
    for part in loc:
        out += f"[{part}]" if isinstance(part, int) else (f".{part}" if out else str(part))
    return out


def format_validation_error(err: ValidationError, source: str = "scenario") -> str:
    """One line per problem: ``source: commands[1].alpha_deg: <what is wrong>``."""
    lines = []
    for e in err.errors(include_url=False):
        where = _loc(tuple(e["loc"]))
        msg = e["msg"].removeprefix("Value error, ")
        lines.append(f"{source}: {where}: {msg}" if where else f"{source}: {msg}")
    return "\n".join(lines)


def parse_scenario(data: Any, source: str = "scenario") -> Scenario:
    """Validate an already-parsed document; :class:`ScenarioError` on any problem."""
    if not isinstance(data, dict):
        raise ScenarioError(f"{source}: the document must be a mapping, got "
                            f"{type(data).__name__}")
    try:
        return Scenario.model_validate(data)
    except ValidationError as e:
        raise ScenarioError(format_validation_error(e, source)) from None
    except (TypeError, ValueError, RecursionError) as e:  # pragma: no cover - defensive
        raise ScenarioError(f"{source}: {e}") from None


def load_scenario(path: str | Path) -> Scenario:
    """Read and validate a YAML scenario file."""
    import yaml  # only the loader needs it

    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as e:
        raise ScenarioError(f"{p}: cannot read: {e}") from None
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as e:
        raise ScenarioError(f"{p}: not valid YAML: {e}") from None
    return parse_scenario(data, str(p))


def resolve_alpha(step: CommandStep, alpha_trim_deg: float, index: int) -> float | None:
    """The absolute alpha target [deg] of ``step`` (``alpha_delta_deg`` added to the trim
    alpha), checked against the envelope; ``None`` when the entry sets no alpha."""
    if step.alpha_deg is not None:
        return step.alpha_deg
    if step.alpha_delta_deg is None:
        return None
    alpha = alpha_trim_deg + step.alpha_delta_deg
    if not (math.isfinite(alpha) and ALPHA_MIN_DEG <= alpha <= ALPHA_MAX_DEG):
        raise ScenarioError(
            f"commands[{index}].alpha_delta_deg: trim alpha {alpha_trim_deg:.3f} deg + "
            f"{step.alpha_delta_deg:g} deg = {alpha:.3f} deg is outside the envelope "
            f"[{ALPHA_MIN_DEG:g}, {ALPHA_MAX_DEG:g}] deg")
    return alpha
