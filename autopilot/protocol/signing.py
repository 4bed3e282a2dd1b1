"""MAVLink 2 message signing of one link, sans-IO (keys, timestamps, the acceptance rule).

Spec: https://mavlink.io/en/guide/message_signing.html. The signature itself -- the 13-byte
block (link id, 48-bit timestamp, first 6 bytes of SHA-256(secret_key + header + payload +
CRC + link id + timestamp)), the per-stream replay check and the outgoing timestamp -- is
pymavlink's own implementation (``MAVLink_message.sign_packet``, ``MAVLink.check_signature``
and ``MAVLink.decode`` of the generated dialect); this module only configures it and adds what
pymavlink leaves to the application:

- **Keys** (:func:`load_signing_key`): a key FILE holds a passphrase, and the secret key is
  SHA-256 of its UTF-8 bytes -- MAVProxy's ``signing setup PASSPHRASE`` / ``signing key
  PASSPHRASE`` convention (``SigningModule.passphrase_to_key`` in
  ``MAVProxy/modules/mavproxy_signing.py``: ``hashlib.sha256(passphrase.encode('ascii'))``,
  identical for every passphrase MAVProxy accepts; its command line splits on white space, so
  the passphrase is the file's text without surrounding white space or the final newline). A
  file holding exactly 64 hex digits is those 32 bytes instead.
- **Timestamps** (:class:`TimestampStore`): 10 us units since 1 Jan 2015 00:00 UTC, never
  going backwards, persisted beside the key (``FILE.timestamp``) as a *reservation*: the file
  always holds a value above every timestamp already used, so a restart -- even after
  ``kill -9`` -- continues above it. It is rewritten only when the link's timestamp comes
  within half a reservation (30 s by default) of it: at most about once per 30 s of clock.
- **The acceptance rule** (:class:`LinkSigner`), PX4's: once keyed, an incoming message acts
  only when signed with the key and newer than the last one of its stream (link id, system,
  component); unsigned HEARTBEAT and RADIO_STATUS are let through. Everything else is dropped,
  never decoded for use, counted by reason (:class:`SigningCounters`) and summarised by a
  rate-limited STATUSTEXT text (:meth:`LinkSigner.statustext`). Every message sent through a
  configured encoder is signed.
- **Re-keying** (:func:`decide_setup_signing`): SETUP_SIGNING changes the key only when it
  arrives signed with the current one.

One deliberate difference from calling pymavlink's ``decode`` alone: pymavlink records a
stream's timestamp *before* it compares the signature, so one forged frame with a large
timestamp would make every later genuine frame of that stream look like a replay. The
signature is therefore checked here first (the same SHA-256 formula) and only frames that
carry a good one reach pymavlink's timestamp check.

Imports: pymavlink and the standard library only (no other module of this project).
"""

from __future__ import annotations

import hashlib
import math
import os
import string
from dataclasses import dataclass, fields
from enum import StrEnum
from pathlib import Path
from typing import Any

from pymavlink.dialects.v20 import ardupilotmega as mav

SIGNING_EPOCH_UNIX_S = 1_420_070_400
"""1 Jan 2015 00:00:00 UTC as a Unix time [s]: the origin of signing timestamps."""
TIMESTAMP_UNITS_PER_S = 100_000
"""Signing timestamps count 10 us units."""
TIMESTAMP_MAX = 2**48 - 1
"""The wire carries 48 bits of timestamp."""
KEY_LEN = 32
"""Secret key length [bytes]."""
SIGNATURE_BLOCK_LEN = mav.MAVLINK_SIGNATURE_BLOCK_LEN
"""Link id (1) + timestamp (6) + signature (6) appended to a signed frame [bytes]."""
UNSIGNED_ALLOWED_MSGIDS = frozenset({mav.MAVLINK_MSG_ID_HEARTBEAT,
                                     mav.MAVLINK_MSG_ID_RADIO_STATUS})
"""Messages accepted unsigned on a keyed link (PX4's ``accept_unsigned``: HEARTBEAT and
RADIO_STATUS, so that a ground station without the key still sees the vehicle and radios
still report)."""
_HEX = frozenset(string.hexdigits)
_PYMAVLINK_REFUSED = "Invalid signature"  # MAVError text of pymavlink's decode


class SigningKeyError(ValueError):
    """A key or timestamp file that cannot be used (the message says which and why)."""


# === keys ===================================================================================
def passphrase_to_key(passphrase: str) -> bytes:
    """The 32-byte secret key of ``passphrase``: SHA-256 of its UTF-8 bytes (MAVProxy)."""
    return hashlib.sha256(passphrase.encode("utf-8")).digest()


def parse_signing_key(text: str, source: str = "signing key") -> bytes:
    """The secret key written as ``text``: 64 hex digits are the key itself, anything else is
    a passphrase (surrounding white space and the final newline are not part of it)."""
    s = text.strip()
    if not s:
        raise SigningKeyError(f"{source}: empty (write a passphrase or 64 hex digits)")
    if len(s) == 2 * KEY_LEN and _HEX.issuperset(s):
        return bytes.fromhex(s)
    return passphrase_to_key(s)


def load_signing_key(path: str | os.PathLike[str]) -> bytes:
    """The secret key held by the key file ``path`` (see :func:`parse_signing_key`)."""
    p = Path(path)
    try:
        raw = p.read_bytes()
    except OSError as e:
        raise SigningKeyError(f"signing key file {p}: cannot read it ({e.strerror or e})") from None
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError:
        raise SigningKeyError(f"signing key file {p}: not UTF-8 text") from None
    return parse_signing_key(text, f"signing key file {p}")


def save_signing_key(path: str | os.PathLike[str], key: bytes) -> None:
    """Write ``key`` to ``path`` as 64 hex digits (owner-only permissions, atomic replace)."""
    _check_key(key)
    _write_atomic(Path(path), key.hex() + "\n")


def _check_key(key: bytes) -> None:
    if not isinstance(key, bytes) or len(key) != KEY_LEN:
        raise SigningKeyError(f"a signing key is {KEY_LEN} bytes")


def _write_atomic(path: Path, text: str) -> None:
    tmp = path.with_name(path.name + ".tmp")
    fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
    with os.fdopen(fd, "w", encoding="ascii") as f:
        f.write(text)
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)  # readers see the old or the new file, never half of one


# === timestamps =============================================================================
def unix_to_signing_timestamp(unix_s: float) -> int:
    """Signing timestamp [10 us since 2015-01-01 UTC] of the Unix time ``unix_s`` [s]
    (clamped to the 48-bit wire range; a clock before 2015 gives 0)."""
    if not math.isfinite(unix_s):
        return 0
    ts = int((unix_s - SIGNING_EPOCH_UNIX_S) * TIMESTAMP_UNITS_PER_S)
    return min(max(ts, 0), TIMESTAMP_MAX)


def timestamp_path_for(key_path: str | os.PathLike[str]) -> Path:
    """Where the timestamp of the key file ``key_path`` is kept: ``FILE.timestamp``."""
    p = Path(key_path)
    return p.with_name(p.name + ".timestamp")


class TimestampStore:
    """The persisted high-water mark of one key's signing timestamp.

    The file holds one decimal integer, a *reservation*: every timestamp handed out so far is
    below it. :meth:`note` rewrites it to ``timestamp + reserve`` only once the link's
    timestamp has used half of the present reservation, to ``reserve`` above the old
    reservation (it is already above the timestamp), so writes are rare (the first after
    ``reserve/2`` of clock, then once per ``reserve``: 60 s by default;
    tests/test_signing_links.py counts them) and a crash loses nothing: the next start begins
    at the reservation, which is above anything sent before.
    """

    def __init__(self, path: str | os.PathLike[str], reserve_s: float = 60.0) -> None:
        if not (math.isfinite(reserve_s) and reserve_s > 0.0):
            raise ValueError("reserve_s must be a positive number of seconds")
        self.path = Path(path)
        """The timestamp file."""
        self.reserve = int(reserve_s * TIMESTAMP_UNITS_PER_S)
        """How far above the present timestamp each write reserves [10 us]."""
        self.reserved = 0
        """The value in the file (0: none yet) [10 us]."""
        self.writes = 0
        """Files written by this store."""

    def load(self) -> int:
        """The stored reservation (0 when there is no file yet)."""
        try:
            text = self.path.read_text(encoding="ascii")
        except FileNotFoundError:
            return 0
        except (OSError, UnicodeDecodeError) as e:
            raise SigningKeyError(f"signing timestamp file {self.path}: cannot read it ({e})"
                                  ) from None
        try:
            value = int(text.strip())
        except ValueError:
            raise SigningKeyError(
                f"signing timestamp file {self.path}: not an integer; delete it to restart "
                "from the clock (ground stations may then see replays until it passes)"
            ) from None
        if not 0 <= value <= TIMESTAMP_MAX:
            raise SigningKeyError(f"signing timestamp file {self.path}: {value} out of range")
        self.reserved = max(self.reserved, value)
        return value

    def note(self, timestamp: int) -> bool:
        """The link's timestamp is now ``timestamp``: extend the reservation if it is half
        used. True when the file was written."""
        if timestamp < self.reserved - self.reserve // 2:
            return False
        self.reserved = min(max(timestamp, self.reserved) + self.reserve, TIMESTAMP_MAX)
        _write_atomic(self.path, f"{self.reserved}\n")
        self.writes += 1
        return True


# === the acceptance rule ====================================================================
class Verdict(StrEnum):
    """What the signing rule made of one incoming frame."""

    OFF = "off"  # no key: signing is not enforced, the frame is decoded as it is
    SIGNED = "signed"  # signed with the key, newer than its stream's last: acts
    UNSIGNED_ALLOWED = "unsigned_allowed"  # HEARTBEAT / RADIO_STATUS without a good signature
    UNSIGNED = "unsigned"  # dropped: no signature
    BAD_SIGNATURE = "bad_signature"  # dropped: signed, but not with the key
    REPLAY = "replay"  # dropped: good signature, timestamp not newer than the stream's last

    @property
    def accepted(self) -> bool:
        """True when the frame may act."""
        return self in (Verdict.OFF, Verdict.SIGNED, Verdict.UNSIGNED_ALLOWED)


@dataclass
class SigningCounters:
    """Incoming frames by verdict on one signer (mutable; one instance per signer)."""

    signed: int = 0
    """Accepted: signed with the key."""
    unsigned_allowed: int = 0
    """Accepted without a good signature (HEARTBEAT, RADIO_STATUS)."""
    unsigned: int = 0
    """Dropped: unsigned."""
    bad_signature: int = 0
    """Dropped: wrongly signed."""
    replay: int = 0
    """Dropped: replayed or stale timestamp."""

    @property
    def rejected(self) -> int:
        """Frames dropped by the signing rule."""
        return self.unsigned + self.bad_signature + self.replay

    def as_dict(self) -> dict[str, int]:
        return {f.name: getattr(self, f.name) for f in fields(self)}


@dataclass(frozen=True)
class SigningPolicy:
    """How a keyed link treats what it receives and reports."""

    unsigned_allowed_msgids: frozenset[int] = UNSIGNED_ALLOWED_MSGIDS
    """Message ids accepted without a good signature."""
    statustext_interval_s: float = 5.0
    """At most one rejection summary per this much of the caller's clock [s]."""
    link_id: int = 0
    """Link id written into outgoing signatures (0..255)."""

    def validate(self) -> SigningPolicy:
        if not (math.isfinite(self.statustext_interval_s) and self.statustext_interval_s >= 0):
            raise ValueError("statustext_interval_s must be a non-negative number")
        if not 0 <= self.link_id <= 255:
            raise ValueError("link_id must be 0..255")
        return self


class LinkSigner:
    """The signing state of one link: one pymavlink ``MAVLinkSigning`` shared by the link's
    decoder and all its encoders (so outgoing timestamps are one increasing sequence and a
    newer incoming timestamp moves them on, as the spec asks), plus the counters.

    Sans-IO: clocks are arguments. ``key=None`` leaves the link unsigned (the default)."""

    def __init__(self, key: bytes | None = None, policy: SigningPolicy | None = None,
                 store: TimestampStore | None = None, now_unix_s: float = 0.0) -> None:
        self.policy = (policy if policy is not None else SigningPolicy()).validate()
        self.store = store
        """Where the timestamp is persisted (None: memory only)."""
        self.counters = SigningCounters()
        self._state = mav.MAVLinkSigning()
        self._state.link_id = self.policy.link_id
        self._state.timestamp = max(unix_to_signing_timestamp(now_unix_s),
                                    store.load() if store is not None else 0)
        self._reported = SigningCounters()
        self._next_text_s = -math.inf
        self._plain: dict[type, Any] = {}  # keyless decoders, by dialect class
        self.set_key(key)

    # --- configuration ----------------------------------------------------------------------
    @property
    def keyed(self) -> bool:
        """True when signing is enforced."""
        return self._state.secret_key is not None

    @property
    def timestamp(self) -> int:
        """The next outgoing signing timestamp [10 us since 2015-01-01 UTC]."""
        return int(self._state.timestamp)

    def set_key(self, key: bytes | None, initial_timestamp: int = 0) -> None:
        """Use ``key`` from now on (None: stop signing); the timestamp never goes back."""
        if key is not None:
            _check_key(key)
        st = self._state
        st.secret_key = key
        st.sign_outgoing = key is not None
        st.allow_unsigned_callback = self._allow_unsigned if key is not None else None
        st.timestamp = max(st.timestamp, min(max(int(initial_timestamp), 0), TIMESTAMP_MAX))
        self._persist()

    def configure(self, link: Any) -> None:
        """Make the pymavlink ``MAVLink`` instance ``link`` sign and check with this signer
        (its decoder or any of its encoders; the signing state is shared, not copied)."""
        link.signing = self._state

    def advance(self, now_unix_s: float) -> None:
        """Move the outgoing timestamp up to the clock ``now_unix_s`` [s] (never back) and
        persist it when due. Call it from the link's periodic tick."""
        st = self._state
        st.timestamp = max(st.timestamp, unix_to_signing_timestamp(now_unix_s))
        self._persist()

    def _persist(self) -> None:
        if self.store is not None and self.keyed:
            self.store.note(int(self._state.timestamp))

    def _allow_unsigned(self, _link: Any, msgid: int) -> bool:
        return msgid in self.policy.unsigned_allowed_msgids

    # --- input ------------------------------------------------------------------------------
    def decode(self, frame: bytes | bytearray, decoder: Any) -> tuple[Any | None, Verdict]:
        """(message or None, verdict) of one CRC-checked MAVLink frame.

        ``decoder`` is a pymavlink ``MAVLink`` instance configured by :meth:`configure`. A
        dropped frame returns None and is counted; a frame pymavlink cannot decode for other
        reasons raises its ``MAVError`` as ``decode`` does (the caller counts those)."""
        buf = bytearray(frame)
        if not self.keyed:
            return decoder.decode(buf), Verdict.OFF
        msgid, signed = _frame_id(buf)
        allowed = msgid in self.policy.unsigned_allowed_msgids
        c = self.counters
        if not signed:
            if not allowed:
                c.unsigned += 1
                return None, Verdict.UNSIGNED
            c.unsigned_allowed += 1
            return decoder.decode(buf), Verdict.UNSIGNED_ALLOWED
        if not self._signature_matches(buf):
            if not allowed:
                c.bad_signature += 1
                return None, Verdict.BAD_SIGNATURE
            # let through as pymavlink and the C library do (the callback decides), but
            # decoded without the key: the forged timestamp must not reach the stream table
            c.unsigned_allowed += 1
            return self._unkeyed(decoder).decode(buf), Verdict.UNSIGNED_ALLOWED
        try:
            msg = decoder.decode(buf)  # pymavlink: the stream timestamp (replay) check
        except Exception as e:  # noqa: BLE001 - the dialect's MAVError (any dialect)
            if str(e) != _PYMAVLINK_REFUSED:
                raise
            c.replay += 1
            return None, Verdict.REPLAY
        if getattr(msg, "_signed", False):
            c.signed += 1
            return msg, Verdict.SIGNED
        c.unsigned_allowed += 1  # an allowed id whose timestamp was old: let through unsigned
        return msg, Verdict.UNSIGNED_ALLOWED

    def _unkeyed(self, decoder: Any) -> Any:
        cls = type(decoder)
        plain = self._plain.get(cls)
        if plain is None:
            plain = self._plain[cls] = cls(None, 0, 0)
        return plain

    def _signature_matches(self, buf: bytearray) -> bool:
        # the formula of pymavlink's MAVLink.check_signature, without its stream bookkeeping
        key = self._state.secret_key
        assert key is not None
        h = hashlib.sha256(key)
        h.update(buf[:-6])
        return h.digest()[:6] == bytes(buf[-6:])

    # --- reporting --------------------------------------------------------------------------
    def statustext(self, now_s: float) -> str | None:
        """A summary of the frames dropped since the last summary, at most once per
        ``policy.statustext_interval_s`` of the caller's clock ``now_s`` [s]; None when nothing
        new was dropped or the last summary is too recent. The caller sends it."""
        c, r = self.counters, self._reported
        if c.rejected == r.rejected or now_s < self._next_text_s:
            return None
        text = (f"signing: dropped {c.unsigned - r.unsigned} unsigned, "
                f"{c.bad_signature - r.bad_signature} bad sig, "
                f"{c.replay - r.replay} replay")
        self._reported = SigningCounters(**c.as_dict())
        self._next_text_s = now_s + self.policy.statustext_interval_s
        return text


def _frame_id(buf: bytearray) -> tuple[int, bool]:
    """(message id, signed?) of a MAVLink frame (MAVLink 1 frames are never signed)."""
    if buf and buf[0] == mav.PROTOCOL_MARKER_V2 and len(buf) >= mav.HEADER_LEN_V2:
        return buf[7] | (buf[8] << 8) | (buf[9] << 16), bool(buf[2] & mav.MAVLINK_IFLAG_SIGNED)
    return (buf[5] if len(buf) > 5 else -1), False


# === SETUP_SIGNING ==========================================================================
@dataclass(frozen=True)
class SetupSigningDecision:
    """What to do with one SETUP_SIGNING."""

    accepted: bool
    """True: apply ``key`` and ``initial_timestamp`` (:meth:`LinkSigner.set_key`)."""
    reason: str
    """Why (for a STATUSTEXT); never empty."""
    key: bytes | None = None
    """The new key; None with ``accepted`` means signing is switched off (all-zero key,
    MAVProxy's ``signing remove``)."""
    initial_timestamp: int = 0
    """The sender's timestamp; the link's never goes back below its own."""


def decide_setup_signing(msg: Any, verdict: Verdict, sysid: int, compid: int
                         ) -> SetupSigningDecision:
    """Whether the decoded SETUP_SIGNING ``msg`` (``verdict`` from :meth:`LinkSigner.decode`)
    may change the key of the system ``sysid``/``compid``: only when signing is on and the
    message arrived signed with the present key (:attr:`Verdict.SIGNED`). With signing off
    it is refused too: a key is enabled with ``--signing-key``, never by an unsigned
    message that anyone on the network could send."""
    try:
        target_system = int(msg.target_system)
        target_component = int(msg.target_component)
        key = bytes(int(b) for b in msg.secret_key)
        initial = int(msg.initial_timestamp)
    except (AttributeError, TypeError, ValueError):
        return SetupSigningDecision(False, "SETUP_SIGNING: malformed message")
    if target_system != sysid or target_component not in (0, compid):
        return SetupSigningDecision(False, f"SETUP_SIGNING: addressed to {target_system}/"
                                           f"{target_component}, not to {sysid}/{compid}")
    if verdict == Verdict.OFF:
        return SetupSigningDecision(False, "SETUP_SIGNING refused: signing is off (start "
                                           "the autopilot with --signing-key FILE)")
    if verdict != Verdict.SIGNED:
        return SetupSigningDecision(False, "SETUP_SIGNING refused: it must be signed with "
                                           f"the current key ({verdict.value})")
    if len(key) != KEY_LEN:
        return SetupSigningDecision(False, f"SETUP_SIGNING: key of {len(key)} bytes")
    initial = min(max(initial, 0), TIMESTAMP_MAX)
    if not any(key):
        return SetupSigningDecision(True, "signing switched off by SETUP_SIGNING (zero key)",
                                    None, initial)
    return SetupSigningDecision(True, "signing key changed by SETUP_SIGNING", key, initial)
