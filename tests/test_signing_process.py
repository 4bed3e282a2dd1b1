"""MAVLink 2 signing end to end: ``f16-sitl serve --signing-key`` + ``f16-autopilot
--signing-key --sim-signing-key`` as real processes, real clients on loopback UDP.

- pymavlink (``mavutil``, ``setup_signing`` with the key): its command is obeyed and every
  message it receives is signed with the key; a pymavlink station without the key is not
  obeyed and is told why (STATUSTEXT) and how much (NAMED_VALUE_INT SIGN_DROP);
- the tools' client (``GcsClient(signing_key=...)``): right key works; no key / wrong key
  fails with "no answer: is the signing key right?" instead of hanging;
- MAVProxy: ``signing key PASSPHRASE`` then ``mode AUTOPILOT`` is accepted.
"""

from __future__ import annotations

import asyncio
import os
import signal
import subprocess
import time

import pytest
from pymavlink import mavutil
from pymavlink.dialects.v20 import all as mav
from test_autopilot_process import PY, Proc, free_udp_port, start_autopilot

from autopilot.protocol import CustomMode
from autopilot.protocol.signing import passphrase_to_key
from gcs_tools.flight.launcher import LISTENING
from gcs_tools.link.client import CommandRefused, GcsClient

PASSPHRASE = "f16-signing-test"


@pytest.fixture
def processes():
    procs: list[Proc] = []
    yield procs
    for p in reversed(procs):
        p.stop(signal.SIGTERM)


@pytest.fixture
def key_file(tmp_path):
    f = tmp_path / "signing.key"
    f.write_text(PASSPHRASE + "\n")
    return f


def _signed_pair(processes, key_file, *ap_args: str) -> int:
    """A signed plant and autopilot; returns the autopilot's ground-station port."""
    plant = Proc([PY, "-m", "sitl.cli", "serve", "--altitude-m", "4500", "--airspeed-mps",
                  "175", "--listen", "127.0.0.1:0", "--speed", "1", "--quiet",
                  "--signing-key", str(key_file)])
    processes.append(plant)
    port = int(plant.wait_line(LISTENING.pattern).group(2))
    ap, gcs_port = start_autopilot("--sim", f"127.0.0.1:{port}", "--gcs-listen", "127.0.0.1:0",
                                   "--signing-key", str(key_file), "--sim-signing-key",
                                   str(key_file), *ap_args)
    processes.append(ap)
    return gcs_port


def _conn(port: int, key: bytes | None) -> mavutil.mavfile:
    c = mavutil.mavlink_connection(f"udpout:127.0.0.1:{port}", source_system=255,
                                   source_component=190, dialect="all")
    if key is not None:
        c.setup_signing(key, sign_outgoing=True)
    return c


def _collect(c: mavutil.mavfile, seconds: float) -> list:
    out = []
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        c.mav.heartbeat_send(mav.MAV_TYPE_GCS, mav.MAV_AUTOPILOT_INVALID, 0, 0, 0)
        m = c.recv_match(blocking=True, timeout=0.2)
        if m is not None:
            out.append(m)
    return out


def _drain(c: mavutil.mavfile) -> None:
    """Read everything queued on ``c``'s socket. A station that has not read for seconds
    has a full receive buffer (the autopilot streams telemetry at it: 212,992 bytes queued
    after 3 s here), and the kernel drops what arrives next -- the ACK of the command it
    sends now (seen: the signed DO_SET_MODE acted on, its ACK, STATUSTEXT, HEARTBEAT and
    CURRENT_MODE lost at the station's socket, /proc/net/udp drops +4)."""
    while c.recv_match(blocking=False) is not None:
        pass


def _wait(c: mavutil.mavfile, kind: str, pred=lambda m: True, timeout: float = 10.0):
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        c.mav.heartbeat_send(mav.MAV_TYPE_GCS, mav.MAV_AUTOPILOT_INVALID, 0, 0, 0)
        m = c.recv_match(type=kind, blocking=True, timeout=0.2)
        if m is not None and pred(m):
            return m
    return None


def test_pymavlink_with_and_without_the_key(processes, key_file, monkeypatch):
    monkeypatch.setenv("MAVLINK20", "1")  # mavutil's MAVLink 2 dialect (signing) for "all"
    port = _signed_pair(processes, key_file)
    good = _conn(port, passphrase_to_key(PASSPHRASE))
    bad = _conn(port, None)
    try:
        hb = _wait(good, "HEARTBEAT", lambda m: m.base_mode & mav.MAV_MODE_FLAG_SAFETY_ARMED)
        assert hb is not None and hb._signed, "the signed plant link flies, signed telemetry"
        # without the key: the command is never acted on, the station is told
        bad.mav.command_long_send(1, 1, mav.MAV_CMD_DO_SET_MODE, 0,
                                  mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
                                  int(CustomMode.AUTOPILOT), 0, 0, 0, 0, 0)
        seen = _collect(bad, 3.0)
        assert not [m for m in seen if m.get_type() == "COMMAND_ACK"]
        texts = [m.text for m in seen if m.get_type() == "STATUSTEXT"]
        assert any(t.startswith("signing: dropped") and "unsigned" in t for t in texts), texts
        drops = [m.value for m in seen if m.get_type() == "NAMED_VALUE_INT"
                 and m.name == "SIGN_DROP"]
        assert drops and drops[-1] >= 1
        modes = [m.custom_mode for m in seen if m.get_type() == "HEARTBEAT"]
        assert modes and set(modes) == {int(CustomMode.ATTITUDE)}
        # with the key: obeyed, and the answer is signed
        _drain(good)  # its socket filled while the station without the key was watched
        good.mav.command_long_send(1, 1, mav.MAV_CMD_DO_SET_MODE, 0,
                                   mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
                                   int(CustomMode.AUTOPILOT), 0, 0, 0, 0, 0)
        ack = _wait(good, "COMMAND_ACK", lambda m: m.command == mav.MAV_CMD_DO_SET_MODE)
        assert ack is not None and ack.result == mav.MAV_RESULT_ACCEPTED and ack._signed
        assert _wait(good, "HEARTBEAT", lambda m: m.custom_mode == 3) is not None
    finally:
        good.close()
        bad.close()


def test_gcs_client_and_cli_with_right_wrong_and_no_key(processes, key_file, tmp_path):
    from gcs_tools.cli import main

    port = _signed_pair(processes, key_file)
    wrong = tmp_path / "wrong.key"
    wrong.write_text("not the passphrase\n")

    async def set_mode(key) -> str:
        async with GcsClient.connect(f"udpout:127.0.0.1:{port}", timeout_s=15.0,
                                     ack_timeout_s=0.3, retries=1, signing_key=key) as c:
            try:
                return (await c.set_mode("AUTOPILOT")).result_name
            except CommandRefused as e:
                return str(e)

    for key in (None, wrong):
        got = asyncio.run(set_mode(key))
        assert "no answer: is the signing key right?" in got, got
    assert asyncio.run(set_mode(key_file)) == "ACCEPTED"
    assert main(["mode", "PILOT", "--connect", f"udpout:127.0.0.1:{port}",
                 "--signing-key", str(key_file)]) == 0
    assert main(["mode", "PILOT", "--connect", f"udpout:127.0.0.1:{port}"]) != 0


def test_mavproxy_signing_key_then_mode(processes, key_file, tmp_path):
    from autopilot.cli import main

    exe = os.path.join(os.path.dirname(PY), "mavproxy.py")
    assert os.path.exists(exe), "MAVProxy (a dev dependency) is not installed"
    home = tmp_path / "home"
    assert main(["--write-mode-map", str(home / ".pymavlink" / "custom_mode_map.json")]) == 0
    listen = free_udp_port()
    mp = Proc([PY, exe, f"--master=udpin:127.0.0.1:{listen}", "--no-state",
               "--default-modules=mode,cmdlong,signing"], env=dict(os.environ, HOME=str(home)),
              stdin=subprocess.PIPE, merge_stdout=True)
    processes.append(mp)
    mp.wait_line(r"Connect udpin", timeout=20.0)
    plant = Proc([PY, "-m", "sitl.cli", "serve", "--altitude-m", "4500", "--airspeed-mps",
                  "175", "--listen", "127.0.0.1:0", "--speed", "1", "--quiet",
                  "--signing-key", str(key_file)])
    processes.append(plant)
    sim = int(plant.wait_line(LISTENING.pattern).group(2))
    ap, _ = start_autopilot("--sim", f"127.0.0.1:{sim}", "--gcs", f"127.0.0.1:{listen}",
                            "--signing-key", str(key_file), "--sim-signing-key", str(key_file))
    processes.append(ap)

    def cmd(line: str) -> None:
        assert mp.p.stdin is not None
        mp.p.stdin.write(line + "\n")
        mp.p.stdin.flush()

    mp.wait_line(r"Mode ATTITUDE", timeout=20.0)
    cmd("mode AUTOPILOT")  # unsigned: dropped, and the autopilot says so
    mp.wait_line(r"AP: signing: dropped [1-9]\d* unsigned", timeout=15.0)
    cmd(f"signing key {PASSPHRASE}")
    mp.wait_line(r"Setup signing key")
    cmd("mode AUTOPILOT")
    mp.wait_line(r"DO_SET_MODE: ACCEPTED", timeout=10.0)
    mp.wait_line(r"Mode AUTOPILOT", timeout=10.0)
    assert mp.p.stdin is not None
    mp.p.stdin.close()
    mp.stop(signal.SIGTERM)
    assert ap.stop(signal.SIGINT) == 0
