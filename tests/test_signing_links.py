"""MAVLink 2 signing wired into the links (sans-IO; pymavlink is the reference).

- the plant link's fast signer (``autopilot.protocol.framesign``) writes byte for byte what
  pymavlink's signing writes, accepts what pymavlink signs, and pymavlink accepts its frames;
  unsigned, wrongly signed and replayed datagrams are refused; the compiled plant parser
  reads signed datagrams; an in-memory signed lockstep flies exactly as an unsigned one;
- the autopilot's ground-station endpoint, keyed: a pymavlink station with the key is
  answered (and every answer is signed), one without it or with another key is dropped,
  counted (SYS_STATUS errors_comm, NAMED_VALUE_INT SIGN_DROP) and told by a rate-limited
  STATUSTEXT; a re-sent captured frame is dropped; SETUP_SIGNING re-keys only when signed
  with the current key;
- the ground-station client core (``GcsProtocol``) signs what it sends and drops what the
  vehicle did not sign with its key.

Clocks are simulated: the signing timestamps start from a fixed Unix time.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as hs
from pymavlink.dialects.v20 import all as mav
from test_autopilot_gcs import A, Harness, trimmed  # noqa: F401 - the fixture

from autopilot.commands import Result
from autopilot.mavlink.codec import PlantFrameDecoder, encode_actuator_controls
from autopilot.mavlink.node import AutopilotNode, NodeConfig
from autopilot.protocol import CustomMode
from autopilot.protocol.framesign import FrameSigner, frame_signer_from_file
from autopilot.protocol.signing import (
    LinkSigner,
    TimestampStore,
    load_signing_key,
    passphrase_to_key,
    timestamp_path_for,
    unix_to_signing_timestamp,
)
from gcs_tools.link.protocol import Ack, GcsProtocol

KEY = passphrase_to_key("correct horse battery staple")
OTHER = passphrase_to_key("wrong horse")
UNIX_S = 1_800_000_000.0
TS = unix_to_signing_timestamp(UNIX_S)


def _signing_mav(key: bytes | None, ts: int = TS, sysid: int = 255, compid: int = 190,
                 allow_unsigned: bool = False) -> mav.MAVLink:
    m = mav.MAVLink(None, sysid, compid)
    m.robust_parsing = True
    if key is not None:
        m.signing.secret_key = key
        m.signing.sign_outgoing = True
        m.signing.timestamp = ts
        m.signing.link_id = 0
        if allow_unsigned:
            m.signing.allow_unsigned_callback = lambda _mav, _msgid: True
    return m


def _pymavlink_signed(datagram: bytes, key: bytes, ts: int) -> bytes:
    """``datagram``'s messages re-packed by pymavlink with signing (same ids and sequence)."""
    msgs = mav.MAVLink(None).parse_buffer(datagram)
    assert msgs
    out = b""
    for msg in msgs:
        tx = _signing_mav(key, ts, msg.get_srcSystem(), msg.get_srcComponent())
        tx.seq = msg.get_seq()
        out += bytes(msg.pack(tx))
        ts = tx.signing.timestamp
    return out


@pytest.fixture(scope="module")
def plant_datagram_at(trimmed):  # noqa: F811
    from sitl.sensors import plant_datagram

    params, x, u = trimmed

    def make(time_usec: int = 120_000, seq: int = 7) -> bytes:
        return plant_datagram(time_usec, x, u, params, seq)

    return make


# --- the plant link's fast signer --------------------------------------------------------
def test_frame_signer_is_byte_identical_to_pymavlink(plant_datagram_at):
    controls = encode_actuator_controls(120_000, -0.05, 0.01, 0.002, 0.4, 9)
    hb = mav.MAVLink_heartbeat_message(1, 8, 0, 0, 4, 3).pack(mav.MAVLink(None, 1, 1))
    ack = mav.MAVLink_command_ack_message(76, 0).pack(mav.MAVLink(None, 1, 51))
    for unsigned in (plant_datagram_at(), plant_datagram_at(10**9, 255), controls,
                     bytes(hb), bytes(ack) + controls):
        signer = FrameSigner(KEY)
        signer.timestamp = TS
        signed = signer.sign(unsigned)
        assert signed == _pymavlink_signed(unsigned, KEY, TS)
        n = len(mav.MAVLink(None).parse_buffer(unsigned))
        assert signer.timestamp == TS + n  # one tick per frame, as pymavlink's sign_packet
        rx = _signing_mav(KEY, TS)  # pymavlink with the key takes every frame as signed
        got = rx.parse_buffer(signed)
        assert len(got) == n and all(m._signed for m in got)


def test_frame_signer_verify_against_pymavlink(plant_datagram_at):
    dg = _pymavlink_signed(plant_datagram_at(), KEY, TS)
    rx = FrameSigner(KEY, now_unix_s=UNIX_S)
    assert rx.verify(dg)
    assert not rx.verify(dg)  # the same datagram again: a replay
    assert rx.counters.replay == 1
    newer = _pymavlink_signed(plant_datagram_at(130_000), KEY, TS + 4)
    assert rx.verify(newer)
    assert not rx.verify(plant_datagram_at())  # unsigned
    assert not FrameSigner(OTHER, now_unix_s=UNIX_S).verify(dg)  # another key
    stale = _pymavlink_signed(plant_datagram_at(), KEY, TS - 7_000_000)  # 70 s behind clock
    assert not FrameSigner(KEY, now_unix_s=UNIX_S).verify(stale)  # a new stream too old
    assert not rx.verify(_pymavlink_signed(plant_datagram_at(135_000), KEY, TS + 50)[:-3])
    c = rx.counters
    assert (c.accepted, c.replay, c.unsigned, c.malformed) == (2, 1, 1, 1)
    # a forged frame (bad signature) with a huge timestamp does not poison the stream
    forged = bytearray(_pymavlink_signed(plant_datagram_at(140_000), KEY, TS + 10**9))
    forged[-1] ^= 0xFF
    assert not rx.verify(bytes(forged)) and rx.counters.bad_signature == 1
    assert rx.verify(_pymavlink_signed(plant_datagram_at(150_000), KEY, TS + 8))


@settings(max_examples=200, deadline=None)
@given(prefix=hs.binary(min_size=0, max_size=40), data=hs.binary(min_size=0, max_size=300),
       cut=hs.integers(min_value=0, max_value=8))
def test_compiled_sha256_is_hashlibs(prefix, data, cut):
    """The compiled SHA-256 the fast signer uses (FIPS 180-4) against hashlib, on every
    length across the padding boundaries, from arrays and from bytes."""
    import hashlib

    from autopilot.protocol.sha256 import sha256_into

    digest = np.empty(32, dtype=np.uint8)
    stop = max(cut, len(data) - cut)
    want = hashlib.sha256(prefix + data[cut:stop]).digest()
    key = np.frombuffer(prefix, dtype=np.uint8)
    sha256_into(key, data, cut, stop, digest)
    assert digest.tobytes() == want
    sha256_into(key, np.frombuffer(data, dtype=np.uint8), cut, stop, digest)
    assert digest.tobytes() == want


def test_frame_signer_several_streams_in_one_datagram():
    """Frames of two streams (two senders) in one datagram: each is held to its own stream's
    last timestamp, as pymavlink's per-stream rule; a replay in either drops the datagram."""
    a = encode_actuator_controls(120_000, -0.05, 0.01, 0.002, 0.4, 9)
    b = bytes(mav.MAVLink_heartbeat_message(1, 8, 0, 0, 4, 3).pack(mav.MAVLink(None, 7, 1)))
    rx = FrameSigner(KEY, now_unix_s=UNIX_S)
    first = _pymavlink_signed(a, KEY, TS + 100) + _pymavlink_signed(b, KEY, TS + 5)
    assert rx.verify(first) and rx.timestamp >= TS + 100
    # stream b moved on, stream a did not: a replay of a
    assert not rx.verify(_pymavlink_signed(a, KEY, TS + 100) + _pymavlink_signed(b, KEY, TS + 6))
    # both newer (b below a's timestamp is fine: streams are separate)
    assert rx.verify(_pymavlink_signed(a, KEY, TS + 101) + _pymavlink_signed(b, KEY, TS + 6))
    # one stream's frames out of order inside one datagram: a replay
    assert not rx.verify(_pymavlink_signed(a, KEY, TS + 200) + _pymavlink_signed(a, KEY, TS + 150))
    c = rx.counters
    assert (c.accepted, c.replay, c.bad_signature, c.unsigned, c.malformed) == (2, 2, 0, 0, 0)
    # a replay before a bad frame is counted as the replay (the first frame that fails)
    bad = bytearray(_pymavlink_signed(b, KEY, TS + 9))
    bad[-1] ^= 1
    assert not rx.verify(_pymavlink_signed(a, KEY, TS + 50) + bytes(bad))
    assert rx.counters.replay == 3 and rx.counters.bad_signature == 0
    assert not rx.verify(_pymavlink_signed(a, KEY, TS + 300) + bytes(bad))
    assert rx.counters.bad_signature == 1


def test_frame_signer_replay_rule_across_the_compiled_fast_path():
    """The last single-stream datagram's stream is checked inside the compiled call (the
    plant link's case); datagrams of another stream switch it, and neither stream's replay
    gets through at any point of the switching."""
    a = encode_actuator_controls(120_000, -0.05, 0.01, 0.002, 0.4, 9)
    b = bytes(mav.MAVLink_heartbeat_message(1, 8, 0, 0, 4, 3).pack(mav.MAVLink(None, 7, 1)))
    rx = FrameSigner(KEY, now_unix_s=UNIX_S)
    a1, a2, a3 = (_pymavlink_signed(a, KEY, TS + k) for k in (1, 2, 3))
    b1, b2 = (_pymavlink_signed(b, KEY, TS + k) for k in (1, 2))
    assert rx.verify(a1) and rx.verify(a2)  # a new stream, then the fast path
    assert not rx.verify(a2) and not rx.verify(a1)  # replays on the fast path
    assert rx.verify(b1)  # another stream takes the fast path over
    assert not rx.verify(a2)  # ... and stream a's last is still known
    assert rx.verify(b2) and not rx.verify(b2)
    assert rx.verify(a3) and not rx.verify(b2) and not rx.verify(a3)
    c = rx.counters
    assert (c.accepted, c.replay, c.bad_signature, c.unsigned, c.malformed) == (5, 6, 0, 0, 0)
    assert rx.timestamp >= TS + 3  # the newest incoming timestamp moved ours on
    # a bad signature on the fast path's stream is counted as such and records nothing
    forged = bytearray(_pymavlink_signed(a, KEY, TS + 10**6))
    forged[-1] ^= 1
    assert not rx.verify(bytes(forged)) and rx.counters.bad_signature == 1
    assert rx.verify(_pymavlink_signed(a, KEY, TS + 4))


def test_frame_signer_signs_what_pymavlink_does_not_know():
    """The signed flag patches the CRC by a constant of the frame length whatever the
    message, so a frame of an id outside the dialect is signed too, and verifies."""
    frame = bytearray(encode_actuator_controls(120_000, -0.05, 0.01, 0.002, 0.4, 9))
    frame[7:10] = (0xABCDEF).to_bytes(3, "little")  # an unknown id (its CRC is not checked)
    tx, rx = FrameSigner(KEY, now_unix_s=UNIX_S), FrameSigner(KEY, now_unix_s=UNIX_S)
    signed = tx.sign(bytes(frame))
    assert len(signed) == len(frame) + 13 and signed[2] == 1
    assert rx.verify(signed)


def test_compiled_plant_parser_reads_signed_datagrams(plant_datagram_at):
    unsigned = plant_datagram_at()
    signer = FrameSigner(KEY, now_unix_s=UNIX_S)
    signed = signer.sign(unsigned)
    a, b = PlantFrameDecoder(), PlantFrameDecoder()
    assert a.feed(signed) == b.feed(unsigned)
    assert a.stats.delivered == 1 and a.stats.frames == 4


def test_signer_timestamps_persist_beside_the_key(tmp_path):
    key_file = tmp_path / "key.txt"
    key_file.write_text("correct horse battery staple\n")
    s1 = frame_signer_from_file(key_file, "sitl", UNIX_S)
    s1.sign(encode_actuator_controls(0, 0.0, 0.0, 0.0, 0.5, 0))
    used = s1.timestamp
    # a restart with the clock set back still continues above every timestamp used
    s2 = frame_signer_from_file(key_file, "sitl", UNIX_S - 3600.0)
    assert s2.timestamp > used
    assert (tmp_path / "key.txt.sitl.timestamp").exists()
    # started at its reservation (ahead of the clock), it still takes a peer on the clock
    s3 = frame_signer_from_file(key_file, "sitl", UNIX_S)
    assert s3.timestamp > TS
    peer = FrameSigner(load_signing_key(key_file), now_unix_s=UNIX_S)
    assert s3.verify(peer.sign(encode_actuator_controls(0, 0.0, 0.0, 0.0, 0.5, 0)))


def test_signing_renews_the_reservation_when_half_used(tmp_path):
    # the compiled signer says when its timestamp reaches the persisting mark (half of the
    # reservation used): a reservation of 1 ms (100 timestamps) is extended by 100 every 100
    # frames, and the file always stays above every timestamp handed out (a crash at any
    # point restarts above them)
    store = TimestampStore(tmp_path / "k.timestamp", reserve_s=0.001)
    signer = FrameSigner(KEY, store=store, now_unix_s=UNIX_S)
    frame = encode_actuator_controls(0, 0.0, 0.0, 0.0, 0.5, 0)
    first = store.writes
    for _ in range(500):
        signer.sign(frame)
        assert int(store.path.read_text()) >= signer.timestamp  # the next one, unused
    assert store.writes - first == 5


def test_signed_lockstep_flies_as_unsigned(trimmed):  # noqa: F811
    from sitl.clock import PacingConfig
    from sitl.server import PlantServer, ServerConfig

    params, x0, u0 = trimmed

    def fly(signed: bool) -> tuple[np.ndarray, PlantServer, AutopilotNode]:
        plant_signer = FrameSigner(KEY, now_unix_s=UNIX_S) if signed else None
        ap_signer = FrameSigner(KEY, now_unix_s=UNIX_S) if signed else None
        server = PlantServer(ServerConfig(pacing=PacingConfig(speed=math.inf),
                                          initial_peer=("ap", 1)), params, x0, u0, 0.0,
                             signer=plant_signer)
        node = AutopilotNode(NodeConfig(initial_mode=CustomMode.PILOT), plant_signer=ap_signer)
        now = 0.0
        server.poll(now)
        for _ in range(300):
            for data, _addr in server.datagrams_to_send():
                node.feed_plant(data, ("plant", 1), now)
            for data, _addr in node.plant_datagrams():
                server.on_datagram(data, ("ap", 1), now)
            now += 0.01
            server.poll(now)
        return server.x.copy(), server, node

    x_plain, plain, _ = fly(False)
    x_signed, server, node = fly(True)
    assert server.counters.steps == plain.counters.steps >= 250
    assert server.counters.signing_dropped == 0
    assert np.array_equal(x_plain, x_signed)  # signing changes the bytes, never the flight
    # an unsigned actuator frame is never flown; an unsigned plant frame never answered
    steps = server.counters.steps
    server.on_datagram(encode_actuator_controls(server.time_us, 0.0, 0.0, 0.0, 1.0, 0),
                       ("ap", 1), 10.0)
    assert server.counters.signing_dropped == 1 and server.counters.steps == steps
    node.plant_datagrams()
    rejected = node.plant_rejected
    from sitl.sensors import plant_datagram

    node.feed_plant(plant_datagram(server.time_us, server.x, server.u, params, 0),
                    ("plant", 1), 10.0)
    assert node.plant_rejected == rejected + 1 and node.plant_datagrams() == []


# --- the autopilot's ground-station endpoint ---------------------------------------------
class SignedHarness(Harness):
    """The endpoint keyed with ``KEY``; station A signs with ``station_key``."""

    def __init__(self, trimmed, tmp_path, station_key: bytes | None = KEY):  # noqa: F811
        super().__init__(trimmed, targets=(A,))
        key_file = tmp_path / "key"
        key_file.write_text("correct horse battery staple\n")
        signer = LinkSigner(load_signing_key(key_file),
                            store=TimestampStore(timestamp_path_for(key_file)),
                            now_unix_s=UNIX_S)
        self.key_file = key_file
        self.node = AutopilotNode(NodeConfig(gcs=self.node.config.gcs), gcs_signer=signer,
                                  signing_key_path=key_file)
        self.core = self.node.core
        self.stations[A] = _signing_mav(station_key, TS + 100)
        self.inbox[A] = []
        self.unix = UNIX_S
        self.node.tick(self.wall, self.unix)
        self._collect()
        self.run(0.2)
        self.clear()

    @property
    def signer(self) -> LinkSigner:
        return self.node.gcs.signer

    def _collect(self) -> None:
        # what the vehicle sends is read with the right key, whatever the station signs with
        reader = self.__dict__.setdefault("_reader", _keyed_reader())
        for data, addr in self.node.gcs_datagrams():
            self.inbox.setdefault(addr, []).extend(reader.parse_buffer(data) or [])


def _keyed_reader() -> mav.MAVLink:
    return _signing_mav(KEY, TS)


def test_keyed_station_is_answered_and_everything_sent_is_signed(trimmed, tmp_path):  # noqa: F811
    h = SignedHarness(trimmed, tmp_path)
    sent: list[bytes] = []
    h.node.gcs.datagrams_to_send = _tee(h.node.gcs.datagrams_to_send, sent)
    assert h.set_mode(CustomMode.AUTOPILOT) == Result.ACCEPTED
    assert h.core.mode == CustomMode.AUTOPILOT
    h.run(0.5)
    assert sent
    reader = _keyed_reader()
    msgs = [m for d in sent for m in reader.parse_buffer(d) or []]
    assert msgs and all(m._signed for m in msgs)  # nothing leaves unsigned
    assert {m.get_type() for m in msgs} >= {"COMMAND_ACK", "ATTITUDE", "HEARTBEAT"}
    assert h.signer.counters.signed >= 1 and h.signer.counters.rejected == 0


def _tee(fn, sink):
    def wrapped():
        out = fn()
        sink.extend(d for d, _ in out)
        return out
    return wrapped


@pytest.mark.parametrize("station_key", [None, OTHER], ids=["unsigned", "wrong-key"])
def test_unkeyed_or_wrong_key_station_is_dropped_counted_reported(trimmed, tmp_path,  # noqa: F811
                                                                  station_key):
    h = SignedHarness(trimmed, tmp_path, station_key)
    before = h.node.gcs.rejected
    for _ in range(3):
        assert h.command_long(mav.MAV_CMD_DO_SET_MODE, mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
                              int(CustomMode.AUTOPILOT)) == []  # no ACK: never acted on
    assert h.core.mode == CustomMode.ATTITUDE
    c = h.signer.counters
    assert (c.unsigned if station_key is None else c.bad_signature) == 3
    assert h.node.gcs.rejected == before + 3
    # a HEARTBEAT needs no signature (PX4's rule): the station is still a peer
    h.send(mav.MAVLink_heartbeat_message(mav.MAV_TYPE_GCS, 8, 0, 0, 4, 3))
    assert h.signer.counters.unsigned_allowed >= 1
    h.run(1.0)
    texts = [t for t in h.texts() if t.startswith("signing:")]
    dropped = "3 unsigned, 0 bad sig" if station_key is None else "0 unsigned, 3 bad sig"
    assert texts == [f"signing: dropped {dropped}, 0 replay"]
    drops = [m for m in h.take(A, "NAMED_VALUE_INT") if m.name == "SIGN_DROP"]
    assert drops and drops[-1].value == 3
    status = h.take(A, "SYS_STATUS")
    assert status and status[-1].errors_comm >= 3
    # rate-limited: more drops within the interval say nothing until it has passed
    h.command_long(mav.MAV_CMD_DO_SET_MODE, 1, 3)
    h.run(1.0)
    assert not [t for t in h.texts() if t.startswith("signing:")]
    h.run(5.0)
    assert [t for t in h.texts() if t.startswith("signing:")] == [
        "signing: dropped " + ("1 unsigned, 0 bad sig" if station_key is None
                               else "0 unsigned, 1 bad sig") + ", 0 replay"]


def test_replayed_frame_is_dropped(trimmed, tmp_path):  # noqa: F811
    h = SignedHarness(trimmed, tmp_path)
    st = h.station(A)
    frame = bytes(mav.MAVLink_command_long_message(
        1, 1, mav.MAV_CMD_DO_SET_MODE, 0, mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
        int(CustomMode.AUTOPILOT), 0, 0, 0, 0, 0).pack(st))
    h.send(None, raw=frame)
    assert one_result(h.acks()) == Result.ACCEPTED
    assert h.set_mode(CustomMode.ATTITUDE) == Result.ACCEPTED
    h.send(None, raw=frame)  # captured and re-sent by someone else: AUTOPILOT again?
    assert h.acks() == [] and h.core.mode == CustomMode.ATTITUDE
    assert h.signer.counters.replay == 1


def one_result(acks) -> Result:
    assert len(acks) == 1
    return Result(acks[0].result)


def test_setup_signing_needs_the_current_key(trimmed, tmp_path):  # noqa: F811
    new_key = passphrase_to_key("a new key")
    setup = mav.MAVLink_setup_signing_message(1, 1, list(new_key), TS + 10**6)
    h = SignedHarness(trimmed, tmp_path, station_key=OTHER)
    h.send(setup)  # signed with another key: dropped before any handler
    assert h.signer.counters.bad_signature == 1 and load_signing_key(h.key_file) == KEY
    (tmp_path / "b").mkdir()
    (tmp_path / "c").mkdir()
    h2 = SignedHarness(trimmed, tmp_path / "b", station_key=None)
    h2.send(setup)  # unsigned
    assert h2.signer.counters.unsigned == 1 and load_signing_key(h2.key_file) == KEY
    h3 = SignedHarness(trimmed, tmp_path / "c")
    h3.__dict__["_reader"] = _signing_mav(new_key, TS)  # the vehicle answers with the new key
    h3.send(setup)  # signed with the current key: accepted, saved
    h3.run(0.1)
    assert "signing key changed by SETUP_SIGNING (saved)" in h3.texts()
    assert load_signing_key(h3.key_file) == new_key
    assert h3.signer.timestamp >= TS + 10**6
    # the old key no longer works; the new one does
    assert h3.command_long(mav.MAV_CMD_DO_SET_MODE, 1, int(CustomMode.AUTOPILOT)) == []
    h3.stations[A] = _signing_mav(new_key, TS + 2 * 10**6)
    assert h3.set_mode(CustomMode.AUTOPILOT) == Result.ACCEPTED


def test_unkeyed_endpoint_refuses_setup_signing(trimmed):  # noqa: F811
    h = Harness(trimmed, targets=(A,))
    h.run(0.1)
    h.clear()
    h.send(mav.MAVLink_setup_signing_message(1, 1, list(KEY), TS))
    assert not h.node.gcs.signer.keyed
    assert any("signing is off" in t for t in h.texts())


# --- the ground-station client core -------------------------------------------------------
def test_gcs_protocol_signs_and_verifies():
    vehicle_tx = _signing_mav(KEY, TS, 1, 1)
    ack = bytes(mav.MAVLink_command_ack_message(176, 0).pack(vehicle_tx))
    p = GcsProtocol(target=(1, 1), signer=LinkSigner(KEY, now_unix_s=UNIX_S))
    assert p.feed(ack, 0.0) == [Ack(176, 0)]
    assert p.feed(ack, 0.1) == []  # a replay
    unsigned = bytes(mav.MAVLink_command_ack_message(176, 0).pack(mav.MAVLink(None, 1, 1)))
    assert p.feed(unsigned, 0.2) == []
    assert p.signing_rejected == 2 and p.vehicle_signs
    assert "is the signing key right?" in p.signing_hint()
    p.send_command_long(176, [1, 3])
    (sent,) = p.datagrams_to_send()
    vehicle_rx = _signing_mav(KEY, TS)
    (m,) = vehicle_rx.parse_buffer(sent)
    assert m._signed and m.command == 176
    # without a key: signed messages are read (unchecked) and the hint says why none answer
    q = GcsProtocol(target=(1, 1))
    assert q.feed(bytes(mav.MAVLink_command_ack_message(176, 0).pack(
        _signing_mav(KEY, TS + 50, 1, 1))), 0.0) == [Ack(176, 0)]
    assert "give --signing-key FILE" in q.signing_hint()
    assert GcsProtocol().signing_hint() == ""
    assert math.isfinite(p.signer.timestamp)


# --- the keyed SHA-256 behind the fast signer ---------------------------------------------
def test_keyed_sha256_backends_are_hashlibs():
    """Both compiled keyed hashes (OpenSSL's from a keyed midstate, and the numba one the
    signer falls back to) give hashlib's SHA-256(key + data) on every length across the
    padding boundaries; this process signs with OpenSSL's (libcrypto is hashlib's)."""
    import ctypes
    import hashlib

    from autopilot.protocol import sha256 as sh

    assert sh.select_keyed_sha256().backend == "openssl"
    lib = sh._libcrypto()
    assert lib is not None
    rng = np.random.default_rng(5)
    ptr = ctypes.POINTER(ctypes.c_uint8)
    for fn, key_state in (sh._openssl_backend(lib), sh._numba_backend()):
        for n in range(0, 300, 7):
            key = rng.bytes(32)
            data = np.frombuffer(rng.bytes(n), dtype=np.uint8).copy()
            state, scratch = key_state(key), np.zeros(sh.KEYED_STATE_LEN, dtype=np.uint8)
            digest = np.zeros(32, dtype=np.uint8)
            fn.ctypes(state.ctypes.data_as(ptr), data.ctypes.data_as(ptr), n,
                      digest.ctypes.data_as(ptr), scratch.ctypes.data_as(ptr))
            assert digest.tobytes() == hashlib.sha256(key + data.tobytes()).digest(), n


def test_frame_signer_without_libcrypto_signs_with_the_numba_sha256():
    """No libcrypto (or one that disagrees with hashlib): the signer binds the numba SHA-256
    and still signs what pymavlink verifies (a process of its own: the choice is made once
    per process, before the kernels are linked)."""
    import subprocess
    import sys

    code = (
        "import autopilot.protocol.sha256 as s\n"
        "s._libcrypto = lambda: None\n"
        "from pymavlink.dialects.v20 import all as mav\n"
        "from autopilot.mavlink.codec import encode_actuator_controls\n"
        "from autopilot.protocol.framesign import FrameSigner\n"
        f"key = {KEY!r}\n"
        "tx, rx = FrameSigner(key, now_unix_s=1.8e9), FrameSigner(key, now_unix_s=1.8e9)\n"
        "d = tx.sign(encode_actuator_controls(10_000, -0.05, 0.01, 0.0, 0.4, 3))\n"
        "m = mav.MAVLink(None)\n"
        "m.signing.secret_key, m.signing.timestamp = key, 0\n"
        "got = m.parse_buffer(d)\n"
        "print(tx.sha256_backend, rx.verify(d), len(got), got[0]._signed)\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         timeout=120)
    assert out.stdout.split() == ["numba", "True", "1", "True"], out.stderr
