"""Sans-IO core of THE ground-station client (house style 8): :class:`GcsProtocol`.

``feed(datagram, now) -> events`` decodes the vehicle's MAVLink into typed events and keeps
the telemetry snapshot; the ``send_*`` methods queue datagrams for
:meth:`GcsProtocol.datagrams_to_send`; :meth:`GcsProtocol.tick` queues the GCS HEARTBEAT.
pymavlink's generated ``MAVLink`` class is the codec; no pymavlink object leaves this module
except :class:`MissionMessage` (the mission protocol's, ``gcs_tools.link.mission``) and what
a datagram tap decodes for itself. Taps (:class:`DatagramTap`) see every datagram, both
directions, before any filtering: the tlog and Rerun recorders hang there.

Names come from pymavlink's enums (``mav.enums["MAV_RESULT"]`` ...), never from tables of
our own. The socket adapters are in :mod:`gcs_tools.link.adapters` (async, blocking), the
script API in :mod:`gcs_tools.link.client`, the retry helper in
:mod:`gcs_tools.link.request`.
"""

from __future__ import annotations

import math
import struct
from collections import deque
from collections.abc import Iterable
from dataclasses import dataclass, field, replace
from typing import Any, Protocol

from pymavlink.dialects.v20 import all as mav

from autopilot import protocol
from autopilot.protocol import CustomMode
from autopilot.protocol import wire as fp
from autopilot.protocol.signing import LinkSigner
from sitl.units import DEG_TO_RAD

__all__ = [
    "Ack",
    "CommandRefused",
    "ConnectionTimeout",
    "DatagramTap",
    "Event",
    "GcsError",
    "GcsProtocol",
    "LinkQuality",
    "MissionMessage",
    "NamedInt",
    "ParamError",
    "ParamRefused",
    "ParamValue",
    "StatusText",
    "Telemetry",
    "VehicleHeartbeat",
    "command_name",
    "enum_name",
    "mode_label",
    "mode_number",
    "nul_string",
    "param_error_name",
    "result_name",
]

GCS_SYSID = 255
"""Our MAVLink system id (the ground-station convention)."""
GCS_COMPID = mav.MAV_COMP_ID_MISSIONPLANNER
"""Our MAVLink component id (190)."""
DEFAULT_ENDPOINT = f"udpin:0.0.0.0:{protocol.GCS_PORT}"
"""Where the autopilot sends telemetry by default."""

_STATUSTEXT_LEN = 50
_SURFACE_LIMITS_RAD = (  # SERVO_OUTPUT_RAW channel -> position limit [rad]
    (protocol.CH_AILERON, "aileron_rad", protocol.AILERON_LIMIT_DEG * DEG_TO_RAD),
    (protocol.CH_ELEVATOR, "elevator_rad", protocol.ELEVATOR_LIMIT_DEG * DEG_TO_RAD),
    (protocol.CH_RUDDER, "rudder_rad", protocol.RUDDER_LIMIT_DEG * DEG_TO_RAD),
)
_NAMED_REFS = {  # NAMED_VALUE_FLOAT name -> (Telemetry field, multiply-to-SI)
    "NZ": ("nz_g", 1.0),
    "NZ_REF": ("nz_ref_g", 1.0),
    "ALPHA_REF": ("alpha_ref_rad", DEG_TO_RAD),
    "BETA_REF": ("beta_ref_rad", DEG_TO_RAD),
    "ROLL_REF": ("roll_ref_rad", DEG_TO_RAD),
    "ALT_REF": ("altitude_ref_m", 1.0),
    "CLIMB_REF": ("climb_rate_ref_mps", 1.0),
    "SPD_REF": ("airspeed_ref_mps", 1.0),
    "HDG_REF": ("heading_ref_rad", DEG_TO_RAD),
}


# === errors ===============================================================================
class GcsError(Exception):
    """Base class of the client's errors."""


class ConnectionTimeout(GcsError, TimeoutError):
    """No vehicle HEARTBEAT (or no answer) within the timeout."""


class CommandRefused(GcsError):
    """COMMAND_ACK with a result other than ACCEPTED (or no ACK after every retry)."""

    def __init__(self, command: int, result: int | None, reason: str = "") -> None:
        self.command = command
        self.result = result
        """MAV_RESULT, or None when no ACK came."""
        self.reason = reason
        """The STATUSTEXT the autopilot sent with the refusal ("" when none)."""
        what = "no COMMAND_ACK" if result is None else result_name(result)
        super().__init__(f"{command_name(command)}: {what}" + (f": {reason}" if reason else ""))

    @property
    def result_name(self) -> str:
        return "TIMEOUT" if self.result is None else result_name(self.result)


class ParamRefused(GcsError):
    """A parameter read or write the autopilot refused (unknown name, out of range)."""

    def __init__(self, name: str, reason: str, value: float | None = None) -> None:
        self.name = name
        self.reason = reason
        self.value = value
        """The value the vehicle reports now (None when unknown)."""
        super().__init__(f"{name}: {reason}")


def enum_name(enum: str, value: int, short: bool = True) -> str:
    """pymavlink's name of ``value`` in MAVLink enum ``enum`` (``mav.enums[enum]``): without
    the ``ENUM_`` prefix when ``short`` (``DENIED``), whole otherwise (``MAV_RESULT_DENIED``);
    the number (short) or ``ENUM(value)`` for values the dialect does not know."""
    entry = mav.enums.get(enum, {}).get(value)
    if entry is None:
        return str(value) if short else f"{enum}({value})"
    return entry.name.removeprefix(f"{enum}_") if short else str(entry.name)


def result_name(result: int) -> str:
    """MAV_RESULT number -> name without the prefix (``DENIED``)."""
    return enum_name("MAV_RESULT", result)


def command_name(command: int) -> str:
    """MAV_CMD number -> name without the prefix (``DO_SET_MODE``)."""
    return enum_name("MAV_CMD", command)


def param_error_name(error: int) -> str:
    """MAV_PARAM_ERROR number -> name without the prefix."""
    return enum_name("MAV_PARAM_ERROR", error)


def nul_string(raw: Any) -> str:
    """A MAVLink ``char[N]`` field as text: up to the first NUL (bytes decoded as UTF-8,
    undecodable bytes replaced). THE one helper for every string field of the tools."""
    if isinstance(raw, (bytes, bytearray)):
        raw = bytes(raw).decode("utf-8", "replace")
    return str(raw).split("\x00", 1)[0]


def mode_number(mode: str | int) -> int:
    """``"PILOT"`` / ``2`` / ``CustomMode.PILOT`` -> custom mode number."""
    if isinstance(mode, str):
        key = mode.strip().upper()
        if key.isdigit():
            return int(key)
        try:
            return int(CustomMode[key])
        except KeyError:
            names = ", ".join(m.name for m in CustomMode)
            raise ValueError(f"unknown mode {mode!r} (one of {names})") from None
    return int(mode)


def mode_label(custom_mode: int | None) -> str:
    """Custom mode number -> name (``"MODE7"`` for unknown numbers, ``"?"`` for None)."""
    if custom_mode is None:
        return "?"
    try:
        return CustomMode(custom_mode).name
    except ValueError:
        return f"MODE{custom_mode}"


# === events and samples (what leaves this module) =========================================
@dataclass(frozen=True)
class VehicleHeartbeat:
    sysid: int
    compid: int
    custom_mode: int
    base_mode: int
    system_status: int


@dataclass(frozen=True)
class Ack:
    """COMMAND_ACK of one command."""

    command: int
    result: int
    target_system: int = field(default=0, compare=False)
    """The requester the ACK answers (the command's sender, as the MAVLink command protocol
    echoes it; 0: not said)."""
    target_component: int = field(default=0, compare=False)
    """The requesting component (see :meth:`GcsProtocol.send_command_long`'s
    ``source_compid``: a request id the ACK echoes)."""

    @property
    def accepted(self) -> bool:
        return self.result == mav.MAV_RESULT_ACCEPTED

    @property
    def result_name(self) -> str:
        return result_name(self.result)


@dataclass(frozen=True)
class StatusText:
    severity: int
    text: str
    wall_time_s: float
    """When it arrived [s, the client's monotonic clock]."""
    seq: int
    """Running number of STATUSTEXTs received (1, 2, ...)."""


@dataclass(frozen=True)
class ParamValue:
    name: str
    value: float
    index: int
    count: int


@dataclass(frozen=True)
class ParamError:
    name: str
    index: int
    error: int


@dataclass(frozen=True)
class LinkQuality:
    """Link quality seen by the client."""

    messages_per_s: float = 0.0
    """Vehicle messages received per second over the last ~2 s [1/s, wall clock]."""
    lost: int = 0
    """Vehicle messages missing by MAVLink sequence number (received side)."""
    bad: int = 0
    """Undecodable pieces (bad CRC, garbage) received."""
    vehicle_errors_comm: int | None = None
    """SYS_STATUS errors_comm: pieces the autopilot dropped (both of its links)."""
    vehicle_drop_rate: float | None = None
    """SYS_STATUS drop_rate_comm as a fraction (0..1)."""


@dataclass(frozen=True)
class Telemetry:
    """The vehicle's state as last reported, SI units (None: not reported yet / NaN)."""

    time_s: float | None = None
    """Simulation time from the last ATTITUDE's time_boot_ms [s]."""
    custom_mode: int | None = None
    alpha_rad: float | None = None
    beta_rad: float | None = None
    roll_rad: float | None = None
    pitch_rad: float | None = None
    heading_rad: float | None = None
    """Yaw, 0..2 pi from north [rad]."""
    nz_g: float | None = None
    altitude_m: float | None = None
    """Altitude MSL [m] (VFR_HUD)."""
    climb_rate_mps: float | None = None
    airspeed_mps: float | None = None
    aileron_rad: float | None = None
    """Commanded surfaces from SERVO_OUTPUT_RAW [rad], plant sign convention."""
    elevator_rad: float | None = None
    rudder_rad: float | None = None
    throttle: float | None = None
    """Throttle lever 0..1 (SERVO_OUTPUT_RAW)."""
    nz_ref_g: float | None = None
    alpha_ref_rad: float | None = None
    beta_ref_rad: float | None = None
    roll_ref_rad: float | None = None
    altitude_ref_m: float | None = None
    climb_rate_ref_mps: float | None = None
    airspeed_ref_mps: float | None = None
    heading_ref_rad: float | None = None
    link: LinkQuality = field(default_factory=LinkQuality)

    @property
    def mode(self) -> str:
        """Mode name (``"PILOT"``), ``"?"`` before the first HEARTBEAT."""
        return mode_label(self.custom_mode)


@dataclass(frozen=True)
class NamedInt:
    """NAMED_VALUE_INT of the vehicle (the plant's ``HOLD`` notice, ``sitl.server``)."""

    name: str
    value: int
    time_boot_ms: int
    """The sender's time stamp [ms] (the plant's: simulation time)."""


@dataclass(frozen=True)
class MissionMessage:
    """A MISSION_* message of the vehicle, undecoded (``gcs_tools.link.mission`` runs the
    mission protocol on it)."""

    msg: Any
    """The pymavlink message."""


Event = VehicleHeartbeat | Ack | StatusText | ParamValue | ParamError | Telemetry \
    | MissionMessage | NamedInt


class DatagramTap(Protocol):
    """Sees every datagram of a :class:`GcsProtocol`, both directions, as on the wire."""

    def received(self, datagram: bytes) -> None:
        """A datagram from the vehicle, before decoding (bad ones too)."""

    def sent(self, datagram: bytes) -> None:
        """A datagram the adapter has just sent."""


def _finite_or_none(v: float) -> float | None:
    v = float(v)
    return v if math.isfinite(v) else None


# === sans-IO protocol =====================================================================


class GcsProtocol:
    """Sans-IO ground-station side of one vehicle (see the module docstring).

    ``feed`` never raises; undecodable input is counted in ``link.bad``.

    ``heartbeat_period_s`` None: :meth:`tick` sends nothing (a link to the plant's hold
    command, which must not look like a new peer of the plant). ``target`` given: talk to
    that (sysid, compid) from the start instead of the first vehicle HEARTBEAT's sender.
    ``taps``: see :class:`DatagramTap`. ``signer``: MAVLink 2 signing
    (:class:`autopilot.protocol.signing.LinkSigner`; None: unsigned): once keyed, everything
    sent is signed and a vehicle message that is not signed with the key (HEARTBEAT and
    RADIO_STATUS excepted) is dropped and counted in ``signing_rejected``.

    Datagrams are split by THE deframer of the project (:class:`autopilot.protocol.wire.
    Deframer`: datagram boundaries are frame boundaries, a failed candidate frame is skipped
    one byte at a time, ids outside the dialect are refused since their CRC cannot be
    checked) and each frame is decoded by pymavlink through the signer."""

    def __init__(self, sysid: int = GCS_SYSID, compid: int = GCS_COMPID,
                 heartbeat_period_s: float | None = 1.0, target_sysid: int | None = None,
                 target: tuple[int, int] | None = None,
                 taps: Iterable[DatagramTap] = (), signer: LinkSigner | None = None) -> None:
        self._out: list[bytes] = []
        self._codec = mav.MAVLink(self, sysid, compid)
        self._codec.robust_parsing = True
        self.signer = signer if signer is not None else LinkSigner()
        """MAVLink 2 signing of this link (unkeyed: off)."""
        self.signer.configure(self._codec)
        self._deframer = fp.Deframer(fp.LinkStats())
        self.vehicle_signs = False
        """True once a signed frame has arrived (whether or not we could check it)."""
        self.heartbeat_period_s = heartbeat_period_s
        self._next_hb = -math.inf
        self._want_sysid = target_sysid
        self.target: tuple[int, int] | None = target
        """(sysid, compid) of the vehicle, from its first HEARTBEAT (or given)."""
        self.taps: list[DatagramTap] = list(taps)
        self.latest = Telemetry()
        self._last_seq: dict[tuple[int, int], int] = {}
        self._lost = 0
        self._bad = 0
        self._arrivals: deque[float] = deque()
        self._vehicle_errors: int | None = None
        self._vehicle_rate: float | None = None
        self._text_parts: dict[int, list[str]] = {}
        self._text_seq = 0

    # pymavlink's encoder writes frames to its ``file``: that is us
    def write(self, data: bytes) -> None:
        self._out.append(bytes(data))

    def datagrams_to_send(self) -> list[bytes]:
        out, self._out = self._out, []
        return out

    def datagram_sent(self, datagram: bytes) -> None:
        """The adapter sent ``datagram``: show it to the taps."""
        for tap in self.taps:
            tap.sent(datagram)

    @property
    def statustext_count(self) -> int:
        """STATUSTEXTs received so far (the ``seq`` of the last one): a mark to find the
        reason that follows a refusal."""
        return self._text_seq

    # --- output ------------------------------------------------------------------------
    @property
    def signing_rejected(self) -> int:
        """Vehicle messages dropped by the signing rule (unsigned, bad signature, replay)."""
        return self.signer.counters.rejected

    def signing_hint(self) -> str:
        """Why a request may have gone unanswered, as far as signing can tell: a suffix for
        a timeout's message ("" when signing is not involved)."""
        if self.signer.keyed:
            bad = self.signer.counters.rejected
            return ("; no answer: is the signing key right?"
                    + (f" ({bad} vehicle messages failed the signature check)" if bad else ""))
        if self.vehicle_signs:
            return ("; no answer: is the signing key right? (the vehicle signs its messages "
                    "and this ground station has no key: give --signing-key FILE)")
        return ""

    def tick(self, now: float, unix_time_s: float | None = None) -> None:
        """Queue the GCS HEARTBEAT when due (``now`` [s], any monotonic clock); the signing
        timestamp follows ``unix_time_s`` (the Unix clock [s]) when given."""
        if unix_time_s is not None and self.signer.keyed:
            self.signer.advance(unix_time_s)
        if self.heartbeat_period_s is not None and now >= self._next_hb:
            self._next_hb = now + self.heartbeat_period_s
            self.send_heartbeat()

    def send_heartbeat(self) -> None:
        """Queue one GCS HEARTBEAT now."""
        self._codec.heartbeat_send(mav.MAV_TYPE_GCS, mav.MAV_AUTOPILOT_INVALID, 0, 0,
                                   mav.MAV_STATE_ACTIVE)

    def _tgt(self) -> tuple[int, int]:
        return self.target if self.target is not None else (1, 1)

    def send_command_long(self, command: int, params: Iterable[float],
                          confirmation: int = 0, source_compid: int | None = None) -> None:
        """A COMMAND_LONG to the vehicle. ``source_compid``: send it as that component of
        this station (default: the station's own): the responder echoes the sender in its
        COMMAND_ACK (``Ack.target_component``), so a component id per outstanding request
        tells which request an ACK answers."""
        p = [float(x) for x in params]
        if len(p) > 7:
            raise ValueError("COMMAND_LONG has 7 parameters")
        p += [0.0] * (7 - len(p))
        s, c = self._tgt()
        own = self._codec.srcComponent
        if source_compid is not None:
            self._codec.srcComponent = source_compid
        try:
            self._codec.command_long_send(s, c, command, confirmation, *p)
        finally:
            self._codec.srcComponent = own

    def send_request_heartbeat(self) -> None:
        """MAV_CMD_REQUEST_MESSAGE(HEARTBEAT) to any vehicle: an autopilot that answers it
        is found at once instead of at its next 1 Hz HEARTBEAT."""
        self._codec.command_long_send(0, 0, mav.MAV_CMD_REQUEST_MESSAGE, 0,
                                      float(mav.MAVLINK_MSG_ID_HEARTBEAT), 0, 0, 0, 0, 0, 0)

    def send_param_request_list(self) -> None:
        s, c = self._tgt()
        self._codec.param_request_list_send(s, c)

    def send_param_request_read(self, name: str = "", index: int = -1) -> None:
        s, c = self._tgt()
        self._codec.param_request_read_send(s, c, name.encode("ascii"), index)

    def send_datagram(self, datagram: bytes) -> None:
        """Queue ``datagram`` as it is (crafted or replayed bytes: tests, tools)."""
        self._out.append(bytes(datagram))

    def send_message(self, msg: Any) -> None:
        """Queue any pymavlink message (e.g. the mission protocol's)."""
        self._codec.send(msg)

    def send_param_set(self, name: str, value: float) -> None:
        s, c = self._tgt()
        self._codec.param_set_send(s, c, name.encode("ascii"), float(value),
                                   mav.MAV_PARAM_TYPE_REAL32)

    # --- input -------------------------------------------------------------------------
    def feed(self, datagram: bytes, now: float) -> list[Event]:
        """Decode one datagram (``now`` [s], monotonic) into events. Never raises."""
        for tap in self.taps:
            tap.received(datagram)
        try:
            msgs, bad = self._decode(bytes(datagram))
        except Exception:  # noqa: BLE001 - never raises: count it
            self._bad += 1
            return []
        self._bad += bad
        events: list[Event] = []
        for m in msgs:
            try:
                ev = self._on_message(m, now)
            except Exception:  # noqa: BLE001 - one odd message must not stop the link
                self._bad += 1
                continue
            if ev is not None:
                events.append(ev)
        return events

    def _decode(self, data: bytes) -> tuple[list[Any], int]:
        """(messages, undecodable pieces) of ONE datagram: the project's deframer, then
        pymavlink through the signer, frame by frame (messages the signing rule drops are
        neither returned nor counted as undecodable: ``signing_rejected`` counts them)."""
        frames, rejected = self._deframer.split(data)
        msgs: list[Any] = []
        bad = len(rejected)
        for frame in frames:
            raw = frame[5]
            if raw[2] & mav.MAVLINK_IFLAG_SIGNED and raw[0] == mav.PROTOCOL_MARKER_V2:
                self.vehicle_signs = True
            try:
                m, _verdict = self.signer.decode(raw, self._codec)
            except Exception:  # noqa: BLE001 - pymavlink's MAVError (length, ...)
                bad += 1
                continue
            if m is not None and not isinstance(m, mav.MAVLink_unknown):
                msgs.append(m)
        return msgs, bad

    def _link(self, now: float) -> LinkQuality:
        a = self._arrivals
        while a and now - a[0] > 2.0:
            a.popleft()
        span = (a[-1] - a[0]) if len(a) >= 2 else 0.0
        rate = (len(a) - 1) / span if span > 0.05 else 0.0
        return LinkQuality(rate, self._lost, self._bad, self._vehicle_errors,
                           self._vehicle_rate)

    def _on_message(self, m: Any, now: float) -> Event | None:
        kind = m.get_type()
        if kind == "BAD_DATA":
            self._bad += 1
            return None
        src = (m.get_srcSystem(), m.get_srcComponent())
        if kind == "HEARTBEAT":
            if self.target is None and m.type != mav.MAV_TYPE_GCS and \
                    m.autopilot != mav.MAV_AUTOPILOT_INVALID and \
                    (self._want_sysid is None or src[0] == self._want_sysid):
                self.target = src
        if self.target is None or src != self.target:
            return None
        seq = m.get_seq()
        last = self._last_seq.get(src)
        if last is not None:
            gap = (seq - last - 1) % 256
            if gap < 128:  # a larger "gap" is a reorder or a restart, not a loss
                self._lost += gap
        self._last_seq[src] = seq
        self._arrivals.append(now)
        if len(self._arrivals) > 4096:
            self._arrivals.popleft()
        up: dict[str, Any] = {}
        event: Event | None = None
        if kind == "HEARTBEAT":
            up["custom_mode"] = int(m.custom_mode)
            event = VehicleHeartbeat(src[0], src[1], int(m.custom_mode), int(m.base_mode),
                                     int(m.system_status))
        elif kind == "ATTITUDE":
            up.update(time_s=m.time_boot_ms * 1e-3, roll_rad=_finite_or_none(m.roll),
                      pitch_rad=_finite_or_none(m.pitch))
            yaw = _finite_or_none(m.yaw)
            up["heading_rad"] = None if yaw is None else yaw % (2.0 * math.pi)
        elif kind == "AOA_SSA":
            up.update(alpha_rad=_finite_or_none(m.AOA * DEG_TO_RAD),
                      beta_rad=_finite_or_none(m.SSA * DEG_TO_RAD))
        elif kind == "VFR_HUD":
            up.update(altitude_m=_finite_or_none(m.alt), climb_rate_mps=_finite_or_none(m.climb),
                      airspeed_mps=_finite_or_none(m.airspeed))
        elif kind == "SERVO_OUTPUT_RAW":
            for ch, name, limit in _SURFACE_LIMITS_RAD:
                pwm = getattr(m, f"servo{ch + 1}_raw")
                up[name] = (pwm - 1500.0) / 500.0 * limit if pwm else None
            thr = getattr(m, f"servo{protocol.CH_THROTTLE + 1}_raw")
            up["throttle"] = (thr - 1000.0) / 1000.0 if thr else None
        elif kind == "NAMED_VALUE_FLOAT":
            entry = _NAMED_REFS.get(nul_string(m.name))
            if entry is not None:
                v = _finite_or_none(m.value)
                up[entry[0]] = None if v is None else v * entry[1]
        elif kind == "SYS_STATUS":
            self._vehicle_errors = int(m.errors_comm)
            self._vehicle_rate = m.drop_rate_comm / 10000.0
        elif kind == "COMMAND_ACK":
            event = Ack(int(m.command), int(m.result), int(getattr(m, "target_system", 0)),
                        int(getattr(m, "target_component", 0)))
        elif kind == "STATUSTEXT":
            event = self._statustext(m, now)
        elif kind == "PARAM_VALUE":
            event = ParamValue(nul_string(m.param_id), self._param_float(m), int(m.param_index),
                               int(m.param_count))
        elif kind == "PARAM_ERROR":
            event = ParamError(nul_string(m.param_id), int(m.param_index), int(m.error))
        elif kind == "NAMED_VALUE_INT":
            event = NamedInt(nul_string(m.name), int(m.value), int(m.time_boot_ms))
        elif kind.startswith("MISSION_"):
            event = MissionMessage(m)
        self.latest = replace(self.latest, link=self._link(now), **up)
        if kind == "ATTITUDE":
            event = self.latest  # one sample per ATTITUDE, the fastest stream
        return event

    @staticmethod
    def _param_float(m: Any) -> float:
        fmt = {mav.MAV_PARAM_TYPE_INT32: "<i", mav.MAV_PARAM_TYPE_UINT32: "<I",
               mav.MAV_PARAM_TYPE_INT16: "<hxx", mav.MAV_PARAM_TYPE_UINT16: "<Hxx",
               mav.MAV_PARAM_TYPE_INT8: "<bxxx", mav.MAV_PARAM_TYPE_UINT8: "<Bxxx"
               }.get(m.param_type)
        if fmt is None:
            return float(m.param_value)
        return float(struct.unpack(fmt, struct.pack("<f", m.param_value))[0])

    def _statustext(self, m: Any, now: float) -> StatusText | None:
        chunk = nul_string(m.text)
        text_id = int(getattr(m, "id", 0) or 0)
        if text_id:
            parts = self._text_parts.setdefault(text_id, [])
            parts.append(chunk)
            if len(chunk) >= _STATUSTEXT_LEN and len(parts) < 8:
                return None
            chunk = "".join(self._text_parts.pop(text_id))
        self._text_seq += 1
        return StatusText(int(m.severity), chunk, now, self._text_seq)


