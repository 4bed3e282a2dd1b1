"""The scenario format's envelope and errors, and a pydantic-free reading of plain scenarios.

:mod:`gcs_tools.flight.scenario` validates a scenario with pydantic models; importing them
(pydantic, its models' construction and its plugin look-up through ``importlib.metadata``)
costs about as much CPU as NumPy's import, before ``f16-gcs simulate`` flies anything. This
module holds what the flying path needs of the format without pydantic: the envelope
constants, :class:`ScenarioError`, :func:`resolve_alpha` and :func:`check_params` (re-exported
by :mod:`~gcs_tools.flight.scenario`: the same objects), the YAML read of
:func:`read_document`, and :func:`plain_scenario`, which recognises the common still-air
scenario (name, aircraft on the house plant, controller, trim, duration, timed and relative
commands; no ``disturbances:``, ``uncertainty:``, ``expect:`` or wait steps) and returns it
as :class:`PlainScenario`, frozen dataclasses with the attributes and values of the pydantic
``Scenario`` that the offline loop reads.

It only ever *accepts*: whatever it does not recognise as valid by exactly the models' rules
(a strict number: ``int`` or ``float``, never ``bool``; finite; in the field's range; the
entry and ordering checks of the models' validators) it hands to the pydantic models
(:func:`load_for_simulate`), so a bad file is refused with the models' own message, every
time. tests/test_scenario_plain.py holds both readings equal (values and their types) on
every scenario file of the repository and on mutated and random documents, and holds that
none the models refuse is accepted here.

Imports: nothing heavy (YAML when a file is read; NumPy and the autopilot's parameter table
only for a ``params`` entry).
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

# Envelope of the scenario format (boundary units, as the file is written).
ALPHA_MIN_DEG, ALPHA_MAX_DEG = -10.0, 30.0
BETA_MAX_DEG = 10.0
ROLL_MAX_DEG = 80.0
NZ_MIN_G, NZ_MAX_G = -3.0, 9.0
ALTITUDE_MIN_M, ALTITUDE_MAX_M = 100.0, 15000.0
AIRSPEED_MIN_MPS, AIRSPEED_MAX_MPS = 80.0, 400.0
CLIMB_RATE_MAX_MPS = 100.0
TURN_RATE_MAX_DEG_S = 30.0
"""Fastest trim turn [deg/s] (``sitl.trim.TrimTarget``'s bound)."""
DURATION_MAX_S = 3600.0
"""Longest offline run [s] (an hour at 100 Hz is 360k rows: anything longer is a typo)."""

MODE_NAMES = ("ATTITUDE", "PILOT", "AUTOPILOT")
"""Modes a scenario may select (``autopilot.protocol.CustomMode`` names)."""

TARGET_KEYS: tuple[str, ...] = ("alpha_deg", "alpha_delta_deg", "beta_deg", "roll_deg", "nz_g",
                                "roll_rate_dps", "altitude_m", "climb_rate_mps", "airspeed_mps",
                                "heading_deg")
"""Keys of a command entry that set a target."""

TARGET_RANGES: dict[str, tuple[float, float]] = {
    "alpha_deg": (ALPHA_MIN_DEG, ALPHA_MAX_DEG),
    "alpha_delta_deg": (ALPHA_MIN_DEG - ALPHA_MAX_DEG, ALPHA_MAX_DEG - ALPHA_MIN_DEG),
    "beta_deg": (-BETA_MAX_DEG, BETA_MAX_DEG),
    "roll_deg": (-ROLL_MAX_DEG, ROLL_MAX_DEG),
    "nz_g": (NZ_MIN_G, NZ_MAX_G),
    "roll_rate_dps": (-360.0, 360.0),
    "altitude_m": (ALTITUDE_MIN_M, ALTITUDE_MAX_M),
    "climb_rate_mps": (-CLIMB_RATE_MAX_MPS, CLIMB_RATE_MAX_MPS),
    "airspeed_mps": (AIRSPEED_MIN_MPS, AIRSPEED_MAX_MPS),
    "heading_deg": (-360.0, 360.0),
}
"""Closed range of each target key (the models' ``ge``/``le``), boundary units."""
XCG_RANGE = (0.2, 0.5)
"""Centre-of-gravity range [fraction of the MAC] (``Aircraft.xcg``)."""
NAME_MAX = 100
"""Longest scenario name (``Scenario.name``)."""
NAME_PATTERN = r"[A-Za-z0-9_.-]+"
"""What a scenario name is made of (``Scenario.name``: used for output directories)."""

_NAME = re.compile(NAME_PATTERN)
_EXACT_INT = 2**53  # larger ints do not convert to float exactly: leave them to the models


class ScenarioError(ValueError):
    """A scenario that cannot be flown; the message names the entry and the field."""


def check_params(params: dict[str, float]) -> None:
    """Names in the autopilot's table, values finite, in its range, whole where the field is
    an integer (the command handler checks the same again at run time, with the live set)."""
    from dataclasses import fields

    import numpy as np

    from autopilot.control.params import PARAM_TABLE, ControlParams

    if not params:
        raise ValueError("params: give at least one NAME: value")
    ints = {f.name for f in fields(ControlParams) if f.type in (int, "int")}
    for name, value in params.items():
        spec = PARAM_TABLE.get(name)
        if spec is None:
            raise ValueError(f"params.{name}: unknown autopilot parameter (names as the "
                             f"ground station lists them, e.g. SPD_KV)")
        # judged as the command handler judges what PARAM_SET carries: the float32 value
        sent = float(np.float32(value)) if math.isfinite(value) else value
        if not math.isfinite(value) or spec.accepted(sent) is None:
            raise ValueError(f"params.{name}: {value:g} is outside "
                             f"[{spec.min_value:g}, {spec.max_value:g}] {spec.unit}")
        if spec.field in ints and value != int(value):
            raise ValueError(f"params.{name}: must be a whole number")


def resolve_alpha(step: Any, alpha_trim_deg: float, index: int) -> float | None:
    """The absolute alpha target [deg] of ``step`` (``alpha_delta_deg`` added to the trim
    alpha), checked against the envelope; ``None`` when the entry sets no alpha."""
    if step.alpha_deg is not None:
        return step.alpha_deg  # type: ignore[no-any-return]
    if step.alpha_delta_deg is None:
        return None
    alpha = alpha_trim_deg + step.alpha_delta_deg
    if not (math.isfinite(alpha) and ALPHA_MIN_DEG <= alpha <= ALPHA_MAX_DEG):
        raise ScenarioError(
            f"commands[{index}].alpha_delta_deg: trim alpha {alpha_trim_deg:.3f} deg + "
            f"{step.alpha_delta_deg:g} deg = {alpha:.3f} deg is outside the envelope "
            f"[{ALPHA_MIN_DEG:g}, {ALPHA_MAX_DEG:g}] deg")
    return alpha


def read_document(path: str | Path) -> Any:
    """The parsed YAML document of a scenario file; :class:`ScenarioError` naming the file
    when it cannot be read or is not YAML."""
    import yaml  # only the loader needs it

    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as e:
        raise ScenarioError(f"{p}: cannot read: {e}") from None
    try:
        return yaml.safe_load(text)
    except yaml.YAMLError as e:
        raise ScenarioError(f"{p}: not valid YAML: {e}") from None


@dataclass(frozen=True, slots=True)
class PlainAircraft:
    """``scenario.Aircraft`` on the house plant."""

    aero: str = "hifi"
    xcg: float = 0.35
    plant: str = "tp1538"

    def model_dump(self) -> dict[str, Any]:
        """``Aircraft.model_dump()`` (the house plant's record leaves ``plant`` out)."""
        return {"aero": self.aero, "xcg": self.xcg}


@dataclass(frozen=True, slots=True)
class PlainTrim:
    """``scenario.TrimCondition``."""

    altitude_m: float
    airspeed_mps: float
    turn_rate_deg_s: float = 0.0

    def model_dump(self) -> dict[str, Any]:
        """``TrimCondition.model_dump()`` (wings level leaves the turn rate out)."""
        out = {"altitude_m": self.altitude_m, "airspeed_mps": self.airspeed_mps,
               "turn_rate_deg_s": self.turn_rate_deg_s}
        if self.turn_rate_deg_s == 0.0:
            del out["turn_rate_deg_s"]
        return out

    def __str__(self) -> str:
        # as pydantic prints a model (the trim's error message names the condition so)
        return (f"altitude_m={self.altitude_m!r} airspeed_mps={self.airspeed_mps!r} "
                f"turn_rate_deg_s={self.turn_rate_deg_s!r}")


@dataclass(frozen=True, slots=True)
class PlainStep:
    """A timed command entry (``scenario.CommandStep``; a relative entry resolved)."""

    at_s: float
    mode: str | None = None
    alpha_deg: float | None = None
    alpha_delta_deg: float | None = None
    beta_deg: float | None = None
    roll_deg: float | None = None
    nz_g: float | None = None
    roll_rate_dps: float | None = None
    altitude_m: float | None = None
    climb_rate_mps: float | None = None
    airspeed_mps: float | None = None
    heading_deg: float | None = None
    params: dict[str, float] | None = None


@dataclass(frozen=True, slots=True)
class PlainScenario:
    """A still-air scenario of timed commands, as the offline loop reads a ``Scenario``."""

    name: str
    trim: PlainTrim
    duration_s: float
    commands: list[PlainStep]
    """The entries as timed commands (``Scenario.commands``: relative times resolved)."""
    aircraft: PlainAircraft = field(default_factory=PlainAircraft)
    controller: str = "backstepping"
    expect: tuple[()] = ()
    disturbances: None = None
    uncertainty: None = None

    @property
    def disturbed(self) -> bool:
        """Never: a scenario with a ``disturbances:`` or ``uncertainty:`` section is the
        models' (``Scenario.disturbed``)."""
        return False


class _NotPlain(Exception):
    """The document is not one :func:`plain_scenario` accepts (the models judge it)."""


def _number(v: Any, lo: float | None = None, hi: float | None = None, *,
            above: float | None = None) -> float:
    """A strict, finite float field value in ``[lo, hi]`` (``> above``), as pydantic's
    strict ``float`` with ``allow_inf_nan=False`` converts it."""
    if type(v) is int:
        if abs(v) > _EXACT_INT:
            raise _NotPlain
        x = float(v)
    elif type(v) is float:
        x = v
    else:
        raise _NotPlain
    if (not math.isfinite(x) or (lo is not None and not x >= lo)
            or (hi is not None and not x <= hi) or (above is not None and not x > above)):
        raise _NotPlain
    return x


def _mapping(v: Any, allowed: frozenset[str]) -> dict[str, Any]:
    if type(v) is not dict or not all(type(k) is str and k in allowed for k in v):
        raise _NotPlain
    return v


_SCENARIO_KEYS = frozenset(("name", "aircraft", "controller", "trim", "duration_s", "commands",
                            "expect", "disturbances", "uncertainty"))
_AIRCRAFT_KEYS = frozenset(("aero", "xcg", "plant"))
_TRIM_KEYS = frozenset(("altitude_m", "airspeed_mps", "turn_rate_deg_s"))
_ENTRY_KEYS = frozenset(("mode", "params", *TARGET_KEYS))
_AT_KEYS = _ENTRY_KEYS | {"at_s"}
_AFTER_KEYS = _ENTRY_KEYS | {"after_s"}


def _aircraft(v: Any) -> PlainAircraft:
    d = _mapping(v, _AIRCRAFT_KEYS)
    aero, plant = d.get("aero", "hifi"), d.get("plant", "tp1538")
    if type(aero) is not str or aero not in ("hifi", "lofi") or type(plant) is not str \
            or plant != "tp1538":
        raise _NotPlain  # jsbsim flies the models' path (its trim reads the environment)
    return PlainAircraft(aero, _number(d.get("xcg", 0.35), *XCG_RANGE))


def _trim(v: Any) -> PlainTrim:
    d = _mapping(v, _TRIM_KEYS)
    if "altitude_m" not in d or "airspeed_mps" not in d:
        raise _NotPlain
    return PlainTrim(_number(d["altitude_m"], ALTITUDE_MIN_M, ALTITUDE_MAX_M),
                     _number(d["airspeed_mps"], AIRSPEED_MIN_MPS, AIRSPEED_MAX_MPS),
                     _number(d.get("turn_rate_deg_s", 0.0), -TURN_RATE_MAX_DEG_S,
                             TURN_RATE_MAX_DEG_S))


def _entry(d: dict[str, Any], at_s: float) -> PlainStep:
    """The entry's targets by ``_Targets``' field and ``_consistent`` rules."""
    values: dict[str, Any] = {}
    mode = d.get("mode")
    if mode is not None and (type(mode) is not str or mode not in MODE_NAMES):
        raise _NotPlain
    for key in TARGET_KEYS:
        if d.get(key) is not None:
            values[key] = _number(d[key], *TARGET_RANGES[key])
    params = d.get("params")
    if params is not None:
        if type(params) is not dict or not all(type(k) is str for k in params):
            raise _NotPlain
        params = {k: _number(p) for k, p in params.items()}
        try:
            check_params(params)
        except ValueError:
            raise _NotPlain from None
    if mode is None and params is None and not values:
        raise _NotPlain
    if ("alpha_deg" in values and "alpha_delta_deg" in values
            or "climb_rate_mps" in values and "altitude_m" not in values
            or values.get("climb_rate_mps") == 0.0
            or "roll_rate_dps" in values and "nz_g" not in values
            or "nz_g" in values and any(k in values for k in
                                        ("alpha_deg", "beta_deg", "alpha_delta_deg"))):
        raise _NotPlain
    return PlainStep(at_s, mode, params=params, **values)


def _commands(v: Any, duration_s: float) -> list[PlainStep]:
    """The entries as timed commands, checked as ``Scenario._ordered`` checks them."""
    if type(v) is not list:
        raise _NotPlain
    out: list[PlainStep] = []
    prev = 0.0
    for item in v:
        if type(item) is not dict or "wait" in item:
            raise _NotPlain
        if "after_s" in item:
            d = _mapping(item, _AFTER_KEYS)
            t = prev + _number(d["after_s"], 0.0, DURATION_MAX_S)
        else:
            d = _mapping(item, _AT_KEYS)
            if "at_s" not in d:
                raise _NotPlain
            t = _number(d["at_s"], 0.0)
            if t < prev:
                raise _NotPlain
        if t > duration_s:
            raise _NotPlain
        out.append(_entry(d, t))
        prev = max(prev, t)
    return out


def plain_scenario(data: Any) -> PlainScenario | None:
    """``data`` as a :class:`PlainScenario` when it is a valid scenario this module reads
    (module docstring), else None (the pydantic models then judge it)."""
    try:
        d = _mapping(data, _SCENARIO_KEYS)
        name = d.get("name")
        if type(name) is not str or len(name) > NAME_MAX or _NAME.fullmatch(name) is None:
            raise _NotPlain
        controller = d.get("controller", "backstepping")
        if type(controller) is not str or controller not in ("backstepping", "lqr", "ndi"):
            raise _NotPlain
        if d.get("disturbances") is not None or d.get("uncertainty") is not None \
                or d.get("expect", []) != [] or type(d.get("expect", [])) is not list:
            raise _NotPlain
        if "trim" not in d or "duration_s" not in d:
            raise _NotPlain
        duration_s = _number(d["duration_s"], hi=DURATION_MAX_S, above=0.0)
        return PlainScenario(name, _trim(d["trim"]), duration_s,
                             _commands(d.get("commands", []), duration_s),
                             _aircraft(d.get("aircraft", {})), controller)
    except _NotPlain:
        return None


def load_for_simulate(path: str | Path) -> Any:
    """The scenario file ``path`` for the offline loop: a :class:`PlainScenario` when
    :func:`plain_scenario` accepts it, else the pydantic ``Scenario`` (or the models'
    :class:`ScenarioError`), exactly as ``scenario.load_scenario`` reads it."""
    data = read_document(path)
    plain = plain_scenario(data)
    if plain is not None:
        return plain
    from gcs_tools.flight.scenario import parse_scenario

    return parse_scenario(data, str(Path(path)))
