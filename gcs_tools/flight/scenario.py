"""Scenario files: what to fly offline (``f16-gcs simulate``), as validated pydantic models.

A scenario is YAML::

    name: paper-altitude
    aircraft: {aero: hifi, xcg: 0.35}       # hifi | lofi; CG as a fraction of the MAC;
                                            # plant: tp1538 (default) | jsbsim
    trim: {altitude_m: 4500, airspeed_mps: 175}   # turn_rate_deg_s: 3 starts in a turn
    duration_s: 60
    commands:                               # applied at simulation time at_s; keys may combine
      - {at_s: 0, mode: AUTOPILOT}
      - {at_s: 5, altitude_m: 4000, climb_rate_mps: -20}

Command keys: ``params`` (autopilot parameters by their MAVLink names,
``autopilot.control.params.PARAM_TABLE``, e.g. ``{SPD_FILT_S: 5}``: each one a PARAM_SET
through the command handler, before the entry's mode and targets, in the order given; names
and ranges checked here), ``mode`` (ATTITUDE | PILOT | AUTOPILOT), ``alpha_deg`` or
``alpha_delta_deg`` (the same target given relative to the trim angle of attack, which is
only known once the aircraft is trimmed: resolved by :func:`resolve_alpha`), ``beta_deg``,
``roll_deg``, ``nz_g`` (with ``roll_rate_dps`` under PILOT_ROLL_MODE 1), ``altitude_m``
(optionally ``climb_rate_mps``, magnitude used, sign ignored as the command handler does),
``airspeed_mps``, ``heading_deg``. Keys in one entry combine; the entry is translated into
typed commands of :mod:`autopilot.commands` (parameters, then the mode, then the targets)
by the simulator, so a scenario goes through the same handler as MAVLink commands.

Everything is checked before anything flies: unknown keys, wrong types, NaN/inf, targets
outside the envelope below, an entry earlier than the one before it, or after the end of the
run. Errors are raised as :class:`ScenarioError` naming the file, the entry index and the
field (``commands[1].alpha_deg: ...``).

The envelope here is the scenario format's, deliberately a little wider than the autopilot's
own limits (``ControlParams``): a target the present autopilot parameters refuse is the
command handler's to reject, at run time, with its reason.

The plant's environment, off when absent: a ``disturbances:`` section (``seed``, ``wind``,
``turbulence``, ``gusts``, ``sensors``, ``delay_s``, ``actuator_faults``) and an
``uncertainty:`` section (plant-only model error), exactly ``sitl.environment``'s schema
(``f16-sitl serve --environment`` reads the same two sections), validated with the rest
(``disturbances.wind.speed_mps: ...``). ``f16-gcs simulate`` flies them and ``f16-gcs run
--launch`` hands them to the plant; either adds the wind and ground-track columns to the
record (:data:`gcs_tools.flight.simulate.DISTURBED_COLUMNS`).

Live flight (``f16-gcs run`` without ``--launch``) extends the same format:

    commands:
      - {at_s: 0, mode: AUTOPILOT}
      - {at_s: 1, altitude_m: 4000, climb_rate_mps: 20}
      - {wait: {altitude_m: {below: 4010}}, timeout_s: 60}     # a wait step
      - {after_s: 10, airspeed_mps: 180}                        # timed from the wait
    expect:                                                     # checked at the end
      - {field: altitude_m, within: [3990, 4010]}               # final value
      - {field: nz_g, max: 2.5}                                 # largest over the flight
      - {field: mode, equals: AUTOPILOT}

Step kinds of ``commands`` (told apart by their keys): a *timed command* (``at_s``, time from
the start of the run, as before), a *relative command* (``after_s``, time after the previous
entry: the previous command's time, or the moment the previous wait was met) and a *wait*
(``wait: {FIELD: CONDITION, ...}`` with ``timeout_s``: every condition must hold on one
telemetry sample). Conditions: ``{below: X}``, ``{above: X}``, ``{within: [LO, HI]}`` (closed)
on numeric fields, ``{equals: NAME}`` on ``mode``; fields are :data:`TELEMETRY_FIELDS`.
After a wait the times are unknown in advance, so an ``at_s`` entry there is an error
(use ``after_s``). A wait's ``timeout_s`` and ``duration_s`` are simulation time: the run
ends at ``duration_s`` whatever is left, and a step not reached by then fails the run.

``expect`` entries: ``{field: F, <check>...}``; ``below``/``above``/``within``/``equals``
test the final value of ``F``, ``max: X`` that its largest value over the flight is ``<= X``
and ``min: X`` that its smallest is ``>= X``; several checks in one entry must all hold.

Offline (``f16-gcs simulate``, ``f16-gcs run --launch``) commands are applied at exact control
steps from a plan made before flying: ``after_s`` entries are resolved to absolute times
there, but a wait step is refused (:attr:`Scenario.commands` raises :class:`ScenarioError`
naming it); expectations are checked on the offline record (the same field names).
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Annotated, Any, Literal

from pydantic import (
    BaseModel,
    ConfigDict,
    Discriminator,
    Field,
    Tag,
    ValidationError,
    model_serializer,
    model_validator,
)

from gcs_tools.flight.scenario_plain import (  # the format's envelope, without pydantic
    AIRSPEED_MAX_MPS,
    AIRSPEED_MIN_MPS,
    ALPHA_MAX_DEG,
    ALPHA_MIN_DEG,
    ALTITUDE_MAX_M,
    ALTITUDE_MIN_M,
    BETA_MAX_DEG,
    CLIMB_RATE_MAX_MPS,
    DURATION_MAX_S,
    MODE_NAMES,
    NAME_MAX,
    NAME_PATTERN,
    NZ_MAX_G,
    NZ_MIN_G,
    ROLL_MAX_DEG,
    TARGET_KEYS,
    TARGET_RANGES,
    TURN_RATE_MAX_DEG_S,
    XCG_RANGE,
    ScenarioError,
    check_params,
    read_document,
    resolve_alpha,
)
from sitl.environment import Disturbances, Environment, Uncertainty

__all__ = ["AIRSPEED_MAX_MPS", "AIRSPEED_MIN_MPS", "ALPHA_MAX_DEG", "ALPHA_MIN_DEG",
           "ALTITUDE_MAX_M", "ALTITUDE_MIN_M", "BETA_MAX_DEG", "CLIMB_RATE_MAX_MPS",
           "DURATION_MAX_S", "MODE_NAMES", "NZ_MAX_G", "NZ_MIN_G", "ROLL_MAX_DEG",
           "TARGET_KEYS", "TELEMETRY_FIELDS", "TURN_RATE_MAX_DEG_S", "AfterStep", "Aircraft",
           "CommandStep", "Condition", "Expectation", "Scenario", "ScenarioError",
           "TrimCondition", "WaitStep", "check_params", "format_validation_error",
           "load_scenario", "parse_scenario", "resolve_alpha"]

_STRICT = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False, strict=True)
"""Strict: a quoted "5" or a `true` where a number belongs is a mistake, not a number."""


def _f(lo: float | None = None, hi: float | None = None, **kw: Any) -> Any:
    return Field(default=None, ge=lo, le=hi, **kw)


class Aircraft(BaseModel):
    """Which plant to fly."""

    model_config = _STRICT

    aero: Literal["hifi", "lofi"] = "hifi"
    """Aerodynamic model of the plant."""
    xcg: float = Field(default=0.35, ge=XCG_RANGE[0], le=XCG_RANGE[1])
    """Centre of gravity [fraction of the mean aerodynamic chord]."""
    plant: Literal["tp1538", "jsbsim"] = "tp1538"
    """The plant: ours (NASA TP-1538 data) or JSBSim's F-16 (``sitl.jsbsim``: its own
    aerodynamics, mass and CG, engine; ``aero`` and ``xcg`` must then stay at their
    defaults: ``uncertainty:`` moves its CG, ``sitl.jsbsim.model_error``)."""

    @model_validator(mode="after")
    def _jsbsim_own(self) -> Aircraft:
        if self.plant == "jsbsim" and (self.aero != "hifi" or self.xcg != 0.35):
            raise ValueError("plant jsbsim flies JSBSim's own aerodynamics and CG: leave aero "
                             "and xcg at their defaults (hifi, 0.35)")
        return self

    @model_serializer(mode="wrap")
    def _dump(self, handler: Any) -> Any:
        out = handler(self)
        if isinstance(out, dict) and self.plant == "tp1538":
            out.pop("plant", None)  # the default plant's records stay as they were
        return out


class TrimCondition(BaseModel):
    """The level trim the run starts from: wings level, or a steady coordinated turn."""

    model_config = _STRICT

    altitude_m: float = Field(ge=ALTITUDE_MIN_M, le=ALTITUDE_MAX_M)
    """Trim altitude above MSL [m]."""
    airspeed_mps: float = Field(ge=AIRSPEED_MIN_MPS, le=AIRSPEED_MAX_MPS)
    """Trim true airspeed [m/s]."""
    turn_rate_deg_s: float = Field(default=0.0, ge=-TURN_RATE_MAX_DEG_S,
                                   le=TURN_RATE_MAX_DEG_S)
    """Heading rate of a steady coordinated turn [deg/s], positive right (``sitl.trim``,
    S&L Sect. 3.6); 0, the default, is wings-level flight."""

    @model_serializer(mode="wrap")
    def _dump(self, handler: Any) -> Any:
        out = handler(self)
        if isinstance(out, dict) and self.turn_rate_deg_s == 0.0:
            out.pop("turn_rate_deg_s", None)  # wings-level records stay as they were
        return out


class _Targets(BaseModel):
    """The target keys of a command entry (see the module docstring)."""

    model_config = _STRICT

    @model_validator(mode="before")
    @classmethod
    def _one_time(cls, data: Any) -> Any:
        if isinstance(data, dict) and "at_s" in data and "after_s" in data:
            raise ValueError("give at_s or after_s, not both")
        return data

    mode: Literal["ATTITUDE", "PILOT", "AUTOPILOT"] | None = None
    """Mode to select (applied before the targets of the same entry)."""
    alpha_deg: float | None = _f(*TARGET_RANGES["alpha_deg"])
    """Angle-of-attack target [deg] (ATTITUDE)."""
    alpha_delta_deg: float | None = _f(*TARGET_RANGES["alpha_delta_deg"])
    """Angle-of-attack target relative to the trim alpha [deg] (ATTITUDE)."""
    beta_deg: float | None = _f(*TARGET_RANGES["beta_deg"])
    """Sideslip target [deg] (ATTITUDE)."""
    roll_deg: float | None = _f(*TARGET_RANGES["roll_deg"])
    """Roll-angle target [deg]."""
    nz_g: float | None = _f(*TARGET_RANGES["nz_g"])
    """Load-factor target [g] (PILOT)."""
    roll_rate_dps: float | None = _f(*TARGET_RANGES["roll_rate_dps"])
    """Roll rate about the velocity vector [deg/s] (PILOT with the parameter
    PILOT_ROLL_MODE 1, with ``nz_g``; 0 holds the wings)."""
    altitude_m: float | None = _f(*TARGET_RANGES["altitude_m"])
    """Altitude target [m] (AUTOPILOT)."""
    climb_rate_mps: float | None = _f(*TARGET_RANGES["climb_rate_mps"])
    """Climb/descent rate to reach ``altitude_m`` at [m/s] (magnitude used)."""
    airspeed_mps: float | None = _f(*TARGET_RANGES["airspeed_mps"])
    """Airspeed target [m/s] (every mode)."""
    heading_deg: float | None = _f(*TARGET_RANGES["heading_deg"])
    """Heading target [deg] (AUTOPILOT heading hold)."""
    params: dict[str, float] | None = None
    """Autopilot parameters to set first: MAVLink name -> value in the parameter's unit
    (``autopilot.control.params.PARAM_TABLE``), applied in the order given."""

    @model_validator(mode="after")
    def _consistent(self) -> _Targets:
        if all(getattr(self, k) is None for k in TARGET_KEYS + ("mode", "params")):
            raise ValueError("an entry needs a mode, parameters or at least one target key")
        if self.params is not None:
            check_params(self.params)
        if self.alpha_deg is not None and self.alpha_delta_deg is not None:
            raise ValueError("give alpha_deg or alpha_delta_deg, not both")
        if self.climb_rate_mps is not None and self.altitude_m is None:
            raise ValueError("climb_rate_mps needs altitude_m in the same entry")
        if self.climb_rate_mps == 0.0:
            raise ValueError("climb_rate_mps: must be non-zero")
        if self.roll_rate_dps is not None and self.nz_g is None:
            raise ValueError("roll_rate_dps needs nz_g in the same entry (PILOT)")
        if self.nz_g is not None and (self.alpha_deg is not None or self.beta_deg is not None
                                      or self.alpha_delta_deg is not None):
            raise ValueError("nz_g (PILOT) and alpha/beta (ATTITUDE) cannot combine")
        return self


class CommandStep(_Targets):
    """Ground-station input applied when the simulation time reaches ``at_s``."""

    at_s: float = Field(ge=0.0)
    """Simulation time at which the command is sent, from the start of the run [s]."""


class AfterStep(_Targets):
    """Ground-station input applied ``after_s`` after the previous entry."""

    after_s: float = Field(ge=0.0, le=DURATION_MAX_S)
    """Delay after the previous entry's time (a command's, or when a wait was met) [s]."""

    def at(self, at_s: float) -> CommandStep:
        """The same input as a timed command at ``at_s`` [s]."""
        return CommandStep.model_validate(
            dict(self.model_dump(exclude={"after_s"}, exclude_none=True), at_s=at_s))


TELEMETRY_FIELDS: dict[str, str] = {
    "time_s": "s", "altitude_m": "m", "airspeed_mps": "m/s", "climb_rate_mps": "m/s",
    "nz_g": "g", "alpha_deg": "deg", "beta_deg": "deg", "roll_deg": "deg",
    "pitch_deg": "deg", "heading_deg": "deg", "throttle": "0..1", "elevator_deg": "deg",
    "aileron_deg": "deg", "rudder_deg": "deg", "altitude_ref_m": "m",
    "airspeed_ref_mps": "m/s", "climb_rate_ref_mps": "m/s", "nz_ref_g": "g",
    "alpha_ref_deg": "deg", "roll_ref_deg": "deg", "mode": "name",
}
"""Fields a wait or an expectation may test -> unit. Live they come from the client's
``Telemetry`` sample (angles converted to degrees, ``time_s`` from the run's start), offline
from the record's columns (``roll_deg`` = ``phi_deg``, ``pitch_deg`` = ``theta_deg``,
``heading_deg`` = ``psi_deg``)."""


def _check_field(name: str) -> None:
    if name not in TELEMETRY_FIELDS:
        raise ValueError(f"{name}: unknown field (one of {', '.join(TELEMETRY_FIELDS)})")


class Condition(BaseModel):
    """One test of one field's value (exactly one key)."""

    model_config = _STRICT

    below: float | None = None
    """Holds when the value is ``< below``."""
    above: float | None = None
    """Holds when the value is ``> above``."""
    within: list[float] | None = Field(default=None, min_length=2, max_length=2)
    """Holds when ``LO <= value <= HI``."""
    equals: str | None = None
    """Holds when the value (a mode name) equals it."""

    @model_validator(mode="after")
    def _one(self) -> Condition:
        given = [k for k in ("below", "above", "within", "equals") if getattr(self, k) is not None]
        if len(given) != 1:
            raise ValueError("give exactly one of below, above, within, equals")
        if self.within is not None and self.within[0] > self.within[1]:
            raise ValueError(f"within: [{self.within[0]:g}, {self.within[1]:g}] is empty "
                             "(LO > HI)")
        return self

    def holds(self, value: float | str | None) -> bool:
        """Whether ``value`` passes (None, NaN or a wrong type never does)."""
        if value is None:
            return False
        if self.equals is not None:
            return isinstance(value, str) and value.upper() == self.equals.upper()
        if isinstance(value, str) or not math.isfinite(value):
            return False
        if self.below is not None:
            return value < self.below
        if self.above is not None:
            return value > self.above
        assert self.within is not None
        return self.within[0] <= value <= self.within[1]

    def describe(self) -> str:
        if self.within is not None:
            return f"within [{self.within[0]:g}, {self.within[1]:g}]"
        k = "below" if self.below is not None else "above" if self.above is not None else "equals"
        v = getattr(self, k)
        return f"{k} {v:g}" if isinstance(v, float | int) else f"{k} {v}"


def _check_condition(name: str, cond: Condition) -> None:
    _check_field(name)
    if name == "mode":
        if cond.equals is None:
            raise ValueError("mode: only {equals: NAME} applies to the mode")
        if cond.equals.upper() not in MODE_NAMES:
            raise ValueError(f"mode: unknown mode {cond.equals!r} (one of "
                             f"{', '.join(MODE_NAMES)})")
    elif cond.equals is not None:
        raise ValueError(f"{name}: equals applies to mode only (use below, above, within)")


class WaitStep(BaseModel):
    """Hold the script until every condition holds on one telemetry sample."""

    model_config = _STRICT

    wait: dict[str, Condition] = Field(min_length=1)
    """Field -> condition (all must hold at once)."""
    timeout_s: float = Field(gt=0.0, le=DURATION_MAX_S)
    """Simulation time allowed [s]; the run fails when it passes."""

    @model_validator(mode="after")
    def _fields(self) -> WaitStep:
        for name, cond in self.wait.items():
            try:
                _check_condition(name, cond)
            except ValueError as e:
                raise ValueError(f"wait.{e}") from None
        return self

    def describe(self) -> str:
        return " and ".join(f"{k} {c.describe()}" for k, c in self.wait.items())


class Expectation(BaseModel):
    """An assertion checked at the end of the run (see the module docstring)."""

    model_config = _STRICT

    field: str
    """Field tested (:data:`TELEMETRY_FIELDS`)."""
    below: float | None = None
    """Final value ``< below``."""
    above: float | None = None
    """Final value ``> above``."""
    within: list[float] | None = Field(default=None, min_length=2, max_length=2)
    """Final value in ``[LO, HI]``."""
    equals: str | None = None
    """Final mode name."""
    max: float | None = None
    """Largest value over the flight ``<= max``."""
    min: float | None = None
    """Smallest value over the flight ``>= min``."""

    @model_validator(mode="after")
    def _valid(self) -> Expectation:
        _check_field(self.field)
        finals = [k for k in ("below", "above", "within", "equals") if getattr(self, k) is not None]
        if not finals and self.max is None and self.min is None:
            raise ValueError("give a check: below, above, within, equals, max or min")
        if len(finals) > 1:
            raise ValueError(f"{' and '.join(finals)}: give one final-value check per entry")
        if self.field == "mode" and (self.max is not None or self.min is not None
                                     or self.equals is None):
            raise ValueError("mode: only equals applies to the mode")
        if finals:
            _check_condition(self.field, self.final_condition())  # type: ignore[arg-type]
        return self

    def final_condition(self) -> Condition | None:
        """The final-value test as a :class:`Condition` (None when there is none)."""
        keys = {k: getattr(self, k) for k in ("below", "above", "within", "equals")
                if getattr(self, k) is not None}
        return Condition.model_validate(keys) if keys else None


_STEP_TAGS = {"<at_s>": CommandStep, "<after_s>": AfterStep, "<wait>": WaitStep}


def _step_kind(v: Any) -> str:
    if isinstance(v, dict):
        return "<wait>" if "wait" in v else "<after_s>" if "after_s" in v else "<at_s>"
    return next((t for t, cls in _STEP_TAGS.items() if isinstance(v, cls)), "<at_s>")


Step = Annotated[
    Annotated[CommandStep, Tag("<at_s>")] | Annotated[AfterStep, Tag("<after_s>")]
    | Annotated[WaitStep, Tag("<wait>")],
    Discriminator(_step_kind)]
"""One entry of ``commands``: a timed command, a relative command or a wait (by its keys)."""


class Scenario(BaseModel):
    """A complete offline experiment."""

    model_config = _STRICT

    name: Annotated[str, Field(min_length=1, max_length=NAME_MAX, pattern=f"^{NAME_PATTERN}$")]
    """Identifier (used for output directories)."""
    aircraft: Aircraft = Field(default_factory=Aircraft)
    """Plant configuration."""
    controller: Literal["backstepping", "lqr", "ndi"] = "backstepping"
    """The autopilot's inner alpha/beta/phi law (parameter CTRL_LAW, applied through the
    command handler at t = 0): the paper's backstepping, the gain-scheduled PI-LQR or the
    nonlinear dynamic inversion baseline (issue 14); a plain key, so a campaign can vary it."""
    trim: TrimCondition
    """Initial condition."""
    duration_s: float = Field(gt=0.0, le=DURATION_MAX_S)
    """Simulated time [s]."""
    steps: list[Step] = Field(default_factory=list, alias="commands")
    """Ordered ground-station input and waits (the file's ``commands`` list)."""
    expect: list[Expectation] = Field(default_factory=list)
    """Assertions checked at the end of the run."""
    disturbances: Disturbances | None = None
    """Wind, turbulence, gusts, sensor errors, delay, actuator faults
    (``sitl.environment.Disturbances``); None: still air, ideal sensors."""
    uncertainty: Uncertainty | None = None
    """Plant-only model error (``sitl.environment.Uncertainty``); None: none."""

    @property
    def disturbed(self) -> bool:
        """True when the scenario has a ``disturbances:`` or ``uncertainty:`` section (the
        record then carries the wind and ground-track columns)."""
        return self.disturbances is not None or self.uncertainty is not None

    def environment(self) -> Environment:
        """The two sections as the plant's ``sitl.environment.Environment``."""
        return Environment(disturbances=self.disturbances or Disturbances(),
                           uncertainty=self.uncertainty or Uncertainty())

    @model_validator(mode="after")
    def _ordered(self) -> Scenario:
        problems = []
        prev = 0.0  # earliest time of the previous entry (a wait met at once)
        waited = False
        for i, c in enumerate(self.steps):
            if isinstance(c, WaitStep):
                waited = True
                continue
            if isinstance(c, CommandStep):
                if waited:
                    problems.append(f"commands[{i}].at_s: after a wait step the times are "
                                    f"not known in advance: use after_s (relative to the "
                                    f"previous entry)")
                    continue
                if c.at_s < prev:
                    problems.append(f"commands[{i}].at_s: {c.at_s:g} s is earlier than the "
                                    f"previous entry's {prev:g} s (time must not go "
                                    f"backwards)")
                t, key = c.at_s, "at_s"
            else:
                t, key = prev + c.after_s, "after_s"
            if t > self.duration_s:
                problems.append(f"commands[{i}].{key}: t = {t:g} s"
                                f"{' at the earliest' if waited else ''} is after the end of "
                                f"the run (duration_s {self.duration_s:g} s)")
            prev = max(prev, t)
        if problems:
            raise ValueError("; ".join(problems))
        return self

    @property
    def waits(self) -> list[int]:
        """Indices of the wait steps."""
        return [i for i, c in enumerate(self.steps) if isinstance(c, WaitStep)]

    @property
    def commands(self) -> list[CommandStep]:
        """The entries as timed commands for an offline plan (``after_s`` resolved);
        :class:`ScenarioError` when there is a wait step (it needs live telemetry)."""
        if self.waits:
            i = self.waits[0]
            raise ScenarioError(
                f"{self.name}: commands[{i}].wait: a wait step needs live telemetry; fly this "
                f"scenario with `f16-gcs run` without --launch (simulate and --launch apply "
                f"commands at exact steps planned before flying)")
        out: list[CommandStep] = []
        prev = 0.0
        for c in self.steps:
            step = c if isinstance(c, CommandStep) else c.at(prev + c.after_s)  # type: ignore[union-attr]
            prev = step.at_s
            out.append(step)
        return out


def _loc(loc: tuple[int | str, ...]) -> str:
    out = ""
    for part in loc:
        if isinstance(part, str) and part in _STEP_TAGS:
            continue  # the step kind the discriminator picked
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
    return parse_scenario(read_document(path), str(Path(path)))
