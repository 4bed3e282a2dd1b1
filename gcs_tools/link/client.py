"""Async script API of a ground station: ``GcsClient``, the asyncio adapter over the sans-IO
core (:class:`gcs_tools.link.protocol.GcsProtocol`)::

      async with GcsClient.connect("udpout:127.0.0.1:14551", timeout_s=10) as c:
          await c.set_mode("AUTOPILOT")
          await c.set_altitude(4600.0, rate_mps=20.0)
          await c.wait_for(lambda s: s.altitude_m > 4590.0, timeout_s=60)

Endpoints follow pymavlink's strings (:class:`gcs_tools.link.endpoints.Endpoint`):
``udpin:HOST:PORT`` listens (the autopilot sends to 127.0.0.1:14550 by default) and answers
whoever sent the first datagram; ``udpout:HOST:PORT`` and ``udp:HOST:PORT`` send first (a
HEARTBEAT at once, then at 1 Hz) to an autopilot's ``--gcs-listen`` socket. The socket is
:func:`gcs_tools.link.adapters.open_datagram_endpoint`'s; ``taps`` see every datagram.

Commands are retried like QGroundControl (``retries`` resends with an incremented
``confirmation`` after ``ack_timeout_s`` without a COMMAND_ACK, through
:class:`gcs_tools.link.request.Request`); a result other than ACCEPTED raises
:class:`CommandRefused` carrying the STATUSTEXT reason the autopilot sent with it.
"""

from __future__ import annotations

import asyncio
import contextlib
import math
import os
import struct
import time
from collections.abc import AsyncIterator, Callable, Iterable
from typing import Any

from pymavlink.dialects.v20 import all as mav

from autopilot.protocol.signing import LinkSigner, load_signing_key
from gcs_tools.link.adapters import open_datagram_endpoint
from gcs_tools.link.endpoints import Endpoint
from gcs_tools.link.protocol import (
    DEFAULT_ENDPOINT,
    Ack,
    CommandRefused,
    ConnectionTimeout,
    DatagramTap,
    Event,
    GcsError,
    GcsProtocol,
    LinkQuality,
    MissionMessage,
    ParamError,
    ParamRefused,
    ParamValue,
    StatusText,
    Telemetry,
    VehicleHeartbeat,
    mode_label,
    mode_number,
    param_error_name,
    result_name,
)
from gcs_tools.link.request import Request


def client_signer(signing_key: bytes | str | os.PathLike[str] | None, now_unix_s: float
                  ) -> LinkSigner | None:
    """The ground station's signer of ``signing_key`` (see :class:`GcsClient`), or None.

    Its timestamp starts at the Unix clock and lives in memory only: a ground station sends
    few messages (each moves the timestamp on by 10 us), so a restarted one is already past
    the last timestamp its previous run used; and it must not share the vehicle's timestamp
    file when both run from one key file."""
    if signing_key is None:
        return None
    key = signing_key if isinstance(signing_key, bytes) else load_signing_key(signing_key)
    return LinkSigner(key, now_unix_s=now_unix_s)

__all__ = [
    "DEFAULT_ENDPOINT",
    "Ack",
    "CommandRefused",
    "ConnectionTimeout",
    "Endpoint",
    "GcsClient",
    "GcsError",
    "GcsProtocol",
    "LinkQuality",
    "MissionMessage",
    "ParamRefused",
    "StatusText",
    "Telemetry",
    "VehicleHeartbeat",
    "client_signer",
    "mode_label",
    "mode_number",
    "result_name",
]


class GcsClient:
    """Ground station of one vehicle over UDP. Open with :meth:`connect`."""

    def __init__(self, endpoint: Endpoint, *, ack_timeout_s: float = 1.0, retries: int = 3,
                 reason_wait_s: float = 0.3, target_sysid: int | None = None,
                 taps: Iterable[DatagramTap] = (),
                 signing_key: bytes | str | os.PathLike[str] | None = None) -> None:
        """``signing_key``: MAVLink 2 signing -- the 32-byte secret key itself, or the path of
        a key file (a passphrase, or 64 hex digits: :func:`autopilot.protocol.signing.
        load_signing_key`); None: unsigned."""
        self.endpoint = endpoint
        self.ack_timeout_s = ack_timeout_s
        """Wait for one COMMAND_ACK / PARAM_VALUE before resending [s, wall]."""
        self.retries = retries
        """Resends after the first attempt."""
        self.reason_wait_s = reason_wait_s
        """After a refusal, how long to wait for the STATUSTEXT reason [s, wall]."""
        self.proto = GcsProtocol(target_sysid=target_sysid, taps=taps,
                                 signer=client_signer(signing_key, time.time()))
        self.statustexts: list[StatusText] = []
        """Every STATUSTEXT received, oldest first."""
        self.vehicle: VehicleHeartbeat | None = None
        self._transport: asyncio.DatagramTransport | None = None
        self._peer: tuple[str, int] | None = (
            None if endpoint.listen else (endpoint.host, endpoint.port))
        self._changed = asyncio.Event()
        self._waiters: list[tuple[Callable[[Event], bool], asyncio.Future[Event]]] = []
        self._subscribers: list[asyncio.Queue[Telemetry]] = []
        self._command_lock = asyncio.Lock()
        self._param_lock = asyncio.Lock()
        self._hb_task: asyncio.Task[None] | None = None
        self._heard = asyncio.Event()
        self._events = 0
        self._param_seen: dict[str, tuple[int, float]] = {}

    # --- life cycle -----------------------------------------------------------------------
    @classmethod
    @contextlib.asynccontextmanager
    async def connect(cls, endpoint: str | Endpoint = DEFAULT_ENDPOINT, timeout_s: float = 10.0,
                      **kwargs: Any) -> AsyncIterator[GcsClient]:
        """Open the socket, wait for the vehicle's HEARTBEAT (``ConnectionTimeout`` after
        ``timeout_s``), yield the client, close on exit."""
        client = cls(Endpoint.parse(endpoint), **kwargs)
        await client.open()
        try:
            await client.wait_heartbeat(timeout_s)
            yield client
        finally:
            client.close()

    async def open(self) -> None:
        self._transport = await open_datagram_endpoint(self.endpoint, self._received)
        self._hb_task = asyncio.create_task(self._heartbeats())

    def close(self) -> None:
        if self._hb_task is not None:
            self._hb_task.cancel()
            self._hb_task = None
        if self._transport is not None:
            self._transport.close()
            self._transport = None
        for _, fut in self._waiters:
            if not fut.done():
                fut.cancel()
        self._waiters.clear()

    async def wait_heartbeat(self, timeout_s: float) -> VehicleHeartbeat:
        try:
            await asyncio.wait_for(self._heard.wait(), timeout_s)
        except TimeoutError:
            raise ConnectionTimeout(f"no vehicle HEARTBEAT on {self.endpoint} within "
                                    f"{timeout_s:g} s") from None
        assert self.vehicle is not None
        return self.vehicle

    async def _heartbeats(self) -> None:
        while True:
            self.proto.tick(time.monotonic(), time.time())
            if not self._heard.is_set():
                self.proto.send_request_heartbeat()
            self.flush()
            await asyncio.sleep(0.2)

    def flush(self) -> None:
        """Send what the protocol queued (dropped while a ``udpin`` client has heard nobody)."""
        out = self.proto.datagrams_to_send()
        if self._transport is None or self._peer is None:
            return  # udpin before the vehicle spoke: nobody to send to yet
        for d in out:
            self._transport.sendto(d, self._peer)
            self.proto.datagram_sent(d)

    def send_message(self, msg: Any) -> None:
        """Send any pymavlink message now (the mission protocol's)."""
        self.proto.send_message(msg)
        self.flush()

    def expect(self, pred: Callable[[Event], bool]) -> asyncio.Future[Event]:
        """A future resolved by the first event with ``pred(event)`` true."""
        fut: asyncio.Future[Event] = asyncio.get_running_loop().create_future()
        self._waiters.append((pred, fut))
        return fut

    async def request(self, send: Callable[[int], None], done: Callable[[Event], bool],
                      timeout_s: float, retries: int | None = None) -> Event | None:
        """``send(attempt)`` (queue the datagrams of attempt 0, 1, ...) until an event with
        ``done(event)`` comes (returned), resending after ``timeout_s`` [s, wall] up to
        ``retries`` times (default :attr:`retries`); None when none came."""
        req: Request[Event] = Request(send, done, timeout_s,
                                      self.retries if retries is None else retries)
        req.start(time.monotonic())
        self.flush()
        while req.answer is None:
            wait_s = req.step(time.monotonic())
            self.flush()
            if wait_s is None:
                return None
            with contextlib.suppress(TimeoutError):
                await asyncio.wait_for(self.expect(req.feed), wait_s)
        return req.answer

    def _received(self, data: bytes, addr: tuple[str, int]) -> None:
        if self.endpoint.listen and self._peer is None:
            self._peer = addr
        events = self.proto.feed(data, time.monotonic())
        for ev in events:
            self._dispatch(ev)
        self._changed.set()
        self._changed = asyncio.Event()

    def _dispatch(self, ev: Event) -> None:
        self._events += 1
        if isinstance(ev, ParamValue):
            self._param_seen[ev.name] = (self._events, ev.value)
        if isinstance(ev, VehicleHeartbeat):
            self.vehicle = ev
            self._heard.set()
        elif isinstance(ev, StatusText):
            self.statustexts.append(ev)
            if len(self.statustexts) > 1000:
                del self.statustexts[:100]
        elif isinstance(ev, Telemetry):
            for q in self._subscribers:
                if q.full():
                    q.get_nowait()
                q.put_nowait(ev)
        keep = []
        for pred, fut in self._waiters:
            if fut.done():
                continue
            if pred(ev):
                fut.set_result(ev)
            else:
                keep.append((pred, fut))
        self._waiters = keep

    # --- telemetry ------------------------------------------------------------------------
    @property
    def latest(self) -> Telemetry:
        """The snapshot of everything reported so far."""
        return self.proto.latest

    async def telemetry(self, maxsize: int = 1000) -> AsyncIterator[Telemetry]:
        """Samples as they arrive (one per ATTITUDE); the oldest is dropped when the
        consumer falls ``maxsize`` behind."""
        q: asyncio.Queue[Telemetry] = asyncio.Queue(maxsize)
        self._subscribers.append(q)
        try:
            while True:
                yield await q.get()
        finally:
            self._subscribers.remove(q)

    async def wait_for(self, predicate: Callable[[Telemetry], bool],
                       timeout_s: float) -> Telemetry:
        """Wait until ``predicate(latest)`` is true (None fields count as false); raises
        ``TimeoutError`` after ``timeout_s`` of wall time."""
        async def poll() -> Telemetry:
            while True:
                snap = self.latest
                try:
                    if predicate(snap):
                        return snap
                except TypeError:  # a field still None
                    pass
                await self._changed.wait()

        try:
            return await asyncio.wait_for(poll(), timeout_s)
        except TimeoutError:
            raise TimeoutError(f"condition not met within {timeout_s:g} s; last: "
                               f"{self.latest}") from None

    # --- commands -------------------------------------------------------------------------
    async def command_long(self, command: int, *params: float) -> Ack:
        """Send COMMAND_LONG, await its COMMAND_ACK (resending on timeout); raise
        :class:`CommandRefused` unless ACCEPTED."""
        async with self._command_lock:
            text_mark = self.proto.statustext_count
            ev = await self.request(
                lambda attempt: self.proto.send_command_long(command, params,
                                                             confirmation=min(attempt, 255)),
                lambda e: isinstance(e, Ack) and e.command == command, self.ack_timeout_s)
            if ev is None:
                raise CommandRefused(command, None, f"no COMMAND_ACK after {self.retries + 1} "
                                     f"attempts of {self.ack_timeout_s:g} s"
                                     + self.proto.signing_hint())
            assert isinstance(ev, Ack)
            if ev.result == mav.MAV_RESULT_IN_PROGRESS:
                ev = await self._finish_in_progress(command)
            if not ev.accepted:
                raise CommandRefused(command, ev.result, await self._reason(text_mark))
            return ev

    async def _finish_in_progress(self, command: int) -> Ack:
        fut = self.expect(lambda e: isinstance(e, Ack) and e.command == command
                           and e.result != mav.MAV_RESULT_IN_PROGRESS)
        ev = await asyncio.wait_for(fut, 30.0)
        assert isinstance(ev, Ack)
        return ev

    async def _reason(self, mark: int, prefix: str = "") -> str:
        """The first STATUSTEXT after ``mark`` (waits up to ``reason_wait_s``)."""
        def found() -> str | None:
            for t in self.statustexts:
                if t.seq > mark and t.text.startswith(prefix):
                    return t.text
            return None

        end = time.monotonic() + self.reason_wait_s
        while (text := found()) is None:
            left = end - time.monotonic()
            if left <= 0:
                return ""
            fut = self.expect(lambda e: isinstance(e, StatusText))
            with contextlib.suppress(TimeoutError):
                await asyncio.wait_for(fut, left)
        return text

    async def set_mode(self, mode: str | int) -> Ack:
        """``"ATTITUDE"``, ``"PILOT"``, ``"AUTOPILOT"`` (or the number)."""
        return await self.command_long(mav.MAV_CMD_DO_SET_MODE,
                                       mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, mode_number(mode))

    async def set_altitude(self, altitude_m: float, rate_mps: float | None = None) -> Ack:
        """AUTOPILOT altitude target [m MSL]; climb/descent rate [m/s] (None: the largest)."""
        return await self.command_long(mav.MAV_CMD_GUIDED_CHANGE_ALTITUDE, 0.0, 0.0,
                                       math.nan if rate_mps is None else rate_mps, 0.0, 0.0,
                                       0.0, altitude_m)

    async def set_speed(self, airspeed_mps: float) -> Ack:
        """Airspeed target [m/s]."""
        return await self.command_long(mav.MAV_CMD_DO_CHANGE_SPEED, 0.0, airspeed_mps, -1.0)

    async def set_attitude(self, alpha_deg: float | None = None, beta_deg: float | None = None,
                           roll_deg: float | None = None) -> Ack:
        """ATTITUDE-mode targets [deg]; None keeps the present one."""
        def p(v: float | None) -> float:
            return math.nan if v is None else float(v)
        return await self.command_long(mav.MAV_CMD_USER_1, p(alpha_deg), p(beta_deg),
                                       p(roll_deg))

    async def set_load_factor(self, nz_g: float, roll_deg: float | None = None) -> Ack:
        """PILOT targets: load factor [g], roll [deg] (None keeps)."""
        return await self.command_long(mav.MAV_CMD_USER_2, nz_g,
                                       math.nan if roll_deg is None else roll_deg)

    async def set_heading(self, heading_deg: float) -> Ack:
        """AUTOPILOT heading hold [deg from north]."""
        return await self.command_long(mav.MAV_CMD_GUIDED_CHANGE_HEADING, 1.0, heading_deg)

    # --- parameters -----------------------------------------------------------------------
    async def param_list(self) -> dict[str, float]:
        """Every parameter (PARAM_REQUEST_LIST, then reads by index for any missing)."""
        async with self._param_lock:
            got: dict[int, ParamValue] = {}
            count: int | None = None

            def take(e: Event) -> bool:
                nonlocal count
                if isinstance(e, ParamValue) and e.index >= 0:
                    got[e.index] = e
                    count = e.count
                    return count is not None and len(got) >= count
                return False

            def ask(attempt: int) -> None:
                if attempt == 0 or count is None:
                    self.proto.send_param_request_list()
                    return
                for i in range(count):
                    if i not in got:
                        self.proto.send_param_request_read(index=i)

            await self.request(ask, take, self.ack_timeout_s * 2)
            if count is not None and len(got) >= count:
                return {got[i].name: got[i].value for i in sorted(got)}
            raise GcsError(f"parameter list incomplete: {len(got)} of {count}"
                           + self.proto.signing_hint())

    async def param_get(self, name: str) -> float:
        """One parameter; :class:`ParamRefused` when the vehicle has no such name."""
        key = name.strip().upper()
        async with self._param_lock:
            mark = self.proto.statustext_count
            ev = await self.request(
                lambda _attempt: self.proto.send_param_request_read(key),
                lambda e: isinstance(e, (ParamValue, ParamError)) and e.name == key,
                self.ack_timeout_s)
            if ev is None:
                raise ParamRefused(key, "no PARAM_VALUE (timeout)" + self.proto.signing_hint())
            if isinstance(ev, ParamError):
                raise ParamRefused(key, await self._reason(mark) or param_error_name(ev.error))
            assert isinstance(ev, ParamValue)
            return ev.value

    async def param_set(self, name: str, value: float) -> float:
        """Set a parameter, return the vehicle's new value; :class:`ParamRefused` (with the
        STATUSTEXT reason) when it keeps the old one."""
        key = name.strip().upper()
        want = struct.unpack("<f", struct.pack("<f", float(value)))[0]
        async with self._param_lock:
            mark = self.proto.statustext_count
            value_mark = self._events
            ev = await self.request(
                lambda _attempt: self.proto.send_param_set(key, value),
                lambda e: isinstance(e, (ParamValue, ParamError)) and e.name == key,
                self.ack_timeout_s)
            if ev is None:
                raise ParamRefused(key, "no PARAM_VALUE (timeout)" + self.proto.signing_hint())
            if isinstance(ev, ParamValue) and (ev.value == want or
                                               (math.isnan(want) and math.isnan(ev.value))):
                return ev.value
            reason = await self._reason(mark)  # the old value comes before the reason
            seen = self._param_seen.get(key)
            old = seen[1] if seen is not None and seen[0] > value_mark else None
            if old is None and isinstance(ev, ParamValue):
                old = ev.value
            if not reason:
                reason = (param_error_name(ev.error) if isinstance(ev, ParamError)
                          else f"vehicle kept {old:g}")
            raise ParamRefused(key, reason, old)
