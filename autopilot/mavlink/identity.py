"""Who the autopilot is on MAVLink: HEARTBEAT, AUTOPILOT_VERSION and the standard-modes messages.

Pure builders of pymavlink message objects (link layer only: nothing here leaves
``autopilot.mavlink``). The dialect is pymavlink's ``all`` (``AVAILABLE_MODES``,
``CURRENT_MODE`` and ``AVAILABLE_MODES_MONITOR`` are in ``development.xml``, which
``ardupilotmega`` does not include); every other message has the same CRC_EXTRA in both.

Identity:

- sysid 1, compid 1 (``protocol.AUTOPILOT_SYSID/COMPID``), MAV_TYPE_FIXED_WING,
  MAV_AUTOPILOT_GENERIC;
- base_mode = MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, plus MAV_MODE_FLAG_SAFETY_ARMED once plant
  frames flow (the jet is flying: there is no ground phase to arm in);
- custom_mode = :class:`autopilot.protocol.CustomMode` (ATTITUDE 1, PILOT 2, AUTOPILOT 3,
  MISSION 4);
- system_status STANDBY before the first plant frame, ACTIVE while flying, CRITICAL while
  the plant link is lost;
- AUTOPILOT_VERSION.capabilities = MAVLINK2 | MISSION_INT | COMMAND_INT | PARAM_ENCODE_BYTEWISE
  | SET_ATTITUDE_TARGET | SET_POSITION_TARGET_GLOBAL_INT. Exactly one param-encoding bit:
  BYTEWISE, MAVSDK's default for a non-ArduPilot autopilot. Every parameter is REAL32, for
  which bytewise and C-cast encodings are the same bytes, so either kind of ground station
  reads the same values.
"""

from __future__ import annotations

import hashlib

from pymavlink.dialects.v20 import all as mav

from autopilot import protocol
from autopilot.modes import ACTIVE_MODES
from autopilot.protocol import CustomMode

__all__ = [
    "CAPABILITIES",
    "FLIGHT_SW_VERSION",
    "MODE_NAMES",
    "autopilot_version",
    "available_modes",
    "available_modes_monitor",
    "current_mode",
    "heartbeat",
    "mode_number",
]

MODE_NAMES: dict[int, str] = {int(m): m.name for m in ACTIVE_MODES}
"""custom_mode -> name of every mode a ground station may select (the AVAILABLE_MODES set and
the MAVProxy mode map ``autopilot/data/mavproxy_modes.json``)."""

CAPABILITIES = (
    mav.MAV_PROTOCOL_CAPABILITY_MAVLINK2
    | mav.MAV_PROTOCOL_CAPABILITY_MISSION_INT
    | mav.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
    | mav.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE
    | mav.MAV_PROTOCOL_CAPABILITY_SET_ATTITUDE_TARGET
    | mav.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_GLOBAL_INT
)
"""AUTOPILOT_VERSION.capabilities (see the module docstring)."""

VERSION = (0, 1, 0)
"""Autopilot software version (major, minor, patch)."""
FLIGHT_SW_VERSION = (VERSION[0] << 24) | (VERSION[1] << 16) | (VERSION[2] << 8) | 0
"""AUTOPILOT_VERSION.flight_sw_version: major, minor, patch, FIRMWARE_VERSION_TYPE_DEV (0)."""

_HEARTBEAT_TYPE = mav.MAV_TYPE_FIXED_WING
_HEARTBEAT_AUTOPILOT = mav.MAV_AUTOPILOT_GENERIC


def mode_number(name: str) -> int | None:
    """custom_mode of a mode name (case-insensitive), or None."""
    key = name.strip().upper()
    for number, n in MODE_NAMES.items():
        if n == key:
            return number
    return None


def heartbeat(mode: CustomMode, flying: bool, plant_lost: bool) -> mav.MAVLink_message:
    """HEARTBEAT of the autopilot (see the module docstring)."""
    base = mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
    if flying:
        base |= mav.MAV_MODE_FLAG_SAFETY_ARMED
    if plant_lost:
        status = mav.MAV_STATE_CRITICAL
    elif flying:
        status = mav.MAV_STATE_ACTIVE
    else:
        status = mav.MAV_STATE_STANDBY
    return mav.MAVLink_heartbeat_message(_HEARTBEAT_TYPE, _HEARTBEAT_AUTOPILOT, base, int(mode),
                                         status, 3)


def autopilot_version(instance: int = 0) -> mav.MAVLink_message:
    """AUTOPILOT_VERSION: capabilities, version and a uid stable per ``--instance``."""
    digest = hashlib.sha256(f"f16-autopilot/{instance}".encode()).digest()
    uid = int.from_bytes(digest[:8], "little")
    return mav.MAVLink_autopilot_version_message(
        capabilities=CAPABILITIES,
        flight_sw_version=FLIGHT_SW_VERSION,
        middleware_sw_version=0,
        os_sw_version=0,
        board_version=0,
        flight_custom_version=[0] * 8,
        middleware_custom_version=[0] * 8,
        os_custom_version=[0] * 8,
        vendor_id=0,
        product_id=0,
        uid=uid,
        uid2=list(digest[8:26]),
    )


def available_modes(index: int = 0) -> list[mav.MAVLink_message]:
    """AVAILABLE_MODES for mode ``index`` (1-based), or for every mode when ``index`` is 0.

    An index outside 1..N gives an empty list. All modes are custom (standard_mode
    NON_STANDARD) and user-selectable (properties 0).
    """
    numbers = sorted(MODE_NAMES)
    n = len(numbers)
    picks = range(1, n + 1) if index == 0 else ([index] if 1 <= index <= n else [])
    return [
        mav.MAVLink_available_modes_message(
            number_modes=n, mode_index=i, standard_mode=mav.MAV_STANDARD_MODE_NON_STANDARD,
            custom_mode=numbers[i - 1], properties=0,
            mode_name=MODE_NAMES[numbers[i - 1]].encode("ascii"))
        for i in picks
    ]


def current_mode(mode: CustomMode, intended: int | None = None) -> mav.MAVLink_message:
    """CURRENT_MODE: the active custom mode and the one last commanded (0 = unknown)."""
    return mav.MAVLink_current_mode_message(
        standard_mode=mav.MAV_STANDARD_MODE_NON_STANDARD, custom_mode=int(mode),
        intended_custom_mode=int(mode) if intended is None else int(intended))


def available_modes_monitor() -> mav.MAVLink_message:
    """AVAILABLE_MODES_MONITOR: the mode set never changes, so its sequence stays 0."""
    return mav.MAVLink_available_modes_monitor_message(seq=0)


SYSID = protocol.AUTOPILOT_SYSID
COMPID = protocol.AUTOPILOT_COMPID
