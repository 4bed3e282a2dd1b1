"""The asyncio adapter of ``f16-autopilot``: two UDP sockets around :class:`AutopilotNode`.

- the plant socket (ephemeral local port) sends HEARTBEATs to the plant address and answers
  every plant datagram, to its sender, with the actuator frame the node queued;
- the ground-station socket (``--gcs-listen`` address, or an ephemeral port) sends telemetry
  to the configured targets and answers whoever talks to it.

Everything else (decoding, the laws, telemetry, failsafes) is in the sans-IO node; this
module only moves bytes and calls :meth:`AutopilotNode.tick` every ``tick_s`` of wall time.
With ``AppConfig.log_csv`` it also writes the node's step records (:data:`LOG_COLUMNS`, one
row per flown frame, floats in ``repr`` form so they read back exactly); the launcher
(``gcs_tools.flight.launcher``) merges that log with the plant's into the offline loop's CSV.
ICMP "port unreachable" (a ground station not running yet) is ignored. At exit it prints its
CPU time per plant datagram (first to last; one per step in lockstep), the figure
``benchmarks/bench_lockstep.py`` reads.
"""

from __future__ import annotations

import asyncio
import contextlib
import dataclasses
import enum
import json
import signal
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from autopilot.core import _DIAG_SCALARS
from autopilot.mavlink.node import AutopilotNode, CommandRecord, NodeConfig, StepRecord
from autopilot.protocol.binlog import BinaryLogWriter

__all__ = ["LOG_COLUMNS", "AppConfig", "BindError", "StepLog", "format_addr", "make_node",
           "serve"]

LOG_NAV_FIELDS: tuple[str, ...] = ("p_rps", "q_rps", "r_rps", "north_m", "east_m",
                                   "altitude_m")
"""NavState fields in the step log (``nav_`` prefixed), as the autopilot decoded them."""
LOG_COMMAND_FIELDS: tuple[str, ...] = ("elevator_rad", "aileron_rad", "rudder_rad", "throttle")
"""ActuatorCommand fields in the step log (``cmd_`` prefixed)."""
LOG_COLUMNS: tuple[str, ...] = (
    ("time_usec", "mode") + tuple(_DIAG_SCALARS)
    + tuple(f"nav_{f}" for f in LOG_NAV_FIELDS) + tuple(f"cmd_{f}" for f in LOG_COMMAND_FIELDS))
"""Columns of the step log: time, mode name, every scalar diagnostic (SI), nav, command."""


class StepLog:
    """The ``--log-csv`` writer: one row per :class:`StepRecord`, header first; command
    datagrams (:class:`CommandRecord`) go to ``FILE.commands.jsonl`` (targets before and
    after, floats exact)."""

    def __init__(self, path: Path, binary: bool = False) -> None:
        self._binary: BinaryLogWriter | None = None
        if binary:  # the mode column holds the CustomMode number
            self._binary = BinaryLogWriter(path, LOG_COLUMNS)
        else:
            self._f = path.open("w", encoding="utf-8", newline="")
            self._f.write(",".join(LOG_COLUMNS) + "\n")
        self._c = Path(str(path) + ".commands.jsonl").open("w", encoding="utf-8")

    def write_commands(self, records: list[CommandRecord]) -> None:
        for r in records:
            self._c.write(json.dumps({"time_usec": r.time_usec, "before": _targets(r.before),
                                      "after": _targets(r.after),
                                      "commands": [list(c) for c in r.commands]}) + "\n")

    def write(self, records: list[StepRecord]) -> None:
        if self._binary is not None:
            if records:
                self._binary.write(np.array([_row(r) for r in records], dtype=np.float64))
            return
        w = self._f.write
        for r in records:
            d, n, c = r.diagnostics, r.nav, r.command
            vals = [str(r.time_usec), d.mode.name]
            vals += [repr(float(getattr(d, k))) for k in _DIAG_SCALARS]
            vals += [repr(float(getattr(n, k))) for k in LOG_NAV_FIELDS]
            vals += [repr(float(getattr(c, k))) for k in LOG_COMMAND_FIELDS]
            w(",".join(vals) + "\n")

    def close(self) -> None:
        if self._binary is not None:
            self._binary.close()
        else:
            self._f.close()
        self._c.close()


def _row(r: StepRecord) -> list[float]:
    """One step record as the float64 row of :data:`LOG_COLUMNS` (mode: its number)."""
    d, n, c = r.diagnostics, r.nav, r.command
    return ([float(r.time_usec), float(int(d.mode))]
            + [float(getattr(d, k)) for k in _DIAG_SCALARS]
            + [float(getattr(n, k)) for k in LOG_NAV_FIELDS]
            + [float(getattr(c, k)) for k in LOG_COMMAND_FIELDS])


def _targets(t: Any) -> dict[str, Any]:
    return {f.name: (getattr(t, f.name).name if isinstance(getattr(t, f.name), enum.Enum)
                     else getattr(t, f.name)) for f in dataclasses.fields(t)}


@dataclass(frozen=True)
class AppConfig:
    """Sockets and the node."""

    node: NodeConfig = field(default_factory=NodeConfig)
    """The sans-IO autopilot."""
    gcs_listen: tuple[str, int] | None = None
    """Bind the ground-station socket here (None: an ephemeral port on ``gcs_bind_host``)."""
    gcs_bind_host: str = "127.0.0.1"
    """Host of the ephemeral ground-station socket when ``gcs_listen`` is None."""
    sim_bind_host: str = "127.0.0.1"
    """Local host of the plant socket (ephemeral port)."""
    tick_s: float = 0.02
    """Period of the wall-clock duties [s]."""
    log_csv: Path | None = None
    """Write the step log (:data:`LOG_COLUMNS`) here; needs ``node.record``."""
    signing_key: Path | None = None
    """MAVLink 2 signing of the ground-station link: the key file (a passphrase or 64 hex
    digits; timestamp in ``FILE.timestamp``); None: unsigned."""
    sim_signing_key: Path | None = None
    """MAVLink 2 signing of the plant link (``f16-sitl serve --signing-key`` with the same
    file; timestamp in ``FILE.autopilot-plant.timestamp``); None: unsigned."""
    log_binary: bool = False
    """The step log as float64 rows (:mod:`autopilot.protocol.binlog`), not CSV."""


GCS_TIMESTAMP_RESERVE_S = 10.0
"""How far ahead the ground-station link's signing timestamp is reserved in its file [s]
(rewritten every 5 s of clock)."""


def make_node(config: AppConfig, now_unix_s: float) -> AutopilotNode:
    """The node of ``config``, with its signers when keys are configured (raises
    :class:`autopilot.protocol.signing.SigningKeyError` for an unusable key file)."""
    gcs_signer = plant_signer = None
    if config.signing_key is not None:
        from autopilot.protocol.signing import (
            LinkSigner,
            TimestampStore,
            load_signing_key,
            timestamp_path_for,
        )

        # a short reservation: pymavlink (ours and the ground stations') accepts a new
        # stream only within a minute of its own timestamp, which starts at the reservation
        store = TimestampStore(timestamp_path_for(config.signing_key), GCS_TIMESTAMP_RESERVE_S)
        gcs_signer = LinkSigner(load_signing_key(config.signing_key), store=store,
                                now_unix_s=now_unix_s)
    if config.sim_signing_key is not None:
        from autopilot.protocol.framesign import frame_signer_from_file

        plant_signer = frame_signer_from_file(config.sim_signing_key, "autopilot-plant",
                                              now_unix_s)
    return AutopilotNode(config.node, gcs_signer=gcs_signer, plant_signer=plant_signer,
                         signing_key_path=config.signing_key)


class BindError(OSError):
    """A socket could not be bound (port taken, bad address)."""


def format_addr(addr: Any) -> str:
    return f"{addr[0]}:{addr[1]}" if isinstance(addr, tuple) and len(addr) >= 2 else str(addr)


class _Protocol(asyncio.DatagramProtocol):
    def __init__(self, on_datagram: Callable[[bytes, Any], None]) -> None:
        self._on_datagram = on_datagram

    def datagram_received(self, data: bytes, addr: Any) -> None:
        self._on_datagram(data, addr)

    def error_received(self, exc: Exception) -> None:  # ICMP unreachable and the like
        pass


async def serve(config: AppConfig, stop: asyncio.Event | None = None,
                node: AutopilotNode | None = None, log: Callable[[str], None] | None = None
                ) -> int:
    """Run until ``stop`` is set or SIGINT/SIGTERM; returns the exit status (0).

    Raises :class:`BindError` when a socket cannot be bound.
    """
    loop = asyncio.get_running_loop()
    stop = stop if stop is not None else asyncio.Event()
    node = node if node is not None else make_node(config, time.time())
    # compile (or load from numba's cache) the control kernels before the sockets exist: a
    # cold cache otherwise stalls the first plant frame for seconds (tens when cold)
    # while both sockets' buffers fill; the signing clocks follow at the first tick
    node.core.warm_up()
    say = log if log is not None else (lambda s: print(s, file=sys.stderr, flush=True))
    transports: dict[str, asyncio.DatagramTransport] = {}
    errors = {"n": 0}
    step_log = (StepLog(config.log_csv, config.log_binary) if config.log_csv is not None
                else None)

    def flush() -> None:
        if step_log is not None:
            step_log.write(node.take_records())
            step_log.write_commands(node.take_command_records())
        sim = transports.get("sim")
        gcs = transports.get("gcs")
        if sim is not None:
            for data, addr in node.plant_datagrams():
                _sendto(sim, data, addr)
        if gcs is not None:
            for data, addr in node.gcs_datagrams():
                _sendto(gcs, data, addr)

    def guarded(fn: Callable[[], None]) -> None:
        try:
            fn()
            flush()
        except Exception as exc:  # noqa: BLE001 - never let a datagram stop the loop
            errors["n"] += 1
            if errors["n"] <= 3:
                say(f"f16-autopilot: internal error (ignored): {exc!r}")

    cpu: list[float] = []  # CPU time [s] at the first and at the last plant datagram
    plant_datagrams = 0

    def on_plant(data: bytes, addr: Any) -> None:
        nonlocal plant_datagrams
        guarded(lambda: node.feed_plant(data, addr, time.monotonic()))
        plant_datagrams += 1
        if len(cpu) < 2:
            cpu.append(time.process_time())
        else:
            cpu[1] = time.process_time()

    def on_gcs(data: bytes, addr: Any) -> None:
        guarded(lambda: node.feed_gcs(data, addr, time.monotonic()))

    try:
        try:
            sim_t, _ = await loop.create_datagram_endpoint(
                lambda: _Protocol(on_plant), local_addr=(config.sim_bind_host, 0))
        except OSError as e:
            raise BindError(f"cannot bind the plant socket on {config.sim_bind_host}: "
                            f"{e.strerror or e}") from None
        transports["sim"] = sim_t
        listen = config.gcs_listen or (config.gcs_bind_host, 0)
        try:
            gcs_t, _ = await loop.create_datagram_endpoint(lambda: _Protocol(on_gcs),
                                                           local_addr=listen)
        except OSError as e:
            raise BindError(f"cannot bind the ground-station port {format_addr(listen)}: "
                            f"{e.strerror or e}") from None
        transports["gcs"] = gcs_t
        for sig in (signal.SIGINT, signal.SIGTERM):
            with contextlib.suppress(NotImplementedError, RuntimeError):
                loop.add_signal_handler(sig, stop.set)
        targets = ", ".join(format_addr(a) for a in config.node.gcs.targets) or "none"
        say(f"f16-autopilot: plant {format_addr(config.node.sim_addr)} (local "
            f"{format_addr(sim_t.get_extra_info('sockname'))}); ground stations -> {targets}; "
            f"ground-station port {format_addr(gcs_t.get_extra_info('sockname'))}; "
            f"mode {config.node.initial_mode.name}")
        while not stop.is_set():
            guarded(lambda: node.tick(time.monotonic(), time.time()))
            with contextlib.suppress(asyncio.TimeoutError):
                await asyncio.wait_for(stop.wait(), config.tick_s)
        return 0
    finally:
        for sig in (signal.SIGINT, signal.SIGTERM):
            with contextlib.suppress(NotImplementedError, RuntimeError, ValueError):
                loop.remove_signal_handler(sig)
        for t in transports.values():
            t.close()
        if len(cpu) == 2:  # the cost of a lockstep step here, whatever the machine's load
            say(f"f16-autopilot: final: plant_datagrams={plant_datagrams} cpu_us/datagram="
                f"{(cpu[1] - cpu[0]) / (plant_datagrams - 1) * 1e6:.1f}"
                + (f" plant_rejected={node.plant_rejected} plant_repeats={node.plant_repeats}"
                   if node.plant_signer is not None else ""))
        if step_log is not None:
            step_log.write(node.take_records())
            step_log.write_commands(node.take_command_records())
            step_log.close()


def _sendto(transport: asyncio.DatagramTransport, data: bytes, addr: Any) -> None:
    if not (isinstance(addr, tuple) and len(addr) >= 2):
        return
    with contextlib.suppress(OSError, ValueError, TypeError):
        transport.sendto(data, addr)
