"""The asyncio adapter of ``f16-autopilot``: two UDP sockets around :class:`AutopilotNode`.

- the plant socket (ephemeral local port) sends HEARTBEATs to the plant address and answers
  every plant datagram, to its sender, with the actuator frame the node queued;
- the ground-station socket (``--gcs-listen`` address, or an ephemeral port) sends telemetry
  to the configured targets and answers whoever talks to it.

Everything else (decoding, the laws, telemetry, failsafes) is in the sans-IO node; this
module only moves bytes and calls :meth:`AutopilotNode.tick` every ``tick_s`` of wall time.
ICMP "port unreachable" (a ground station not running yet) is ignored.
"""

from __future__ import annotations

import asyncio
import contextlib
import signal
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from autopilot.mavlink.node import AutopilotNode, NodeConfig

__all__ = ["AppConfig", "BindError", "format_addr", "serve"]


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
    node = node if node is not None else AutopilotNode(config.node)
    say = log if log is not None else (lambda s: print(s, file=sys.stderr, flush=True))
    transports: dict[str, asyncio.DatagramTransport] = {}
    errors = {"n": 0}

    def flush() -> None:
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

    def on_plant(data: bytes, addr: Any) -> None:
        guarded(lambda: node.feed_plant(data, addr, time.monotonic()))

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
            guarded(lambda: node.tick(time.monotonic()))
            with contextlib.suppress(asyncio.TimeoutError):
                await asyncio.wait_for(stop.wait(), config.tick_s)
        return 0
    finally:
        for sig in (signal.SIGINT, signal.SIGTERM):
            with contextlib.suppress(NotImplementedError, RuntimeError, ValueError):
                loop.remove_signal_handler(sig)
        for t in transports.values():
            t.close()


def _sendto(transport: asyncio.DatagramTransport, data: bytes, addr: Any) -> None:
    if not (isinstance(addr, tuple) and len(addr) >= 2):
        return
    with contextlib.suppress(OSError, ValueError, TypeError):
        transport.sendto(data, addr)
