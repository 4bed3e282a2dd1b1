"""One ground station of ``benchmarks/soak.py``: random valid commands at a steady rate of
simulation time, through THE ground-station client (``gcs_tools.link``).

Run as a child process by the soak (``python benchmarks/soak_gcs.py JSON``): it opens a
:class:`~gcs_tools.link.adapters.BlockingLink` (``udpin``: the autopilot's ``--gcs`` target;
``udpout``: a station that connects out to ``--gcs-listen``), prints ``port N`` once bound
and ``heard`` at the vehicle's first HEARTBEAT, flies until a line arrives on stdin, then
prints one JSON summary line.

What it sends (one action every ``period_s`` of the simulation time it receives, from a
``random.Random`` seeded by the soak's seed and the station's index):

- a mode change (ATTITUDE, PILOT or AUTOPILOT: MISSION needs a mission, none is loaded);
- a target the mode it last saw accepts (``autopilot.commands``' table): USER_1 attitude
  (alpha/beta/roll, ATTITUDE; roll in PILOT and AUTOPILOT), USER_2 load factor (PILOT),
  DO_CHANGE_ALTITUDE / GUIDED_CHANGE_ALTITUDE / GUIDED_CHANGE_HEADING (AUTOPILOT),
  DO_CHANGE_SPEED (every mode), all inside :data:`SAFE` (which lies inside every envelope the
  parameter sets below can make);
- a PARAM_SET of a ``PARAM_TABLE`` entry (this station's half of the names: the two never
  set the same one, so a PARAM_VALUE answers exactly one request) at its default times
  0.8..1.25, clipped to the entry's range;
- and, when the state leaves :data:`SAFE`'s box, the safety pilot's commands instead
  (AUTOPILOT, altitude 6000 m, 200 m/s): random valid inputs must not fly the jet into the
  ground, which would end the soak for a reason that is not the link's.

Every command waits for its answer (COMMAND_ACK of its id; PARAM_VALUE with the value sent
or PARAM_ERROR of the name) through :class:`~gcs_tools.link.request.Request`, a 1 s wall
timeout and 3 resends; a command without an answer after them counts as unanswered.
Telemetry is checked on the way: the largest step of ATTITUDE ``time_boot_ms`` (simulation
time) between consecutive samples, samples going backwards, the last SYS_STATUS
``errors_comm``.
"""

from __future__ import annotations

import json
import math
import os
import random
import socket
import struct
import sys
import threading
import time
from collections import Counter
from dataclasses import dataclass, fields
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from pymavlink.dialects.v20 import all as mav  # noqa: E402

from autopilot.control.params import PARAM_TABLE, ControlParams  # noqa: E402
from autopilot.protocol import CustomMode  # noqa: E402
from gcs_tools.link.adapters import BlockingLink  # noqa: E402
from gcs_tools.link.protocol import (  # noqa: E402
    Ack,
    Event,
    GcsProtocol,
    ParamError,
    ParamValue,
    StatusText,
    Telemetry,
    VehicleHeartbeat,
    result_name,
)
from gcs_tools.link.request import Request  # noqa: E402

RCVBUF_BYTES = 4 * 1024 * 1024
"""Receive buffer of the station's socket: at ``--speed max`` the default telemetry (~130
messages per simulated second) arrives ~50x faster than in real time; 4 MB (this machine's
``net.core.rmem_max``) holds a few seconds of it through a scheduler stall."""
REQUEST_TIMEOUT_S = 1.0
"""Wall-clock wait for one attempt's answer [s]."""
REQUEST_RETRIES = 3
"""Resends after the first attempt."""
EXCLUDED_PARAMS = frozenset({"CTL_RATE_HZ"})
"""Not set: the plant's control period is fixed (10 ms); another law rate is another
experiment, not a soak of the link."""


@dataclass(frozen=True)
class SafeBox:
    """Where random targets are drawn, and the state box the safety pilot keeps."""

    altitude_m: tuple[float, float] = (3000.0, 9000.0)
    airspeed_mps: tuple[float, float] = (160.0, 250.0)
    climb_rate_mps: tuple[float, float] = (5.0, 30.0)
    alpha_deg: tuple[float, float] = (1.0, 6.0)
    beta_deg: tuple[float, float] = (-1.0, 1.0)
    roll_deg: float = 30.0
    """|roll| target in ATTITUDE and PILOT [deg]."""
    bank_deg: float = 20.0
    """|roll| target in AUTOPILOT [deg] (below LIM_BANK x 0.8)."""
    nz_g: tuple[float, float] = (0.8, 1.4)
    state_altitude_m: tuple[float, float] = (2000.0, 11000.0)
    state_airspeed_mps: tuple[float, float] = (130.0, 320.0)
    state_pitch_deg: float = 35.0
    state_roll_deg: float = 60.0


SAFE = SafeBox()
MODES = (CustomMode.ATTITUDE, CustomMode.PILOT, CustomMode.AUTOPILOT)


@dataclass(frozen=True)
class StationConfig:
    """One station (passed to the child as JSON)."""

    endpoint: str
    """``udpin:127.0.0.1:0`` or ``udpout:127.0.0.1:PORT``."""
    index: int
    """0 or 1: its half of the parameter names and its random stream."""
    seed: int
    period_s: float = 1.0
    """Simulation time between two actions [s]."""
    first_heartbeat_s: float = 0.05
    """HEARTBEAT period until the first telemetry [s, wall]; until the vehicle's HEARTBEAT
    has been heard each one goes with a REQUEST_MESSAGE(HEARTBEAT): the autopilot learns of
    a station from its traffic and streams to it at once, but the station takes nothing from
    a vehicle it has not identified by a HEARTBEAT, which comes unasked only at 1 Hz (wall)
    or on a mode change -- 10-16 s of simulation time at ``--speed max``."""


def _float32(v: float) -> float:
    return float(struct.unpack("<f", struct.pack("<f", v))[0])


class Plan:
    """The random action stream of one station (no I/O): :meth:`next` -> an action."""

    def __init__(self, cfg: StationConfig) -> None:
        self.rng = random.Random(f"soak/{cfg.seed}/{cfg.index}")
        names = [n for n in PARAM_TABLE if n not in EXCLUDED_PARAMS]
        self.param_names = names[cfg.index::2]
        self._defaults = ControlParams()
        self._int_fields = {f.name for f in fields(ControlParams) if f.type in (int, "int")}

    def param_value(self, name: str) -> float:
        spec = PARAM_TABLE[name]
        default = float(getattr(self._defaults, spec.field))
        if default == 0.0:
            v = spec.min_value + self.rng.uniform(0.0, 0.2) * (spec.max_value - spec.min_value)
        else:
            v = default * math.exp(self.rng.uniform(math.log(0.8), math.log(1.25)))
        v = min(max(v, spec.min_value), spec.max_value)
        return float(round(v)) if spec.field in self._int_fields else v

    def unsafe(self, t: Telemetry) -> str | None:
        """Which edge of the state box the vehicle is beyond (None: inside it)."""
        alt, spd, pitch, roll = t.altitude_m, t.airspeed_mps, t.pitch_rad, t.roll_rad
        if alt is None or spd is None or pitch is None or roll is None:
            return "no state yet"
        for name, v, lo, hi in (
                ("altitude", alt, *SAFE.state_altitude_m),
                ("airspeed", spd, *SAFE.state_airspeed_mps),
                ("pitch", abs(math.degrees(pitch)), 0.0, SAFE.state_pitch_deg),
                ("roll", abs(math.degrees(roll)), 0.0, SAFE.state_roll_deg)):
            if v < lo:
                return f"{name} low"
            if v > hi:
                return f"{name} high"
        return None

    def recovery(self, mode: int, step: int) -> tuple[Any, ...]:
        """The safety pilot's next command (AUTOPILOT, then mid-box altitude and speed)."""
        if mode != CustomMode.AUTOPILOT:
            return ("cmd", mav.MAV_CMD_DO_SET_MODE,
                    (mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, int(CustomMode.AUTOPILOT)))
        if step % 2 == 0:
            return ("cmd", mav.MAV_CMD_DO_CHANGE_ALTITUDE, (6000.0, mav.MAV_FRAME_GLOBAL))
        return ("cmd", mav.MAV_CMD_DO_CHANGE_SPEED, (0.0, 200.0, -1.0))

    def next(self, mode: int) -> tuple[Any, ...]:
        """A random action for a vehicle last seen in ``mode``."""
        r, u = self.rng, self.rng.uniform
        x = r.random()
        if x < 0.1:
            return ("cmd", mav.MAV_CMD_DO_SET_MODE,
                    (mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, int(r.choice(MODES))))
        if x < 0.3:
            name = r.choice(self.param_names)
            return ("param", name, self.param_value(name))
        if x < 0.45:
            return ("cmd", mav.MAV_CMD_DO_CHANGE_SPEED, (float(r.choice((0, 1))),
                                                        u(*SAFE.airspeed_mps), -1.0))
        if mode == CustomMode.ATTITUDE:
            nan = math.nan
            alpha = u(*SAFE.alpha_deg) if r.random() < 0.7 else nan
            beta = u(*SAFE.beta_deg) if r.random() < 0.3 else nan
            roll = u(-SAFE.roll_deg, SAFE.roll_deg) if r.random() < 0.7 or alpha != alpha \
                else nan
            return ("cmd", mav.MAV_CMD_USER_1, (alpha, beta, roll))
        if mode == CustomMode.PILOT:
            if r.random() < 0.7:
                return ("cmd", mav.MAV_CMD_USER_2, (u(*SAFE.nz_g), u(-SAFE.roll_deg,
                                                                     SAFE.roll_deg)))
            return ("cmd", mav.MAV_CMD_USER_1, (math.nan, math.nan,
                                                u(-SAFE.roll_deg, SAFE.roll_deg)))
        y = r.random()  # AUTOPILOT
        if y < 0.3:
            return ("cmd", mav.MAV_CMD_DO_CHANGE_ALTITUDE, (u(*SAFE.altitude_m),
                                                           float(r.choice((0, 3)))))
        if y < 0.5:
            return ("cmd", mav.MAV_CMD_GUIDED_CHANGE_ALTITUDE,
                    (0.0, 0.0, u(*SAFE.climb_rate_mps), 0.0, 0.0, 0.0, u(*SAFE.altitude_m)))
        if y < 0.8:
            return ("cmd", mav.MAV_CMD_GUIDED_CHANGE_HEADING, (1.0, u(0.0, 360.0)))
        return ("cmd", mav.MAV_CMD_USER_1, (math.nan, math.nan,
                                            u(-SAFE.bank_deg, SAFE.bank_deg)))


class _SysStatusTap:
    """Reads errors_count1/2 (plant / ground-station link drops) from every SYS_STATUS
    datagram (GcsProtocol keeps only their sum, errors_comm); decodes nothing else."""

    def __init__(self) -> None:
        self._codec = mav.MAVLink(None)
        self.count1: int | None = None
        self.count2: int | None = None
        self.seen = 0
        """SYS_STATUS datagrams decoded."""

    def received(self, datagram: bytes) -> None:
        if len(datagram) > 10 and datagram[0] == mav.PROTOCOL_MARKER_V2 and \
                int.from_bytes(datagram[7:10], "little") == mav.MAVLINK_MSG_ID_SYS_STATUS:
            try:
                m = self._codec.decode(bytearray(datagram))
            except Exception:  # noqa: BLE001 - garbage is counted by the protocol
                return
            self.count1, self.count2 = int(m.errors_count1), int(m.errors_count2)
            self.seen += 1

    def sent(self, datagram: bytes) -> None:
        pass


class Station:
    """The station's state and counters around one :class:`GcsProtocol`."""

    def __init__(self, cfg: StationConfig) -> None:
        self.cfg = cfg
        self.sys_status = _SysStatusTap()
        self.proto = GcsProtocol(heartbeat_period_s=cfg.first_heartbeat_s,
                                 taps=[self.sys_status])
        self.link = BlockingLink.open(cfg.endpoint, self.proto)
        if self.link.local_address[1] == 0:  # udpout: bind before the first send, loopback
            self.link.sock.bind(("127.0.0.1", 0))
        self.link.sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, RCVBUF_BYTES)
        self.link.listeners.append(self._on_event)
        self.plan = Plan(cfg)
        self.mode: int | None = None
        self.heard = False
        """A vehicle HEARTBEAT has arrived (announced with a line ``heard`` on stdout)."""
        self.first_t: float | None = None
        self.last_t: float | None = None
        self.max_gap_s = 0.0
        self.max_gap_at_s: float | None = None
        self.samples = 0
        self.backwards = 0
        self.results: Counter[str] = Counter()
        self.sent: Counter[str] = Counter()
        self.unanswered: list[str] = []
        self.resends = 0
        self.recoveries: Counter[str] = Counter()
        """Safety-pilot actions by the edge of the box that called for them."""
        self.texts: Counter[int] = Counter()
        self.text_samples: list[tuple[float | None, str]] = []
        """STATUSTEXTs of severity ERROR or worse: (simulation time of the last sample, text)."""

    def _on_event(self, ev: Event) -> None:
        if isinstance(ev, Telemetry):
            t = ev.time_s
            if t is None:
                return
            self.samples += 1
            if self.last_t is None:
                self.first_t = t
                self.proto.heartbeat_period_s = 1.0
            elif t < self.last_t:
                self.backwards += 1
            elif t - self.last_t > self.max_gap_s:
                self.max_gap_s, self.max_gap_at_s = t - self.last_t, self.last_t
            self.last_t = t
        elif isinstance(ev, VehicleHeartbeat):
            if not self.heard:  # the soak starts the flight once both stations have heard
                self.heard = True
                print("heard", flush=True)
            self.mode = ev.custom_mode
        elif isinstance(ev, StatusText):
            self.texts[ev.severity] += 1
            if ev.severity <= mav.MAV_SEVERITY_ERROR and len(self.text_samples) < 20:
                self.text_samples.append((self.last_t, ev.text))

    def _request(self, label: str, send: Any, done: Any) -> Event | None:
        req: Request[Event] = Request(send, done, REQUEST_TIMEOUT_S, REQUEST_RETRIES)
        ans = self.link.request(req)
        self.resends += max(0, req.attempt)
        self.sent[label] += 1
        if ans is None:
            self.unanswered.append(f"{label} at t={self.last_t}")
        return ans

    def act(self, action: tuple[Any, ...]) -> None:
        proto = self.proto
        if action[0] == "param":
            name, value = action[1], action[2]
            want = _float32(value)
            ans = self._request(
                "PARAM_SET", lambda _a: proto.send_param_set(name, value),
                lambda ev: (isinstance(ev, ParamError) and ev.name == name)
                or (isinstance(ev, ParamValue) and ev.name == name and ev.value == want))
            if ans is not None:
                self.results["PARAM_VALUE" if isinstance(ans, ParamValue)
                             else "PARAM_ERROR"] += 1
            return
        command, params = action[1], action[2]
        label = mav.enums["MAV_CMD"][command].name.removeprefix("MAV_CMD_")
        ans = self._request(
            label, lambda attempt: proto.send_command_long(command, params, attempt),
            lambda ev: isinstance(ev, Ack) and ev.command == command)
        if isinstance(ans, Ack):
            self.results[result_name(ans.result)] += 1
            if command == mav.MAV_CMD_DO_SET_MODE and ans.accepted:
                self.mode = int(params[1])

    def fly(self, stop: threading.Event) -> None:
        next_t = self.cfg.period_s * (1.0 + 0.5 * self.cfg.index)
        step = 0
        next_request_wall = -math.inf
        while not stop.is_set():
            now = time.monotonic()
            if self.proto.target is None and now >= next_request_wall:
                self.proto.send_request_heartbeat()  # answered at once (see StationConfig)
                next_request_wall = now + self.cfg.first_heartbeat_s
            self.link.pump(0.02)
            t = self.last_t
            if t is None or t < next_t:
                continue
            next_t = t + self.cfg.period_s
            step += 1
            why = self.plan.unsafe(self.proto.latest)
            if why is not None:
                self.recoveries[why] += 1
                self.act(self.plan.recovery(self.mode or 0, step))
            else:
                self.act(self.plan.next(self.mode or 0))

    def summary(self) -> dict[str, Any]:
        link = self.proto.latest.link
        return {
            "index": self.cfg.index, "samples": self.samples, "first_t_s": self.first_t,
            "last_t_s": self.last_t, "max_gap_s": self.max_gap_s,
            "max_gap_at_s": self.max_gap_at_s, "backwards": self.backwards,
            "sent": dict(self.sent), "answered": sum(self.results.values()),
            "results": dict(self.results), "unanswered": self.unanswered,
            "resends": self.resends, "recoveries": dict(self.recoveries),
            "errors_comm": link.vehicle_errors_comm,
            "errors_count1": self.sys_status.count1, "errors_count2": self.sys_status.count2,
            "sys_status_seen": self.sys_status.seen, "lost_by_seq": link.lost,
            "bad_received": link.bad, "statustext_by_severity": dict(self.texts),
            "error_texts": self.text_samples, "send_errors": self.link.send_errors,
            "unrouted": self.link.unrouted,
        }


def main(argv: list[str] | None = None) -> int:
    args = sys.argv[1:] if argv is None else argv
    cfg = StationConfig(**json.loads(args[0]))
    station = Station(cfg)
    print(f"port {station.link.local_address[1]} pid {os.getpid()}", flush=True)
    stop = threading.Event()

    def wait_stdin() -> None:
        sys.stdin.readline()
        stop.set()

    threading.Thread(target=wait_stdin, daemon=True).start()
    t0 = time.monotonic()
    try:
        station.fly(stop)
    finally:
        out = station.summary()
        out["wall_s"] = time.monotonic() - t0
        print(json.dumps(out), flush=True)
        station.link.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
