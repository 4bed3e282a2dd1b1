"""The plant's live ``SIM_*`` parameters, sans-IO: MAVLink parameter requests in, answers out.

A ground station changes the weather of a running plant as it does ArduPilot SITL's, with
the parameter protocol (MAVLink "Parameter Protocol": PARAM_REQUEST_LIST, PARAM_REQUEST_READ,
PARAM_SET -> PARAM_VALUE, every value MAV_PARAM_TYPE_REAL32) addressed to the plant's own
component (``autopilot.protocol.PLANT_SYSID`` / ``PLANT_COMPID``); the autopilot routes them
(``autopilot.mavlink.gcs.routing``). Enabled by ``ServerConfig.live_params``
(``f16-sitl serve --sim-params``, either plant: JSBSim's flies the same sky,
``sitl.jsbsim.environment``); off, the plant ignores them as before.

==============  =========  =============================================================
SIM_WIND_SPD    m/s        steady horizontal wind speed, 0 .. 100 (ArduPilot's name)
SIM_WIND_DIR    deg        direction the wind blows FROM, clockwise from north, -360 .. 360
                           (ArduPilot's name and convention)
SIM_WIND_Z      m/s        vertical air velocity, positive UP, -30 .. 30 (ArduPilot has an
                           angle, SIM_WIND_DIR_Z, instead: a speed says what it is here)
SIM_WIND_TURB   level      Dryden turbulence: 0 none, 1 light, 2 moderate, 3 severe
                           (MIL-F-8785C exceedance 1e-2 / 1e-3 / 1e-5; ArduPilot's name, a
                           level here where ArduPilot takes a magnitude)
==============  =========  =============================================================

Validation: a value that is not finite, outside its range, or not a whole level is refused:
the old PARAM_VALUE goes back, then a STATUSTEXT with the reason, and ``counters.refused``
counts it. Unknown names and indices are answered with a STATUSTEXT and counted too.

Determinism: an accepted change is *pending* until the plant's next control-period boundary
(:meth:`SimParamTable.take_change`, called by ``sitl.server`` before it advances): the step
that starts at the current sample is the first one flown in the new air, and the STATUSTEXT
says from which simulation time. The lockstep frame is unchanged.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields, replace
from typing import Any

from autopilot.protocol import wire as fp  # pymavlink's dialect, on first use: offline, none
from sitl.sky.sky import TURBULENCE_LEVELS, TurbulenceConfig
from sitl.sky.wind import SteadyWind

__all__ = ["SIM_PARAMS", "ParamRequest", "SimParamCounters", "SimParamSpec", "SimParamTable",
           "param_request"]


@dataclass(frozen=True)
class SimParamSpec:
    """One live parameter: its name, range and unit."""

    name: str
    lo: float
    """Smallest accepted value [unit]."""
    hi: float
    """Largest accepted value [unit]."""
    unit: str
    whole: bool = False
    """Only whole numbers (a level)."""


SIM_PARAMS: tuple[SimParamSpec, ...] = (
    SimParamSpec("SIM_WIND_SPD", 0.0, 100.0, "m/s"),
    SimParamSpec("SIM_WIND_DIR", -360.0, 360.0, "deg"),
    SimParamSpec("SIM_WIND_Z", -30.0, 30.0, "m/s"),
    SimParamSpec("SIM_WIND_TURB", 0.0, float(len(TURBULENCE_LEVELS)), "level", whole=True),
)
_INDEX = {s.name: i for i, s in enumerate(SIM_PARAMS)}
_STATUSTEXT_LEN = 50  # MAVLink STATUSTEXT text field [chars]


@dataclass(frozen=True)
class ParamRequest:
    """A PARAM_REQUEST_LIST / PARAM_REQUEST_READ / PARAM_SET received on the plant link."""

    kind: str
    """``PARAM_REQUEST_LIST``, ``PARAM_REQUEST_READ`` or ``PARAM_SET``."""
    target_system: int
    target_component: int
    param_id: str = ""
    """Parameter name (READ by name, SET), upper case, NULs stripped."""
    param_index: int = -1
    """READ by index (-1: by name)."""
    param_value: float = math.nan
    """SET: the new value."""


@dataclass
class SimParamCounters:
    """What the ground stations asked of the table."""

    requests: int = 0
    """Parameter requests addressed to the plant."""
    accepted: int = 0
    """PARAM_SETs applied (pending until the next step boundary)."""
    refused: int = 0
    """PARAM_SETs refused (not finite, out of range, not a whole level)."""
    unknown: int = 0
    """Requests naming a parameter or index the plant does not have."""

    def as_dict(self) -> dict[str, int]:
        return {f.name: getattr(self, f.name) for f in fields(self)}


class SimParamTable:
    """The live parameters of one plant (see the module docstring).

    ``wind`` / ``turbulence``: the air the plant starts in (its environment's); the table's
    values start from them, and every change keeps their other fields (shear, model)."""

    def __init__(self, wind: SteadyWind, turbulence: TurbulenceConfig | None) -> None:
        self._wind = wind
        self._turbulence = turbulence
        level = 0 if turbulence is None or turbulence.level is None else (
            TURBULENCE_LEVELS.index(turbulence.level) + 1)
        self.values: dict[str, float] = {
            "SIM_WIND_SPD": wind.speed_mps, "SIM_WIND_DIR": wind.from_deg,
            "SIM_WIND_Z": wind.vertical_mps, "SIM_WIND_TURB": float(level)}
        """Present value of each parameter [its unit]."""
        self.counters = SimParamCounters()
        self._pending = False

    @classmethod
    def still(cls) -> SimParamTable:
        """The table of a plant in still air (every value 0)."""
        return cls(SteadyWind(), None)

    def handle(self, req: ParamRequest, time_us: int) -> list[Any]:
        """The answers to one request (pymavlink messages, in order); ``time_us``: the
        simulation time the next step starts from [us]."""
        c = self.counters
        c.requests += 1
        if req.kind == "PARAM_REQUEST_LIST":
            return [self._value(s.name) for s in SIM_PARAMS]
        name = req.param_id
        if req.kind == "PARAM_REQUEST_READ" and req.param_index >= 0:
            if req.param_index >= len(SIM_PARAMS):
                c.unknown += 1
                return [_text(f"plant: no parameter index {req.param_index}",
                              fp.dialect().MAV_SEVERITY_WARNING)]
            name = SIM_PARAMS[req.param_index].name
        if name not in _INDEX:
            c.unknown += 1
            return [_text(f"plant: unknown parameter {name[:20]!r}",
                          fp.dialect().MAV_SEVERITY_WARNING)]
        if req.kind == "PARAM_REQUEST_READ":
            return [self._value(name)]
        spec = SIM_PARAMS[_INDEX[name]]
        why = _refusal(spec, req.param_value)
        if why is not None:
            c.refused += 1
            # ArduPilot's answer to a refused set: the unchanged value, then the reason
            return [self._value(name), _text(f"{name} {why}", fp.dialect().MAV_SEVERITY_WARNING)]
        value = float(req.param_value)
        c.accepted += 1
        if value != self.values[name]:
            self.values[name] = value
            self._pending = True
        return [self._value(name),
                _text(f"{name}={value:g} from t={time_us / 1e6:.3f}s",
                      fp.dialect().MAV_SEVERITY_INFO)]

    @property
    def pending(self) -> bool:
        """An accepted change not yet taken by the plant."""
        return self._pending

    def take_change(self) -> tuple[SteadyWind, TurbulenceConfig | None] | None:
        """At a step boundary: the air to fly from now on (None: no change since the last
        call). The steady wind keeps the environment's shear; a level keeps its model."""
        if not self._pending:
            return None
        self._pending = False
        v = self.values
        wind = replace(self._wind, speed_mps=v["SIM_WIND_SPD"], from_deg=v["SIM_WIND_DIR"],
                       vertical_mps=v["SIM_WIND_Z"])
        level = round(v["SIM_WIND_TURB"])
        base = self._turbulence
        if level == 0:
            turbulence = None
        elif base is not None and base.level == TURBULENCE_LEVELS[level - 1]:
            turbulence = base  # unchanged: the running Dryden process goes on
        else:
            turbulence = TurbulenceConfig(level=TURBULENCE_LEVELS[level - 1],
                                          model=base.model if base is not None else "8785c")
        self._wind, self._turbulence = wind, turbulence
        return wind, turbulence

    def _value(self, name: str) -> Any:
        return fp.dialect().MAVLink_param_value_message(
            name.encode("ascii"), self.values[name], fp.dialect().MAV_PARAM_TYPE_REAL32,
            len(SIM_PARAMS), _INDEX[name])


def _refusal(spec: SimParamSpec, value: float) -> str | None:
    """Why ``value`` cannot be set (None: it can)."""
    if not math.isfinite(value):
        return f"refused: {value} not finite"
    if not spec.lo <= value <= spec.hi:
        return f"refused: {value:g} not in {spec.lo:g}..{spec.hi:g} {spec.unit}"
    if spec.whole and value != round(value):
        return f"refused: {value:g} not a whole {spec.unit}"
    return None


def _text(text: str, severity: int) -> Any:
    return fp.dialect().MAVLink_statustext_message(
        severity, text[:_STATUSTEXT_LEN].encode("ascii", "replace"))


def param_request(msg: Any) -> ParamRequest:
    """A :class:`ParamRequest` from a decoded pymavlink parameter request."""
    kind = msg.get_type()
    raw = getattr(msg, "param_id", "")
    if isinstance(raw, bytes):
        raw = raw.decode("ascii", "replace")
    name = str(raw).split("\x00", 1)[0].strip().upper()
    return ParamRequest(kind=kind, target_system=int(msg.target_system),
                        target_component=int(msg.target_component), param_id=name,
                        param_index=int(getattr(msg, "param_index", -1)),
                        param_value=float(getattr(msg, "param_value", math.nan)))
