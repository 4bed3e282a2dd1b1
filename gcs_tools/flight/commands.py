"""THE mapping of a scenario entry to autopilot commands and of those to MAVLink, used by the
offline loop (``simulate``), the launcher and live runs alike.

:func:`entry_commands`: a scenario entry -> the typed handler commands
(``autopilot.commands``): parameters first (``SetParam``, a PARAM_SET on the wire), then the
mode, attitude or load factor, altitude, airspeed, heading, every value rounded to float32 as
a COMMAND_LONG (or PARAM_SET) parameter carries it (so the offline loop and a ground station
over UDP give the handler the same numbers).

:func:`wire_command`: a typed command -> the COMMAND_LONG ``(command, params)`` that makes
the autopilot's endpoint build it. An altitude without a climb rate goes as
``MAV_CMD_DO_CHANGE_ALTITUDE`` (the handler's default rate, as offline); with one, as
``MAV_CMD_GUIDED_CHANGE_ALTITUDE`` (param 3 the rate, param 7 the altitude).
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any

import numpy as np

from gcs_tools.flight.scenario_plain import PlainStep, resolve_alpha

if TYPE_CHECKING:  # the pydantic models: imported by what reads a scenario, not here
    from gcs_tools.flight.scenario import AfterStep, CommandStep

__all__ = ["entry_commands", "f32", "setup_commands", "wire_command"]


def f32(v: float | None) -> float | None:
    """``v`` as a float32 COMMAND_LONG parameter carries it (None stays None)."""
    return None if v is None else float(np.float32(v))


def _f32(v: float) -> float:
    return float(np.float32(v))


def entry_commands(step: CommandStep | AfterStep | PlainStep, index: int, alpha_ref_deg: float
                   ) -> list[Any]:
    """The typed handler commands of scenario entry ``index``; ``alpha_delta_deg`` is added
    to ``alpha_ref_deg`` (the trim alpha offline, the alpha at the start of a live run)
    and checked against the envelope (``ScenarioError``)."""
    from autopilot import commands as ac
    from autopilot.protocol import CustomMode

    out: list[Any] = []
    for name, value in (step.params or {}).items():
        out.append(ac.SetParam(name, _f32(value)))
    if step.mode is not None:
        out.append(ac.SetMode(int(CustomMode[step.mode])))
    alpha = f32(resolve_alpha(step, alpha_ref_deg, index))
    beta, roll = f32(step.beta_deg), f32(step.roll_deg)
    if step.nz_g is not None:
        out.append(ac.SetLoadFactor(_f32(step.nz_g), roll, f32(step.roll_rate_dps)))
    elif alpha is not None or beta is not None or roll is not None:
        out.append(ac.SetAttitudeTarget(alpha, beta, roll))
    if step.altitude_m is not None:
        rate = None if step.climb_rate_mps is None else f32(abs(step.climb_rate_mps))
        out.append(ac.SetAltitude(_f32(step.altitude_m), rate))
    if step.airspeed_mps is not None:
        out.append(ac.SetAirspeed(_f32(step.airspeed_mps)))
    if step.heading_deg is not None:
        out.append(ac.SetHeading(_f32(step.heading_deg)))
    return out


def setup_commands(scenario: Any) -> list[Any]:
    """The typed handler commands that configure the autopilot for ``scenario`` before its
    first entry (applied at t = 0): ``SetParam("CTRL_LAW", n)`` for a ``controller`` other
    than the default backstepping law, nothing otherwise (so a default scenario's record is
    what it was)."""
    from autopilot import commands as ac
    from autopilot.control.params import CTRL_LAW_BACKSTEPPING, CTRL_LAW_NAMES

    law = CTRL_LAW_NAMES[scenario.controller]
    return [] if law == CTRL_LAW_BACKSTEPPING else [ac.SetParam("CTRL_LAW", float(law))]


def wire_command(cmd: Any) -> tuple[int, list[float]]:
    """The COMMAND_LONG ``(command id, params)`` of typed command ``cmd``; ``ValueError`` for
    a command no COMMAND_LONG builds."""
    from pymavlink.dialects.v20 import all as mav

    from autopilot import commands as ac

    def v(x: float | None) -> float:
        return math.nan if x is None else float(x)

    if isinstance(cmd, ac.SetMode):
        return mav.MAV_CMD_DO_SET_MODE, [float(mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED),
                                         float(cmd.mode)]
    if isinstance(cmd, ac.SetAttitudeTarget):
        return mav.MAV_CMD_USER_1, [v(cmd.alpha_deg), v(cmd.beta_deg), v(cmd.roll_deg)]
    if isinstance(cmd, ac.SetLoadFactor):
        if cmd.roll_rate_dps is None:  # the paper's two parameters, as before
            return mav.MAV_CMD_USER_2, [float(cmd.nz_g), v(cmd.roll_deg)]
        return mav.MAV_CMD_USER_2, [float(cmd.nz_g), v(cmd.roll_deg), float(cmd.roll_rate_dps)]
    if isinstance(cmd, ac.SetAltitude):
        if cmd.climb_rate_mps is None:  # the handler's default rate, as offline
            return mav.MAV_CMD_DO_CHANGE_ALTITUDE, [float(cmd.altitude_m),
                                                    float(mav.MAV_FRAME_GLOBAL)]
        return mav.MAV_CMD_GUIDED_CHANGE_ALTITUDE, [0.0, 0.0, abs(float(cmd.climb_rate_mps)),
                                                    0.0, 0.0, 0.0, float(cmd.altitude_m)]
    if isinstance(cmd, ac.SetAirspeed):
        return mav.MAV_CMD_DO_CHANGE_SPEED, [0.0, float(cmd.airspeed_mps), -1.0]
    if isinstance(cmd, ac.SetHeading):
        return mav.MAV_CMD_GUIDED_CHANGE_HEADING, [1.0, float(cmd.heading_deg)]
    if isinstance(cmd, ac.SetParam):
        raise ValueError(f"{cmd!r} is a PARAM_SET, not a COMMAND_LONG: send it with the "
                         f"ground-station client's param_set")
    raise ValueError(f"no MAVLink command for {cmd!r}")
