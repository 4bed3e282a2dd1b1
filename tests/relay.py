"""A seeded UDP fault relay on 127.0.0.1, for the link tests and ``benchmarks/``.

:class:`Relay` sits between a client (the autopilot's plant socket: it sends to
:attr:`Relay.port`) and a server (the plant's listen address). Every datagram, in each
direction, goes through :class:`Faults`: lost (alone, or in a burst), duplicated, held back
so that the next one overtakes it (reordering), or delayed. The decisions come from one
``random.Random`` per direction seeded from ``Faults.seed``, so a given sequence of datagrams
meets the same faults; when they happen in wall time depends on the processes, which is the
point: the flight must not.

Runs in a daemon thread (``select`` on two sockets and a timer heap); :meth:`Relay.close`
stops it. :attr:`Relay.counts` says what was done, per direction (``up``: client -> server,
``down``: server -> client).
"""

from __future__ import annotations

import heapq
import random
import select
import socket
import threading
import time
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass, field

HOST = "127.0.0.1"


@dataclass(frozen=True)
class Faults:
    """Fault probabilities per datagram (each direction alike) and their sizes."""

    loss: float = 0.0
    """Probability a datagram is dropped."""
    duplicate: float = 0.0
    """Probability a datagram is sent twice (the copy after ``dup_delay_max_s``, random)."""
    reorder: float = 0.0
    """Probability a datagram is held back until the next one of its direction has gone (or
    ``reorder_hold_max_s`` passed): a later datagram overtakes it."""
    delay: float = 0.0
    """Probability a datagram is delayed by up to ``delay_max_s`` (uniform)."""
    delay_max_s: float = 0.03
    dup_delay_max_s: float = 0.01
    reorder_hold_max_s: float = 0.03
    burst: float = 0.0
    """Probability a datagram starts a burst: it and the next ``burst_len - 1`` are lost."""
    burst_len: int = 4
    seed: int = 0
    script: Callable[[str, bytes, float], float | None] | None = field(default=None,
                                                                       compare=False)
    """A deterministic fault before the random ones: ``script(direction, datagram, now)``
    returns None (no say), a negative number (drop it) or a delay [s] for that datagram."""


@dataclass(order=True)
class _Entry:
    at: float
    n: int
    direction: str = field(compare=False)
    data: bytes = field(compare=False)
    live: bool = field(default=True, compare=False)


class FaultModel:
    """Sans-IO: what :class:`Faults` does to the datagrams of two directions, on any clock.

    :meth:`push` a datagram received at ``now``; :meth:`pop_due` the ones to deliver by
    ``now``, in order; :meth:`next_time` says when the next is due. ``latency_s`` is added to
    every delivery (the wire itself; 0 for the UDP relay, whose wire is real).
    """

    def __init__(self, faults: Faults, latency_s: float = 0.0) -> None:
        self.faults = faults
        self.latency_s = latency_s
        self.counts: dict[str, Counter[str]] = {"up": Counter(), "down": Counter()}
        self._rng = {"up": random.Random(f"{faults.seed}/up"),
                     "down": random.Random(f"{faults.seed}/down")}
        self._burst = {"up": 0, "down": 0}
        self._held: dict[str, _Entry | None] = {"up": None, "down": None}
        self._heap: list[_Entry] = []
        self._n = 0

    def _at(self, t: float, direction: str, data: bytes) -> _Entry:
        self._n += 1
        entry = _Entry(t, self._n, direction, data)
        heapq.heappush(self._heap, entry)
        return entry

    def push(self, direction: str, data: bytes, now: float) -> None:
        f, rng, c = self.faults, self._rng[direction], self.counts[direction]
        c["in"] += 1
        r_burst, r_loss, r_dup, r_reorder, r_delay = (rng.random() for _ in range(5))
        dup_after, delay_by = rng.random(), rng.random()
        at = now + self.latency_s
        scripted = f.script(direction, data, now) if f.script is not None else None
        if scripted is not None:
            c["scripted"] += 1
            if scripted >= 0.0:
                self._at(at + scripted, direction, data)
            return
        if self._burst[direction] > 0:
            self._burst[direction] -= 1
            c["burst_lost"] += 1
            return
        if r_burst < f.burst:
            self._burst[direction] = f.burst_len - 1
            c["burst_lost"] += 1
            return
        if r_loss < f.loss:
            c["lost"] += 1
            return
        if r_dup < f.duplicate:
            c["duplicated"] += 1
            self._at(at + dup_after * f.dup_delay_max_s, direction, data)
        if r_reorder < f.reorder and self._held[direction] is None:
            c["reordered"] += 1
            self._held[direction] = self._at(at + f.reorder_hold_max_s, direction, data)
            return
        if r_delay < f.delay:
            c["delayed"] += 1
            self._at(at + delay_by * f.delay_max_s, direction, data)
            return
        self._at(at, direction, data)
        held = self._held[direction]
        if held is not None:  # overtaken by this one: goes right after it
            self._held[direction] = None
            held.live = False
            self._at(at, direction, held.data)

    def next_time(self) -> float | None:
        while self._heap and not self._heap[0].live:
            heapq.heappop(self._heap)
        return self._heap[0].at if self._heap else None

    def pop_due(self, now: float) -> list[tuple[str, bytes]]:
        out: list[tuple[str, bytes]] = []
        while (t := self.next_time()) is not None and t <= now:
            entry = heapq.heappop(self._heap)
            if self._held[entry.direction] is entry:
                self._held[entry.direction] = None
            out.append((entry.direction, entry.data))
        return out


class Relay:
    """The UDP relay between a client and ``server`` (see the module docstring)."""

    def __init__(self, server: tuple[str, int], faults: Faults) -> None:
        self.server = server
        self.model = FaultModel(faults)
        self.front = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.front.bind((HOST, 0))
        self.back = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.back.bind((HOST, 0))
        self.port: int = self.front.getsockname()[1]
        """Where the client sends (the autopilot's ``--sim``)."""
        self.client: tuple[str, int] | None = None
        self.counts = self.model.counts
        self.send_errors = 0
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def close(self) -> None:
        self._stop.set()
        self._thread.join(2.0)
        self.front.close()
        self.back.close()

    def __enter__(self) -> Relay:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def _run(self) -> None:
        socks = [self.front, self.back]
        model = self.model
        while not self._stop.is_set():
            for direction, data in model.pop_due(time.monotonic()):
                try:
                    if direction == "up":
                        self.back.sendto(data, self.server)
                    elif self.client is not None:
                        self.front.sendto(data, self.client)
                except OSError:
                    self.send_errors += 1
            t = model.next_time()
            wait = 0.05 if t is None else min(0.05, max(0.0, t - time.monotonic()))
            try:
                ready, _, _ = select.select(socks, [], [], wait)
            except (OSError, ValueError):
                return
            for s in ready:
                try:
                    data, addr = s.recvfrom(65535)
                except OSError:
                    continue
                if s is self.front:
                    self.client = addr
                    model.push("up", data, time.monotonic())
                else:
                    model.push("down", data, time.monotonic())


# -- whole processes through the relay (the property test and bench_link_faults) -------------

TURN_TRIM = ("--altitude-m", "4500", "--airspeed-mps", "175", "--turn-rate-deg-s", "3")
"""The issue's flight: a 3 deg/s turn trim, flown in AUTOPILOT."""
SESSION_ID = 4242
"""Fixed plant session id of these runs (the log does not depend on it)."""


@dataclass(frozen=True)
class Flight:
    """One plant + autopilot run through a relay."""

    log_csv: bytes
    """The plant's ``--log-csv`` (true state and controls of every published sample)."""
    final: dict[str, float]
    """The plant's final status line, ``key=value`` fields as numbers."""
    relay: dict[str, Counter[str]]
    """What the relay did, per direction."""
    autopilot_stderr: str


def _final_fields(line: str) -> dict[str, float]:
    out: dict[str, float] = {}
    for tok in line.split():
        k, sep, v = tok.partition("=")
        if sep:
            try:
                out[k] = float(v.rstrip("s"))
            except ValueError:
                pass
    return out


def fly(faults: Faults, flight_s: float, workdir: str, timeout_s: float = 120.0,
        plant_args: tuple[str, ...] = ()) -> Flight:
    """Serve the turn trim at ``--speed max`` for ``flight_s`` of simulation time to an
    ``f16-autopilot --mode AUTOPILOT`` whose plant link goes through a :class:`Relay` with
    ``faults``; returns the plant's log and counters once the plant has stopped."""
    import os
    import subprocess
    import sys
    import tempfile

    log = tempfile.NamedTemporaryFile(dir=workdir, suffix=".csv", delete=False)
    log.close()
    plant = subprocess.Popen(
        [sys.executable, "-m", "sitl.cli", "serve", *TURN_TRIM, "--listen", f"{HOST}:0",
         "--speed", "max", "--duration-s", str(flight_s), "--log-csv", log.name,
         "--session-id", str(SESSION_ID), "--status-interval-s", "0", *plant_args],
        stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
        start_new_session=True)
    ap = None
    try:
        assert plant.stderr is not None
        from gcs_tools.flight.launcher import read_listening

        port = read_listening(plant.stderr)[1]
        with Relay((HOST, port), faults) as relay:
            gcs = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            gcs.bind((HOST, 0))  # a silent ground station: telemetry goes somewhere
            try:
                ap = subprocess.Popen(
                    [sys.executable, "-m", "autopilot.cli", "--sim", f"{HOST}:{relay.port}",
                     "--gcs", f"{HOST}:{gcs.getsockname()[1]}", "--mode", "AUTOPILOT"],
                    stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL,
                    stderr=subprocess.PIPE, text=True, start_new_session=True)
                rest = plant.communicate(timeout=timeout_s)[1]
            finally:
                gcs.close()
            counts = {k: Counter(v) for k, v in relay.counts.items()}
        finals = [ln for ln in rest.splitlines() if "final:" in ln]
        assert plant.returncode == 0 and finals, rest
        ap.terminate()
        ap_err = ap.communicate(timeout=10)[1]
        with open(log.name, "rb") as f:
            data = f.read()
        return Flight(data, _final_fields(finals[-1].split("final:", 1)[1]), counts, ap_err)
    finally:
        for p in (plant, ap):
            if p is not None and p.poll() is None:
                os.killpg(p.pid, 9)
                p.wait(5)
        os.unlink(log.name)


# -- the same lockstep in one process, on a simulated wall clock ------------------------------

PLANT_ADDR = ("127.0.0.1", 4560)
AUTOPILOT_ADDR = ("127.0.0.1", 40000)


@dataclass(frozen=True)
class VirtualFlight:
    """One in-process flight of ``sitl.server.PlantServer`` and ``AutopilotNode``."""

    log_csv: bytes
    """What ``f16-sitl serve --log-csv`` writes for these samples (``sitl.app.StateLog``)."""
    plant: dict[str, int]
    """The plant server's counters."""
    autopilot: dict[str, int]
    """The node's link counters: repeats, stale, sessions."""
    wall_s: float
    """Simulated wall time from the first to the last sample [s]."""
    faults: dict[str, Counter[str]]


def turn_trim() -> tuple[object, object, object]:
    """``(params, x0, u0)`` exactly as ``f16-sitl serve`` with :data:`TURN_TRIM` builds them."""
    import numpy as np

    from sitl.cli import _config, build_parser
    from sitl.plant import build_params
    from sitl.trim import TrimTarget, trim

    args = build_parser().parse_args(["serve", *TURN_TRIM])
    plant = _config(args)
    params = build_params(plant)
    result = trim(TrimTarget(args.altitude_m, args.airspeed_mps, args.gamma_deg,
                             args.turn_rate_deg_s), plant, params)
    return params, result.state.copy(), np.asarray(result.controls, dtype=float).copy()


def fly_virtual(faults: Faults, flight_s: float, trim_: tuple[object, object, object],
                workdir: str, latency_s: float = 1e-4, step_cost_s: float = 2e-4,
                session_id: int = SESSION_ID) -> VirtualFlight:
    """:func:`fly` without processes or sockets: the sans-IO plant server and autopilot node
    exchange datagrams through a :class:`FaultModel` on a simulated wall clock (each hop
    ``latency_s``, each autopilot step ``step_cost_s``), the server's adaptive
    retransmission included."""
    import os
    import tempfile
    from pathlib import Path

    from autopilot.mavlink.gcs import GcsConfig
    from autopilot.mavlink.node import AutopilotNode, NodeConfig
    from autopilot.protocol import CustomMode
    from sitl.app import StateLog
    from sitl.clock import MAX_SPEED, PacingConfig
    from sitl.server import PlantServer, ServerConfig

    params, x0, u0 = trim_
    cfg = ServerConfig(pacing=PacingConfig(speed=MAX_SPEED), duration_s=flight_s, record=True,
                       session_id=session_id)
    now = 0.0
    plant = PlantServer(cfg, params, x0, u0, now)  # type: ignore[arg-type]
    node = AutopilotNode(NodeConfig(sim_addr=PLANT_ADDR, gcs=GcsConfig(targets=()),
                                    initial_mode=CustomMode.AUTOPILOT))
    wire = FaultModel(faults, latency_s)
    fd, name = tempfile.mkstemp(suffix=".csv", dir=workdir)
    os.close(fd)
    log = StateLog(Path(name))
    first_wall: float | None = None
    next_tick = 0.0
    try:
        while not plant.done:
            log.write(plant.take_released())
            for data, _ in plant.datagrams_to_send():
                wire.push("down", data, now)
            for data, _ in node.plant_datagrams():
                wire.push("up", data, now)
            node.gcs_datagrams()
            times = [t for t in (plant.next_deadline(), wire.next_time(), next_tick)
                     if t is not None]
            now = max(now, min(times))
            for direction, data in wire.pop_due(now):
                if direction == "down":
                    if first_wall is None:
                        first_wall = now
                    node.feed_plant(data, PLANT_ADDR, now)
                    now += step_cost_s
                else:
                    plant.on_datagram(data, AUTOPILOT_ADDR, now)
            if now >= next_tick:
                node.tick(now)
                next_tick = now + 0.02
            plant.poll(now)
        log.write(plant.take_released())
        log.close()
        data = Path(name).read_bytes()
    finally:
        os.unlink(name)
    return VirtualFlight(data, plant.counters.as_dict(),
                         {"repeats": node.plant_repeats, "stale": node.plant_stale,
                          "sessions": node.plant_sessions},
                         now - (first_wall or 0.0), wire.counts)
