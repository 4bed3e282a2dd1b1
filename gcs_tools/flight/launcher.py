"""``f16-gcs run SCENARIO --launch``: fly a scenario through the two real processes, as a
ground station, and get the offline loop's record bit for bit.

Processes: ``f16-sitl serve`` (the scenario's aircraft and trim, ``--hold-at-start``,
``--log-csv FILE --log-format f64``) and ``f16-autopilot`` (``--prime-first-frame``, the same
float64 step log, ``--gcs none``,
``--gcs-listen`` an ephemeral port) pointed at it, both on ephemeral loopback ports read from
their start-up lines. The launcher talks MAVLink (the tools' one client, one UDP socket) to
the plant's hold command and to the autopilot's ground-station port.

Why holds. Wall-clock delivery cannot put a command at an exact simulation step, and the
offline loop (:func:`gcs_tools.flight.simulate.simulate`) applies the commands due at step ``k``
after the autopilot has flown step ``k - 1`` and before it flies step ``k``. So for each
command time ``T`` (in order) the launcher

1. sets the plant's sim-time hold at ``T`` (``MAV_CMD_USER_3`` to the plant, see
   ``sitl.server``) and waits for the plant's ``HOLD`` notice: the sample at ``T`` is
   computed and not sent, so the autopilot has flown (and answered) ``T - period`` and
   nothing more;
2. sends the entries due at ``T`` to the autopilot (COMMAND_LONG, one per datagram, each
   awaited: COMMAND_ACK; a refusal stops the run with the ACK result and the STATUSTEXT
   reason); holds and commands are resent on an adaptive timeout (:class:`_Link`), so a
   lossy, duplicating or reordering link costs time, never a different record; each
   request goes out from a component id of its own (:data:`REQUEST_COMPIDS`) that its ACK
   echoes, so a late ACK of an earlier request never answers a later one;
3. moves the hold on, which releases the sample at ``T``.

At ``T = 0`` the autopilot must have taken its references from the first sample (the offline
``core.reset(nav0)``) without flying it: the plant, held at start, primes it with sample 0
once; the autopilot (``--prime-first-frame``) resets on it and flies it when the plant sends
it again at the release; the launcher waits for that reset (HEARTBEAT state ACTIVE, asked
with REQUEST_MESSAGE). The last hold is one step after the end: when it is reached the
autopilot has flown the final sample. Both processes are then stopped (SIGTERM, wait,
SIGKILL as a last resort; a launcher killed before it can stop them leaves no orphans: they
stop themselves, :mod:`gcs_tools.flight.launcher_procs`) and their logs (float64 rows,
:mod:`autopilot.protocol.binlog`: the values bit for bit at a buffer copy per row) merged by
``time_usec`` with the offline loop's own column code
(``fill_plant_columns``/``fill_autopilot_columns``; the plant's outputs are recomputed from
its logged true state with the same compiled ``plant_outputs``), then
metrics and figures as ``f16-gcs simulate`` writes them.

The ground station is the tools' one client: the sans-IO core
(:class:`gcs_tools.link.protocol.GcsProtocol`) under its blocking adapter
(:class:`gcs_tools.link.adapters.BlockingLink`; the launcher is a script, not a server): one
socket, a deadline per wait. Entries become commands through :mod:`gcs_tools.flight.commands`,
the mapping the offline loop uses.
"""

from __future__ import annotations

import contextlib
import json
import math
import re
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from types import SimpleNamespace
from typing import Any

from autopilot.protocol import MAV_CMD_HOLD
from autopilot.protocol.lifeline import FLAG as LIFELINE_FLAG
from gcs_tools.flight.commands import wire_command
from gcs_tools.flight.launcher_procs import LISTENING, ChildProcess, LaunchError, read_listening
from gcs_tools.flight.scenario import Scenario
from gcs_tools.flight.simulate import (
    CONTROL_PERIOD_USEC,
    WIRE_FIELDS,
    AppliedCommand,
    SimulationError,
    SimulationResult,
    build_result,
    fill_autopilot_columns,
    fill_plant_columns,
    fill_wind_columns,
    n_rows_of,
    new_record,
    plan_commands,
    plant_outputs_of,
    step_usec,
    target_changes,
    trim_scenario,
)

__all__ = ["LISTENING", "LaunchConfig", "LaunchError", "launch", "read_listening"]

HOST = "127.0.0.1"


@dataclass(frozen=True)
class LaunchConfig:
    """How to launch and fly."""

    speed: str = "max"
    """The plant's ``--speed`` (1, N or max)."""
    python: str = sys.executable
    """Interpreter that runs both processes."""
    start_timeout_s: float = 60.0
    """Wall time for a process to print its start-up line [s]."""
    step_timeout_s: float = 20.0
    """Wall time allowed beyond the paced duration of each hold interval (at ``max``: its
    duration at 1x) [s]."""
    ack_timeout_s: float = 5.0
    """Wall time to wait for one COMMAND_ACK [s]."""
    stop_timeout_s: float = 5.0
    """Wall time between SIGTERM and SIGKILL [s]."""
    tlog: Path | None = None
    """Write the launcher's MAVLink ``.tlog`` here (both directions of both sessions, as
    any ground station's: a :class:`gcs_tools.link.taps.FrameTap` on the one client)."""
    route: Callable[[str, tuple[str, int]], tuple[str, int]] | None = None
    """Where a process is reached: ``route(name, address)`` with name ``"plant"`` (the
    launcher's hold session), ``"autopilot"`` (its ground-station session) or ``"sim"`` (the
    autopilot's ``--sim``); None: the process itself. The link tests put fault relays
    there."""


class _RoundTrip:
    """The launcher's retransmission timeout: :data:`sitl.server.RTO_RTT_FACTOR` times the
    median of the recent round trips of requests answered at their first attempt (Karn's
    rule: a resent request's answer cannot say which attempt it answers), within
    ``RTO_MIN_S .. RTO_MAX_S``; ``RTO_MAX_S`` before any measurement (as the plant's own)."""

    def __init__(self) -> None:
        from collections import deque

        from sitl.server import RTO_MAX_S, RTT_WINDOW

        self._rtts: deque[float] = deque(maxlen=RTT_WINDOW)
        self.rto_s = RTO_MAX_S
        self.resends = 0
        """Datagrams sent again after a timeout (holds and commands)."""

    def measured(self, rtt_s: float) -> None:
        from sitl.server import RTO_MAX_S, RTO_MIN_S, RTO_RTT_FACTOR

        self._rtts.append(rtt_s)
        median = sorted(self._rtts)[len(self._rtts) // 2]
        self.rto_s = min(max(RTO_RTT_FACTOR * median, RTO_MIN_S), RTO_MAX_S)


class _Duplicates:
    """A datagram tap that says whether the datagram being decoded is an exact copy of a
    recent one (a duplicated datagram: the sender's frame sequence number makes every real
    message differ), so that a late copy of an earlier ACK or notice cannot answer a newer
    request."""

    WINDOW = 64
    """Recent datagrams remembered (the sequence numbers wrap after 256 messages)."""

    def __init__(self) -> None:
        from collections import deque

        self._recent: deque[bytes] = deque(maxlen=self.WINDOW)
        self.repeat = False
        """The datagram being decoded is a copy."""
        self.copies = 0

    def received(self, datagram: bytes) -> None:
        self.repeat = datagram in self._recent
        self.copies += self.repeat
        if not self.repeat:
            self._recent.append(bytes(datagram))

    def sent(self, datagram: bytes) -> None:
        pass


class _NoCopies:
    """The plant session's tap: its datagrams are never flagged as copies (the plant packs
    its ACKs and notices with a fixed sequence number, so equal bytes are the normal case:
    a repeated hold's ACK; a stale one is harmless, the notice decides)."""

    def __init__(self, shared: _Duplicates) -> None:
        self._shared = shared

    def received(self, datagram: bytes) -> None:
        self._shared.repeat = False

    def sent(self, datagram: bytes) -> None:
        pass


REQUEST_COMPIDS = range(25, 100)
"""Component ids the launcher sends its requests from, one per request in turn (MAVLink's
MAV_COMP_ID_USER1 .. USER75, privately managed): both processes echo the requester in their
COMMAND_ACK, so an ACK is matched to its request by command *and* component -- a late ACK
of an earlier request (one of its resends answered first) can never answer the next one,
even of the same command. 75 ids: a request's ACK would have to come 75 requests late."""

NOTICE_RESEND_MIN_S = 0.02
"""Floor of the hold's resend interval while the plant flies to it [s]: the notice is
awaited for as long as the flight to the hold takes, so the hold is repeated at most this
often (a repeat is one datagram for the plant, answered with its ACK and, once the hold is
reached, the notice again)."""


class _Link:
    """The launcher's ground station: one blocking socket
    (:class:`gcs_tools.link.adapters.BlockingLink`) with two sessions of the one protocol
    core, to the plant's hold command and to the autopilot's ground-station port.

    Every request is retransmitted on the adaptive timeout (:class:`_RoundTrip`) through the
    one retry helper (:class:`gcs_tools.link.request.Request`), ``confirmation`` raised on
    each resend: a hold until its ACK and again until its notice (a repeated hold for a hold
    already reached makes the plant send the notice again), a command until its ACK (the
    autopilot executes a request once and answers its repeats with the first result:
    :func:`autopilot.mavlink.gcs.commands.repeat_of`)."""

    def __init__(self, plant: tuple[str, int], autopilot: tuple[str, int],
                 taps: tuple[Any, ...] = ()) -> None:
        from autopilot.protocol import AUTOPILOT_COMPID, AUTOPILOT_SYSID, PLANT_COMPID, PLANT_SYSID
        from gcs_tools.link.adapters import BlockingLink
        from gcs_tools.link.protocol import GcsProtocol

        self.link = BlockingLink((HOST, 0))
        self.copies = _Duplicates()
        # no heartbeats to the plant: its peer is the autopilot, and we must not look like one
        self.plant = GcsProtocol(heartbeat_period_s=None, target=(PLANT_SYSID, PLANT_COMPID),
                                 taps=(_NoCopies(self.copies), *taps))
        self.autopilot = GcsProtocol(heartbeat_period_s=None,
                                     target=(AUTOPILOT_SYSID, AUTOPILOT_COMPID),
                                     taps=(self.copies, *taps))
        self.link.add(self.plant, plant)
        self.link.add(self.autopilot, autopilot)
        self.link.listeners.append(self._seen)
        self.statustexts: list[str] = []
        self.holds: list[int] = []  # time_usec of HOLD notices
        self.rtt = _RoundTrip()
        self._requests = 0
        self.received = 0
        """Messages received from both processes (telemetry included)."""

    def request_compid(self) -> int:
        """The component id of the next request (:data:`REQUEST_COMPIDS`, in turn)."""
        self._requests += 1
        return REQUEST_COMPIDS[self._requests % len(REQUEST_COMPIDS)]

    def _seen(self, ev: Any) -> None:
        from gcs_tools.link.protocol import NamedInt, StatusText

        self.received += 1
        if self.copies.repeat:
            return
        if isinstance(ev, StatusText):
            self.statustexts.append(ev.text)
        elif isinstance(ev, NamedInt) and ev.name == "HOLD":
            self.holds.append(ev.time_boot_ms * 1000)

    def close(self) -> None:
        self.link.close()

    def wait(self, done: Callable[[Any], bool], timeout_s: float, what: str) -> Any:
        """The first event with ``done(event)``; :class:`LaunchError` after ``timeout_s``."""
        ev = self.link.wait(done, timeout_s)
        if ev is None:
            raise LaunchError(f"timed out after {timeout_s:.1f} s waiting for {what}")
        return ev

    def _retried(self, send: Callable[[int], None], done: Callable[[Any], bool],
                 resend_s: float, timeout_s: float, what: str) -> Any:
        """``send(attempt)`` until ``done(event)``, every ``resend_s``, for ``timeout_s``."""
        from gcs_tools.link.request import Request

        retries = max(1, math.ceil(timeout_s / resend_s))
        req: Request[Any] = Request(send, done, resend_s, retries)
        t0 = time.monotonic()
        ev = self.link.request(req)
        self.rtt.resends += max(0, req.attempt)
        if ev is None:
            raise LaunchError(f"timed out after {timeout_s:.1f} s waiting for {what}")
        if req.attempt == 0:
            self.rtt.measured(time.monotonic() - t0)
        return ev

    def command(self, proto: Any, cmd: int, params: list[float], timeout_s: float,
                what: str, compid: int | None = None) -> Any:
        """A COMMAND_LONG from component ``compid`` (default: the next request's), resent
        with ``confirmation`` raised until the COMMAND_ACK of that command to that
        component."""
        from gcs_tools.link.protocol import Ack

        rid = self.request_compid() if compid is None else compid
        return self._retried(
            lambda attempt: proto.send_command_long(cmd, params, min(attempt, 255), rid),
            lambda e: (isinstance(e, Ack) and e.command == cmd and e.target_component == rid
                       and not self.copies.repeat),
            self.rtt.rto_s, timeout_s, what)

    def set_hold(self, t_usec: int | None, timeout_s: float) -> None:
        """Hold the plant at ``t_usec`` (None clears) and wait until it holds there."""
        params = [-1.0 if t_usec is None else t_usec / 1e6]
        self.holds.clear()
        rid = self.request_compid()
        self.command(self.plant, MAV_CMD_HOLD, params, _ack_timeout(timeout_s),
                     "the plant's hold ACK", rid)
        if t_usec is None:
            return
        self._retried(
            lambda attempt: self.plant.send_command_long(MAV_CMD_HOLD, params,
                                                         min(attempt + 1, 255), rid),
            lambda _e: t_usec in self.holds, max(self.rtt.rto_s, NOTICE_RESEND_MIN_S),
            timeout_s, f"the plant to reach t = {t_usec / 1e6:g} s")


def _ack_timeout(timeout_s: float) -> float:
    return max(2.0, min(timeout_s, 10.0))


def _plant_argv(cfg: LaunchConfig, s: Scenario, log: Path,
                environment: Path | None = None) -> list[str]:
    return [cfg.python, "-m", "sitl.cli", "serve", "--altitude-m", repr(s.trim.altitude_m),
            "--airspeed-mps", repr(s.trim.airspeed_mps), "--xcg", repr(s.aircraft.xcg),
            "--aero", s.aircraft.aero, *(["--plant", s.aircraft.plant]
                                         if s.aircraft.plant != "tp1538" else []),
            *(["--turn-rate-deg-s", repr(s.trim.turn_rate_deg_s)]
              if s.trim.turn_rate_deg_s != 0.0 else []),
            "--listen", f"{HOST}:0", "--speed", cfg.speed,
            "--hold-at-start", "--log-csv", str(log), "--log-format", "f64", "--quiet",
            "--status-interval-s", "0", LIFELINE_FLAG,
            *(["--environment", str(environment)] if environment is not None else [])]


def write_environment(scenario: Scenario, logs_dir: Path) -> Path | None:
    """The scenario's ``disturbances:`` / ``uncertainty:`` sections as the plant's
    ``--environment`` file in ``logs_dir`` (None without them). Floats are written in
    shortest round-trip form, so the plant flies exactly the offline loop's values."""
    if not scenario.disturbed:
        return None
    import yaml

    path = logs_dir / "environment.yaml"
    path.write_text(yaml.safe_dump(scenario.environment().model_dump(mode="json"),
                                   sort_keys=False), encoding="utf-8")
    return path


def _autopilot_argv(cfg: LaunchConfig, plant: tuple[str, int], log: Path,
                    controller: str = "backstepping") -> list[str]:
    return [cfg.python, "-m", "autopilot.cli", "--sim", f"{plant[0]}:{plant[1]}",
            "--gcs", "none", "--gcs-listen", f"{HOST}:0", "--mode", "ATTITUDE",
            "--prime-first-frame", "--log-csv", str(log), "--log-format", "f64", LIFELINE_FLAG,
            *(["--controller", controller] if controller != "backstepping" else [])]


_GCS_PORT = re.compile(r"ground-station port ([0-9.]+):(\d+)")


def launch(scenario: Scenario, logs_dir: Path, config: LaunchConfig | None = None,
           say: Callable[[str], None] | None = None) -> SimulationResult:
    """Fly ``scenario`` through both processes; the merged record (as ``simulate``'s).

    Raises :class:`SimulationError` for a refused command (with the partial record),
    :class:`LaunchError` when a process does not start or a wait times out,
    :class:`ScenarioError` when the scenario cannot be trimmed.
    """
    cfg = config or LaunchConfig()
    say = say or (lambda _s: None)
    speed = math.inf if cfg.speed.strip().lower() == "max" else float(cfg.speed)
    params, tr, alpha_trim_deg = trim_scenario(scenario)
    # the set-up entry (index -1: the controller) goes to f16-autopilot as --controller
    plans = [p for p in plan_commands(scenario, alpha_trim_deg) if p[0] >= 0]
    n_rows = n_rows_of(scenario)
    end_usec = (n_rows - 1) * CONTROL_PERIOD_USEC
    logs_dir.mkdir(parents=True, exist_ok=True)
    plant_log, ap_log = logs_dir / "plant.f64", logs_dir / "autopilot.f64"
    for f in (plant_log, ap_log, Path(str(ap_log) + ".commands.jsonl")):
        f.unlink(missing_ok=True)

    procs: list[ChildProcess] = []
    link: _Link | None = None
    applied: list[AppliedCommand] = []
    failure: SimulationError | None = None
    refused_at: int | None = None
    stack = contextlib.ExitStack()
    try:
        plant = ChildProcess("f16-sitl", _plant_argv(cfg, scenario, plant_log,
                                                     write_environment(scenario, logs_dir)))
        procs.append(plant)
        plant_addr = plant.listening(cfg.start_timeout_s)
        route = cfg.route or (lambda _name, addr: addr)
        ap = ChildProcess("f16-autopilot", _autopilot_argv(cfg, route("sim", plant_addr),
                                                           ap_log, scenario.controller))
        procs.append(ap)
        m = ap.wait_for(_GCS_PORT, cfg.start_timeout_s)
        ap_addr = (m.group(1), int(m.group(2)))
        say(f"plant {plant_addr[0]}:{plant_addr[1]}, autopilot ground-station port "
            f"{ap_addr[0]}:{ap_addr[1]}, speed {cfg.speed}")
        if cfg.tlog is not None:
            from gcs_tools.link.taps import FrameTap
            from gcs_tools.recording.tlog import TlogWriter

            tlog = stack.enter_context(TlogWriter(cfg.tlog))
            taps: tuple[Any, ...] = (FrameTap([lambda m, t_us: tlog.write(m.get_msgbuf(), t_us)],
                                              flush=tlog.flush),)
        else:
            taps = ()
        link = _Link(route("plant", plant_addr), route("autopilot", ap_addr), taps)

        def interval(t0: int, t1: int) -> float:
            # at max speed the interval is allowed what it takes at 1x: a long flight on a
            # loaded machine (300 s at ~1,000 steps/s) is slow, not stuck
            paced = (t1 - t0) * 1e-6 / (1.0 if math.isinf(speed) else speed)
            return paced + cfg.step_timeout_s

        link.set_hold(0, cfg.start_timeout_s)
        _wait_primed(link, ap, cfg.start_timeout_s)
        if cfg.tlog is None:
            _streams_off(link, cfg.ack_timeout_s)
        held = 0
        for at_usec in sorted({step_usec(c.at_s) for _i, c, _a, _cmds in plans}):
            if at_usec > end_usec:
                break
            if at_usec != held:
                link.set_hold(at_usec, interval(held, at_usec))
                held = at_usec
            for i, _step, _alpha, cmds in (p for p in plans if step_usec(p[1].at_s) == at_usec):
                for cmd in cmds:
                    answer, reason = _send(link, cmd, cfg.ack_timeout_s)
                    applied.append(AppliedCommand(i, at_usec / 1e6, repr(cmd), answer, reason))
                    if answer != "ACCEPTED":
                        failure = SimulationError(
                            f"{scenario.name}: commands[{i}] at t = {at_usec / 1e6:.2f} s: "
                            f"{cmd!r} refused ({answer}): {reason}")
                        refused_at = at_usec
                        break
                if failure is not None:
                    break
            if failure is not None:
                break
        if failure is None:
            link.set_hold(end_usec + CONTROL_PERIOD_USEC,
                          interval(held, end_usec + CONTROL_PERIOD_USEC))
    finally:
        if link is not None:
            say(f"{link.received} messages received from the two processes")
            link.close()
        for p in reversed(procs):
            p.stop(cfg.stop_timeout_s)
        stack.close()

    rows_expected = n_rows if failure is None else (refused_at or 0) // CONTROL_PERIOD_USEC
    record = _merge(scenario, tr.summary(), alpha_trim_deg, params, plans, applied,
                    plant_log, ap_log, n_rows, rows_expected, failure is None)
    if failure is not None:
        failure.result = record
        raise failure
    return record


def _wait_primed(link: _Link, ap: ChildProcess, timeout_s: float) -> None:
    """Until the autopilot has reset on the primed first sample (HEARTBEAT ACTIVE)."""
    from pymavlink.dialects.v20 import all as mav

    from gcs_tools.link.protocol import VehicleHeartbeat

    deadline = time.monotonic() + timeout_s
    link.autopilot.send_heartbeat()
    while time.monotonic() < deadline:
        if ap.p.poll() is not None:
            raise LaunchError(f"f16-autopilot exited with status {ap.p.returncode}:\n  "
                              f"{ap.tail()}")
        link.autopilot.send_command_long(mav.MAV_CMD_REQUEST_MESSAGE,
                                         [float(mav.MAVLINK_MSG_ID_HEARTBEAT)])
        with contextlib.suppress(LaunchError):
            hb = link.wait(lambda e: isinstance(e, VehicleHeartbeat), 0.5, "HEARTBEAT")
            if hb.system_status == mav.MAV_STATE_ACTIVE:
                return
        time.sleep(0.01)
    raise LaunchError(f"the autopilot did not take the plant's first sample within "
                      f"{timeout_s:g} s")


def _streams_off(link: _Link, timeout_s: float) -> None:
    """Every telemetry stream of the autopilot off for the launcher (MAV_CMD_SET_MESSAGE_INTERVAL,
    interval -1, this peer only), as a ground station asks for what it needs: the launcher
    reads the processes' own logs, not telemetry, and at ``--speed max`` the default streams
    are ~140 messages per simulated second that this process would decode on the cores the
    lockstep pair flies on (300 s of flight: 42,000 messages, ~5 s of CPU). Kept when a tlog
    is written: a tlog records what any ground station sees. The flight is the same either
    way (telemetry never feeds back; tests/test_launcher.py)."""
    from pymavlink.dialects.v20 import all as mav

    from autopilot.mavlink.gcs.config import STREAMS

    for name, msgid in STREAMS.items():
        ack = link.command(link.autopilot, mav.MAV_CMD_SET_MESSAGE_INTERVAL,
                           [float(msgid), -1.0, 0.0, 0.0, 0.0, 0.0, 0.0], timeout_s,
                           f"COMMAND_ACK of the {name} stream off")
        if ack.result != mav.MAV_RESULT_ACCEPTED:
            raise LaunchError(f"the autopilot refused to stop its {name} stream "
                              f"(result {ack.result})")


def _send(link: _Link, cmd: Any, timeout_s: float) -> tuple[str, str]:
    """One command to the autopilot; (result name, STATUSTEXT reason)."""
    from pymavlink.dialects.v20 import all as mav

    from autopilot.commands import SetParam
    from gcs_tools.link.protocol import StatusText, result_name

    if isinstance(cmd, SetParam):
        return _send_param(link, cmd, timeout_s)
    try:
        cmd_id, params = wire_command(cmd)
    except ValueError as e:
        raise LaunchError(str(e)) from None
    link.statustexts.clear()
    ack = link.command(link.autopilot, cmd_id, params, timeout_s, f"COMMAND_ACK of {cmd!r}")
    name = result_name(ack.result)
    if ack.result == mav.MAV_RESULT_ACCEPTED:
        return name, ""
    # the endpoint sends its STATUSTEXT reason right after the ACK
    with contextlib.suppress(LaunchError):
        link.wait(lambda e: isinstance(e, StatusText), 0.5, "STATUSTEXT")
    return name, " ".join(link.statustexts)


def _send_param(link: _Link, cmd: Any, timeout_s: float) -> tuple[str, str]:
    """A scenario parameter as a ground station sets it: PARAM_SET, resent until the
    PARAM_VALUE (or PARAM_ERROR) of that name; ACCEPTED when the vehicle now holds the value
    (float32, as the message carries it), else DENIED with the STATUSTEXT reason (the
    offline handler's result names)."""
    import struct

    from gcs_tools.link.protocol import ParamError, ParamValue, StatusText

    key = cmd.name.strip().upper()
    want = struct.unpack("<f", struct.pack("<f", float(cmd.value)))[0]
    link.statustexts.clear()
    ev = link._retried(
        lambda _attempt: link.autopilot.send_param_set(key, cmd.value),
        lambda e: (isinstance(e, (ParamValue, ParamError)) and e.name == key
                   and not link.copies.repeat),
        link.rtt.rto_s, timeout_s, f"PARAM_VALUE of {cmd!r}")
    if isinstance(ev, ParamValue) and ev.value == want:
        return "ACCEPTED", ""
    with contextlib.suppress(LaunchError):  # the reason follows the old value
        link.wait(lambda e: isinstance(e, StatusText), 0.5, "STATUSTEXT")
    return "DENIED", " ".join(link.statustexts)


def _read_log(path: Path) -> tuple[tuple[str, ...], Any, dict[int, int]]:
    """A process's float64 step log: (columns, rows, time_usec -> index of its last row)."""
    import numpy as np

    from autopilot.protocol.binlog import read_binary_log

    if not path.exists() or path.stat().st_size == 0:
        return (), np.empty((0, 0)), {}
    columns, rows = read_binary_log(path)
    return columns, rows, {int(t): i for i, t in enumerate(rows[:, 0].tolist())}


def _merge(scenario: Scenario, trim_summary: dict[str, float], alpha_trim_deg: float,
           params: Any, plans: list[Any], applied: list[AppliedCommand], plant_log: Path,
           ap_log: Path, n_rows: int, rows_expected: int, completed: bool
           ) -> SimulationResult:
    """The record from the two logs: whole columns at once (:func:`_fill_columns`), checked
    against simulate's per-row column code."""
    from autopilot.protocol import CustomMode

    p_cols, p_rows, p_at = _read_log(plant_log)
    a_cols, a_rows, a_at = _read_log(ap_log)
    p_idx: list[int] = []
    a_idx: list[int] = []
    for k in range(min(n_rows, rows_expected)):  # rows up to the first step either lacks
        t_us = k * CONTROL_PERIOD_USEC
        pi, ai = p_at.get(t_us), a_at.get(t_us)
        if pi is None or ai is None:
            break
        p_idx.append(pi)
        a_idx.append(ai)
    rows = len(p_idx)
    if completed and rows != n_rows:
        raise LaunchError(f"the logs hold {rows} of {n_rows} rows (plant {len(p_at)}, "
                          f"autopilot {len(a_at)})")
    data, wire = new_record(n_rows)
    modes: list[str] = []
    if rows:
        pr, ar = p_rows[p_idx], a_rows[a_idx]
        _fill_columns(scenario, params, p_cols, pr, a_cols, ar, data, wire)
        a_index = {c: i for i, c in enumerate(a_cols)}
        names = {m: CustomMode(m).name for m in set(ar[:, a_index.get("mode", 0)].astype(int)
                                                     .tolist())}
        modes = [names[m] for m in ar[:, a_index.get("mode", 0)].astype(int).tolist()]
    specs = _specs(plans, applied, Path(str(ap_log) + ".commands.jsonl"))
    return build_result(scenario, trim_summary, alpha_trim_deg, data, wire, modes, applied,
                        specs, rows, completed)


def _fill_columns(scenario: Scenario, params: Any, p_cols: tuple[str, ...], pr: Any,
                  a_cols: tuple[str, ...], ar: Any, data: Any, wire: Any) -> None:
    """``data[:n]``, ``wire[:n]`` from the ``n`` matched plant rows ``pr`` and autopilot rows
    ``ar``, bit for bit what simulate's per-row column code writes: the autopilot's columns
    through ``fill_autopilot_columns`` itself (products of whole columns are the products of
    their elements), the plant's with :func:`_plant_block`; the first and last rows are
    then recomputed with the per-row code and must agree (else every row is, so that a
    change of simulate's columns can never make the launcher's record differ)."""
    import numpy as np

    plant_outputs = plant_outputs_of(scenario)

    n = len(pr)
    nx = sum(1 for c in p_cols if c.startswith("x"))
    nu = sum(1 for c in p_cols if c.startswith("u"))  # controls, then the wind with a sky
    xs, us = pr[:, 1:1 + nx], pr[:, 1 + nx:1 + nx + nu]
    row_params = params_by_row(scenario, params, n)
    ys = np.array([plant_outputs(x, u, p)
                   for x, u, p in zip(xs, us, row_params, strict=True)])
    a_index = {c: i for i, c in enumerate(a_cols)}
    val_cols = [(c, a_index[c]) for c in a_cols if c not in ("time_usec", "mode")]
    cols_t = ar.T
    diag = SimpleNamespace(**{c: cols_t[i] for c, i in val_cols})
    cmd = SimpleNamespace(**{c[4:]: cols_t[i] for c, i in val_cols if c.startswith("cmd_")})
    t_s = np.arange(n) * CONTROL_PERIOD_USEC / 1e6
    block = data[:n].T
    fill_autopilot_columns(block, t_s, diag, cmd)  # type: ignore[arg-type]  # columns
    _plant_block(block, xs.T, us.T, ys.T)
    wire[:n, :] = ar[:, [a_index[f"nav_{f}"] for f in WIRE_FIELDS]]

    def row_by_row(k: int, row: Any) -> None:
        x, u = xs[k].copy(), us[k].copy()
        fill_plant_columns(row, x, u, plant_outputs(x, u, row_params[k]))
        if scenario.disturbed:
            fill_wind_columns(row, x, u[4:7] if nu > 4 else np.zeros(3))
        a = ar[k].tolist()
        one_cmd = SimpleNamespace(**{c[4:]: a[i] for c, i in val_cols if c.startswith("cmd_")})
        fill_autopilot_columns(row, k * CONTROL_PERIOD_USEC / 1e6,
                               SimpleNamespace(**{c: a[i] for c, i in val_cols}), one_cmd)

    if scenario.disturbed:  # the wind columns (math.hypot is not numpy's): row by row
        for k in range(n):
            fill_wind_columns(data[k], xs[k], us[k, 4:7] if nu > 4 else np.zeros(3))
    for k in {0, n - 1}:
        row = np.full(data.shape[1], np.nan)
        row_by_row(k, row)
        if row.tobytes() != data[k].tobytes():
            for j in range(n):
                row_by_row(j, data[j])
            return


def params_by_row(scenario: Scenario, params: Any, n: int) -> list[Any]:
    """The plant parameters each of the first ``n`` rows was flown with: ``params``, changed
    by the scenario's actuator faults from the row after the plant step at which each
    begins -- what the plant's (and the offline loop's) ``PlantEnvironment.advance`` does,
    replayed on an environment of the scenario's own (so that an ``effectiveness`` fault's
    forces, hence ``nz_g``, are the offline loop's). Rows share the arrays of one fault
    epoch."""
    import numpy as np

    from gcs_tools.flight.simulate import PLANT_STEPS_PER_PERIOD, plant_environment
    from sitl.environment import PlantEnvironment
    from sitl.plant import DEFAULT_PLANT_DT_S

    faulted = scenario.disturbed and scenario.environment().disturbances.actuator_faults
    env = plant_environment(scenario, params) if faulted else None
    if not isinstance(env, PlantEnvironment):
        return [params] * n
    rows = [params] * min(n, 1)
    current = params
    for k in range(1, n):
        # the last step before row k is step k * S - 1, taken at (k * S - 1) * dt
        env.apply_faults_until((k * PLANT_STEPS_PER_PERIOD - 1) * DEFAULT_PLANT_DT_S)
        if not np.array_equal(env.params, current):
            current = env.params.copy()
        rows.append(current)
    return rows


def _plant_block(block: Any, x: Any, u: Any, y: Any) -> None:
    """``fill_plant_columns`` on whole columns (``block``: the record's columns, transposed;
    ``x``, ``u``, ``y``: states, controls, outputs, one column per row). The per-row code
    reads of ``u`` only the throttle, clipped with ``min``/``max`` of scalars: it is given a
    placeholder in range, then the column is clipped as ``min(max(v, 0.0), 1.0)`` clips
    (the same comparisons, so NaN and -0.0 come out as they do there)."""
    import numpy as np

    from sitl.state import U_THROTTLE

    fill_plant_columns(block, x, np.full(len(u), 0.5), y)
    v = u[U_THROTTLE]
    v = np.where(0.0 > v, 0.0, v)  # max(v, 0.0): 0.0 only when 0.0 > v
    block[_throttle_column()] = np.where(1.0 < v, 1.0, v)  # min(v, 1.0): 1.0 only when 1.0 < v


def _throttle_column() -> int:
    from gcs_tools.flight.simulate import COLUMNS

    return [c for c in COLUMNS if c != "mode"].index("throttle")


def _executed(record: dict[str, Any]) -> bool:
    """A command-log record of one of the launcher's commands, executed: not a repeat (a
    resend or a duplicated datagram, answered and not executed) nor the launcher's own
    housekeeping (REQUEST_MESSAGEs while it waits for the reset, the streams turned off)."""
    from pymavlink.dialects.v20 import all as mav

    own = (mav.MAV_CMD_REQUEST_MESSAGE, mav.MAV_CMD_SET_MESSAGE_INTERVAL)
    return any(not repeat and cmd not in own for cmd, repeat in record.get("commands", ()))


def _specs(plans: list[Any], applied: list[AppliedCommand], commands_log: Path
           ) -> list[Any]:
    """Target changes per accepted entry, from the autopilot's command log (targets before
    the entry's first command and after its last), as the offline loop computes them."""
    from autopilot.commands import SetParam

    if not commands_log.exists():
        return []
    records = [r for line in commands_log.read_text().splitlines() if line
               for r in (json.loads(line),) if _executed(r)]
    # the command log holds COMMAND_LONGs; a scenario's parameters went as PARAM_SETs
    sent = [a for a in applied if not a.command.startswith(f"{SetParam.__name__}(")]
    if len(records) != len(sent):
        raise LaunchError(f"the autopilot logged {len(records)} commands, "
                          f"{len(sent)} were sent")
    by_entry: dict[int, list[dict[str, Any]]] = {}
    for a, r in zip(sent, records, strict=True):
        if a.result == "ACCEPTED":
            by_entry.setdefault(a.index, []).append(r)
    specs: list[Any] = []
    for i, step, alpha, cmds in plans:
        got = by_entry.get(i)
        n_logged = sum(not isinstance(c, SetParam) for c in cmds)
        if got is None or len(got) != n_logged:
            continue  # refused or never sent (or parameters only: no target changes)
        before = SimpleNamespace(**got[0]["before"])
        after = SimpleNamespace(**got[-1]["after"])
        specs.extend(target_changes(step, i, step_usec(step.at_s) / 1e6, alpha, before,
                                    after))
    return specs
