"""Sans-IO ground-station endpoint: any number of ground stations, one command handler.

``GcsEndpoint(core, config)`` takes datagrams with :meth:`GcsEndpoint.feed` (``addr`` is any
hashable the I/O layer uses to answer, normally ``(host, port)``) and queues answers for
:meth:`GcsEndpoint.datagrams_to_send`. It never raises and never blocks. Every state change a
ground station asks for (mode, targets, parameters) goes through
:func:`autopilot.commands.handle`; so does the MANUAL_CONTROL failsafe. Stream rates and
peer bookkeeping are the endpoint's own state.

Clocks: telemetry streams, the MANUAL_CONTROL timeout and every time stamp run on
SIMULATION time (:meth:`on_step` is called once per plant frame, so at N x speed-up the
streams and timeouts scale by N). Only the HEARTBEAT (1 Hz), SYS_STATUS while no plant frames
arrive, peer expiry and STATUSTEXT rate limits use the wall clock (:meth:`tick`).

Peers: the configured targets (``GcsConfig.targets``, PX4's 14550/14540 habit) always get
telemetry; any other address that sends a valid MAVLink frame becomes a peer too and is
forgotten after ``peer_timeout_s`` of wall-clock silence. Each peer has its own sequence
numbers and its own stream intervals.

Robustness: bad CRC, truncated frames, garbage and unknown message ids are dropped and
counted (``stats``, SYS_STATUS errors_comm / drop_rate_comm / errors_count2); valid messages
this autopilot does not handle are counted as ignored (errors_count3). An exception in a
message handler is counted (``internal_errors``) and the message dropped.

Signing (``signer`` keyed, ``f16-autopilot --signing-key``): every frame is judged by
:meth:`autopilot.protocol.signing.LinkSigner.decode` before anything else; what it refuses
(unsigned, wrongly signed, replayed) never reaches a handler and is counted in ``rejected``
(errors_comm); ``autopilot.mavlink.gcs.signing`` reports it and handles SETUP_SIGNING.

The jobs live in their own modules, mixins over :class:`autopilot.mavlink.gcs.base.EndpointBase`
(the shared state and the output queue): ``commands`` (the command table), ``params``,
``streams`` (telemetry), ``manual`` (setpoint streams and the MANUAL_CONTROL failsafe),
``missions`` and ``routing`` (messages addressed to the plant's component go to the plant
link, its answers back). This module holds the inputs: :meth:`GcsEndpoint.feed` (deframing,
peers, the one target check of every message, dispatch), :meth:`GcsEndpoint.tick` and the
node's hooks.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Callable
from pathlib import Path
from typing import Any

from pymavlink.dialects.v20 import all as mav
from pymavlink.dialects.v20 import ardupilotmega as _apm

from autopilot.core import ActuatorCommand, AutopilotCore, Diagnostics
from autopilot.mavlink.gcs.base import SEV_CRITICAL, SEV_INFO, SEV_NOTICE, Cmd, CommandReply, Peer
from autopilot.mavlink.gcs.commands import CommandsMixin
from autopilot.mavlink.gcs.config import Addr, GcsConfig
from autopilot.mavlink.gcs.failsafe import GcsLossMixin
from autopilot.mavlink.gcs.manual import ManualMixin
from autopilot.mavlink.gcs.missions import MissionsMixin
from autopilot.mavlink.gcs.params import ParamsMixin
from autopilot.mavlink.gcs.routing import RoutingMixin
from autopilot.mavlink.gcs.signing import SigningMixin
from autopilot.mavlink.gcs.streams import StreamsMixin
from autopilot.nav import NavState
from autopilot.protocol import wire as fp
from autopilot.protocol.signing import LinkSigner
from autopilot.telemetry import Home, Snapshot

__all__ = ["GcsEndpoint"]

_MAX_MESSAGES_PER_DATAGRAM = 64
_NOTHING_TO_DO = frozenset({"MISSION_ACK"})
"""Valid messages that need no action (the end of a stateless download): not counted as
ignored."""


class GcsEndpoint(CommandsMixin, ParamsMixin, StreamsMixin, ManualMixin, MissionsMixin,
                  SigningMixin, GcsLossMixin, RoutingMixin):
    """The ground-station side of the autopilot (see the module docstring).

    ``signer``: MAVLink 2 signing of this link (:class:`LinkSigner`; None or an unkeyed one:
    off, the default); ``signing_key_path``: its key file, rewritten by SETUP_SIGNING."""

    def __init__(self, core: AutopilotCore, config: GcsConfig | None = None,
                 signer: LinkSigner | None = None,
                 signing_key_path: Path | None = None) -> None:
        super().__init__(core, config, signer)
        self.signing_key_path = signing_key_path
        self._deframer = fp.Deframer(self.stats)
        self._decoder = _apm.MAVLink(None, 0, 0)
        self.signer.configure(self._decoder)
        self._next_heartbeat = -math.inf
        self._routing_init()
        # bounded: only a recording node drains it (per datagram)
        self.handled_commands: deque[tuple[int, bool]] = deque(maxlen=_MAX_MESSAGES_PER_DATAGRAM)
        self.commands_repeated = 0
        self._gcs_last_sim: float | None = None
        self._gcs_lost = self._gcs_pending = False
        self._gcs_silence = 0.0
        for addr in self.config.targets:
            self._peers[addr] = self._new_peer(addr, configured=True)
        self._handlers: dict[str, Callable[[Peer, Any, int, int], None]] = {
            "HEARTBEAT": self._on_heartbeat,
            "COMMAND_LONG": self._on_command_long,
            "COMMAND_INT": self._on_command_int,
            "SET_MODE": self._on_set_mode,
            "PARAM_REQUEST_LIST": self._on_param_request_list,
            "PARAM_REQUEST_READ": self._on_param_request_read,
            "PARAM_SET": self._on_param_set,
            "MANUAL_CONTROL": self._on_manual_control,
            "SET_ATTITUDE_TARGET": self._on_set_attitude_target,
            "SET_POSITION_TARGET_GLOBAL_INT": self._on_set_position_target_global_int,
            "MISSION_REQUEST_LIST": self._on_mission_request_list,
            "MISSION_COUNT": self._on_mission_count,
            "MISSION_CLEAR_ALL": self._on_mission_clear_all,
            "MISSION_ITEM_INT": self._on_mission_item,
            "MISSION_ITEM": self._on_mission_item,
            "MISSION_REQUEST_INT": self._on_mission_request,
            "MISSION_REQUEST": self._on_mission_request,
            "MISSION_SET_CURRENT": self._on_mission_set_current,
            "SETUP_SIGNING": self._on_setup_signing,
        }
        self._commands: dict[int, Callable[[Peer, Cmd], CommandReply]] = {
            mav.MAV_CMD_DO_SET_MODE: self._cmd_do_set_mode,
            mav.MAV_CMD_DO_CHANGE_SPEED: self._cmd_do_change_speed,
            mav.MAV_CMD_DO_CHANGE_ALTITUDE: self._cmd_do_change_altitude,
            mav.MAV_CMD_GUIDED_CHANGE_SPEED: self._cmd_guided_change_speed,
            mav.MAV_CMD_GUIDED_CHANGE_ALTITUDE: self._cmd_guided_change_altitude,
            mav.MAV_CMD_GUIDED_CHANGE_HEADING: self._cmd_guided_change_heading,
            mav.MAV_CMD_USER_1: self._cmd_user_1,
            mav.MAV_CMD_USER_2: self._cmd_user_2,
            mav.MAV_CMD_SET_MESSAGE_INTERVAL: self._cmd_set_message_interval,
            mav.MAV_CMD_GET_MESSAGE_INTERVAL: self._cmd_get_message_interval,
            mav.MAV_CMD_REQUEST_MESSAGE: self._cmd_request_message,
            mav.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES: self._cmd_request_capabilities,
            mav.MAV_CMD_COMPONENT_ARM_DISARM: self._cmd_arm_disarm,
            mav.MAV_CMD_MISSION_START: self._cmd_mission_start,
            mav.MAV_CMD_DO_SET_MISSION_CURRENT: self._cmd_set_mission_current,
        }

    def feed(self, datagram: bytes, addr: Addr, sim_time_s: float, wall_time_s: float) -> None:
        """One datagram from ``addr``. Never raises."""
        st = self.stats
        st.datagrams += 1
        try:
            if math.isfinite(sim_time_s):
                self._sim_time = sim_time_s
            if not isinstance(datagram, bytes):
                datagram = bytes(datagram)
            frames, bad = self._deframer.split(datagram)
            self.rejected += len(bad)
            if not frames:
                return
            peer = self._peers.get(addr)
            if peer is None:
                if len(self._peers) >= self.config.max_peers:
                    self.peers_refused += 1
                    return
                peer = self._peers[addr] = self._new_peer(addr, configured=False)
            peer.last_heard_wall = wall_time_s
            for _id, sysid, compid, seq, values, raw in frames[:_MAX_MESSAGES_PER_DATAGRAM]:
                if values is not None:  # a hot plant message: not ground-station traffic
                    self.ignored += 1
                    continue
                if sysid == self.config.sysid and compid == self.config.compid:
                    self.ignored += 1  # our own traffic echoed back
                    continue
                try:
                    msg, self._verdict = self.signer.decode(raw, self._decoder)
                except Exception:  # noqa: BLE001 - pymavlink raises MAVError and others
                    st.decode_errors += 1
                    self.rejected += 1
                    continue
                if msg is None:  # unsigned, wrongly signed or replayed: never acted on
                    self.rejected += 1
                    continue
                kind = msg.get_type()
                if kind in _NOTHING_TO_DO:
                    continue
                if self._route_to_plant(peer, msg, sysid, compid, seq):
                    continue  # addressed to the plant's component (``routing``)
                handler = self._handlers.get(kind)
                if handler is None or not self._addressed_to_us(kind, msg):
                    self.ignored += 1
                    continue
                try:
                    handler(peer, msg, sysid, compid)
                    self._gcs_heard()
                except Exception:  # noqa: BLE001 - one bad message must not stop the link
                    st.internal_errors += 1
            self.ignored += max(0, len(frames) - _MAX_MESSAGES_PER_DATAGRAM)
        except Exception:  # noqa: BLE001
            st.internal_errors += 1

    def on_reset(self, nav: NavState, restarted: bool) -> None:
        """The core was reset at ``nav`` (first frame, or a new plant process: its session id
        changed)."""
        self._home = Home(nav.north_m, nav.east_m, 0.0)
        p = self.core.params
        self._trim_airspeed = min(max(nav.airspeed_mps, p.airspeed_min_mps), p.airspeed_max_mps)
        for peer in self._peers.values():
            peer.next_due.clear()
        self._manual_armed = False
        self._failsafe_pending = False
        self._sim_time = nav.time_s
        if self._gcs_last_sim is not None:  # a new plant's clock: the silence starts now
            self._gcs_last_sim = nav.time_s
        if restarted:
            self._statustext(f"plant restarted (new session) at t = {nav.time_s:.2f} s: "
                             f"autopilot reset "
                             f"in {self.core.mode.name}", SEV_NOTICE)
        else:
            self._statustext(f"plant link up at t = {nav.time_s:.2f} s, mode "
                             f"{self.core.mode.name}", SEV_INFO)
        self._check_mode_change("reset")

    def set_plant_status(self, flying: bool, lost: bool, rejected: int, good: int,
                         losses: int) -> None:
        """Plant-link state and counters for HEARTBEAT and SYS_STATUS."""
        self._flying = flying
        self._plant_lost = lost
        self._plant_rejected = rejected
        self._plant_good = good
        self._plant_losses = losses

    def on_plant_lost(self, silence_s: float) -> None:
        """The node found no plant frame for ``silence_s`` of wall time."""
        self._plant_lost = True
        self._statustext(f"plant link lost: no frame for {silence_s:.1f} s (wall); holding",
                         SEV_CRITICAL)
        self._broadcast(self._heartbeat())
        self._broadcast(self._sys_status())

    def on_plant_regained(self, nav: NavState) -> None:
        """Plant frames flow again."""
        self._plant_lost = False
        self._statustext(f"plant link regained at t = {nav.time_s:.2f} s", SEV_INFO)
        self._broadcast(self._heartbeat())

    def on_step(self, nav: NavState, command: ActuatorCommand, diagnostics: Diagnostics,
                wall_time_s: float) -> None:
        """A plant frame was flown: failsafes and telemetry on its simulation time."""
        try:
            t = nav.time_s
            self._sim_time = t
            if self._home is None:
                self._home = Home(nav.north_m, nav.east_m, 0.0)
            self._snapshot = Snapshot(nav, command, diagnostics, self.core.targets,
                                      self.core.params, self._home, self.config.origin)
            self._cache.clear()
            self._manual_failsafe(nav)
            self._gcs_loss_failsafe(nav)
            self._fly_mission(nav)
            for peer in self._peers.values():
                self._stream(peer, t)
        except Exception:  # noqa: BLE001
            self.stats.internal_errors += 1

    def tick(self, wall_time_s: float, unix_time_s: float | None = None) -> None:
        """Wall-clock duties: HEARTBEAT, SYS_STATUS while no plant frames flow, peer expiry,
        the signing timestamp (``unix_time_s``: the Unix clock [s]) and its reports."""
        try:
            self._signing_tick(wall_time_s, unix_time_s)
            if wall_time_s >= self._next_heartbeat:
                if self._next_heartbeat == -math.inf or \
                        wall_time_s - self._next_heartbeat > self.config.heartbeat_period_s:
                    self._next_heartbeat = wall_time_s
                self._next_heartbeat += self.config.heartbeat_period_s
                self._broadcast(self._heartbeat())
                if not self._flying or self._plant_lost:
                    self._broadcast(self._sys_status())
            self.mission.tick(wall_time_s)
            self._drain_mission()
            timeout = self.config.peer_timeout_s
            stale = [a for a, p in self._peers.items()
                     if not p.configured and wall_time_s - p.last_heard_wall > timeout]
            for a in stale:
                del self._peers[a]
        except Exception:  # noqa: BLE001
            self.stats.internal_errors += 1

    def report(self, text: str, severity: int = SEV_CRITICAL) -> None:
        """STATUSTEXT to every ground station (events found outside this endpoint)."""
        self._statustext(text, severity)

    def datagrams_to_send(self) -> list[tuple[bytes, Addr]]:
        """Everything queued since the last call, in order: (datagram, address)."""
        out, self._out = self._out, []
        return out

    @property
    def peers(self) -> tuple[Addr, ...]:
        """Addresses served now."""
        return tuple(self._peers)

    def _on_heartbeat(self, peer: Peer, msg: Any, sysid: int, compid: int) -> None:
        peer.sysid, peer.compid = sysid, compid

    def _addressed_to_us(self, kind: str, msg: Any) -> bool:
        """The one target check of every handled message: system 0 / component 0 are
        broadcasts; HEARTBEAT has no target."""
        if kind == "HEARTBEAT":
            return True
        if kind == "MANUAL_CONTROL":
            return self._for_us(msg.target)
        if kind == "SET_MODE":
            return self._for_us(msg.target_system)
        return self._for_us(msg.target_system, msg.target_component)

    def _for_us(self, target_system: int, target_component: int | None = None) -> bool:
        if target_system not in (0, self.config.sysid):
            return False
        return target_component is None or target_component in (0, self.config.compid)
