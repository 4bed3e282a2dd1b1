"""No orphans (issue 10, process faults): ``kill -9`` of the launcher, mid-flight or with the
plant held at start, leaves neither the plant nor the autopilot running; each of them, started
with the lifeline flag, stops cleanly with a message when its standard input closes.

Real processes throughout. The waits are liveness bounds for a loaded machine (wall clock);
what is asserted is which processes exist and how they exited, never how fast.
"""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest

from autopilot.protocol.lifeline import FLAG
from tests.launch_checks import our_processes, write_yaml

ROOT = Path(__file__).resolve().parents[1]
PY = sys.executable
START_S = 120.0
"""Liveness bound for a process to start (a cold compile on a loaded machine) [s, wall]."""
GONE_S = 60.0
"""Liveness bound for the children to be gone after the launcher was killed [s, wall]."""

SCENARIO = {
    "name": "orphans",
    "aircraft": {"aero": "hifi", "xcg": 0.35},
    "trim": {"altitude_m": 4500.0, "airspeed_mps": 175.0},
    "duration_s": 30.0,
    "commands": [{"at_s": 0.0, "mode": "PILOT"}],
}

STALLED_LAUNCHER = """
import sys, threading
from pathlib import Path
import yaml
from gcs_tools.flight.launcher import launch
from gcs_tools.flight.scenario import parse_scenario

def say(text):  # called once both processes are up, before the first hold is sent
    Path(sys.argv[3]).write_text(text)
    threading.Event().wait()  # stall: the plant stays held at start

launch(parse_scenario(yaml.safe_load(Path(sys.argv[1]).read_text())), Path(sys.argv[2]),
       say=say)
"""
"""A launcher that starts both processes (the plant with ``--hold-at-start``) through
:func:`gcs_tools.flight.launcher.launch` and then never releases the plant."""


def _wait(cond, timeout_s: float, what: str) -> None:
    deadline = time.monotonic() + timeout_s
    while not cond():
        assert time.monotonic() < deadline, f"not within {timeout_s:g} s: {what}"
        time.sleep(0.05)


def _cmdlines(pids: list[int]) -> list[str]:
    out = []
    for pid in pids:
        try:
            out.append(Path(f"/proc/{pid}/cmdline").read_bytes().replace(b"\0", b" ").decode())
        except OSError:
            pass
    return out


def _kill9_and_expect_no_children(launcher: subprocess.Popen, tag: str) -> None:
    """SIGKILL the launcher, then every process of the test (its children) must go."""
    children = [p for p in our_processes(tag) if p != launcher.pid]
    assert len(children) >= 2, _cmdlines(children)  # the plant and the autopilot
    launcher.send_signal(signal.SIGKILL)
    launcher.wait(30)
    try:
        _wait(lambda: not our_processes(tag), GONE_S, "the launcher's children gone")
    finally:
        for pid in our_processes(tag):  # a failure must not leave them to the next test
            os.kill(pid, signal.SIGKILL)
    assert our_processes(tag) == []


def test_kill9_of_the_launcher_mid_flight_leaves_no_process(tmp_path: Path) -> None:
    scn = write_yaml(tmp_path / "long.yaml", SCENARIO)
    out = tmp_path / "out"
    err = (tmp_path / "launcher.err").open("w")
    p = subprocess.Popen([PY, "-m", "gcs_tools.cli", "run", str(scn), "--launch", "--speed",
                          "1", "--out", str(out), "--no-figures"], cwd=ROOT,
                         stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=err)
    try:
        log = out / "logs" / "plant.f64"  # the plant's float64 state log: it is flying
        _wait(lambda: log.exists() and log.stat().st_size > 0 or p.poll() is not None,
              START_S, "the plant flying")
        assert p.poll() is None, (tmp_path / "launcher.err").read_text()
        _kill9_and_expect_no_children(p, str(tmp_path))
    finally:
        if p.poll() is None:
            p.kill()
        err.close()


def test_kill9_of_the_launcher_with_the_plant_held_at_start_leaves_no_process(
        tmp_path: Path) -> None:
    scn = write_yaml(tmp_path / "held.yaml", SCENARIO)
    up = tmp_path / "up.txt"
    err = (tmp_path / "launcher.err").open("w")
    p = subprocess.Popen([PY, "-c", STALLED_LAUNCHER, str(scn), str(tmp_path / "logs"),
                          str(up)], cwd=ROOT, stdin=subprocess.DEVNULL,
                         stdout=subprocess.DEVNULL, stderr=err)
    try:
        _wait(lambda: up.exists() or p.poll() is not None, START_S, "both processes up")
        assert p.poll() is None, (tmp_path / "launcher.err").read_text()
        assert "autopilot ground-station port" in up.read_text()
        _kill9_and_expect_no_children(p, str(tmp_path))
    finally:
        if p.poll() is None:
            p.kill()
        err.close()


def _plant(peer_port: int) -> list[str]:
    return [PY, "-m", "sitl.cli", "serve", "--altitude-m", "4500", "--airspeed-mps", "175",
            "--listen", "127.0.0.1:0", "--peer", f"127.0.0.1:{peer_port}", "--speed", "1",
            "--status-interval-s", "0", FLAG]


def _autopilot(peer_port: int) -> list[str]:
    return [PY, "-m", "autopilot.cli", "--sim", f"127.0.0.1:{peer_port}", "--gcs", "none",
            "--gcs-listen", "127.0.0.1:0", FLAG]


@pytest.mark.parametrize("argv, serving", [(_plant, None),
                                           (_autopilot, "ground-station port")],
                         ids=["f16-sitl", "f16-autopilot"])
def test_the_lifeline_stops_a_process_cleanly_when_stdin_closes(argv, serving) -> None:
    """Serving (the plant has sent its first sample to its peer; the autopilot has printed
    its ports, after its signal handlers), a closed stdin is a clean stop: exit status 0,
    the reason on stderr, the plant's final status line."""
    peer = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    peer.bind(("127.0.0.1", 0))
    peer.settimeout(START_S)
    p = subprocess.Popen(argv(peer.getsockname()[1]), cwd=ROOT, stdin=subprocess.PIPE,
                         stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    try:
        assert p.stdin is not None and p.stderr is not None
        if serving is None:
            peer.recvfrom(65_535)  # the plant's first sample: it is in its loop
        else:
            for line in p.stderr:
                if serving in line:
                    break
        p.stdin.close()
        err = p.stderr.read()  # to its end: the process has exited
        p.wait(GONE_S)
    finally:
        peer.close()
        if p.poll() is None:
            p.kill()
            p.wait()
    assert p.returncode == 0, err
    assert "standard input closed" in err
    if serving is None:
        assert "final:" in err
