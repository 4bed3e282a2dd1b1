"""``f16-sitl serve``: the pacer, the sans-IO plant server, and the real process over UDP.

Layers: ``sitl.clock`` (pure arithmetic, no sleeping); ``sitl.server`` in memory with a fake
wall clock (lockstep, peer states, counters, and the trajectory being the same at any speed
and equal to the offline plant); then ``f16-sitl serve`` as a subprocess on 127.0.0.1 with
ephemeral ports, driven by a minimal autopilot peer built on the real codec
(``autopilot.mavlink.codec``) that answers each sample with the trim controls.
Wall-clock speed is a benchmark figure (``benchmarks/bench_lockstep.py``), not asserted here;
only that a paced run never runs ahead of its schedule.
"""

from __future__ import annotations

import math
import os
import random
import re
import signal
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as hs
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from autopilot.mavlink.codec import PlantFrameDecoder, encode_actuator_controls, nav_time_usec
from autopilot.nav import NavState
from gcs_tools.flight.launcher import LISTENING as _LISTEN
from sitl.app import parse_address
from sitl.clock import MAX_SPEED, Pacer, PacingConfig, format_speed, parse_speed
from sitl.link import ActuatorDecoder, ActuatorFrame
from sitl.plant import DEFAULT_PLANT_DT_S, PlantConfig, plant_advance
from sitl.server import PeerState, PlantServer, ServerConfig
from sitl.trim import TrimTarget, trim

ROOT = Path(__file__).resolve().parents[1]
HOST = "127.0.0.1"
PERIOD_US = 10_000
ALTITUDE_M, AIRSPEED_MPS = 4500.0, 175.0


# ==========================================================================================
# sitl.clock
# ==========================================================================================

@pytest.mark.parametrize("text, speed", [("1", 1.0), ("25", 25.0), ("0.5", 0.5),
                                         ("max", MAX_SPEED), (" MAX ", MAX_SPEED)])
def test_parse_speed(text, speed):
    assert parse_speed(text) == speed


@pytest.mark.parametrize("text", ["0", "-1", "nan", "inf", "fast", ""])
def test_parse_speed_rejects(text):
    with pytest.raises(ValueError, match="speed"):
        parse_speed(text)


def test_format_speed():
    assert format_speed(MAX_SPEED) == "max" and format_speed(2.0) == "2x"


def test_pacer_real_time_schedule():
    p = Pacer(PacingConfig(speed=1.0))
    assert p.release(0, 100.0) == 0.0  # not anchored: everything is due
    p.anchor(0, 100.0)
    assert p.due_at(10_000) == pytest.approx(100.01)
    assert p.release(10_000, 100.004) == pytest.approx(0.006)  # early: wait
    assert p.release(10_000, 100.01) == 0.0
    assert p.lag_s(10_000, 100.012) == pytest.approx(0.002)


def test_pacer_speed_factor_scales_wall_time():
    p = Pacer(PacingConfig(speed=4.0))
    p.anchor(1_000_000, 5.0)
    assert p.due_at(1_040_000) == pytest.approx(5.01)  # 40 ms of sim in 10 ms of wall
    fast = Pacer(PacingConfig(speed=MAX_SPEED))
    fast.anchor(0, 5.0)
    assert not fast.paced and fast.release(10**9, 5.0) == 0.0


def test_pacer_catches_up_without_skipping_or_sleeping():
    """A 35 ms stall at 1x: the next samples go out back to back until on schedule."""
    p = Pacer(PacingConfig(speed=1.0, max_lag_s=0.5))
    p.anchor(0, 0.0)
    now = 0.045  # sample 1 (due 0.010) is 35 ms late
    released = []
    for k in range(1, 10):
        wait = p.release(k * PERIOD_US, now)
        now += wait  # what the adapter does: wait exactly that long (0 when late)
        released.append(now)
        now += 0.0001  # 0.1 ms of work per step
    due = [k * 0.01 for k in range(1, 10)]
    assert p.slips == 0
    assert all(r >= d - 1e-12 for r, d in zip(released, due, strict=True))  # never early
    assert released[:4] == pytest.approx([0.045, 0.0451, 0.0452, 0.0453])  # catch-up burst
    assert released[4:] == pytest.approx(due[4:])  # back on the original schedule


def test_pacer_gives_up_catching_up_a_long_stall():
    p = Pacer(PacingConfig(speed=1.0, max_lag_s=0.5))
    p.anchor(0, 0.0)
    assert p.release(PERIOD_US, 3.0) == 0.0  # 2.99 s late: re-anchored, not a 299-step burst
    assert p.slips == 1
    assert p.release(2 * PERIOD_US, 3.0) == pytest.approx(0.01)


@settings(max_examples=200, deadline=None)
@given(speed=hs.sampled_from([0.5, 1.0, 3.0, 20.0]),
       work=hs.lists(hs.floats(0.0, 0.2), min_size=1, max_size=60))
def test_pacer_never_releases_early_and_lag_stays_bounded(speed, work):
    """Whatever the per-step work, a sample never goes out before its due time (as it was
    scheduled when released) and the lag after a release never exceeds max_lag_s."""
    p = Pacer(PacingConfig(speed=speed, max_lag_s=0.3))
    now = 10.0
    p.anchor(0, now)
    for k, w in enumerate(work, start=1):
        now += w
        due = p.due_at(k * PERIOD_US)
        wait = p.release(k * PERIOD_US, now)
        assert wait >= 0.0
        if wait > 0.0:
            assert now + wait == pytest.approx(due)
            now += wait
        assert p.lag_s(k * PERIOD_US, now) <= 0.3 + 1e-9


# ==========================================================================================
# sitl.server, in memory (fake wall clock, no sockets)
# ==========================================================================================

A = (HOST, 40001)
B = (HOST, 40002)


@pytest.fixture(scope="module")
def trimmed(hifi_params):
    r = trim(TrimTarget(ALTITUDE_M, AIRSPEED_MPS), PlantConfig(aero="hifi"), hifi_params)
    return hifi_params, r.state.copy(), np.asarray(r.controls, dtype=float).copy()


def make_server(trimmed, now=0.0, **kw):
    params, x0, u0 = trimmed
    pacing = PacingConfig(speed=kw.pop("speed", MAX_SPEED))
    return PlantServer(ServerConfig(pacing=pacing, **kw), params, x0, u0, now)


def reply(t_us, u, seq=0, **kw):
    """HIL_ACTUATOR_CONTROLS for sample ``t_us`` with the packed controls ``u``."""
    return encode_actuator_controls(t_us, u[1], u[2], u[3], u[0], seq, **kw)


def heartbeat() -> bytes:
    mav = mavlink.MAVLink(None, 1, 1)
    return bytes(mavlink.MAVLink_heartbeat_message(1, 8, 161, 3, 4, 3).pack(mav))


def navs(out):
    """Decoded samples of a server's output: [(NavState, addr)]."""
    dec = PlantFrameDecoder()
    res = []
    for data, addr in out:
        evs = [e for e in dec.feed(data) if isinstance(e, NavState)]
        assert len(evs) == 1, dec.stats
        res.append((evs[0], addr))
    return res


def test_server_waits_for_a_peer_and_publishes_the_trim(trimmed):
    s = make_server(trimmed, initial_peer=A, republish_interval_s=0.5)
    (nav, addr), = navs(s.datagrams_to_send())
    assert addr == A and nav.time_s == 0.0 and s.state is PeerState.WAITING
    assert nav.altitude_m == ALTITUDE_M
    s.poll(0.49)
    assert s.datagrams_to_send() == []
    assert s.next_deadline() == pytest.approx(0.5)
    s.poll(0.5)
    (nav, addr), = navs(s.datagrams_to_send())
    assert addr == A and nav.time_s == 0.0  # re-published, not advanced
    assert s.counters.steps == 0 and s.counters.resent == 1


def test_server_lockstep_one_period_per_valid_reply(trimmed):
    _, _, u0 = trimmed
    s = make_server(trimmed)
    assert s.datagrams_to_send() == []  # no peer known: nothing to send to
    s.on_datagram(heartbeat(), A, 0.01)  # a hello
    (nav, addr), = navs(s.datagrams_to_send())
    assert addr == A and nav_time_usec(nav) == 0
    now = 0.02
    for k in range(5):
        s.on_datagram(reply(k * PERIOD_US, u0, k), A, now)
        (nav, addr), = navs(s.datagrams_to_send())
        assert nav_time_usec(nav) == (k + 1) * PERIOD_US and addr == A
        s.on_datagram(reply(k * PERIOD_US, u0), A, now)  # duplicate: stale, no frame
        s.on_datagram(reply((k + 5) * PERIOD_US, u0), A, now)  # future: stale, no frame
        assert s.datagrams_to_send() == []
        now += 0.001
    c = s.counters
    assert (c.steps, c.accepted, c.stale, c.peers, c.peer_losses) == (5, 5, 10, 1, 0)
    assert s.time_us == 5 * PERIOD_US and s.state is PeerState.LIVE and s.peer == A


def test_server_retransmits_after_a_timeout_from_the_measured_round_trip(trimmed):
    """RTO = RTO_RTT_FACTOR (2) x the median round trip within 1..50 ms (RFC 6298-like,
    Karn's rule: a re-sent sample measures nothing); a fixed --republish-s overrides it."""
    from sitl.server import IDLE_REPUBLISH_S, RTO_MAX_S, RTO_MIN_S, RTO_RTT_FACTOR

    _, _, u0 = trimmed
    s = make_server(trimmed, initial_peer=A, session_id=77)
    assert s.republish_interval_s() == IDLE_REPUBLISH_S  # waiting: no round trip known
    s.datagrams_to_send()
    now = 0.0
    s.on_datagram(reply(0, u0), A, now)  # joins: not a round-trip measurement
    assert s.republish_interval_s() == RTO_MAX_S and s.rtt_median_s is None
    rtts = [0.003, 0.004, 0.002, 0.005, 0.004]
    for k, rtt in enumerate(rtts, start=1):
        s.datagrams_to_send()
        now += rtt
        s.on_datagram(reply(k * PERIOD_US, u0), A, now)
    assert s.rtt_median_s == pytest.approx(0.004)
    rto = s.republish_interval_s()
    assert rto == pytest.approx(RTO_RTT_FACTOR * 0.004)
    assert s.next_deadline() == pytest.approx(now + rto)
    s.datagrams_to_send()
    s.poll(now + rto)  # unanswered: re-sent once, counted as a timeout
    (nav, _), = navs(s.datagrams_to_send())
    assert nav_time_usec(nav) == 6 * PERIOD_US and s.counters.timeouts == 1
    s.on_datagram(reply(6 * PERIOD_US, u0), A, now + rto + 0.030)  # ambiguous: Karn
    assert s.rtt_median_s == pytest.approx(0.004) and len(s._rtts) == len(rtts)
    for k in range(7, 7 + 40):  # a fast peer: the timeout goes down to its floor
        s.datagrams_to_send()
        now += 1e-4
        s.on_datagram(reply(k * PERIOD_US, u0), A, now)
    assert s.republish_interval_s() == RTO_MIN_S
    fixed = make_server(trimmed, initial_peer=A, republish_interval_s=0.25)
    fixed.on_datagram(reply(0, u0), A, 0.0)
    assert fixed.republish_interval_s() == 0.25


def test_server_frames_carry_the_session_id(trimmed):
    s = make_server(trimmed, initial_peer=A, session_id=0xABCDE)
    dec = PlantFrameDecoder()
    (data, _), = s.datagrams_to_send()
    assert any(isinstance(e, NavState) for e in dec.feed(data)) and dec.session_id == 0xABCDE
    assert "session=0abcde" in s.status_line(1.0)
    drawn = {make_server(trimmed).session_id for _ in range(4)}
    assert len(drawn) > 1 and all(1 <= v < 2**24 for v in drawn)
    with pytest.raises(ValueError, match="session_id"):
        ServerConfig(session_id=0)


def test_server_drops_replies_to_other_samples_under_reordering(trimmed):
    """A late duplicate of an answered reply, or one overtaken by a newer, changes nothing."""
    _, _, u0 = trimmed
    s = make_server(trimmed, initial_peer=A)
    s.on_datagram(reply(0, u0), A, 0.0)
    u_other = u0.copy()
    u_other[0] = 1.0  # a reply that, flown, would change the flight
    s.on_datagram(reply(PERIOD_US, u0), A, 0.001)
    x_before = s.x.copy()
    for late in (reply(0, u_other), reply(PERIOD_US, u_other), reply(0, u0)):
        s.on_datagram(late, A, 0.002)
    assert np.array_equal(s.x, x_before) and s.counters.stale == 3
    assert s.time_us == 2 * PERIOD_US and s.counters.accepted == 2


def test_server_paces_the_release_but_steps_at_once(trimmed):
    _, _, u0 = trimmed
    s = make_server(trimmed, speed=1.0, initial_peer=A)
    s.datagrams_to_send()
    s.on_datagram(reply(0, u0), A, 1.000)  # lockstep starts: sample 0 due at 1.000
    assert s.counters.steps == 1 and s.datagrams_to_send() == []
    assert s.next_deadline() == pytest.approx(1.010)
    assert not s.due(1.009) and s.due(1.010)
    s.poll(1.0099)
    assert s.datagrams_to_send() == []
    s.poll(1.010)
    (nav, _), = navs(s.datagrams_to_send())
    assert nav_time_usec(nav) == PERIOD_US


def test_server_drops_nan_and_garbage_and_counts_them(trimmed):
    _, _, u0 = trimmed
    s = make_server(trimmed, initial_peer=A)
    s.datagrams_to_send()
    bad = u0.copy()
    bad[1] = math.nan
    s.on_datagram(reply(0, bad), A, 0.01)
    good = reply(0, u0)
    rng = random.Random(1)
    junk = [b"", b"\xfd", good[:-3], good[:-1] + bytes([good[-1] ^ 0xFF]),
            bytes(rng.randrange(256) for _ in range(300))]
    for j in junk:
        s.on_datagram(j, A, 0.01)
    assert s.datagrams_to_send() == [] and s.counters.steps == 0
    s.on_datagram(b"\x00garbage" + good, A, 0.02)  # a good frame after junk still counts
    assert s.counters.steps == 1
    c = s.counters
    # four junk datagrams (b"" holds no bytes to reject) and the one with junk before a frame
    assert c.dropped == 1 and c.malformed == 5 and c.accepted == 1


def test_server_clamps_out_of_range_controls(trimmed):
    _, _, u0 = trimmed
    s = make_server(trimmed, initial_peer=A)
    wild = u0.copy()
    wild[0] = 7.0  # throttle lever beyond 1
    s.on_datagram(reply(0, wild), A, 0.0)
    assert s.counters.clamped == 1 and s.counters.steps == 1 and s.u[0] == 1.0


def test_server_peer_loss_hold_and_resume_with_a_new_peer(trimmed):
    _, _, u0 = trimmed
    s = make_server(trimmed, initial_peer=A, peer_timeout_s=1.0, republish_interval_s=0.5)
    s.datagrams_to_send()
    now = 0.0
    for k in range(3):
        s.on_datagram(reply(k * PERIOD_US, u0), A, now)
    s.datagrams_to_send()
    u_held, x_held, t_held = s.u.copy(), s.x.copy(), s.time_us
    # A goes silent: re-sent at 0.5 s, lost at 1.0 s, re-published to A after that
    s.poll(0.5)
    assert [a for _, a in s.datagrams_to_send()] == [A] and s.state is PeerState.LIVE
    s.poll(1.0)
    assert s.state is PeerState.HELD and s.counters.peer_losses == 1
    notes = s.take_notices()
    assert any("lost" in n and "holding controls" in n for n in notes)
    assert [nav_time_usec(n) for n, _ in navs(s.datagrams_to_send())] == [t_held]
    s.poll(1.5)
    assert [a for _, a in s.datagrams_to_send()] == [A]
    assert s.time_us == t_held and np.array_equal(s.x, x_held)  # nothing advanced
    assert np.array_equal(s.u, u_held)
    # B says hello (a stale reply from its own time base) and gets the current sample
    s.on_datagram(reply(123, u0), B, 1.6)
    (nav, addr), = navs(s.datagrams_to_send())
    assert addr == B and nav_time_usec(nav) == t_held
    s.poll(2.0)  # re-published to both candidates until someone answers
    assert sorted(a for _, a in s.datagrams_to_send()) == [A, B]
    s.on_datagram(reply(t_held, u0), B, 2.1)
    (nav, addr), = navs(s.datagrams_to_send())
    assert addr == B and nav_time_usec(nav) == t_held + PERIOD_US
    assert s.state is PeerState.LIVE and s.peer == B
    assert s.counters.peer_losses == 1 and s.counters.peers == 2
    assert any("replaces" in n for n in s.take_notices())
    # the old peer's late replies are stale and do not steal lockstep back
    s.on_datagram(reply(t_held, u0), A, 2.2)
    assert s.datagrams_to_send() == [] and s.counters.stale == 2  # 123 from B, this one


def test_server_a_new_address_answering_the_sample_replaces_a_live_peer(trimmed):
    _, _, u0 = trimmed
    s = make_server(trimmed, initial_peer=A)
    s.on_datagram(reply(0, u0), A, 0.0)
    s.on_datagram(reply(PERIOD_US, u0), B, 0.001)
    assert s.peer == B and s.counters.peer_losses == 1 and s.counters.steps == 2


def test_server_stops_after_the_duration(trimmed):
    _, _, u0 = trimmed
    s = make_server(trimmed, initial_peer=A, duration_s=0.03)
    for k in range(3):
        assert not s.done
        s.on_datagram(reply(k * PERIOD_US, u0), A, 0.0)
    assert s.done and s.time_us == 30_000 and s.next_deadline() is None
    assert nav_time_usec(navs(s.datagrams_to_send())[-1][0]) == 30_000
    s.on_datagram(reply(30_000, u0), A, 0.0)  # nothing happens after the end
    assert s.time_us == 30_000


def _fly(trimmed, speed, steps, work_s):
    """Run the server on a fake wall clock, answering each sample with the trim controls
    after ``work_s``; returns (final state, wall time at which each sample went out)."""
    _, _, u0 = trimmed
    now = 0.0
    s = make_server(trimmed, now, speed=speed, initial_peer=A)
    sent = []
    while True:
        out = navs(s.datagrams_to_send())
        assert len(out) <= 1  # never a re-send: the peer always answers
        for nav, _ in out:
            sent.append(now)
            if nav_time_usec(nav) >= steps * PERIOD_US:
                return s.x.copy(), sent
            now += work_s
            s.on_datagram(reply(nav_time_usec(nav), u0), A, now)
        if out:
            continue
        deadline = s.next_deadline()
        assert deadline is not None
        now = max(now, deadline)
        s.poll(now)


def test_trajectory_is_the_same_at_any_speed_and_equals_the_offline_plant(trimmed):
    """Lockstep: pacing changes when samples go out, never the states they carry."""
    params, x0, u0 = trimmed
    steps = 150
    x_max, t_max = _fly(trimmed, MAX_SPEED, steps, 0.0002)
    x_1, t_1 = _fly(trimmed, 1.0, steps, 0.0002)
    x_5, _ = _fly(trimmed, 5.0, steps, 0.004)  # a peer slower than the pace: catch-up
    assert np.array_equal(x_max, x_1) and np.array_equal(x_max, x_5)
    assert t_1[-1] - t_1[0] == pytest.approx(steps * 0.01, abs=1e-3)
    assert t_max[-1] - t_max[0] < 0.1
    # offline: the same float32 wire controls, the same RK4 steps
    (u_wire,) = [e for e in ActuatorDecoder().feed(reply(0, u0)) if isinstance(e, ActuatorFrame)]
    u = np.array([u_wire.throttle, u_wire.elevator_rad, u_wire.aileron_rad, u_wire.rudder_rad])
    x = x0.copy()
    for _ in range(steps):
        x = plant_advance(x, u, DEFAULT_PLANT_DT_S, 2, params)
    assert np.array_equal(x, x_max)


def test_parse_address_and_instance_shift():
    assert parse_address("127.0.0.1:4560") == ("127.0.0.1", 4560)
    assert parse_address("127.0.0.1:4560", 20) == ("127.0.0.1", 4580)
    assert parse_address("127.0.0.1:0", 20) == ("127.0.0.1", 0)  # ephemeral stays ephemeral
    assert parse_address("[::1]:5000") == ("::1", 5000)
    for bad in ("4560", "host:port", ":4560", "h:70000"):
        with pytest.raises(ValueError):
            parse_address(bad)


# ==========================================================================================
# f16-sitl serve, a real process on 127.0.0.1
# ==========================================================================================

_FINAL = re.compile(r"final: (.*)$")


class Plant:
    """``f16-sitl serve`` as a subprocess; stderr lines collected by a thread."""

    def __init__(self, *args: str, listen: str = f"{HOST}:0", wait_ready: bool = True) -> None:
        cmd = [sys.executable, "-m", "sitl.cli", "serve", "--altitude-m", str(ALTITUDE_M),
               "--airspeed-mps", str(AIRSPEED_MPS), "--xcg", "0.35", "--listen", listen, *args]
        self.proc = subprocess.Popen(cmd, stderr=subprocess.PIPE, stdout=subprocess.PIPE,
                                     text=True, cwd=ROOT)
        self.lines: list[str] = []
        self._cv = threading.Condition()
        self._eof = False
        threading.Thread(target=self._read, daemon=True).start()
        self.addr: tuple[str, int] | None = None
        if wait_ready:
            m = self.wait_for(_LISTEN)
            self.addr = (m.group(1), int(m.group(2)))

    def _read(self) -> None:
        assert self.proc.stderr is not None
        for line in self.proc.stderr:
            with self._cv:
                self.lines.append(line.rstrip("\n"))
                self._cv.notify_all()
        with self._cv:
            self._eof = True
            self._cv.notify_all()

    def wait_for(self, pattern: re.Pattern[str], timeout: float = 30.0) -> re.Match[str]:
        end = time.monotonic() + timeout
        seen = 0
        with self._cv:
            while True:
                for line in self.lines[seen:]:
                    m = pattern.search(line)
                    if m:
                        return m
                seen = len(self.lines)
                left = end - time.monotonic()
                if self._eof or left <= 0:
                    raise AssertionError(f"no {pattern.pattern!r} in:\n" + self.text())
                self._cv.wait(left)

    def text(self) -> str:
        with self._cv:
            return "\n".join(self.lines)

    def finish(self, timeout: float = 15.0) -> int:
        try:
            rc = self.proc.wait(timeout)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            raise
        with self._cv:
            while not self._eof:
                self._cv.wait(5.0)
        return rc

    def final(self) -> dict[str, str]:
        m = self.wait_for(_FINAL, timeout=5.0)
        return dict(kv.split("=", 1) for kv in m.group(1).split())

    def kill(self) -> None:
        if self.proc.poll() is None:
            self.proc.kill()
            self.proc.wait(5)


@pytest.fixture
def plants():
    started: list[Plant] = []

    def start(*args: str, **kw) -> Plant:
        p = Plant(*args, **kw)
        started.append(p)
        return p

    yield start
    for p in started:
        p.kill()


class Peer:
    """A minimal autopilot on the real codec: decode the plant datagram, answer it."""

    def __init__(self, plant: tuple[str, int] | None) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind((HOST, 0))
        self.addr = self.sock.getsockname()
        self.plant = plant
        self.dec = PlantFrameDecoder()
        self.seq = 0
        self.last_t = -1

    def close(self) -> None:
        self.sock.close()

    def hello(self) -> None:
        assert self.plant is not None
        self.sock.sendto(heartbeat(), self.plant)

    def recv(self, timeout: float = 5.0) -> tuple[NavState, float] | None:
        """The next sample (re-sent ones included) and its arrival time, None on timeout."""
        end = time.monotonic() + timeout
        while True:
            left = end - time.monotonic()
            if left <= 0:
                return None
            self.sock.settimeout(left)
            try:
                data, addr = self.sock.recvfrom(65536)
            except TimeoutError:
                return None
            now = time.monotonic()
            self.plant = addr
            for ev in self.dec.feed(data):
                if isinstance(ev, NavState):
                    return ev, now

    def recv_new(self, timeout: float = 5.0) -> tuple[NavState, float]:
        """The next sample not seen before."""
        end = time.monotonic() + timeout
        while True:
            got = self.recv(max(0.0, end - time.monotonic()))
            assert got is not None, "no new sample from the plant"
            t = nav_time_usec(got[0])
            if t > self.last_t:
                self.last_t = t
                return got

    def answer(self, nav: NavState, **override: float) -> None:
        """HIL_ACTUATOR_CONTROLS echoing the sample's time: the controls it reports back
        (the trim, as long as only the trim has been applied), or ``override``."""
        c = {"elevator_rad": nav.elevator_rad, "aileron_rad": nav.aileron_rad,
             "rudder_rad": nav.rudder_rad, "throttle": nav.throttle, **override}
        assert self.plant is not None
        self.sock.sendto(encode_actuator_controls(nav_time_usec(nav), seq=self.seq, **c),
                         self.plant)
        self.seq = (self.seq + 1) & 0xFF

    def send(self, data: bytes) -> None:
        assert self.plant is not None
        self.sock.sendto(data, self.plant)


def run_lockstep(peer: Peer, steps: int) -> list[tuple[NavState, float]]:
    got = []
    for _ in range(steps):
        nav, now = peer.recv_new()
        got.append((nav, now))
        peer.answer(nav)
    return got


def test_lockstep_and_trim_hold(plants):
    """--peer publishes to a peer that never spoke; each reply advances exactly 10 ms; no
    sample comes without a reply; 5 s with the trim controls stays at the trim."""
    peer = Peer(None)
    host, port = peer.addr
    plant = plants("--speed", "max", "--duration-s", "5", "--peer", f"{host}:{port}",
                   "--republish-s", "2")  # no re-send during the 0.15 s holds below
    try:
        first, _ = peer.recv_new(timeout=10.0)
        assert nav_time_usec(first) == 0 and first.altitude_m == pytest.approx(ALTITUDE_M)
        times = [0]
        last = first
        peer.answer(first)
        while True:
            nav, _ = peer.recv_new()
            times.append(nav_time_usec(nav))
            last = nav
            if nav_time_usec(nav) >= 5_000_000:
                break
            if len(times) % 100 == 0:  # hold the reply: no new sample may arrive meanwhile
                assert peer.recv(timeout=0.15) is None
            peer.answer(nav)
        assert plant.finish() == 0
    finally:
        peer.close()
    assert np.all(np.diff(times) == PERIOD_US) and times[-1] == 5_000_000
    print(f"\nafter 5 s at trim: altitude {last.altitude_m:.6f} m, airspeed "
          f"{last.airspeed_mps:.6f} m/s, alpha {math.degrees(last.alpha_rad):.6f} deg")
    assert abs(last.altitude_m - ALTITUDE_M) < 0.01
    assert abs(last.airspeed_mps - AIRSPEED_MPS) < 0.01
    f = plant.final()
    assert f["accepted"] == "500" and f["stale"] == "0" and f["peer_losses"] == "0"
    assert f["malformed"] == "0" and f["dropped"] == "0" and f["t"] == "5.000s"


def test_real_time_pacing_keeps_sim_time_and_never_runs_ahead(plants):
    """--speed 1: the schedule starts when the reply to sample 0 arrives, so sample k cannot
    arrive before k * 10 ms after that reply was sent (how close to real time it runs is
    printed, not asserted)."""
    plant = plants("--speed", "1", "--duration-s", "2")
    peer = Peer(plant.addr)
    try:
        peer.hello()
        nav0, _ = peer.recv_new()
        sent0 = time.monotonic()
        peer.answer(nav0)
        got = run_lockstep(peer, 200)
        assert plant.finish() == 0
    finally:
        peer.close()
    t = np.array([nav_time_usec(n) for n, _ in got])
    wall = np.array([w for _, w in got])
    assert np.all(np.diff(t) == PERIOD_US) and t[0] == PERIOD_US and t[-1] == 2_000_000
    assert np.all(wall - sent0 >= t * 1e-6 - 1e-6)  # never ahead of real time
    iv = np.diff(wall) * 1e3
    print(f"\n--speed 1: {t[-1] / 1e6:.2f} s of sim in {wall[-1] - sent0:.3f} s of wall; "
          f"frame interval p50 {np.percentile(iv, 50):.3f} ms, p99 "
          f"{np.percentile(iv, 99):.3f} ms, max {iv.max():.3f} ms; slips "
          f"{plant.final()['slips']}")


def test_peer_restart_hold_and_resume(plants):
    """The peer goes silent for 2 s and a new socket takes over: one peer loss, the plant
    held the sample (no step while held) and resumes exactly where it stopped."""
    plant = plants("--speed", "max", "--peer-timeout-s", "1.0", "--republish-s", "0.5")
    a = Peer(plant.addr)
    b = Peer(plant.addr)
    try:
        a.hello()
        run_lockstep(a, 50)
        held, _ = a.recv_new()  # sample 50: not answered
        t_held = nav_time_usec(held)
        plant.wait_for(re.compile(r"peer .* lost at t=0\.500 s"), timeout=5.0)
        a.close()
        time.sleep(1.0)  # 2 s of silence in all
        b.hello()
        nav, _ = b.recv_new()
        assert nav_time_usec(nav) == t_held  # the same sample, not advanced
        assert nav.altitude_m == held.altitude_m and nav.theta_rad == held.theta_rad
        b.answer(nav)
        got = run_lockstep(b, 50)
        assert [nav_time_usec(n) for n, _ in got] == [t_held + PERIOD_US * (k + 1)
                                                      for k in range(50)]
        plant.wait_for(re.compile(r"peer .* replaces .* at t=0\.500 s"))
        plant.proc.send_signal(signal.SIGTERM)
        assert plant.finish() == 0
    finally:
        b.close()
    f = plant.final()
    assert f["peer_losses"] == "1" and f["peers"] == "2" and f["accepted"] == "101"
    assert "SIGTERM: stopping" in plant.text()


def test_garbage_nan_and_stale_replies_are_dropped_and_counted(plants):
    """3000 random, truncated and bit-flipped datagrams between lockstep replies (100 per
    step, so that the plant's receive buffer never overflows), then NaN and stale replies:
    lockstep goes on and every one of them is counted."""
    plant = plants("--speed", "max", "--status-interval-s", "0.2", "--republish-s", "2",
                   "--peer-timeout-s", "5")  # no re-send or loss during the silences below
    peer = Peer(plant.addr)
    rng = random.Random(20260512)
    n_junk = 0
    try:
        peer.hello()
        run_lockstep(peer, 5)
        for _ in range(30):
            nav, _ = peer.recv_new()
            good = encode_actuator_controls(nav_time_usec(nav), nav.elevator_rad,
                                            nav.aileron_rad, nav.rudder_rad, nav.throttle, 0)
            for i in range(100):
                if i % 3 == 0:
                    junk = bytes(rng.randrange(256) for _ in range(rng.randrange(1, 300)))
                elif i % 3 == 1:
                    junk = good[: rng.randrange(1, len(good))]  # truncated
                else:  # one corrupted byte: bad CRC, bad header or lost magic
                    k = rng.randrange(len(good))
                    junk = good[:k] + bytes([good[k] ^ (1 + rng.randrange(255))]) + good[k + 1:]
                peer.send(junk)
                n_junk += 1
            peer.answer(nav)
        nav, _ = peer.recv_new()
        peer.answer(nav, elevator_rad=math.nan)  # NaN: dropped, no step
        peer.answer(nav, throttle=math.nan)
        assert peer.recv(timeout=0.2) is None
        peer.send(encode_actuator_controls(nav_time_usec(nav) - PERIOD_US, 0.0, 0.0, 0.0,
                                           0.5, 0))  # stale: ignored
        assert peer.recv(timeout=0.1) is None
        peer.answer(nav)  # the valid reply still works
        nav2, _ = peer.recv_new()
        assert nav_time_usec(nav2) == nav_time_usec(nav) + PERIOD_US
        peer.answer(nav2)
        run_lockstep(peer, 5)
        plant.proc.send_signal(signal.SIGINT)
        assert plant.finish() == 0
    finally:
        peer.close()
    f = plant.final()
    assert int(f["malformed"]) == n_junk == 3000, f
    assert f["dropped"] == "2" and f["stale"] == "1" and f["accepted"] == "42"
    assert f["peer_losses"] == "0"
    assert re.search(r"status: t=\d+\.\d+s steps/s=\d+ peer=127\.0\.0\.1:\d+", plant.text())
    assert "SIGINT: stopping" in plant.text()


def test_port_taken_exits_nonzero_with_a_clear_message(plants):
    taken = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    taken.bind((HOST, 0))
    port = taken.getsockname()[1]
    try:
        plant = plants(listen=f"{HOST}:{port}", wait_ready=False)
        rc = plant.finish(timeout=60)
    finally:
        taken.close()
    assert rc == 1
    assert f"cannot listen on {HOST}:{port}" in plant.text()
    assert "in use" in plant.text().lower()


def test_unreachable_trim_exits_nonzero():
    cmd = [sys.executable, "-m", "sitl.cli", "serve", "--altitude-m", "10000",
           "--airspeed-mps", "40", "--listen", f"{HOST}:0"]
    r = subprocess.run(cmd, capture_output=True, text=True, timeout=60, cwd=ROOT)
    assert r.returncode != 0 and "cannot trim at 10000 m, 40 m/s" in r.stderr
    assert "listening" not in r.stderr


def test_sigterm_before_any_peer_exits_zero(plants):
    plant = plants("--speed", "1")
    time.sleep(0.2)
    os.kill(plant.proc.pid, signal.SIGTERM)
    assert plant.finish() == 0
    f = plant.final()
    assert f["state"] == "waiting" and f["t"] == "0.000s" and f["accepted"] == "0"
