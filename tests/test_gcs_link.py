"""``gcs_tools.link``: one module opens sockets, the sans-IO retry helper, the endpoint parser
and the blocking adapter over real loopback UDP."""

from __future__ import annotations

import re
import socket
from pathlib import Path

import pytest
from pymavlink.dialects.v20 import all as mav

from gcs_tools.link.adapters import BlockingLink
from gcs_tools.link.endpoints import Endpoint
from gcs_tools.link.protocol import Ack, GcsProtocol, NamedInt, nul_string, result_name
from gcs_tools.link.request import Request

GCS_TOOLS = Path(__file__).resolve().parents[1] / "gcs_tools"
_OPENS_SOCKET = re.compile(r"\bsocket\.socket\(|create_datagram_endpoint\(|"
                           r"socket\.create_connection\(|socket\.create_server\(")


def test_one_gcs_tools_module_opens_sockets():
    openers = sorted(str(p.relative_to(GCS_TOOLS)) for p in GCS_TOOLS.rglob("*.py")
                     if _OPENS_SOCKET.search(p.read_text(encoding="utf-8")))
    assert openers == ["link/adapters.py"], openers


def test_request_resends_then_expires():
    sent: list[int] = []
    req: Request[int] = Request(sent.append, lambda e: e == 7, timeout_s=1.0, retries=2)
    req.start(0.0)
    assert sent == [0] and req.wait_s(0.25) == 0.75
    assert not req.poll(0.5) and not req.feed(3)
    assert req.poll(1.0) and sent == [0, 1]
    assert req.poll(2.0) and sent == [0, 1, 2]
    assert not req.poll(3.0) and req.expired(3.0) and req.answer is None
    assert sent == [0, 1, 2], "retries=2: three attempts in all"


def test_request_step_is_the_adapters_loop():
    """``step(now)``, the one loop step both adapters run: resend when due, then the wait."""
    sent: list[int] = []
    req: Request[int] = Request(sent.append, lambda e: e == 7, timeout_s=1.0, retries=1)
    req.start(0.0)
    assert req.step(0.25) == 0.75 and sent == [0]
    assert req.step(1.0) == 1.0 and sent == [0, 1]  # the resend, and a whole new wait
    assert req.step(2.0) is None and sent == [0, 1]  # expired: no answer to the last attempt
    answered: Request[int] = Request(sent.append, lambda e: e == 7, timeout_s=1.0, retries=3)
    answered.start(0.0)
    assert answered.feed(7) and answered.step(5.0) == 0.0 and sent == [0, 1, 0]


def test_request_answered_stops_resending():
    sent: list[int] = []
    req: Request[int] = Request(sent.append, lambda e: e == 7, timeout_s=1.0, retries=5)
    req.start(0.0)
    assert req.feed(7) and req.answer == 7
    assert not req.poll(10.0) and not req.expired(10.0) and sent == [0]
    with pytest.raises(ValueError):
        Request(sent.append, lambda e: True, timeout_s=0.0)


def test_endpoint_uses_the_processes_address_parser():
    assert Endpoint.parse("udpout:[::1]:14551") == Endpoint(False, "::1", 14551)
    assert Endpoint.parse("udpin:127.0.0.1:0") == Endpoint(True, "127.0.0.1", 0)
    with pytest.raises(ValueError, match="port"):
        Endpoint.parse("udpout:127.0.0.1:0")


def test_names_come_from_pymavlink():
    assert result_name(mav.MAV_RESULT_TEMPORARILY_REJECTED) == "TEMPORARILY_REJECTED"
    assert result_name(250) == "250"
    assert nul_string(b"HOLD\x00\x00junk") == "HOLD" and nul_string("NZ\x00") == "NZ"


class _Tap:
    def __init__(self) -> None:
        self.rx: list[bytes] = []
        self.tx: list[bytes] = []

    def received(self, d: bytes) -> None:
        self.rx.append(d)

    def sent(self, d: bytes) -> None:
        self.tx.append(d)


def test_blocking_link_routes_two_sessions_and_taps_both_directions():
    """One socket, two fixed-target sessions (the launcher's plant and autopilot): each
    peer's answer reaches its own session, the tap sees the datagrams as on the wire."""
    peers = [socket.socket(socket.AF_INET, socket.SOCK_DGRAM) for _ in range(2)]
    for s in peers:
        s.bind(("127.0.0.1", 0))
        s.settimeout(5.0)
    tap = _Tap()
    a = GcsProtocol(heartbeat_period_s=None, target=(1, 1), taps=[tap])
    b = GcsProtocol(heartbeat_period_s=None, target=(1, 200))
    with BlockingLink(("127.0.0.1", 0)) as link:
        link.add(a, peers[0].getsockname())
        link.add(b, peers[1].getsockname())
        seen: list[object] = []
        link.listeners.append(seen.append)
        for proto, peer, compid in ((a, peers[0], 1), (b, peers[1], 200)):
            req = Request(lambda _n, p=proto: p.send_command_long(mav.MAV_CMD_USER_3, [2.0]),
                          lambda e: isinstance(e, Ack), timeout_s=5.0)
            req.start(0.0)
            link.flush()
            data, addr = peer.recvfrom(4096)
            (cmd,) = mav.MAVLink(None).parse_buffer(data)
            assert (cmd.target_system, cmd.target_component) == (1, compid)
            vehicle = mav.MAVLink(None, 1, compid)
            out = mav.MAVLink_command_ack_message(cmd.command, 0).pack(vehicle)
            out += mav.MAVLink_named_value_int_message(2000, b"HOLD", 2).pack(vehicle)
            peer.sendto(out, addr)
            assert link.wait(lambda e: isinstance(e, NamedInt), 5.0) == NamedInt("HOLD", 2, 2000)
        assert [e for e in seen if isinstance(e, Ack)] == [Ack(mav.MAV_CMD_USER_3, 0)] * 2
        assert len(tap.tx) == 1 and len(tap.rx) == 1, "the tap is on session a only"
        assert link.wait(lambda e: True, 0.05) is None, "nothing more: a timeout, not a hang"
    for s in peers:
        s.close()
