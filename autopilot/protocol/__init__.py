"""The one contract shared by the plant, the autopilot and the ground-station tools.

This package holds everything both processes and the tools must agree on, and nothing else:

- here: mode numbers, the HIL_ACTUATOR_CONTROLS and ACTUATOR_OUTPUT_STATUS channel maps,
  default ports and their parser, MAVLink identities, the plant's hold command;
- ``autopilot.protocol.wire``: the frame layouts, MAVLink 2 framing, CRC and the deframer
  (the fast codec; imports pymavlink);
- ``autopilot.protocol.plantparse``: the compiled parser of the plant datagram (numba);
- ``autopilot.protocol.geodesy``: the flat-earth NED <-> geodetic conversion;
- ``autopilot.protocol.jit``: ``numba.njit`` made on first use (the kernels of ``sitl``,
  ``autopilot`` and the compiled loop; a process flying the ahead-of-time build imports no
  numba).
- ``autopilot.protocol.lifeline``: ``--stop-on-stdin-eof``, the launcher's lifeline (both
  processes stop when the launcher that started them is gone, whatever killed it).

This module has no dependencies and does no work at import (the submodules are imported
explicitly); the package is the only part of ``autopilot`` that ``sitl`` and ``gcs_tools``
may import.
"""

from __future__ import annotations

from enum import IntEnum


class CustomMode(IntEnum):
    """HEARTBEAT custom_mode values (MAV_MODE_FLAG_CUSTOM_MODE_ENABLED set)."""

    ATTITUDE = 1  # alpha / beta / roll tracking
    PILOT = 2  # load factor + roll (the pilot's mode)
    AUTOPILOT = 3  # altitude + climb rate, airspeed, roll or heading hold
    MISSION = 4  # AUTOPILOT longitudinal laws + waypoint guidance (autopilot.guidance)


# HIL_ACTUATOR_CONTROLS.controls[] channel map (PX4 order: roll, pitch, yaw, throttle).
# Surfaces are normalised by their position limits, -1..1, with the plant's sign convention
# (positive elevator = trailing edge down, positive aileron = right aileron down, positive
# rudder decreases r); throttle is the lever, 0..1.
CH_AILERON = 0
CH_ELEVATOR = 1
CH_RUDDER = 2
CH_THROTTLE = 3
ELEVATOR_LIMIT_DEG = 25.0
AILERON_LIMIT_DEG = 21.5
RUDDER_LIMIT_DEG = 30.0

# ACTUATOR_OUTPUT_STATUS.actuator[] channel map of the plant frame (measured positions, SI).
ACT_ELEVATOR_RAD = 0
ACT_AILERON_RAD = 1
ACT_RUDDER_RAD = 2
ACT_LEF_RAD = 3
ACT_THROTTLE = 4
ACT_POWER_PCT = 5
ACT_THRUST_N = 6
ACT_MACH = 7
ACT_QBAR_PA = 8
ACT_AERO_OUT_OF_RANGE = 9  # 1.0 when an aerodynamic table input was clamped/extrapolated
ACT_COUNT = 10
# actuator[ACT_SESSION_ID] (not an actuator, not in the ``active`` mask): the plant process's
# session id, an integer 1 .. 2**24 - 1 (exact in float32) drawn when the plant starts, so
# that the autopilot tells a new plant process from a late frame of the old one; 0 = none
# (the offline loop), which the MAVLink 2 zero-truncation leaves off the wire.
ACT_SESSION_ID = 10
SESSION_ID_MAX = (1 << 24) - 1

# Default ports (PX4 habit). ``--instance I`` adds 10 * I to each.
SIM_PORT = 4560  # the plant listens here for the autopilot
GCS_PORT = 14550  # the autopilot sends to the ground station here
API_PORT = 14540  # the autopilot sends to the API (MAVSDK) here
INSTANCE_PORT_STEP = 10

# MAVLink identities.
AUTOPILOT_SYSID = 1
AUTOPILOT_COMPID = 1
PLANT_SYSID = 1
PLANT_COMPID = 51  # MAV_COMP_ID_USER27: the simulator; any value distinct from 1 works

# The plant's own command (sitl.server): a COMMAND_LONG to PLANT_SYSID/PLANT_COMPID.
MAV_CMD_HOLD = 31012
"""``MAV_CMD_USER_3``: param1 = hold-at simulation time [s], negative clears."""


def parse_address(text: str, port_shift: int = 0, allow_zero: bool = True
                  ) -> tuple[str, int]:
    """``HOST:PORT`` (``[v6]:PORT``) -> ``(host, port + port_shift)``.

    ``--instance I`` shifts every port by ``INSTANCE_PORT_STEP * I``, given or default, in
    both processes; port 0 (ephemeral, where ``allow_zero``) stays 0. Raises ``ValueError``
    with the reason.
    """
    host, sep, port_s = text.strip().rpartition(":")
    if not sep or not host:
        raise ValueError(f"address must be HOST:PORT, got {text!r}")
    host = host[1:-1] if host.startswith("[") and host.endswith("]") else host
    try:
        port = int(port_s)
    except ValueError:
        raise ValueError(f"port must be an integer in {text!r}") from None
    if port == 0 and not allow_zero:
        raise ValueError(f"port 0 is not allowed in {text!r}")
    if port != 0:
        port += port_shift
    if not 0 <= port <= 65535:
        raise ValueError(f"port {port} of {text!r} (instance shift {port_shift}) outside "
                         "0..65535")
    return host, port
