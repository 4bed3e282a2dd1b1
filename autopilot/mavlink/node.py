"""The whole autopilot process, sans-IO: plant link + control laws + ground stations.

``AutopilotNode`` is what ``autopilot.app`` wires to two UDP sockets:

- :meth:`AutopilotNode.feed_plant`: a plant datagram (``sitl.link`` layout) -> NavState ->
  :meth:`AutopilotCore.step` -> one HIL_ACTUATOR_CONTROLS echoing the frame's ``time_usec``,
  queued for the sender of the frame (the autopilot is the plant's lockstep peer: exactly one
  answer per decoded frame). The first frame resets the core (``initial_mode``); a frame
  from another plant process (its session id, ``protocol.ACT_SESSION_ID``, differs from the
  flown one's) resets it in the present mode and re-takes home. A frame repeating the last
  answered ``time_usec`` (the plant re-sends a sample whose answer it did not get) is answered
  with the same reply again, without stepping the laws a second time. A frame of the same
  session older than the last flown one (a late or reordered copy on the wire) is *stale*:
  answered with nothing and counted (``plant_stale``), never a reset -- time going backwards
  says nothing about a restart, so the link cannot change the flight. With
  ``NodeConfig.prime_first_frame`` the first frame only resets the core (no step, no reply)
  and is flown when the plant sends it again: a launcher
  can then send the t = 0 commands between the reset and the first step, as the offline loop
  applies them (``gcs_tools.flight.launcher``);
- :meth:`AutopilotNode.feed_gcs`: ground-station datagrams -> :class:`GcsEndpoint`;
- :meth:`AutopilotNode.tick`: wall-clock duties, every few tens of ms: HEARTBEAT to the
  ground stations and to the plant address (so that a plant that waits to learn its peer
  hears from us; the plant ignores it), and plant-loss detection: no frame for
  ``plant_timeout_s`` of WALL time (simulation time stops with the plant, so it cannot
  measure its own absence) -> STATUSTEXT, HEARTBEAT CRITICAL, SYS_STATUS sensors unhealthy;
  the core holds its state until frames return.
"""

from __future__ import annotations

import math
from collections.abc import Hashable
from dataclasses import dataclass, field
from pathlib import Path

from pymavlink.dialects.v20 import all as mav

from autopilot import protocol
from autopilot.control.params import ControlParams
from autopilot.core import ActuatorCommand, AutopilotCore, Diagnostics
from autopilot.mavlink import identity
from autopilot.mavlink.codec import (
    OtherMessage,
    PlantFrameDecoder,
    Rejected,
    encode_actuator_controls,
    nav_time_usec,
)
from autopilot.mavlink.gcs import GcsConfig, GcsEndpoint
from autopilot.modes import Targets
from autopilot.nav import NavState
from autopilot.protocol import CustomMode
from autopilot.protocol.framesign import FrameSigner
from autopilot.protocol.signing import LinkSigner

__all__ = ["AutopilotNode", "CommandRecord", "NodeConfig", "StepRecord"]

_COMMAND_MSGIDS = frozenset((11, 75, 76))  # SET_MODE, COMMAND_INT, COMMAND_LONG

Addr = Hashable


@dataclass(frozen=True)
class StepRecord:
    """One flown plant frame: what the laws saw, sent and tracked (the step log)."""

    time_usec: int
    """The frame's simulation time [us]."""
    nav: NavState
    """The decoded frame."""
    command: ActuatorCommand
    """What was sent to the plant (before the plant's clamping)."""
    diagnostics: Diagnostics
    """The laws' diagnostics of the step."""


@dataclass(frozen=True)
class CommandRecord:
    """A ground-station datagram holding a command: the targets before and after it."""

    time_usec: int
    """Simulation time of the last plant frame [us]."""
    before: Targets
    """Targets before the datagram was handled."""
    after: Targets
    """Targets after."""
    commands: tuple[tuple[int, bool], ...] = ()
    """(MAV_CMD id, repeat) of each command the datagram held (SET_MODE: DO_SET_MODE); a
    repeat was answered and not executed (a resend or a duplicated datagram)."""


@dataclass(frozen=True)
class NodeConfig:
    """Configuration of the autopilot process (built once by ``autopilot.cli``)."""

    sim_addr: Addr = ("127.0.0.1", protocol.SIM_PORT)
    """The plant's address (HEARTBEATs go there until and while it answers)."""
    gcs: GcsConfig = field(default_factory=GcsConfig)
    """Ground-station endpoint."""
    params: ControlParams = field(default_factory=ControlParams)
    """Initial control-law parameters."""
    initial_mode: CustomMode = CustomMode.ATTITUDE
    """Mode the core starts in at the first frame."""
    plant_timeout_s: float = 1.0
    """No plant frame for this long declares the plant link lost [s, wall clock]."""
    plant_heartbeat_period_s: float = 1.0
    """HEARTBEAT period towards the plant [s, wall clock]."""
    prime_first_frame: bool = False
    """The first plant frame only resets the core; it is flown when it arrives again."""
    record: bool = False
    """Keep a :class:`StepRecord` per flown frame for :meth:`AutopilotNode.take_records`."""

    def validate(self) -> NodeConfig:
        self.gcs.validate()
        self.params.validate()
        if not self.plant_timeout_s > 0.0 or not self.plant_heartbeat_period_s > 0.0:
            raise ValueError("plant_timeout_s and plant_heartbeat_period_s must be > 0")
        return self


class AutopilotNode:
    """Sans-IO autopilot process (see the module docstring). Never raises from its inputs."""

    def __init__(self, config: NodeConfig | None = None, core: AutopilotCore | None = None,
                 gcs_signer: LinkSigner | None = None, plant_signer: FrameSigner | None = None,
                 signing_key_path: Path | None = None):
        """``gcs_signer`` / ``plant_signer``: MAVLink 2 signing of the ground-station link
        (key file ``signing_key_path``, rewritten by SETUP_SIGNING) and of the plant link;
        None: unsigned (the default)."""
        self.config = (config if config is not None else NodeConfig()).validate()
        self.core = core if core is not None else AutopilotCore(self.config.params)
        self.decoder = PlantFrameDecoder()
        self.gcs = GcsEndpoint(self.core, self.config.gcs, gcs_signer, signing_key_path)
        self.plant_signer = plant_signer
        """Signs every plant-link datagram and drops every one not signed with its key."""
        self.plant_rejected = 0
        """Plant-link pieces dropped (bad CRC, garbage, incomplete frames...)."""
        self.plant_ignored = 0
        """Other valid messages on the plant socket."""
        self.plant_losses = 0
        """Times the plant link was declared lost."""
        self.step_errors = 0
        """Exceptions in the control step (a bug: the last command is held)."""
        self.nonfinite_commands = 0
        """Control steps whose command had a NaN/inf (a bug: the last finite one is held)."""
        self._out: list[tuple[bytes, Addr]] = []
        self._seq = 0
        self._hb = mav.MAVLink(None, self.config.gcs.sysid, self.config.gcs.compid)
        self._last_t: float | None = None
        self._last_frame_wall = -math.inf
        self._flying = False
        self._lost = False
        self._next_hb = -math.inf
        self._last_cmd: ActuatorCommand | None = None
        self._last_reply: tuple[int, bytes] | None = None  # (time_usec, datagram)
        self._primed_usec: int | None = None  # first frame taken for the reset only
        self._records: list[StepRecord] = []
        self._command_records: list[CommandRecord] = []
        self.plant_repeats = 0
        """Repeated frames answered with the previous reply (the laws not stepped)."""
        self.plant_stale = 0
        """Frames older than the last flown one of the same plant session (not answered)."""
        self.plant_sessions = 0
        """Plant sessions flown (1 after the first frame; +1 per new plant process)."""
        self._session: int | None = None  # session id of the plant being flown
        self._last_usec: int | None = None  # time_usec of the last flown (or primed) frame
        self._plant_addr: Addr | None = None  # where plant frames come from

    # --- views ------------------------------------------------------------------------
    @property
    def sim_time_s(self) -> float:
        """Simulation time of the last plant frame [s] (0 before the first)."""
        return self._last_t if self._last_t is not None else 0.0

    @property
    def flying(self) -> bool:
        """True once plant frames have arrived."""
        return self._flying

    @property
    def plant_lost(self) -> bool:
        return self._lost

    # --- inputs -----------------------------------------------------------------------
    def feed_plant(self, datagram: bytes, addr: Addr, wall_time_s: float) -> None:
        """One datagram on the plant socket."""
        if self.plant_signer is not None and not self.plant_signer.verify(datagram):
            self.plant_rejected += 1  # unsigned, wrongly signed or replayed: never flown
            self._publish_status()
            return
        try:
            for ev in self.decoder.feed(datagram):
                if isinstance(ev, NavState):
                    self._plant_addr = addr
                    self._frame(ev, addr, wall_time_s)
                elif isinstance(ev, Rejected):
                    self.plant_rejected += 1
                elif isinstance(ev, OtherMessage):
                    # the plant's answer to a routed request goes to the station that asked
                    if not self.gcs.from_plant(ev.msg, ev.sysid, ev.compid,
                                              ev.msg.get_seq()):
                        self.plant_ignored += 1
        except Exception:  # noqa: BLE001 - the socket loop must not die
            self.step_errors += 1
        self._publish_status()

    def feed_gcs(self, datagram: bytes, addr: Addr, wall_time_s: float) -> None:
        """One datagram on the ground-station socket."""
        if not (self.config.record and len(datagram) >= 10 and datagram[0] == 0xFD
                and int.from_bytes(datagram[7:10], "little") in _COMMAND_MSGIDS):
            self.gcs.feed(datagram, addr, self.sim_time_s, wall_time_s)
            self._route_to_plant()
            return
        before = self.core.targets
        self.gcs.handled_commands.clear()
        self.gcs.feed(datagram, addr, self.sim_time_s, wall_time_s)
        self._route_to_plant()
        usec = self._last_reply[0] if self._last_reply is not None else 0
        self._command_records.append(CommandRecord(usec, before, self.core.targets,
                                                   tuple(self.gcs.handled_commands)))

    def tick(self, wall_time_s: float, unix_time_s: float | None = None) -> None:
        """Wall-clock duties (call every few tens of ms); ``unix_time_s``: the Unix clock
        [s], which the signing timestamps follow."""
        try:
            if self.plant_signer is not None and unix_time_s is not None:
                self.plant_signer.advance(unix_time_s)
            if self._flying and not self._lost and \
                    wall_time_s - self._last_frame_wall > self.config.plant_timeout_s:
                self._lost = True
                self.plant_losses += 1
                self._publish_status()
                self.gcs.on_plant_lost(wall_time_s - self._last_frame_wall)
            if wall_time_s >= self._next_hb:
                self._next_hb = wall_time_s + self.config.plant_heartbeat_period_s
                hb = identity.heartbeat(self.core.mode, self._flying, self._lost)
                self._hb.seq = self._seq
                self._out.append((self._signed(hb.pack(self._hb)), self.config.sim_addr))
                self._seq = (self._seq + 1) & 0xFF
        except Exception:  # noqa: BLE001
            self.step_errors += 1
        self.gcs.tick(wall_time_s, unix_time_s)

    def _route_to_plant(self) -> None:
        """Ground-station messages addressed to the plant's component, out on the plant
        link (``autopilot.mavlink.gcs.routing``)."""
        for data in self.gcs.take_for_plant():
            addr = self._plant_addr if self._plant_addr is not None else self.config.sim_addr
            self._out.append((self._signed(data), addr))

    def _signed(self, datagram: bytes) -> bytes:
        return datagram if self.plant_signer is None else self.plant_signer.sign(datagram)

    def plant_datagrams(self) -> list[tuple[bytes, Addr]]:
        """Datagrams for the plant (actuator frames, heartbeats), in order."""
        out, self._out = self._out, []
        return out

    def take_records(self) -> list[StepRecord]:
        """Flown frames since the last call (empty unless ``NodeConfig.record``)."""
        out, self._records = self._records, []
        return out

    def take_command_records(self) -> list[CommandRecord]:
        """Command datagrams handled since the last call (empty unless ``record``)."""
        out, self._command_records = self._command_records, []
        return out

    def gcs_datagrams(self) -> list[tuple[bytes, Addr]]:
        """Datagrams for the ground stations, in order."""
        return self.gcs.datagrams_to_send()

    # --- internals --------------------------------------------------------------------
    def _publish_status(self) -> None:
        self.gcs.set_plant_status(self._flying, self._lost, self.plant_rejected,
                                  self.decoder.stats.frames, self.plant_losses)

    def _frame(self, nav: NavState, addr: Addr, wall: float) -> None:
        core = self.core
        t = nav.time_s
        usec = nav_time_usec(nav)
        session = self.decoder.session_id
        same_plant = self._session is not None and session == self._session
        last = self._last_reply
        if same_plant and last is not None and last[0] == usec:
            # the plant re-sent a sample (our answer was lost or late): answer it again,
            # never step the laws twice on one sample
            self.plant_repeats += 1
            self._last_frame_wall = wall
            self._out.append((self._signed(last[1]), addr))  # a fresh signature: no replay
            return
        if same_plant and self._last_usec is not None and usec < self._last_usec:
            self.plant_stale += 1  # a late copy of a sample already flown: no answer
            return
        first = not core.is_reset
        restarted = not first and not same_plant  # a new plant process
        if first or restarted:
            try:
                core.reset(nav, self.config.initial_mode if first else core.mode)
            except ValueError:
                self._reply(nav, addr, self._measured(nav))  # unusable first frame: hold
                return
            self._session = session
            self.plant_sessions += 1
            if first and self.config.prime_first_frame:
                self._primed_usec = usec  # flown when the plant sends it again
                self._last_t = t
                self._last_usec = usec
                self._last_frame_wall = wall
                self._flying = True
                self._publish_status()
                self.gcs.on_reset(nav, False)
                return
        self._primed_usec = None
        self._last_t = t
        self._last_usec = usec
        self._last_frame_wall = wall
        self._flying = True
        if self._lost:
            self._lost = False
            self.gcs.on_plant_regained(nav)
        self._publish_status()
        if first or restarted:
            self.gcs.on_reset(nav, restarted)
        try:
            cmd, diag = core.step(nav)
        except Exception:  # noqa: BLE001 - hold the last command rather than stop
            self.step_errors += 1
            self._reply(nav, addr, self._last_cmd or self._measured(nav))
            return
        if not _finite_command(cmd):  # a law bug: keep the plant flying on the last command
            self.nonfinite_commands += 1
            if self.nonfinite_commands == 1:
                self.gcs.report(f"control law returned a non-finite command at t = "
                                f"{t:.2f} s: holding the last finite one")
            cmd = self._last_cmd or self._measured(nav)
        self._last_cmd = cmd
        self._reply(nav, addr, cmd)
        if self.config.record:
            self._records.append(StepRecord(usec, nav, cmd, diag))
        self.gcs.on_step(nav, cmd, diag, wall)

    @staticmethod
    def _measured(nav: NavState) -> ActuatorCommand:
        def f(x: float, d: float = 0.0) -> float:
            return x if math.isfinite(x) else d

        return ActuatorCommand(f(nav.elevator_rad), f(nav.aileron_rad), f(nav.rudder_rad),
                               f(nav.throttle, 0.5))

    def _reply(self, nav: NavState, addr: Addr, cmd: ActuatorCommand) -> None:
        data = encode_actuator_controls(nav_time_usec(nav), cmd.elevator_rad, cmd.aileron_rad,
                                        cmd.rudder_rad, cmd.throttle, self._seq,
                                        sysid=self.config.gcs.sysid,
                                        compid=self.config.gcs.compid)
        self._seq = (self._seq + 1) & 0xFF
        self._last_reply = (nav_time_usec(nav), data)
        self._out.append((self._signed(data), addr))


def _finite_command(c: ActuatorCommand) -> bool:
    return all(math.isfinite(v) for v in (c.elevator_rad, c.aileron_rad, c.rudder_rad,
                                          c.throttle))
