"""``f16-sitl serve``: the thin asyncio adapter around ``sitl.server.PlantServer``.

One non-blocking UDP socket bound to the listen address, watched with ``loop.add_reader``;
every received datagram goes to the server, every datagram the server queues goes out of the
same socket; one timer wakes the server at its next deadline; another prints the status line.
SIGINT and SIGTERM stop the loop cleanly (exit 0, final status line, which ends with the
process's CPU time per control step, ``cpu_us/step``, first to last step). All decisions
(lockstep, pacing, peer handling, holds) are the server's. With ``ServeConfig.log_csv`` every
published sample's true state and applied controls are written as they go out (``time_usec,
x0..x{n-1}, u0..u3``, floats in ``repr`` form: they read back exactly).

Two measured choices (``benchmarks/bench_lockstep.py``):

- ``add_reader`` + ``recvfrom``/``sendto`` on the socket rather than
  ``create_datagram_endpoint``: a loopback echo through asyncio's datagram transport ran at
  ~27 k exchanges/s against ~45 k/s this way (blocking sockets: ~63 k/s), i.e. ~15 us saved
  per lockstep step.
- a ``select()`` selector rather than epoll: epoll's timeout is whole milliseconds rounded
  up, which put 0.5-2.7 ms of lateness on every paced sample at ``--speed 1`` (frame interval
  p1..p99 8.1..11.3 ms); ``select()`` has microsecond timeouts (9.85..10.18 ms) and, with
  one socket, costs no more.
"""

from __future__ import annotations

import asyncio
import selectors
import signal
import socket
import sys
import time as _time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any, TextIO

import numpy as np

from autopilot.protocol import parse_address
from sitl.server import Address, PlantDiverged, PlantServer, ServerConfig, format_address

__all__ = ["ServeConfig", "StateLog", "new_event_loop", "open_socket", "parse_address", "run",
           "serve"]

PROG = "f16-sitl"
MAX_DATAGRAM = 65_535
DRAIN_LIMIT = 256
"""Datagrams read per readiness callback at most (timers run between batches in a flood)."""


@dataclass(frozen=True)
class ServeConfig:
    """The served process: where it listens and how it reports."""

    listen: tuple[str, int]
    """Local address of the plant's socket; port 0 picks a free one."""
    server: ServerConfig
    """Lockstep, pacing and peer handling."""
    status_interval_s: float = 1.0
    """Period of the status line on stderr [s, wall clock]; <= 0 disables it."""
    quiet: bool = False
    """No periodic status line and no peer notices (the listening line, errors and the final
    status line are still printed)."""
    log_csv: Path | None = None
    """Write the state log here (needs ``server.record``); None: no log."""
    log_binary: bool = False
    """The state log as float64 rows (:mod:`autopilot.protocol.binlog`), not CSV."""


class StateLog:
    """The ``--log-csv`` writer: ``time_usec`` then the state and the controls, per sample
    (with a sky, ``u`` is ``sitl.plant.N_INPUT`` long: the controls, then the wind NED and
    the gust rates held over the step before the sample)."""

    def __init__(self, path: Path, binary: bool = False) -> None:
        self._path = path
        self._binary: Any = None
        if binary:
            self._f: Any = None
        else:
            self._f = path.open("w", encoding="utf-8", newline="")
        self._header = False
        self._is_binary = binary

    def write(self, samples: list[tuple[int, Any, Any]]) -> None:
        if self._is_binary:
            self._write_binary(samples)
            return
        w = self._f.write
        for t_us, x, u in samples:
            if not self._header:
                self._header = True
                w(",".join(["time_usec"] + [f"x{i}" for i in range(len(x))]
                           + [f"u{i}" for i in range(len(u))]) + "\n")
            w(",".join([str(t_us)] + [repr(v) for v in x.tolist()]
                       + [repr(v) for v in u.tolist()]) + "\n")

    def _write_binary(self, samples: list[tuple[int, Any, Any]]) -> None:
        from autopilot.protocol.binlog import BinaryLogWriter

        if not samples:
            return
        nx, nu = len(samples[0][1]), len(samples[0][2])
        if self._binary is None:
            self._binary = BinaryLogWriter(
                self._path, ["time_usec"] + [f"x{i}" for i in range(nx)]
                + [f"u{i}" for i in range(nu)])
        rows = np.empty((len(samples), 1 + nx + nu))
        for k, (t_us, x, u) in enumerate(samples):
            rows[k, 0] = t_us
            rows[k, 1:1 + nx] = x
            rows[k, 1 + nx:] = u
        self._binary.write(rows)

    def close(self) -> None:
        if self._f is not None:
            self._f.close()
        if self._binary is not None:
            self._binary.close()
        elif self._is_binary:  # no sample: an empty log with its header
            self._path.write_bytes(b"")


def open_socket(listen: tuple[str, int]) -> socket.socket:
    """A non-blocking UDP socket bound to ``listen`` (no SO_REUSEADDR: a taken port fails).

    Raises ``OSError`` (e.g. EADDRINUSE) from ``bind``.
    """
    host, port = listen
    infos = socket.getaddrinfo(host, port, type=socket.SOCK_DGRAM)
    family, _, _, _, sockaddr = infos[0]
    sock = socket.socket(family, socket.SOCK_DGRAM)
    try:
        sock.bind(sockaddr)
        sock.setblocking(False)
    except BaseException:
        sock.close()
        raise
    return sock


class _Runner:
    """Wires one PlantServer to one socket and the loop's timers."""

    def __init__(self, loop: asyncio.AbstractEventLoop, server: PlantServer,
                 sock: socket.socket, config: ServeConfig, err: TextIO) -> None:
        self.loop = loop
        self.server = server
        self.sock = sock
        self.config = config
        self.err = err
        self.stopped: asyncio.Future[None] = loop.create_future()
        self.socket_errors = 0
        self.failure: BaseException | None = None
        self._timer: asyncio.TimerHandle | None = None
        self._timer_when = 0.0
        self._status: asyncio.TimerHandle | None = None
        self._signing: asyncio.TimerHandle | None = None
        self.log = (StateLog(config.log_csv, config.log_binary) if config.log_csv is not None
                    else None)
        self._cpu_first: tuple[int, float] | None = None  # (steps, CPU time [s]) at the first
        self._cpu_last: tuple[int, float] | None = None  # ... and at the last step taken

    # -- socket and timer callbacks -------------------------------------------------------

    def on_readable(self) -> None:
        recvfrom = self.sock.recvfrom
        server = self.server
        time = self.loop.time
        for _ in range(DRAIN_LIMIT):
            if self.stopped.done():
                return
            try:
                data, addr = recvfrom(MAX_DATAGRAM)
            except (BlockingIOError, InterruptedError):
                return
            except OSError:  # e.g. ECONNREFUSED from an ICMP error: nothing to read
                self.socket_errors += 1
                continue
            try:
                server.on_datagram(data, addr, time())
            except PlantDiverged as exc:
                self._fail(exc)
                return
            if server.counters.steps != (0 if self._cpu_last is None else self._cpu_last[0]):
                self._mark_cpu()  # a step was taken
            self._flush()

    def _mark_cpu(self) -> None:
        mark = (self.server.counters.steps, _time.process_time())
        if self._cpu_first is None:
            self._cpu_first = mark
        self._cpu_last = mark

    def cpu_per_step_us(self) -> float | None:
        """CPU time of this process per control step between the first and the last step
        [us] (None before two steps): the cost of a step, whatever the machine's load."""
        a, b = self._cpu_first, self._cpu_last
        if a is None or b is None or b[0] <= a[0]:
            return None
        return (b[1] - a[1]) / (b[0] - a[0]) * 1e6

    def _on_timer(self) -> None:
        self._timer = None
        if self.stopped.done():
            return
        try:
            self.server.poll(self.loop.time())
        except PlantDiverged as exc:
            self._fail(exc)
            return
        self._flush()

    def _flush(self) -> None:
        server = self.server
        if self.log is not None:
            self.log.write(server.take_released())
        out = server.datagrams_to_send()
        if out:
            sendto = self.sock.sendto
            for data, addr in out:
                try:
                    sendto(data, addr)
                except OSError:  # buffer full, unreachable: the sample is re-sent later
                    self.socket_errors += 1
        notes = server.take_notices()
        if notes and not self.config.quiet:
            for note in notes:
                self._print(note)
        if server.done:
            self.stop()
            return
        deadline = server.next_deadline()
        if deadline is None:
            if self._timer is not None:
                self._timer.cancel()
                self._timer = None
        elif self._timer is None or deadline < self._timer_when:
            # Re-arm only when the deadline moved earlier: a timer that fires early finds
            # nothing to do and re-arms (cheaper than cancelling one per step at full speed).
            if self._timer is not None:
                self._timer.cancel()
            self._timer_when = deadline
            self._timer = self.loop.call_at(deadline, self._on_timer)

    # -- status and shutdown --------------------------------------------------------------

    def _print(self, text: str) -> None:
        print(f"{PROG}: {text}", file=self.err, flush=True)

    def _on_status(self) -> None:
        self._print(self.server.status_line(self.loop.time()))
        self._status = self.loop.call_later(self.config.status_interval_s, self._on_status)

    def _on_signing_clock(self) -> None:
        signer = self.server.signer
        if signer is not None:  # the signing timestamp follows the Unix clock (persisted)
            signer.advance(_time.time())
            self._signing = self.loop.call_later(1.0, self._on_signing_clock)

    def start(self) -> None:
        self.loop.add_reader(self.sock.fileno(), self.on_readable)
        self._on_signing_clock()
        if not self.config.quiet and self.config.status_interval_s > 0.0:
            self._status = self.loop.call_later(self.config.status_interval_s, self._on_status)
        self._flush()  # the first sample (to --peer) and the first timer

    def _fail(self, exc: BaseException) -> None:
        self.failure = exc
        self.stop()

    def stop(self, reason: str | None = None) -> None:
        if reason and not self.config.quiet:
            self._print(reason)
        if not self.stopped.done():
            self.stopped.set_result(None)

    def close(self) -> None:
        for h in (self._timer, self._status, self._signing):
            if h is not None:
                h.cancel()
        self.loop.remove_reader(self.sock.fileno())
        if self.log is not None:
            self.log.write(self.server.take_released())
            self.log.close()


async def serve(config: ServeConfig, server_factory: Callable[[float], PlantServer],
                err: TextIO = sys.stderr,
                ready: Callable[[Address], None] | None = None) -> int:
    """Bind ``config.listen``, create the server with ``server_factory(now)`` and serve it
    until it is done, a signal arrives or the plant diverges.

    Prints ``listening on HOST:PORT`` (the bound port) on ``err`` once bound; ``ready``, if
    given, is called with the bound address. Returns the exit status: 0 after a signal or
    the requested duration, 1 when the address cannot be bound or the plant diverged.
    """
    loop = asyncio.get_running_loop()
    try:
        sock = open_socket(config.listen)
    except OSError as exc:
        print(f"{PROG}: error: cannot listen on {format_address(config.listen)}: "
              f"{exc.strerror or exc}", file=err, flush=True)
        return 1
    with sock:
        bound = sock.getsockname()
        print(f"{PROG}: listening on {format_address(bound)}", file=err, flush=True)
        if ready is not None:
            ready(bound)
        server = server_factory(loop.time())
        try:
            runner = _Runner(loop, server, sock, config, err)
        except OSError as exc:  # the state log cannot be written
            print(f"{PROG}: error: cannot write the state log: {exc}", file=err, flush=True)
            return 1
        installed = []
        for sig in (signal.SIGINT, signal.SIGTERM):
            try:
                loop.add_signal_handler(sig, runner.stop,
                                        f"{signal.Signals(sig).name}: stopping")
                installed.append(sig)
            except (NotImplementedError, RuntimeError, ValueError):  # not the main thread
                pass
        try:
            runner.start()
            await runner.stopped
        finally:
            for sig in installed:
                loop.remove_signal_handler(sig)
            runner.close()
    status = 0
    if runner.failure is not None:
        print(f"{PROG}: error: {runner.failure}", file=err, flush=True)
        status = 1
    line = server.status_line(loop.time(), final=True)
    cpu_us = runner.cpu_per_step_us()
    if cpu_us is not None:
        line += f" cpu_us/step={cpu_us:.1f}"
    print(f"{PROG}: {line}", file=err, flush=True)
    return status


def new_event_loop() -> asyncio.AbstractEventLoop:
    """The selector loop ``serve`` runs on: ``select()`` for microsecond timer resolution
    (see the module docstring)."""
    return asyncio.SelectorEventLoop(selectors.SelectSelector())


def run(config: ServeConfig, server_factory: Callable[[float], PlantServer],
        err: TextIO = sys.stderr) -> int:
    """:func:`serve` on a fresh :func:`new_event_loop`; returns the exit status."""
    with asyncio.Runner(loop_factory=new_event_loop) as runner:
        return runner.run(serve(config, server_factory, err))
