"""The socket adapters of the ground-station client: THE one module of ``gcs_tools`` that
opens sockets (``tests/test_gcs_link.py`` checks it).

- :func:`open_datagram_endpoint`: the asyncio UDP transport under
  :class:`gcs_tools.link.client.GcsClient`.
- :class:`BlockingLink`: one blocking UDP socket carrying one or more
  :class:`~gcs_tools.link.protocol.GcsProtocol` sessions, for scripts that wait on one thing
  at a time (the launcher: the plant's hold and the autopilot's ground-station port on one
  socket; ``f16-gcs record``). A deadline per wait; requests through
  :class:`~gcs_tools.link.request.Request`.
- :func:`free_tcp_port`: an ephemeral loopback TCP port (a viewer to spawn on it).

Both adapters are thin: decoding, heartbeats, targets and retries are the sans-IO core's.
"""

from __future__ import annotations

import asyncio
import socket
import time
from collections.abc import Callable
from dataclasses import dataclass

from gcs_tools.link.endpoints import Endpoint
from gcs_tools.link.protocol import Event, GcsProtocol
from gcs_tools.link.request import Request

__all__ = ["BlockingLink", "free_tcp_port", "open_datagram_endpoint"]

Address = tuple[str, int]


def _family(host: str) -> int:
    return socket.AF_INET6 if ":" in host else socket.AF_INET


# === asyncio ==============================================================================
class _Datagrams(asyncio.DatagramProtocol):
    def __init__(self, received: Callable[[bytes, Address], None]) -> None:
        self.received = received

    def datagram_received(self, data: bytes, addr: Address) -> None:
        self.received(data, addr)

    def error_received(self, exc: Exception) -> None:  # e.g. ICMP port unreachable
        pass


async def open_datagram_endpoint(endpoint: Endpoint, received: Callable[[bytes, Address], None]
                                 ) -> asyncio.DatagramTransport:
    """The UDP transport of ``endpoint``: bound to HOST:PORT (``udpin``) or to an ephemeral
    port of HOST's family (``udpout``); every datagram goes to ``received(data, addr)``."""
    loop = asyncio.get_running_loop()
    if endpoint.listen:
        transport, _ = await loop.create_datagram_endpoint(
            lambda: _Datagrams(received), local_addr=(endpoint.host, endpoint.port))
    else:
        fam = _family(endpoint.host)
        transport, _ = await loop.create_datagram_endpoint(
            lambda: _Datagrams(received), family=fam,
            local_addr=("::" if fam == socket.AF_INET6 else "0.0.0.0", 0))
    return transport


# === blocking =============================================================================
@dataclass
class _Session:
    proto: GcsProtocol
    peer: Address | None
    """Where its datagrams go (None: a listening session before anyone spoke)."""


class BlockingLink:
    """One blocking UDP socket for one or more protocol sessions (see the module docstring).

    A datagram from a session's peer goes to that session; from anywhere else it goes to the
    only session when there is one (a listening session adopts the sender as its peer),
    else it is counted in :attr:`unrouted`."""

    def __init__(self, local: Address | None = None, family: int = socket.AF_INET) -> None:
        self.sock = socket.socket(family, socket.SOCK_DGRAM)
        if local is not None:
            self.sock.bind(local)
        self._sessions: list[_Session] = []
        self.listeners: list[Callable[[Event], None]] = []
        """Called with every event of every session (counters, logs)."""
        self.unrouted = 0
        """Datagrams from an address no session talks to."""
        self.send_errors = 0
        """Sends the OS refused (ICMP port unreachable: the peer is not up)."""

    @classmethod
    def open(cls, endpoint: str | Endpoint, proto: GcsProtocol) -> BlockingLink:
        """A link of one session on ``endpoint`` (``udpin``: bind and answer the first
        sender; ``udpout``: send to it from an ephemeral port)."""
        ep = Endpoint.parse(endpoint)
        if ep.listen:
            link = cls(ep.address, _family(ep.host))
            link.add(proto, None)
        else:
            family = socket.getaddrinfo(ep.host, ep.port, type=socket.SOCK_DGRAM)[0][0]
            link = cls(None, family)
            link.add(proto, ep.address)
        return link

    def add(self, proto: GcsProtocol, peer: Address | None) -> None:
        """Carry ``proto``'s datagrams to ``peer``."""
        self._sessions.append(_Session(proto, peer))

    def _session(self, proto: GcsProtocol) -> _Session:
        for s in self._sessions:
            if s.proto is proto:
                return s
        raise KeyError("not a session of this link")

    def peer_of(self, proto: GcsProtocol) -> Address | None:
        """Where ``proto``'s datagrams go (None: a listening session nobody spoke to yet)."""
        return self._session(proto).peer

    def set_peer(self, proto: GcsProtocol, peer: Address) -> None:
        """Send ``proto``'s datagrams to ``peer`` from now on (a listening session that
        speaks first)."""
        self._session(proto).peer = peer

    @property
    def local_address(self) -> Address:
        return tuple(self.sock.getsockname()[:2])  # type: ignore[return-value]

    def close(self) -> None:
        self.sock.close()

    def __enter__(self) -> BlockingLink:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def flush(self) -> None:
        """Send every session's queued datagrams (dropped while a session has no peer)."""
        for s in self._sessions:
            out = s.proto.datagrams_to_send()
            if s.peer is None:
                continue
            for d in out:
                try:
                    self.sock.sendto(d, s.peer)
                except ConnectionRefusedError:
                    self.send_errors += 1
                    continue
                s.proto.datagram_sent(d)

    def _route(self, addr: Address) -> _Session | None:
        for s in self._sessions:
            if s.peer is not None and s.peer[:2] == addr[:2]:
                return s
        if len(self._sessions) == 1:
            s = self._sessions[0]
            if s.peer is None:
                s.peer = addr
            return s
        self.unrouted += 1
        return None

    def receive(self, timeout_s: float, on_event: Callable[[Event], object] | None = None
                ) -> bool:
        """Wait up to ``timeout_s`` for one datagram and feed it to its session; events go to
        the listeners and ``on_event``. False when nothing came."""
        self.sock.settimeout(max(timeout_s, 1e-4))
        try:
            data, addr = self.sock.recvfrom(65535)
        except (TimeoutError, BlockingIOError):
            return False
        except OSError:  # ICMP port unreachable: a peer went away or is not up yet
            return False
        s = self._route(addr)
        if s is None:
            return True
        for ev in s.proto.feed(data, time.monotonic()):
            for listen in self.listeners:
                listen(ev)
            if on_event is not None:
                on_event(ev)
        return True

    def pump(self, timeout_s: float) -> None:
        """Heartbeats when due (each session's ``tick``), send, receive for ``timeout_s``."""
        now = time.monotonic()
        for s in self._sessions:
            s.proto.tick(now)
        self.flush()
        self.receive(timeout_s)

    def request(self, req: Request[Event]) -> Event | None:
        """Run ``req`` to its answer (returned) or its last timeout (None)."""
        req.start(time.monotonic())
        self.flush()
        while req.answer is None:
            wait_s = req.step(time.monotonic())
            self.flush()
            if wait_s is None:
                return None
            self.receive(wait_s, req.feed)
        return req.answer

    def wait(self, done: Callable[[Event], bool], timeout_s: float) -> Event | None:
        """The first event with ``done(event)`` within ``timeout_s`` (None after it)."""
        return self.request(Request(lambda _attempt: None, done, timeout_s))


def free_tcp_port() -> int:
    """An ephemeral loopback TCP port that was free a moment ago."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as sock:
        sock.bind(("127.0.0.1", 0))
        return int(sock.getsockname()[1])
