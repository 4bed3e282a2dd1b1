"""The plant served over the MAVLink link, sans-IO: datagrams and wall times in, datagrams out.

:class:`PlantServer` owns the plant state ``x``, the applied controls ``u``, the simulation
time (the control-step counter: ``time_us = steps * control_period_us``, never the wall clock
or a packet count) and the peer. It does no I/O and never sleeps: the caller (``sitl.app``)
hands it each received datagram with :meth:`PlantServer.on_datagram`, calls
:meth:`PlantServer.poll` at :meth:`PlantServer.next_deadline`, and sends what
:meth:`PlantServer.datagrams_to_send` returns.

Lockstep. Every sample goes out as one datagram (``sitl.sensors.plant_datagram``, the
compiled twin of ``sitl.link.encode_plant_frame``). The plant
advances one control period (``substeps`` RK4 steps of ``plant_dt_s`` with the controls held)
only when a HIL_ACTUATOR_CONTROLS whose ``time_usec`` equals the last sample's arrives; its
controls are applied over that period. The new sample is computed at once and released when
the pacer (``sitl.clock``) says it is due.

The peer is whoever sent the last valid reply. States:

``waiting``  no peer yet: the current sample (the trim, time 0) is re-published every
             ``republish_interval_s`` to the candidates: ``initial_peer`` and every address
             that sent a valid MAVLink frame (a HEARTBEAT, a stale reply: a *hello*); a hello
             is answered with the current sample at once.
``live``     lockstep with ``peer``. An unanswered sample is re-sent after the
             retransmission timeout (a lost datagram; see *Retransmission*); no valid reply for
             ``peer_timeout_s`` -> ``held``. A valid reply from another address replaces the
             peer (counted as a peer loss).
``held``     the peer was lost: the controls are held (not applied: the plant does not
             advance), the current sample is re-published to the old peer and to hellos, and
             lockstep resumes with whoever answers the current sample's ``time_usec``.

Retransmission. With ``republish_interval_s = None`` (the default) the timeout in ``live`` is
derived from the measured round trip, as TCP's RTO is (RFC 6298, with its rule of Karn and
Partridge: a sample that was re-sent gives no round-trip measurement, its reply is ambiguous):
:data:`RTO_RTT_FACTOR` (2) times the median of the last :data:`RTT_WINDOW` round trips (first send
of a sample -> its accepted reply), clamped to :data:`RTO_MIN_S` .. :data:`RTO_MAX_S`
(:data:`RTO_MAX_S` before any measurement). The median, not the mean plus deviation of RFC
6298, because a loopback round trip is a few hundred us with rare long stalls (a garbage
collection, a scheduler slice) that must not inflate the timeout. While ``waiting`` or
``held`` the sample is re-published every :data:`IDLE_REPUBLISH_S`. A number for
``republish_interval_s`` (``--republish-s``) fixes the interval in every state instead.
A lost datagram in either direction then costs one timeout, a few round trips, where a fixed
0.5 s made 5 % loss 79x slower (``benchmarks/bench_link_faults.py``).

Session. Every frame carries the plant's session id (``autopilot.protocol.ACT_SESSION_ID``),
drawn from ``os.urandom`` when the server is created (``ServerConfig.session_id`` fixes it):
the autopilot tells a new plant process from a late frame of this one by it, never by the
simulation time going backwards.

Sim-time hold (``clock: hold, step N``): a COMMAND_LONG to the plant's ids with
``MAV_CMD_USER_3`` (:data:`MAV_CMD_HOLD`), param1 = hold-at simulation time [s] (rounded to
the nearest control step; negative clears), answered with COMMAND_ACK, makes the plant stop
before publishing the sample at that time: once it is computed it is not sent (nor re-sent,
nor given to hellos) until the hold moves past it or is cleared, and the requester is told
with a NAMED_VALUE_INT ``HOLD`` (``time_boot_ms`` = the held sample's time [ms], ``value``
= its step number). ``ServerConfig.hold_at_s = 0`` (``--hold-at-start``) starts held at
t = 0; there, and only there (no step taken yet), each address that says hello is sent the
held sample once (*priming*: an autopilot takes its references from it without flying it,
``f16-autopilot --prime-first-frame``); the release then publishes it normally. Releasing
re-anchors the pacer, so a hold costs no catch-up burst. A launcher uses this to deliver
ground-station commands at exact simulation steps (``gcs_tools.flight.launcher``).

Both timeouts are wall-clock liveness measures and are not scaled by the speed factor: in
lockstep no simulation time passes while the plant waits, so a peer that is slow in wall time
is not late in simulation time. Replies with another ``time_usec`` are counted as stale and
ignored; NaN controls and corrupt bytes are dropped and counted (``sitl.link``); nothing a
peer sends makes the server raise.
"""

from __future__ import annotations

import math
import os
from collections import deque
from collections.abc import Iterable
from dataclasses import dataclass, field, fields
from enum import StrEnum
from typing import TYPE_CHECKING, Any

import numpy as np
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from autopilot import protocol
from autopilot.protocol import MAV_CMD_HOLD
from autopilot.protocol.framesign import FrameSigner
from sitl.clock import Pacer, PacingConfig, format_speed
from sitl.link import (
    MESSAGES_PER_FRAME,
    ActuatorDecoder,
    ActuatorFrame,
    CommandLong,
    ParamRequest,
    Rejected,
    RejectReason,
)
from sitl.plant import DEFAULT_PLANT_DT_S, plant_advance
from sitl.sensors import plant_datagram
from sitl.units import RAD_TO_DEG

if TYPE_CHECKING:
    from sitl.environment import PlantEnvironment
    from sitl.simparams import SimParamTable

__all__ = [
    "Address",
    "PeerState",
    "PlantDiverged",
    "PlantServer",
    "ServerConfig",
    "ServerCounters",
    "format_address",
]

Address = tuple[Any, ...]
"""A socket address as asyncio reports it: ``(host, port)`` for IPv4."""

HOLD_NAME = "HOLD"
"""NAMED_VALUE_INT name of the hold-reached notice."""

MAX_CANDIDATES = 8
"""Hello addresses remembered while there is no live peer (the most recent ones)."""

RTO_RTT_FACTOR = 2.0
"""Adaptive retransmission timeout = this x the median recent round trip. A loss costs about
one timeout where an exchange costs one round trip, so with a fraction f of the exchanges
failing (f = 9.75 % at 5 % loss each way) the wall time grows by ~f x this factor. Measured
on a quiet 2-core machine (benchmarks/bench_link_faults.py, 5 pairs of 30 s flights): 3 gave
a median 1.55x at 5 % loss (goal 1.5x), 2 gives 1.27x; a spurious re-send (a round trip
beyond 2x the median: ~2.5 % of clean steps) costs only a datagram, answered from the
autopilot's last reply."""
RTO_MIN_S = 0.001
"""Lower bound of the adaptive retransmission timeout [s]: a few loop wake-ups (the serve
loop's ``select()`` timer has microsecond resolution); at the floor a loss costs more than
``RTO_RTT_FACTOR`` round trips, so it sits below the round trip of a typical loopback pair
(0.3-0.7 ms)."""
RTO_MAX_S = 0.05
"""Upper bound of the adaptive retransmission timeout, and its value before any round trip
was measured [s]."""
RTT_WINDOW = 32
"""Round trips the median is taken over (the most recent ones)."""
IDLE_REPUBLISH_S = 0.5
"""Re-publishing interval while waiting for a peer or held, with the adaptive timeout [s]."""


def draw_session_id() -> int:
    """A random plant session id, 1 .. ``protocol.SESSION_ID_MAX`` (``os.urandom``)."""
    return int.from_bytes(os.urandom(3), "little") % protocol.SESSION_ID_MAX + 1


def format_address(addr: Address | None) -> str:
    """``host:port`` (``[host]:port`` for IPv6), ``-`` for none."""
    if addr is None:
        return "-"
    host, port = addr[0], addr[1]
    return f"[{host}]:{port}" if ":" in str(host) else f"{host}:{port}"


class PlantDiverged(RuntimeError):
    """The plant state left the representable range (NaN, inf, beyond float32)."""


class PeerState(StrEnum):
    """Where the server stands with its peer (see the module docstring)."""

    WAITING = "waiting"
    LIVE = "live"
    HELD = "held"


@dataclass(frozen=True)
class ServerConfig:
    """How the plant is served; wall-clock quantities are [s] of ``time.monotonic()``."""

    pacing: PacingConfig = field(default_factory=PacingConfig)
    """Speed factor and catch-up bound (``sitl.clock``)."""
    control_period_us: int = 10_000
    """Simulation time between samples (one lockstep exchange) [us]."""
    plant_dt_s: float = DEFAULT_PLANT_DT_S
    """RK4 step [s]; ``control_period_us`` must be a whole number of them."""
    peer_timeout_s: float = 1.0
    """No valid reply for this long (wall clock) and the peer is lost [s]."""
    republish_interval_s: float | None = None
    """An unanswered sample is re-sent this often (wall clock) [s]; None: adaptive (the
    measured round trip in lockstep, :data:`IDLE_REPUBLISH_S` otherwise)."""
    hello_interval_s: float = 0.05
    """A hello from one address is answered at most this often (wall clock) [s]."""
    duration_s: float | None = None
    """Stop once the sample at this simulation time has been sent; None runs forever [s]."""
    initial_peer: Address | None = None
    """Where to publish the first sample before any peer has spoken; None: only to hellos."""
    sysid: int = protocol.PLANT_SYSID
    """MAVLink system id of the plant's frames."""
    compid: int = protocol.PLANT_COMPID
    """MAVLink component id of the plant's frames."""
    hold_at_s: float | None = None
    """Initial sim-time hold [s] (0: wait at t = 0 for a launcher); None: no hold."""
    record: bool = False
    """Keep every released sample for :meth:`PlantServer.take_released` (the state log)."""
    session_id: int | None = None
    """Plant session id carried in every frame, 1 .. ``protocol.SESSION_ID_MAX``; None:
    drawn at random when the server is created (:func:`draw_session_id`)."""
    live_params: bool = False
    """Answer the ``SIM_*`` parameters (``sitl.simparams``) addressed to the plant and fly
    their changes (needs an environment); the state log then always holds the wind
    columns. False: parameter requests are ignored, as before."""

    def __post_init__(self) -> None:
        if not self.control_period_us > 0:
            raise ValueError(f"control_period_us must be positive, got {self.control_period_us}")
        n = self.control_period_us * 1e-6 / self.plant_dt_s
        if not (self.plant_dt_s > 0.0 and abs(n - round(n)) < 1e-9 and round(n) >= 1):
            raise ValueError(f"control period {self.control_period_us} us is not a whole "
                             f"number of plant steps of {self.plant_dt_s} s")
        if not self.peer_timeout_s > 0.0:
            raise ValueError(f"peer_timeout_s must be positive, got {self.peer_timeout_s}")
        if self.republish_interval_s is not None and not self.republish_interval_s > 0.0:
            raise ValueError(
                f"republish_interval_s must be positive, got {self.republish_interval_s}")
        if self.session_id is not None and not 1 <= self.session_id <= protocol.SESSION_ID_MAX:
            raise ValueError(f"session_id must be 1 .. {protocol.SESSION_ID_MAX}, "
                             f"got {self.session_id}")
        if not self.hello_interval_s >= 0.0:
            raise ValueError(f"hello_interval_s must be >= 0, got {self.hello_interval_s}")
        if self.hold_at_s is not None and not (self.hold_at_s >= 0.0
                                               and math.isfinite(self.hold_at_s)):
            raise ValueError(f"hold_at_s must be finite and >= 0, got {self.hold_at_s}")
        if self.duration_s is not None and not (self.duration_s >= 0.0
                                                and math.isfinite(self.duration_s)):
            raise ValueError(f"duration_s must be finite and >= 0, got {self.duration_s}")

    @property
    def substeps(self) -> int:
        """RK4 steps per control period."""
        return round(self.control_period_us * 1e-6 / self.plant_dt_s)


@dataclass
class ServerCounters:
    """What happened on the link (one instance per server; the status line prints them)."""

    steps: int = 0
    """Control periods simulated."""
    frames_sent: int = 0
    """Plant datagrams sent, re-sends included."""
    resent: int = 0
    """Of which re-sends of an unanswered sample (re-publishing while waiting or held)."""
    timeouts: int = 0
    """Retransmission timeouts in lockstep (the peer's answer to a sample did not come)."""
    accepted: int = 0
    """Actuator frames answering the current sample (each advanced the plant once)."""
    clamped: int = 0
    """Actuator frames with a control out of range (clamped by the decoder)."""
    dropped: int = 0
    """Actuator frames dropped for NaN controls."""
    malformed: int = 0
    """Datagrams holding corrupt bytes (garbage, truncated, bad CRC, ...), dropped."""
    stale: int = 0
    """Actuator frames whose time_usec is not the current (sent) sample's, ignored."""
    ignored: int = 0
    """Valid MAVLink frames that are not actuator frames (HEARTBEAT, ...)."""
    hellos: int = 0
    """Addresses sent the current sample because they spoke while there was no live peer."""
    peers: int = 0
    """Times lockstep (re)started with a peer."""
    peer_losses: int = 0
    """Times the peer timed out or was replaced by another address."""
    slips: int = 0
    """Times the pacing gave up catching up a lag beyond max_lag_s (re-anchored)."""
    holds: int = 0
    """Times the plant stopped at a sim-time hold."""
    signing_dropped: int = 0
    """Datagrams dropped by the signing rule (unsigned, wrongly signed, replayed)."""

    def as_dict(self) -> dict[str, int]:
        return {f.name: getattr(self, f.name) for f in fields(self)}


_CORRUPT = frozenset(r for r in RejectReason if r is not RejectReason.NAN_CONTROL)


class PlantServer:
    """Sans-IO plant server (see the module docstring). Never raises on peer input.

    ``params`` is ``sitl.plant.build_params(...)``; ``x0``/``u0`` the initial state and
    controls (the trim); ``now`` the wall time of creation. :meth:`poll` and
    :meth:`on_datagram` raise :class:`PlantDiverged` only when the plant itself diverged.
    """

    def __init__(self, config: ServerConfig, params: np.ndarray, x0: np.ndarray,
                 u0: np.ndarray, now: float, environment: PlantEnvironment | None = None,
                 signer: FrameSigner | None = None) -> None:
        self.config = config
        self.signer = signer
        """MAVLink 2 signing of the link (None: unsigned): every datagram out is signed
        (afresh at each send: a re-sent sample is no replay), every one in must be signed."""
        self._params = params
        self._env = environment if environment is not None and environment.active else None
        """Wind, faults and sensor errors (``sitl.environment``); None: still air, ideal."""
        self._environment = environment  # active or not: live parameters may wake it
        self.sim_params: SimParamTable | None = None
        """The live ``SIM_*`` parameters (``ServerConfig.live_params``); None: off."""
        if config.live_params:
            if environment is None or not hasattr(environment, "set_air"):
                raise ValueError("live SIM_* parameters need the plant's environment "
                                 "(sitl.environment.PlantEnvironment)")
            from sitl.simparams import SimParamTable

            sky = environment.sky
            self.sim_params = (SimParamTable(sky.config.wind, sky.config.turbulence)
                               if sky is not None else SimParamTable.still())
        self._dt = config.plant_dt_s
        self._substeps = config.substeps
        self._period_us = config.control_period_us
        self._duration_us = (None if config.duration_s is None
                             else round(config.duration_s * 1e6))
        self.x = np.array(x0, dtype=np.float64)
        """Plant state at the current sample (``sitl.state`` layout)."""
        self.u = np.array(u0, dtype=np.float64)
        """Controls applied over the last period (held while there is no peer)."""
        self.counters = ServerCounters()
        self.decoder = ActuatorDecoder()
        self.pacer = Pacer(config.pacing)
        self.state = PeerState.WAITING
        self.peer: Address | None = None
        """Address of the live (or last) peer."""
        self.done = False
        """True once the sample at ``duration_s`` has been sent."""
        self.first_step_wall: float | None = None
        self.last_step_wall: float | None = None
        self._seq = 0
        self._candidates: dict[Address, float] = {}  # hello address -> last send [wall]
        if config.initial_peer is not None:
            self._candidates[config.initial_peer] = -math.inf
        self._out: list[tuple[bytes, Address]] = []
        self._notices: list[str] = []
        self._status_wall = now
        self._status_steps = 0
        self._hold_us: int | None = (None if config.hold_at_s is None
                                     else self._to_step_us(config.hold_at_s))
        self._hold_client: Address | None = None  # who is told when the hold is reached
        self._hold_noticed: int | None = None  # time_us of the last HOLD notice / count
        self._primed: set[Address] = set()
        self._released: list[tuple[int, np.ndarray, np.ndarray]] = []
        self._recorded_us = -1
        self._mav = mavlink.MAVLink(None, config.sysid, config.compid)
        self.session_id = (config.session_id if config.session_id is not None
                           else draw_session_id())
        """The session id in every frame (``protocol.ACT_SESSION_ID``)."""
        self._rtts: deque[float] = deque(maxlen=RTT_WINDOW)  # recent round trips [s]
        self._rto_s = RTO_MAX_S
        self._resent_current = False  # the current sample was re-sent (Karn: no RTT)
        self._frame = self._encode()
        self._sent = False  # the current sample has gone out at least once
        self._sent_at = now  # first send of the current sample [wall]
        self._last_send = -math.inf
        self.poll(now)

    # -- queries ---------------------------------------------------------------------------

    @property
    def time_us(self) -> int:
        """Simulation time of the current sample [us]."""
        return self.counters.steps * self._period_us

    @property
    def held(self) -> bool:
        """True while the current sample is at or beyond the sim-time hold."""
        return self._hold_us is not None and self.time_us >= self._hold_us

    @property
    def hold_us(self) -> int | None:
        """The sim-time hold [us] (None: none)."""
        return self._hold_us

    def set_hold(self, hold_at_s: float | None, now: float) -> None:
        """Hold before publishing the sample at ``hold_at_s`` [s] (rounded to the control
        step; None or negative clears). Releasing re-anchors the pacer."""
        was = self.held and not self._sent
        self._hold_us = (None if hold_at_s is None or hold_at_s < 0.0
                         else self._to_step_us(hold_at_s))
        self._hold_noticed = None
        if was and not self.held and self.pacer.anchored:
            self.pacer.anchor(self.time_us, now)
        self.poll(now)

    def take_released(self) -> list[tuple[int, np.ndarray, np.ndarray]]:
        """``(time_us, x, u)`` of each sample published since the last call (with
        ``ServerConfig.record``): the true state and the controls applied over the period
        before it (with an environment, the ``sitl.plant.N_INPUT`` inputs: controls + the
        wind held over the last step)."""
        out, self._released = self._released, []
        return out

    def datagrams_to_send(self) -> list[tuple[bytes, Address]]:
        """Datagrams queued since the last call, with their destinations (drains the queue)."""
        out, self._out = self._out, []
        return out

    def take_notices(self) -> list[str]:
        """Human-readable events since the last call (peer found, lost, replaced)."""
        out, self._notices = self._notices, []
        return out

    def next_deadline(self) -> float | None:
        """Wall time at which :meth:`poll` has work next (None: only input can change
        anything). After :meth:`poll` or :meth:`on_datagram` at ``now`` it is later than
        ``now``."""
        if self.done:
            return None
        if not self._sent:
            return None if self.held else self.pacer.due_at(self.time_us)
        deadline = self._last_send + self.republish_interval_s()
        if self.state is PeerState.LIVE:
            deadline = min(deadline, self._sent_at + self.config.peer_timeout_s)
        return deadline

    def republish_interval_s(self) -> float:
        """The present re-send interval of an unanswered sample [s] (see *Retransmission*)."""
        fixed = self.config.republish_interval_s
        if fixed is not None:
            return fixed
        return self._rto_s if self.state is PeerState.LIVE else IDLE_REPUBLISH_S

    @property
    def rtt_median_s(self) -> float | None:
        """Median of the recent round trips [s] (None before the first)."""
        if not self._rtts:
            return None
        return sorted(self._rtts)[len(self._rtts) // 2]

    def due(self, now: float) -> bool:
        """True when :meth:`poll` at ``now`` has something to do."""
        d = self.next_deadline()
        return d is not None and d <= now

    # -- input -----------------------------------------------------------------------------

    def on_datagram(self, data: bytes, addr: Address, now: float) -> None:
        """Handle one received datagram from ``addr`` at wall time ``now``."""
        c = self.counters
        if self.signer is not None and not self.signer.verify(data):
            c.signing_dropped += 1  # unsigned, wrongly signed or replayed: never acted on
            return
        st = self.decoder.stats
        good_before = st.frames
        events = self.decoder.feed(data)
        good = st.frames - good_before
        c.clamped = st.clamped
        c.dropped = st.nan_dropped
        actuator_frames = 0
        corrupt = False
        for ev in events:
            if isinstance(ev, CommandLong):
                if self._control(ev, addr, now):
                    actuator_frames += 1  # consumed: neither ignored nor a hello
            elif isinstance(ev, ParamRequest):
                if self._param_request(ev, addr):
                    actuator_frames += 1  # consumed: neither ignored nor a hello
            elif isinstance(ev, ActuatorFrame):
                actuator_frames += 1
                if self._sent and not self.done and ev.time_usec == self.time_us:
                    self._accept(ev, addr, now)
                else:
                    c.stale += 1
                    self._hello(addr, now)
            elif isinstance(ev, Rejected):
                if ev.reason in _CORRUPT:
                    corrupt = True
                else:
                    actuator_frames += 1  # a NaN frame is an actuator frame, dropped
        if corrupt:
            c.malformed += 1
        if good > actuator_frames:
            c.ignored += good - actuator_frames
            self._hello(addr, now)
        self.poll(now)

    def poll(self, now: float) -> None:
        """Do what is due at wall time ``now``: release the next sample, re-send an
        unanswered one, declare the peer lost."""
        if self.done:
            return
        cfg = self.config
        if not self._sent:
            if self.held:
                self._on_hold()
                return
            if self.pacer.release(self.time_us, now) > 0.0:
                return
            self.counters.slips = self.pacer.slips
            self._sent = True
            self._sent_at = now
            self._record()
            self._send_current(now, resend=False)
            if self._duration_us is not None and self.time_us >= self._duration_us:
                self.done = True
            return
        # the same sums as next_deadline(): a deadline it reports is always acted upon
        if self.state is PeerState.LIVE and now >= self._sent_at + cfg.peer_timeout_s:
            self._lose_peer(f"no valid reply for {now - self._sent_at:.2f} s")
            self._send_current(now, resend=True)
        elif now >= self._last_send + self.republish_interval_s():
            if self.state is PeerState.LIVE:
                self.counters.timeouts += 1
            self._send_current(now, resend=True)

    # -- status ----------------------------------------------------------------------------

    def status_line(self, now: float, final: bool = False) -> str:
        """One line: simulation time, steps/s since the last status line, peer, counters."""
        c = self.counters
        dt = now - self._status_wall
        rate = (c.steps - self._status_steps) / dt if dt > 0.0 else 0.0
        self._status_wall, self._status_steps = now, c.steps
        head = "final" if final else "status"
        line = (f"{head}: t={self.time_us / 1e6:.3f}s steps/s={rate:.0f} "
                f"peer={format_address(self.peer)} state={self.state.value} "
                f"sent={c.frames_sent} accepted={c.accepted} clamped={c.clamped} "
                f"dropped={c.dropped} malformed={c.malformed} stale={c.stale} "
                f"peer_losses={c.peer_losses} resent={c.resent} ignored={c.ignored} "
                f"hellos={c.hellos} peers={c.peers} slips={c.slips} timeouts={c.timeouts} "
                f"rto_ms={self.republish_interval_s() * 1e3:.2f} "
                f"session={self.session_id:06x}")
        if self.signer is not None:  # MAVLink 2 signing: what the check dropped, by reason
            v = self.signer.counters
            line += (f" signing_dropped={c.signing_dropped} unsigned={v.unsigned} "
                     f"bad_signature={v.bad_signature} replay={v.replay}")
        if self.sim_params is not None:
            p = self.sim_params.counters
            line += (f" sim_params={p.requests} sim_set={p.accepted} "
                     f"sim_refused={p.refused} sim_unknown={p.unknown}")
        if final:
            line += f" mean_steps/s={self.mean_step_rate():.1f}"
        return line

    def mean_step_rate(self) -> float:
        """Control steps per wall second between the first and the last step (0 if < 2)."""
        if self.first_step_wall is None or self.last_step_wall is None:
            return 0.0
        span = self.last_step_wall - self.first_step_wall
        return (self.counters.steps - 1) / span if span > 0.0 else 0.0

    # -- internals -------------------------------------------------------------------------

    def _to_step_us(self, t_s: float) -> int:
        p = self._period_us
        return round(t_s * 1e6 / p) * p

    def _record(self) -> None:
        if self.config.record and self._recorded_us != self.time_us:
            self._recorded_us = self.time_us
            # with a sky, the wind held over the step goes with the controls (u of
            # ``sitl.plant.N_INPUT``): the log then gives the air-relative outputs again
            env = self._env if self.sim_params is None else self._environment
            u = self.u if env is None else env.inputs(self.u)
            self._released.append((self.time_us, self.x, u))

    def _on_hold(self) -> None:
        """The current sample is held: tell the requester (once per hold)."""
        if self._hold_noticed == self.time_us:
            return
        self._hold_noticed = self.time_us
        self.counters.holds += 1
        if self._hold_client is not None:
            msg = mavlink.MAVLink_named_value_int_message(
                (self.time_us // 1000) & 0xFFFFFFFF, HOLD_NAME.encode(), self.counters.steps)
            self._out.append((self._signed(msg.pack(self._mav)), self._hold_client))

    def _control(self, m: CommandLong, addr: Address, now: float) -> bool:
        """A COMMAND_LONG: answered if it is addressed to the plant (True: consumed)."""
        if m.target_system != self.config.sysid or m.target_component != self.config.compid:
            return False
        if m.command != MAV_CMD_HOLD:
            result = mavlink.MAV_RESULT_UNSUPPORTED
        elif not math.isfinite(m.param1):
            result = mavlink.MAV_RESULT_DENIED
        else:
            result = mavlink.MAV_RESULT_ACCEPTED
        # the requester echoed (MAVLink's command protocol): the launcher matches each ACK to
        # its request by the component id it sent the request from
        ack = mavlink.MAVLink_command_ack_message(m.command, result, 0, 0, m.sysid, m.compid)
        self._out.append((self._signed(ack.pack(self._mav)), addr))
        if result == mavlink.MAV_RESULT_ACCEPTED:
            self._hold_client = addr
            self.set_hold(None if m.param1 < 0.0 else m.param1, now)
        return True

    def _param_request(self, req: ParamRequest, addr: Address) -> bool:
        """A parameter request: answered if live parameters are on and it is addressed to
        the plant (True: consumed)."""
        if (self.sim_params is None or req.target_system != self.config.sysid
                or req.target_component != self.config.compid):
            return False
        for msg in self.sim_params.handle(req, self.time_us):
            self._out.append((self._signed(msg.pack(self._mav)), addr))
            self._mav.seq = (self._mav.seq + 1) & 0xFF
        return True

    def _take_param_change(self) -> None:
        """At the step boundary: fly the air the live parameters changed to (from now)."""
        assert self.sim_params is not None and self._environment is not None
        change = self.sim_params.take_change()
        if change is None:
            return
        self._environment.set_air(*change)
        self._env = self._environment if self._environment.active else None

    def _encode(self) -> bytes:
        try:
            if self._env is not None:
                data = self._env.datagram(self.time_us, self.x, self.u, self._seq,
                                          self.config.sysid, self.config.compid,
                                          self.session_id)
            else:
                data = plant_datagram(self.time_us, self.x, self.u, self._params, self._seq,
                                      self.config.sysid, self.config.compid, self.session_id)
        except (OverflowError, ValueError) as exc:
            raise PlantDiverged(f"plant diverged at t={self.time_us / 1e6:.3f} s: {exc}") from exc
        self._seq = (self._seq + MESSAGES_PER_FRAME) & 0xFF
        return data

    def _signed(self, data: bytes) -> bytes:
        return data if self.signer is None else self.signer.sign(data)

    def _targets(self) -> Iterable[Address]:
        if self.state is PeerState.LIVE:
            assert self.peer is not None
            return (self.peer,)
        return tuple(self._candidates)

    def _send_current(self, now: float, resend: bool) -> None:
        c = self.counters
        for addr in self._targets():
            self._out.append((self._signed(self._frame), addr))
            c.frames_sent += 1
            if resend:
                c.resent += 1
            if addr in self._candidates:
                self._candidates[addr] = now
        if resend:
            self._resent_current = True
        self._last_send = now

    def _hello(self, addr: Address, now: float) -> None:
        """A valid frame from ``addr`` while there is no live peer: send it the sample."""
        if (self.held and not self._sent and self.counters.steps == 0
                and addr not in self._primed and self.state is PeerState.WAITING):
            # held at the start: prime the address once with the held sample (t = 0)
            self._primed.add(addr)
            self._candidates[addr] = now
            self.counters.hellos += 1
            self.counters.frames_sent += 1
            self._record()
            self._out.append((self._signed(self._frame), addr))
            return
        if self.state is PeerState.LIVE or not self._sent or self.done:
            return
        last = self._candidates.pop(addr, None)
        self._candidates[addr] = -math.inf if last is None else last  # most recent last
        while len(self._candidates) > MAX_CANDIDATES:
            del self._candidates[next(iter(self._candidates))]
        if last is not None and now - last < self.config.hello_interval_s:
            return
        self.counters.hellos += 1
        self.counters.frames_sent += 1
        self._out.append((self._signed(self._frame), addr))
        self._candidates[addr] = now

    def _lose_peer(self, why: str) -> None:
        c = self.counters
        c.peer_losses += 1
        self.state = PeerState.HELD
        self._candidates = {self.peer: self._last_send} if self.peer is not None else {}
        u = self.u
        self._notices.append(
            f"peer {format_address(self.peer)} lost at t={self.time_us / 1e6:.3f} s ({why}); "
            f"holding controls (throttle {u[0]:.4f}, elevator {u[1] * RAD_TO_DEG:.3f} deg, "
            f"aileron {u[2] * RAD_TO_DEG:.3f} deg, rudder {u[3] * RAD_TO_DEG:.3f} deg) and "
            f"re-publishing the sample every {self.republish_interval_s():g} s")

    def _accept(self, f: ActuatorFrame, addr: Address, now: float) -> None:
        c = self.counters
        if self.state is not PeerState.LIVE or addr != self.peer:
            if self.state is PeerState.LIVE:
                old = self.peer
                self._lose_peer(f"replaced by {format_address(addr)}")
                what = f"replaces {format_address(old)}"
            elif self.state is PeerState.HELD:
                what = ("resumes" if addr == self.peer
                        else f"replaces {format_address(self.peer)}")
            else:
                what = "joins"
            self.state = PeerState.LIVE
            self.peer = addr
            self._candidates.clear()
            c.peers += 1
            self.pacer.anchor(self.time_us, now)
            self._notices.append(
                f"peer {format_address(addr)} {what} at t={self.time_us / 1e6:.3f} s "
                f"(sysid {f.sysid}, compid {f.compid}): lockstep at "
                f"{format_speed(self.config.pacing.speed)}")
        elif not self._resent_current:  # Karn: only an unambiguous reply measures the RTT
            self._measure_rtt(now - self._sent_at)
        c.accepted += 1
        u = np.array((f.throttle, f.elevator_rad, f.aileron_rad, f.rudder_rad))
        if self.sim_params is not None and self.sim_params.pending:
            self._take_param_change()
        if self._env is not None:
            x = self._env.advance(self.x, u, self._substeps)
        else:
            x = plant_advance(self.x, u, self._dt, self._substeps, self._params)
        if not math.isfinite(float(x.sum())):
            raise PlantDiverged(
                f"plant state not finite after the step from t={self.time_us / 1e6:.3f} s")
        self.x = x
        self.u = u
        c.steps += 1
        if self.first_step_wall is None:
            self.first_step_wall = now
        self.last_step_wall = now
        self._frame = self._encode()
        self._sent = False
        self._resent_current = False

    def _measure_rtt(self, rtt_s: float) -> None:
        self._rtts.append(rtt_s)
        median = sorted(self._rtts)[len(self._rtts) // 2]
        self._rto_s = min(max(RTO_RTT_FACTOR * median, RTO_MIN_S), RTO_MAX_S)
