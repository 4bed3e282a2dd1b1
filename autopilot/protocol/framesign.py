"""MAVLink 2 signing of whole datagrams of raw frames: the plant link's fast path.

The plant link's frames are written by compiled code (``sitl.sensors.plant_datagram``,
``autopilot.protocol.wire.pack_frame``) and read by compiled code
(``autopilot.protocol.plantparse``), never by pymavlink's ``MAVLink`` objects, so pymavlink's
signing (``MAVLink_message.sign_packet`` / ``MAVLink.check_signature``) cannot be switched on
there. :class:`FrameSigner` does the same thing to the bytes, byte-identical to pymavlink
(``tests/test_signing_links.py`` holds it to pymavlink as the reference, both ways):

- :meth:`FrameSigner.sign`: every unsigned MAVLink 2 frame of a datagram gets the signed flag
  (incompat_flags bit 0, which the CRC covers: it changes the CRC by a constant of the frame
  length, whatever the message, so the CRC is patched and any message can be signed), then
  the 13-byte signature block: link id, 48-bit timestamp (little-endian),
  the first 6 bytes of SHA-256(secret_key + frame + link id + timestamp). The timestamp goes
  up by one per frame (pymavlink's rule), shared by every frame this signer writes.
- :meth:`FrameSigner.verify`: every frame of a datagram must be signed with the key, each
  newer than the last of its stream (link id, system, component); a new stream is accepted
  when at most one minute behind the clock, and a newer incoming timestamp moves ours on --
  pymavlink's ``check_signature``, except that the signature is compared *before* the
  stream's timestamp is recorded (as :class:`autopilot.protocol.signing.LinkSigner` does, so
  a forged frame cannot poison a stream), and that a new stream is measured against the
  clock, not against our own timestamp (which starts at the persisted reservation, up to a
  minute ahead of the clock, and runs ahead by 10 us a frame in a fast lockstep). One bad
  frame rejects the whole datagram (a plant datagram is one sample: half of it is nothing).

The key, the timestamp origin and persistence are :mod:`autopilot.protocol.signing`'s
(:class:`~autopilot.protocol.signing.TimestampStore`).

Both are one compiled call per datagram (:func:`_sign_frames`, :func:`_check_frames`); the
hash inside is :data:`autopilot.protocol.sha256.keyed_sha256`: OpenSSL's SHA-256 (libcrypto,
the library ``hashlib`` uses, SHA-NI where the CPU has it) from a midstate that has hashed the
key already, or the compiled FIPS 180-4 code of that module when libcrypto cannot be used
(:attr:`FrameSigner.sha256_backend` says which). With ``hashlib`` and a Python loop per frame,
signing cost the plant link a quarter of its lockstep rate, almost all of it the Python
around the hash; with the numba hash, sign + verify of a plant datagram and of an actuator
frame took 18.5 us of CPU per step (the minimum over repeats), with OpenSSL's 8.7 us
(``benchmarks/bench_lockstep.py --signed``). The signer's whole state (key midstate, scratch,
the CRC patches, the timestamp, the last stream's replay mark, the check's table) is one byte
array, so each call passes the datagram and that array only (numba's handling costs a few
hundred ns per array argument, the hash of a frame about as much). The replay rule of the
plant link's case -- the same single stream as the last datagram, in order and newer -- is
decided in the compiled check; any other case (a new stream, several streams, a replay, a bad
frame) in Python, on what the check left in the state.

Imports: numba, numpy, fastcrc (pymavlink's X.25 as the fallback, through ``wire``);
libcrypto through ctypes and llvmlite, when a signer is made.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

import numba as nb
import numpy as np

from autopilot.protocol import wire as fp
from autopilot.protocol.sha256 import (
    DIGEST_LEN,
    KEYED_STATE_LEN,
    keyed_sha256,
    select_keyed_sha256,
)
from autopilot.protocol.signing import (
    TIMESTAMP_MAX,
    SigningKeyError,
    TimestampStore,
    load_signing_key,
    unix_to_signing_timestamp,
)

__all__ = ["FrameSigner", "FrameVerdict", "frame_signer_from_file"]

_NEW_STREAM_WINDOW = 6000 * 1000  # 60 s in 10 us: pymavlink's check_signature
_SIGNED = fp.IFLAG_SIGNED
_MIN_SIGNED_FRAME = fp.HEADER_LEN_V2 + fp.CRC_LEN + fp.SIGNATURE_LEN
_MAX_FRAMES = 65_536 // _MIN_SIGNED_FRAME + 1  # signed frames in the largest UDP datagram
# verdicts of _check_frames
_OK, _UNSIGNED, _MALFORMED, _BAD_SIGNATURE = 0, 1, 2, 3


def _signed_size(n: int) -> int:
    """The most bytes signing a datagram of ``n`` bytes can give (a signature block per
    12-byte frame at most)."""
    return n + fp.SIGNATURE_LEN * (n // (fp.HEADER_LEN_V2 + fp.CRC_LEN) + 1)


_MAX_FRAME = fp.HEADER_LEN_V2 + 255 + fp.CRC_LEN + fp.SIGNATURE_LEN  # the longest frame
_N_DELTAS = fp.HEADER_LEN_V2 + 255 + fp.CRC_LEN + 1  # _flag_deltas' length

# The signer's state: ONE uint8 array, the only argument of the kernels besides the datagram
# (and the output buffer of _sign_frames), because every array argument costs the call from
# Python a few hundred ns of numba's argument handling, several times the hash of a frame.
# Regions (byte offsets):
_KEYED_AT = 0  # the key's state of keyed_sha256
_SCRATCH_AT = _KEYED_AT + KEYED_STATE_LEN  # keyed_sha256's scratch
_DIGEST_AT = _SCRATCH_AT + KEYED_STATE_LEN  # a digest
_FRAME_AT = _DIGEST_AT + DIGEST_LEN  # a copy of the frame being checked (the hash reads a
_DELTAS_AT = _FRAME_AT + _MAX_FRAME  # pointer, ``bytes`` have none); _flag_deltas as uint16
_VARS_AT = (_DELTAS_AT + 2 * _N_DELTAS + 7) // 8 * 8  # int64 variables (_V_*), aligned
_N_VARS = 16
_TABLE_AT = _VARS_AT + 8 * _N_VARS  # int64 [2, _MAX_FRAMES]: each checked frame's stream, ts
_STATE_LEN = _TABLE_AT + 16 * _MAX_FRAMES
# the int64 variables: the next outgoing timestamp, the link id, the *hot* stream (the last
# single-stream datagram's, -1: none) and its last timestamp, then what _check_frames found
# (for the general path in Python: verdict, frames checked, mixed, stream, first and last
# timestamp, ordered; see _check_frames)
_V_TS, _V_LINK, _V_HOT, _V_HOT_TS = 0, 1, 2, 3
_V_VERDICT, _V_FRAMES, _V_MIXED, _V_STREAM, _V_FIRST, _V_LAST, _V_ORDERED = 4, 5, 6, 7, 8, 9, 10
# the outgoing timestamp at which the reservation in the store is half used (persist due)
_V_PERSIST = 11


@nb.njit(cache=True)
def _flag_deltas():
    """What setting incompat_flags bit 0 does to the CRC of an unsigned frame, by frame
    length (index: the frame's bytes, 12 .. 267). The CRC (MCRF4XX) is affine in its input,
    crc(a ^ d) = crc(a) ^ crc0(d) with crc0 the CRC from 0, so the change is crc0 of the one
    bit followed by the rest of the CRC's input (header after the magic byte, payload,
    CRC_EXTRA) as zeros -- the same for every message, CRC_EXTRA included."""
    table = np.zeros(_N_DELTAS, dtype=np.int64)
    for frame_len in range(fp.HEADER_LEN_V2 + fp.CRC_LEN, len(table)):
        crc = 0
        for i in range(frame_len - 2):  # the CRC covers bytes 1 .. len - 3 and CRC_EXTRA
            b = 1 if i == 1 else 0
            tmp = (b ^ (crc & 0xFF)) & 0xFF
            tmp = (tmp ^ (tmp << 4)) & 0xFF
            crc = ((crc >> 8) ^ (tmp << 8) ^ (tmp << 3) ^ (tmp >> 4)) & 0xFFFF
        table[frame_len] = crc
    return table


@nb.njit(cache=True)
def _sign_frames(buf, st, out):
    """Sign ``buf`` (bytes) into ``out`` (uint8, at least :func:`_signed_size` bytes) with
    the signer state ``st`` (see :meth:`FrameSigner.sign`); returns the length written, or
    its bitwise complement (``~length``, negative) when the timestamp has reached the
    persisting mark ``_V_PERSIST`` (so that the caller needs no second look at the state).
    The timestamp and the link id are ``st``'s variables; the timestamp moves on by one per
    frame signed."""
    v = st[_VARS_AT:_TABLE_AT].view(np.int64)
    ts = v[_V_TS]
    link = v[_V_LINK]
    keyed = st[_KEYED_AT:_SCRATCH_AT]
    scratch = st[_SCRATCH_AT:_DIGEST_AT]
    digest = st[_DIGEST_AT:_FRAME_AT]
    n = len(buf)
    i = 0
    o = 0
    while i < n:
        if buf[i] != 0xFD or n - i < 12:
            end = n  # not a MAVLink 2 frame: the rest is copied as it is
        else:
            flags = buf[i + 2]
            end = i + 12 + buf[i + 1]
            if flags == 0 and end <= n:
                crc_at = end - 2
                d = _DELTAS_AT + 2 * (end - i)
                crc = (np.int64(buf[crc_at]) | (np.int64(buf[crc_at + 1]) << 8)) \
                    ^ (np.int64(st[d]) | (np.int64(st[d + 1]) << 8))
                first = o
                for j in range(i, crc_at):
                    out[o] = buf[j]
                    o += 1
                out[first + 2] = 1  # incompat_flags: signed
                out[o] = crc & 0xFF
                out[o + 1] = crc >> 8
                out[o + 2] = link
                for j in range(6):
                    out[o + 3 + j] = (ts >> (8 * j)) & 0xFF
                o += 9
                # SHA-256(key + frame + link + ts)
                keyed_sha256(keyed.ctypes, out[first:o].ctypes, o - first, digest.ctypes,
                             scratch.ctypes)
                for j in range(6):
                    out[o + j] = digest[j]
                o += 6
                if ts < 0xFFFFFFFFFFFF:  # TIMESTAMP_MAX: the wire's 48 bits
                    ts += 1
                i = end
                continue
            end = min(n, end + (13 if flags & 1 else 0))  # signed already, or cut: as it is
        for j in range(i, end):
            out[o] = buf[j]
            o += 1
        i = end
    v[_V_TS] = ts
    return ~o if ts >= v[_V_PERSIST] else o


@nb.njit(cache=True)
def _check_frames(buf, st):
    """Check the signature of every frame of ``buf`` (bytes) with the signer state ``st``;
    True when the datagram is accepted here: every frame signed with the key, all of the hot
    stream, in order and newer than its last (that stream and the outgoing timestamp then
    move on). False: the general path decides (:meth:`FrameSigner._verify_general`), from
    what this wrote to ``st``'s variables -- verdict, frames checked, mixed, stream, first
    and last timestamp, ordered -- and table.

    A verdict other than ``_OK`` is about frame number ``frames checked``; the frames before
    it are signed with the key. Frame ``j``'s stream (link id << 16 | system << 8 |
    component) and timestamp go to the table's rows 0 and 1. ``mixed``: the checked frames
    are of more than one stream (the table says which); otherwise ``stream`` is theirs, and
    ``ordered`` the number of leading frames whose timestamps increase."""
    v = st[_VARS_AT:_TABLE_AT].view(np.int64)
    table = st[_TABLE_AT:].view(np.int64)
    keyed = st[_KEYED_AT:_SCRATCH_AT]
    scratch = st[_SCRATCH_AT:_DIGEST_AT]
    digest = st[_DIGEST_AT:_FRAME_AT]
    frame = st[_FRAME_AT:_DELTAS_AT]
    n = len(buf)
    i = 0
    k = 0
    mixed = 0
    ordered = 0
    stream = -1
    first = last = np.int64(-1)
    verdict = _OK
    while i < n:
        if buf[i] != 0xFD or n - i < 12 or not buf[i + 2] & 1:
            verdict = _UNSIGNED
            break
        end = i + 25 + buf[i + 1]
        if end > n:
            verdict = _MALFORMED
            break
        m = end - 6 - i
        for j in range(m):  # a copy: ``buf`` is ``bytes``, the hash reads a pointer
            frame[j] = buf[i + j]
        keyed_sha256(keyed.ctypes, frame.ctypes, m, digest.ctypes, scratch.ctypes)
        good = True
        for j in range(6):
            if digest[j] != buf[end - 6 + j]:
                good = False
        if not good:
            verdict = _BAD_SIGNATURE
            break
        s = (np.int64(buf[end - 13]) << 16) | (np.int64(buf[i + 5]) << 8) | buf[i + 6]
        t = np.int64(0)
        for j in range(6):
            t |= np.int64(buf[end - 12 + j]) << (8 * j)
        table[k] = s
        table[_MAX_FRAMES + k] = t
        if k == 0:
            stream, first, ordered = s, t, 1
        elif s != stream:
            mixed = 1
        elif ordered == k and t > last:
            ordered += 1
        last = t
        k += 1
        i = end
    if (verdict == _OK and k > 0 and mixed == 0 and ordered == k and stream == v[_V_HOT]
            and first > v[_V_HOT_TS]):
        v[_V_HOT_TS] = last
        if last > v[_V_TS]:
            v[_V_TS] = last
        return True
    v[_V_VERDICT] = verdict
    v[_V_FRAMES] = k
    v[_V_MIXED] = mixed
    v[_V_STREAM] = stream
    v[_V_FIRST] = first
    v[_V_LAST] = last
    v[_V_ORDERED] = ordered
    return False


@dataclass
class FrameVerdict:
    """Counts of :meth:`FrameSigner.verify` (mutable; one per signer)."""

    accepted: int = 0
    """Datagrams whose every frame was signed with the key and new."""
    unsigned: int = 0
    """Datagrams dropped: a frame without a signature (or not MAVLink 2)."""
    bad_signature: int = 0
    """Datagrams dropped: a frame signed, but not with the key."""
    replay: int = 0
    """Datagrams dropped: a frame whose timestamp is not newer than its stream's last."""
    malformed: int = 0
    """Datagrams dropped: not a sequence of whole frames."""

    @property
    def rejected(self) -> int:
        return self.unsigned + self.bad_signature + self.replay + self.malformed


class FrameSigner:
    """Signs and verifies datagrams of raw MAVLink 2 frames with one key (see the module
    docstring). Sans-IO: clocks are arguments."""

    def __init__(self, key: bytes, link_id: int = 0, store: TimestampStore | None = None,
                 now_unix_s: float = 0.0) -> None:
        if not isinstance(key, bytes) or len(key) != 32:
            raise SigningKeyError("a signing key is 32 bytes")
        if not 0 <= link_id <= 255:
            raise ValueError("link_id must be 0..255")
        hasher = select_keyed_sha256()  # before the kernels are linked (see sha256)
        self.sha256_backend = hasher.backend
        """Which SHA-256 signs and checks (``openssl`` or ``numba``)."""
        st = self._st = np.zeros(_STATE_LEN, dtype=np.uint8)
        st[_KEYED_AT:_SCRATCH_AT] = hasher.key_state(key)
        st[_DELTAS_AT:_DELTAS_AT + 2 * _N_DELTAS] = \
            _flag_deltas().astype("<u2").view(np.uint8)
        self._vars = st[_VARS_AT:_TABLE_AT].view(np.int64)  # the kernels' variables (_V_*)
        self._table = st[_TABLE_AT:].view(np.int64).reshape(2, _MAX_FRAMES)
        self._vars[_V_LINK] = link_id
        self._vars[_V_HOT] = -1
        self.store = store
        """Where the timestamp is persisted (None: memory only)."""
        self.timestamp = max(unix_to_signing_timestamp(now_unix_s),
                             store.load() if store is not None else 0)
        self.counters = FrameVerdict()
        self._clock = unix_to_signing_timestamp(now_unix_s)  # the last clock reading [10 us]
        # link id << 16 | system << 8 | component -> last timestamp, of every stream but the
        # hot one (_V_HOT), whose entry here may be behind (_V_HOT_TS is its last)
        self._streams: dict[int, int] = {}
        self._out = np.empty(_signed_size(1024), dtype=np.uint8)  # _sign_frames' output
        self._out_view = self._out.data
        self._fits = 1024  # the longest datagram _out holds signed
        # the persisting mark: 0 (due at once) with a store, above any timestamp without
        self._vars[_V_PERSIST] = 0 if store is not None else TIMESTAMP_MAX + 1
        self._persist()
        # Load the compiled kernels now (numba's first use in a process can take seconds
        # under load), so that the first sample of a link is not late: a signed empty frame,
        # on a copy of the state (nothing recorded, the timestamp unused).
        dummy = bytes((fp.MAGIC_V2,)) + bytes(fp.HEADER_LEN_V2 - 1 + fp.CRC_LEN)
        scratch_state = st.copy()
        n = _sign_frames(dummy, scratch_state, self._out)
        _check_frames(self._out[:n].tobytes(), scratch_state)

    @property
    def timestamp(self) -> int:
        """The next outgoing timestamp [10 us since 2015-01-01 UTC]."""
        return int(self._vars[_V_TS])

    @timestamp.setter
    def timestamp(self, value: int) -> None:
        self._vars[_V_TS] = value

    def advance(self, now_unix_s: float) -> None:
        """Move the timestamp up to the clock (never back) and persist it when due."""
        self._clock = max(self._clock, unix_to_signing_timestamp(now_unix_s))
        if self._clock > self.timestamp:
            self.timestamp = self._clock
        self._persist()

    def _persist(self) -> None:
        st = self.store
        if st is not None and st.note(self.timestamp):
            self._vars[_V_PERSIST] = st.reserved - st.reserve // 2

    # --- output -----------------------------------------------------------------------------
    def sign(self, datagram: bytes) -> bytes:
        """``datagram`` with every unsigned MAVLink 2 frame signed (signed frames, MAVLink 1
        frames and anything that is not a whole frame are copied as they are). One compiled
        call (:func:`_sign_frames`): the signed flag changes the CRC by a constant of the
        frame length, so the CRC is patched, not redone; the hash is
        :data:`autopilot.protocol.sha256.keyed_sha256`."""
        if type(datagram) is not bytes:
            datagram = bytes(datagram)  # one compiled specialisation
        if len(datagram) > self._fits:
            self._fits = len(datagram)
            self._out = np.empty(_signed_size(self._fits), dtype=np.uint8)
            self._out_view = self._out.data
        n = _sign_frames(datagram, self._st, self._out)
        if n < 0:  # the reservation is half used: persist it (one file write per ~30 s)
            n = ~n
            self._persist()
        return self._out_view[:n].tobytes()

    # --- input ------------------------------------------------------------------------------
    def verify(self, datagram: bytes) -> bool:
        """True when every frame of ``datagram`` is signed with the key and newer than the
        last of its stream (the streams then move on); False (counted by the reason of the
        first frame that fails) otherwise, and nothing is recorded.

        The plant link's case -- one stream, the same as the last datagram's, in order and
        newer -- is decided inside the compiled call; anything else by
        :meth:`_verify_general`, on what that call found."""
        if type(datagram) is not bytes:
            datagram = bytes(datagram)  # one compiled specialisation
        if _check_frames(datagram, self._st):
            self.counters.accepted += 1
            return True
        return self._verify_general()

    def _verify_general(self) -> bool:
        """:meth:`verify` of the datagram :func:`_check_frames` has just looked at and not
        accepted by itself (a new stream, several streams, a replay, a bad frame)."""
        c = self.counters
        v = self._vars
        verdict, n, mixed, stream, first, last, ordered = v[_V_VERDICT:_V_ORDERED + 1].tolist()
        streams = self._streams
        hot = int(v[_V_HOT])
        if hot >= 0:
            streams[hot] = int(v[_V_HOT_TS])  # the hot stream's last, for the rules below
        seen: dict[int, int] | None = {}
        if n and mixed:
            seen = self._replay_check(n)
        elif n:  # one stream: its frames in order, newer than its last
            known = streams.get(stream)
            if ordered == n and (first + _NEW_STREAM_WINDOW >= self._clock if known is None
                                 else first > known):
                seen = {stream: last}
            else:
                seen = None
        if seen is None:
            c.replay += 1
            return False
        if verdict != _OK:
            if verdict == _UNSIGNED:
                c.unsigned += 1
            elif verdict == _BAD_SIGNATURE:
                c.bad_signature += 1
            else:
                c.malformed += 1
            return False
        if not n:
            c.malformed += 1
            return False
        streams.update(seen)
        if not mixed:
            hot = stream  # the next datagram of this stream is checked in the compiled call
        if hot >= 0:
            v[_V_HOT] = hot
            v[_V_HOT_TS] = streams[hot]
        newest = max(seen.values())
        if newest > self.timestamp:
            self.timestamp = newest
        c.accepted += 1
        return True

    def _replay_check(self, n: int) -> dict[int, int] | None:
        """The newest timestamp of each stream among the first ``n`` frames of the last
        :func:`_check_frames` table; None when one of them is a replay."""
        seen: dict[int, int] = {}
        streams = self._streams
        for stream, ts in zip(*self._table[:, :n].tolist(), strict=True):
            last = seen.get(stream)
            if last is None:
                last = streams.get(stream)
                if last is None and ts + _NEW_STREAM_WINDOW < self._clock:
                    return None
            if last is not None and ts <= last:
                return None
            seen[stream] = ts
        return seen


def frame_signer_from_file(key_path: str | os.PathLike[str], role: str,
                           now_unix_s: float) -> FrameSigner:
    """The plant-link signer of the key file ``key_path`` (a passphrase or 64 hex digits,
    :func:`autopilot.protocol.signing.load_signing_key`); its timestamp is kept beside the key
    in ``FILE.ROLE.timestamp`` (``role``: ``sitl``, ``autopilot-plant``), one file per end so
    that two processes keyed from one file never overwrite each other's reservation."""
    store = TimestampStore(Path(f"{os.fspath(key_path)}.{role}.timestamp"))
    return FrameSigner(load_signing_key(key_path), store=store, now_unix_s=now_unix_s)
