"""MAVLink 2 wire format of the hot HIL messages: layouts, framing, CRC, datagram splitting.

This module is *wire format only* -- payload layouts, MAVLink 2 framing, the X.25 CRC and a
datagram splitter -- and holds no autopilot logic. It is part of the contract package
``autopilot.protocol`` because both ends of the link (``sitl.link``, the plant side, and
``autopilot.mavlink.codec``) must agree on the same bytes, and one copy of the layouts is the
way to make sure they do. ``sitl`` imports nothing of ``autopilot`` but this package.

Why a hand-written path at all: pymavlink's generated ``MAVLink`` class costs 10-30 us to
encode, parse or decode one message (see ``benchmarks/bench_codec.py``); the few messages sent
at every control step go through precompiled ``struct`` layouts here instead (2-6 us). Their
output is byte-identical to pymavlink's ``MAVLink.send()`` / ``pack()`` (MAVLink 2, unsigned),
which ``tests/test_link_codec.py`` checks with hypothesis; anything else on the wire is handed
to pymavlink (``pymavlink.dialects.v20.ardupilotmega``).

Layouts are the payloads in *wire order* (fields sorted by type size, extensions last, arrays
flattened), exactly pymavlink's ``unpacker`` formats; CRC_EXTRA bytes are the dialect's. A
MAVLink 2 sender strips trailing zero bytes off the payload (keeping at least one byte) and a
receiver pads them back: :func:`pack_frame` and :class:`Deframer` do both.
"""

from __future__ import annotations

import math
import struct
from dataclasses import dataclass, fields
from enum import StrEnum
from typing import Any

from autopilot import protocol


def dialect() -> Any:
    """pymavlink's ``ardupilotmega`` dialect, imported on first use (its generated module
    costs ~50 ms of start-up, and the offline loop decodes nothing that needs it)."""
    from pymavlink.dialects.v20 import ardupilotmega

    return ardupilotmega


try:  # fastcrc is a declared dependency; pymavlink's own X.25 is the fallback
    from fastcrc.crc16 import mcrf4xx as _mcrf4xx
except ImportError:  # pragma: no cover - exercised only without fastcrc

    def _mcrf4xx(data: bytes, initial: int | None = None) -> int:  # type: ignore[misc]
        crc = dialect().x25crc(b"")
        crc.crc = 0xFFFF if initial is None else initial
        crc.accumulate(data)
        return int(crc.crc)


MAGIC_V2 = 0xFD
MAGIC_V1 = 0xFE
IFLAG_SIGNED = 0x01
SIGNATURE_LEN = 13
HEADER_LEN_V2 = 10  # magic, len, incompat, compat, seq, sysid, compid, msgid (3 bytes)
HEADER_LEN_V1 = 6  # magic, len, seq, sysid, compid, msgid
CRC_LEN = 2


@dataclass(frozen=True)
class Layout:
    """Wire layout of one MAVLink message."""

    msgid: int
    """MAVLink message id."""
    name: str
    """MAVLink message name."""
    crc_extra: int
    """CRC_EXTRA seed byte of the message definition (from the dialect)."""
    fmt: str
    """``struct`` format of the full (untruncated) payload, wire order, little-endian."""

    @property
    def struct(self) -> struct.Struct:
        return _STRUCTS[self.msgid]


# Wire order, from the message definitions (common.xml; AOA_SSA from ardupilotmega.xml) as
# generated into pymavlink's ardupilotmega dialect; tests/test_link_codec.py checks each one.
HIL_SENSOR = Layout(107, "HIL_SENSOR", 108, "<QfffffffffffffIB")
"""time_usec, xacc, yacc, zacc [m/s^2], xgyro, ygyro, zgyro [rad/s], xmag, ymag, zmag [gauss],
abs_pressure, diff_pressure [hPa], pressure_alt [m], temperature [degC], fields_updated,
id (extension)."""
ODOMETRY = Layout(331, "ODOMETRY", 91, "<Qfff4fffffff21f21fBBBBb")
"""time_usec, x, y, z [m], q[4] (w, x, y, z), vx, vy, vz [m/s], rollspeed, pitchspeed,
yawspeed [rad/s], pose_covariance[21], velocity_covariance[21], frame_id, child_frame_id,
reset_counter, estimator_type, quality (the last three are extensions)."""
AOA_SSA = Layout(11020, "AOA_SSA", 205, "<Qff")
"""time_usec, AOA [deg], SSA [deg]."""
ACTUATOR_OUTPUT_STATUS = Layout(375, "ACTUATOR_OUTPUT_STATUS", 251, "<QI32f")
"""time_usec, active (bitmask), actuator[32]."""
HIL_ACTUATOR_CONTROLS = Layout(93, "HIL_ACTUATOR_CONTROLS", 47, "<QQ16fB")
"""time_usec, flags, controls[16], mode."""

FAST_LAYOUTS: dict[int, Layout] = {
    m.msgid: m
    for m in (HIL_SENSOR, ODOMETRY, AOA_SSA, ACTUATOR_OUTPUT_STATUS, HIL_ACTUATOR_CONTROLS)
}
_STRUCTS: dict[int, struct.Struct] = {m.msgid: struct.Struct(m.fmt) for m in FAST_LAYOUTS.values()}
_PAD = bytes(256)

# Enumerations used in the fields above (values from the MAVLink common dialect).
MAV_FRAME_LOCAL_NED = 1
MAV_FRAME_BODY_FRD = 12
MAV_ESTIMATOR_TYPE_MOCAP = 6  # external ground truth: the simulator's state
MAV_MODE_FLAG_CUSTOM_MODE_ENABLED = 1
MAV_MODE_FLAG_HIL_ENABLED = 32
MAV_MODE_FLAG_SAFETY_ARMED = 128
HIL_SENSOR_UPDATED_ACCEL_GYRO_BARO = (
    0x0007  # XACC | YACC | ZACC
    | 0x0038  # XGYRO | YGYRO | ZGYRO
    | 0x0200  # ABS_PRESSURE
    | 0x0400  # DIFF_PRESSURE
    | 0x0800  # PRESSURE_ALT
    | 0x1000  # TEMPERATURE
)  # no magnetometer in the plant: xmag..zmag are 0 and their bits are clear

# HIL_ACTUATOR_CONTROLS normalisation of the surfaces (protocol.CH_* channels): [rad] per unit.
AILERON_LIMIT_RAD = math.radians(protocol.AILERON_LIMIT_DEG)
ELEVATOR_LIMIT_RAD = math.radians(protocol.ELEVATOR_LIMIT_DEG)
RUDDER_LIMIT_RAD = math.radians(protocol.RUDDER_LIMIT_DEG)

PA_PER_HPA = 100.0
ZERO_CELSIUS_K = 273.15

_H9 = struct.Struct("<BBBBBBHB")  # the v2 header after the magic byte


def pack_frame(layout: Layout, seq: int, sysid: int, compid: int, *values: Any) -> bytes:
    """One MAVLink 2 frame (unsigned), byte-identical to pymavlink's ``pack()``.

    ``values`` are the payload fields in wire order (``layout.fmt``). Raises ``struct.error``
    / ``OverflowError`` exactly where pymavlink would (e.g. a finite value beyond the float32
    range, a negative unsigned integer).
    """
    return frame(layout.msgid, _STRUCTS[layout.msgid].pack(*values), seq, sysid, compid)


def frame(msgid: int, payload: bytes, seq: int, sysid: int, compid: int) -> bytes:
    """Frame a payload of a fast-path message as MAVLink 2 (unsigned).

    Trailing zero bytes are stripped here (at least one byte stays), as MAVLink 2 requires, so
    ``payload`` may be the full payload or any prefix of it followed by zeros only -- a
    caller may leave out trailing fields that are zero. ``seq`` is taken mod 256.
    """
    payload = payload.rstrip(b"\x00") or b"\x00"
    body = _H9.pack(len(payload), 0, 0, seq & 0xFF, sysid, compid, msgid & 0xFFFF, msgid >> 16)
    body += payload
    crc = _mcrf4xx(_EXTRA_BYTE[msgid], _mcrf4xx(body))
    return b"\xfd" + body + crc.to_bytes(2, "little")


_EXTRA_BYTE: dict[int, bytes] = {m.msgid: bytes((m.crc_extra,)) for m in FAST_LAYOUTS.values()}


class RejectReason(StrEnum):
    """Why bytes on the link were dropped."""

    GARBAGE = "garbage"  # bytes before/between frames that start no frame
    TRUNCATED = "truncated"  # a frame start whose frame runs past the end of the datagram
    BAD_HEADER = "bad_header"  # unsupported incompat_flags
    UNKNOWN_MSGID = "unknown_msgid"  # not in the dialect: CRC cannot be checked
    BAD_CRC = "bad_crc"
    DECODE_ERROR = "decode_error"  # pymavlink refused a frame with a good CRC
    NAN_CONTROL = "nan_control"  # HIL_ACTUATOR_CONTROLS with NaN in a used channel
    INCOMPLETE = "incomplete"  # a plant datagram without all four plant messages
    TIME_MISMATCH = "time_mismatch"  # plant messages of one datagram with different time_usec
    INTERNAL_ERROR = "internal_error"  # a bug in this module: counted, never raised


@dataclass(frozen=True)
class Rejected:
    """Event: something on the link was dropped (it is also counted in the decoder's stats)."""

    reason: RejectReason
    """What was wrong."""
    detail: str = ""
    """Human-readable context (message id, byte count, ...)."""


@dataclass
class LinkStats:
    """Counters of one decoder (mutable, one instance per decoder; nothing module-level)."""

    datagrams: int = 0
    """Datagrams fed."""
    frames: int = 0
    """Frames with a good CRC (any message)."""
    garbage_bytes: int = 0
    """Bytes skipped while looking for a frame start."""
    truncated: int = 0
    """Frame starts whose frame runs past the end of the datagram."""
    bad_header: int = 0
    """Frame starts with unsupported incompat_flags."""
    unknown_msgid: int = 0
    """Frame starts with a message id unknown to the dialect."""
    bad_crc: int = 0
    """Frame starts whose CRC does not match."""
    decode_errors: int = 0
    """Frames with a good CRC that pymavlink could not decode."""
    ignored: int = 0
    """Good frames of messages this decoder does not use."""
    clamped: int = 0
    """Actuator frames with at least one control outside its range (clamped, delivered)."""
    nan_dropped: int = 0
    """Actuator frames with NaN in a used control channel (dropped)."""
    incomplete: int = 0
    """Plant datagrams missing one of the four plant messages (dropped)."""
    time_mismatch: int = 0
    """Plant datagrams whose messages disagree on time_usec (dropped)."""
    nonfinite: int = 0
    """Plant frames delivered with a NaN/inf state value (passed through, counted)."""
    aero_out_of_range: int = 0
    """Plant frames flagged by the plant as outside its aerodynamic tables (delivered)."""
    delivered: int = 0
    """Events delivered (NavState or ActuatorFrame)."""
    internal_errors: int = 0
    """Exceptions caught inside the decoder (a bug; the test suite expects zero)."""

    def as_dict(self) -> dict[str, int]:
        return {f.name: getattr(self, f.name) for f in fields(self)}


RawFrame = tuple[int, int, int, int, tuple[Any, ...] | None, bytes]
"""A frame with a good CRC, before message decoding (internal to the link layer):
``(msgid, sysid, compid, seq, values, raw)``. ``values``: the payload fields in wire order for
the fast layouts (zero-padded as MAVLink 2 requires), None for any other message. ``raw``: the
whole frame as received (signature block included), for pymavlink's decoder, a signature
check or a recorder -- of every frame, the fast ones too. A plain tuple because a NamedTuple
costs 0.3 us more per frame on the hot path."""

_HDR_V2 = struct.Struct("<BBBBBBBHB")
_HDR_V1 = struct.Struct("<BBBBBB")
_FAST_DECODE: dict[int, tuple[bytes, struct.Struct, int]] = {
    m.msgid: (bytes((m.crc_extra,)), _STRUCTS[m.msgid], _STRUCTS[m.msgid].size)
    for m in FAST_LAYOUTS.values()
}


def _next_magic(data: bytes, start: int) -> int:
    a = data.find(b"\xfd", start)
    b = data.find(b"\xfe", start)
    if a < 0:
        return b
    if b < 0:
        return a
    return a if a < b else b


class Deframer:
    """Split one datagram into CRC-checked frames (MAVLink 2, and MAVLink 1 for completeness).

    Datagram boundaries are frame boundaries: nothing is buffered from one datagram to the
    next. A frame start that fails (truncated, bad header, unknown id, bad CRC) is counted and
    the search resumes one byte later, so a valid frame after a corrupt one is still found.
    Counts are therefore of *candidate* frame starts. Signed frames are accepted without
    checking the signature (as pymavlink does without a key). Never raises on ``bytes``.
    """

    def __init__(self, stats: LinkStats) -> None:
        self.stats = stats

    def split(self, data: bytes) -> tuple[list[RawFrame], list[Rejected]]:
        """(good frames, rejections) of one datagram, each in datagram order."""
        st = self.stats
        frames: list[RawFrame] = []
        bad: list[Rejected] = []
        mv = memoryview(data)
        n = len(data)
        i = 0
        fast = _FAST_DECODE
        while i < n:
            c = data[i]
            if c == MAGIC_V2:
                if n - i < HEADER_LEN_V2 + CRC_LEN:
                    st.truncated += 1
                    bad.append(Rejected(RejectReason.TRUNCATED, f"header at {i}"))
                    i += 1
                    continue
                _, mlen, incompat, _, seq, sysid, compid, lo, hi = _HDR_V2.unpack_from(data, i)
                if incompat & ~IFLAG_SIGNED:
                    st.bad_header += 1
                    bad.append(Rejected(RejectReason.BAD_HEADER, f"incompat 0x{incompat:02x}"))
                    i += 1
                    continue
                msgid = lo | (hi << 16)
                pstart = i + HEADER_LEN_V2
                crc_at = pstart + mlen
                end = crc_at + CRC_LEN + (SIGNATURE_LEN if incompat else 0)
            elif c == MAGIC_V1:
                if n - i < HEADER_LEN_V1 + CRC_LEN:
                    st.truncated += 1
                    bad.append(Rejected(RejectReason.TRUNCATED, f"header at {i}"))
                    i += 1
                    continue
                _, mlen, seq, sysid, compid, msgid = _HDR_V1.unpack_from(data, i)
                pstart = i + HEADER_LEN_V1
                crc_at = pstart + mlen
                end = crc_at + CRC_LEN
            else:
                j = _next_magic(data, i)
                if j < 0:
                    j = n
                st.garbage_bytes += j - i
                bad.append(Rejected(RejectReason.GARBAGE, f"{j - i} bytes at {i}"))
                i = j
                continue
            if end > n:
                st.truncated += 1
                bad.append(Rejected(RejectReason.TRUNCATED, f"msgid {msgid} at {i}"))
                i += 1
                continue
            spec = fast.get(msgid)
            if spec is not None:
                extra = spec[0]
            else:
                cls = dialect().mavlink_map.get(msgid)
                if cls is None:
                    st.unknown_msgid += 1
                    bad.append(Rejected(RejectReason.UNKNOWN_MSGID, f"msgid {msgid} at {i}"))
                    i += 1
                    continue
                extra = bytes((cls.crc_extra,))
            crc = _mcrf4xx(extra, _mcrf4xx(mv[i + 1 : crc_at]))
            if crc != data[crc_at] | (data[crc_at + 1] << 8):
                st.bad_crc += 1
                bad.append(Rejected(RejectReason.BAD_CRC, f"msgid {msgid} at {i}"))
                i += 1
                continue
            st.frames += 1
            if spec is not None:
                s, size = spec[1], spec[2]
                if mlen >= size:
                    values = s.unpack_from(data, pstart)
                else:
                    values = s.unpack(data[pstart:crc_at] + _PAD[: size - mlen])
                frames.append((msgid, sysid, compid, seq, values, data[i:end]))
            else:
                frames.append((msgid, sysid, compid, seq, None, data[i:end]))
            i = end
        return frames, bad
