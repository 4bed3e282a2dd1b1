"""``f16-autopilot`` as a real process: with ``f16-sitl serve`` over loopback UDP, ephemeral
ports, a pymavlink ground station on a plain socket.

Every process is started in its own session and stopped (SIGTERM/SIGINT, then SIGKILL) by
the fixtures, whatever the test's outcome.
"""

from __future__ import annotations

import math
import os
import queue
import random
import re
import signal
import socket
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Iterator
from typing import Any

import pytest
from pymavlink.dialects.v20 import all as mav

from gcs_tools.flight.launcher import LISTENING
from gcs_tools.link.adapters import BlockingLink
from gcs_tools.link.endpoints import Endpoint
from gcs_tools.link.protocol import GcsProtocol

PY = sys.executable


class Proc:
    """A child process whose stderr is collected line by line (for readiness and checks)."""

    def __init__(self, args: list[str], env: dict[str, str] | None = None,
                 stdin: Any = subprocess.DEVNULL, merge_stdout: bool = False) -> None:
        self.args = args
        self.p = subprocess.Popen(
            args, stdin=stdin, stdout=subprocess.PIPE if merge_stdout else subprocess.DEVNULL,
            stderr=subprocess.STDOUT if merge_stdout else subprocess.PIPE, text=True,
            env=env, start_new_session=True, bufsize=1)
        self.lines: list[str] = []
        self._q: queue.Queue[str] = queue.Queue()
        stream = self.p.stdout if merge_stdout else self.p.stderr
        self._t = threading.Thread(target=self._read, args=(stream,), daemon=True)
        self._t.start()

    def _read(self, stream: Any) -> None:
        for line in stream:
            line = line.rstrip("\n")
            self.lines.append(line)
            self._q.put(line)

    def wait_line(self, pattern: str, timeout: float = 20.0) -> re.Match[str]:
        rx = re.compile(pattern)
        end = time.monotonic() + timeout
        for line in list(self.lines):
            if m := rx.search(line):
                return m
        while time.monotonic() < end:
            try:
                line = self._q.get(timeout=0.05)
            except queue.Empty:
                if self.p.poll() is not None and self._q.empty():
                    break
                continue
            if m := rx.search(line):
                return m
        raise AssertionError(f"no line matching {pattern!r} from {self.args[:4]}: "
                             f"{self.lines[-20:]}")

    def stop(self, sig: int = signal.SIGTERM, timeout: float = 8.0) -> int | None:
        """Signal, wait, SIGKILL the process group if it hangs. Returns the exit status."""
        if self.p.poll() is None:
            try:
                self.p.send_signal(sig)
                self.p.wait(timeout)
            except subprocess.TimeoutExpired:
                pass
        if self.p.poll() is None:
            try:
                os.killpg(self.p.pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
            self.p.wait(5)
        self._t.join(2)
        return self.p.returncode


def start_plant(speed: str = "1", altitude_m: float = 4500.0, airspeed_mps: float = 175.0
                ) -> tuple[Proc, int]:
    plant = Proc([PY, "-m", "sitl.cli", "serve", "--altitude-m", str(altitude_m),
                  "--airspeed-mps", str(airspeed_mps), "--listen", "127.0.0.1:0",
                  "--speed", speed, "--quiet"])
    port = int(plant.wait_line(LISTENING.pattern).group(2))
    return plant, port


def start_autopilot(*args: str, env: dict[str, str] | None = None) -> tuple[Proc, int]:
    ap = Proc([PY, "-m", "autopilot.cli", *args], env=env)
    port = int(ap.wait_line(r"ground-station port 127\.0\.0\.1:(\d+)").group(1))
    return ap, port


def free_udp_port() -> int:
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()
    return port


class Station:
    """The tests' ground station: the tools' one client (``gcs_tools.link``: a listening
    ``BlockingLink`` session over ``GcsProtocol``, no heartbeats of its own) with a datagram
    tap that shows every frame received as pymavlink decodes it, so tests read the wire."""

    def __init__(self, port: int = 0) -> None:
        self.proto = GcsProtocol(heartbeat_period_s=None, taps=[self])
        self.link = BlockingLink.open(Endpoint(True, "127.0.0.1", port), self.proto)
        self.sock = self.link.sock
        self.port = self.link.local_address[1]
        self.mav = mav.MAVLink(None, 255, 190)  # the tap's decoder; packs crafted bytes
        self.mav.robust_parsing = True
        self._inbox: list[Any] = []

    @property
    def peer(self) -> tuple[str, int] | None:
        return self.link.peer_of(self.proto)

    def close(self) -> None:
        self.link.close()

    def received(self, datagram: bytes) -> None:
        self._inbox += [m for m in self.mav.parse_buffer(datagram) or []
                        if m.get_type() != "BAD_DATA"]

    def sent(self, datagram: bytes) -> None:
        pass

    def send(self, msg: Any, to: tuple[str, int] | None = None) -> None:
        if to is not None:
            self.link.set_peer(self.proto, to)
        assert self.peer is not None, "no autopilot address yet"
        self.proto.send_message(msg)
        self.link.flush()

    def send_raw(self, data: bytes) -> None:
        assert self.peer is not None
        self.proto.send_datagram(data)
        self.link.flush()

    def messages(self, seconds: float) -> Iterator[Any]:
        end = time.monotonic() + seconds
        while True:
            while self._inbox:
                yield self._inbox.pop(0)
            left = end - time.monotonic()
            if left <= 0:
                return
            self.link.receive(min(left, 0.05))

    def wait(self, kind: str, pred: Callable[[Any], bool] = lambda m: True,
             timeout: float = 30.0) -> Any:
        # timeout: a liveness bound (wall clock) generous enough for a loaded 2-core machine;
        # the loop returns at the first match, so it costs nothing when all is well
        for m in self.messages(timeout):
            if m.get_type() == kind and pred(m):
                return m
        raise AssertionError(f"no {kind} within {timeout} s")

    def collect(self, seconds: float) -> list[Any]:
        return list(self.messages(seconds))

    def command(self, command: int, *params: float, timeout: float = 15.0) -> int:
        self.proto.send_command_long(command, params)
        self.link.flush()
        return self.wait("COMMAND_ACK", lambda m: m.command == command, timeout).result


class Pair:
    def __init__(self, speed: str, *ap_args: str) -> None:
        self.station = Station()
        self.plant, self.plant_port = start_plant(speed)
        self.ap, self.ap_port = start_autopilot("--sim", f"127.0.0.1:{self.plant_port}",
                                                "--gcs", f"127.0.0.1:{self.station.port}",
                                                *ap_args)
        self.station.wait("HEARTBEAT", timeout=30.0)

    def close(self) -> tuple[int | None, int | None]:
        rc_ap = self.ap.stop(signal.SIGTERM)
        rc_plant = self.plant.stop(signal.SIGINT)
        self.station.close()
        return rc_ap, rc_plant


@pytest.fixture
def pair_factory():
    pairs: list[Pair] = []

    def make(speed: str = "1", *ap_args: str) -> Pair:
        p = Pair(speed, *ap_args)
        pairs.append(p)
        return p

    yield make
    for p in pairs:
        p.close()


# --- tests ----------------------------------------------------------------------------
def test_two_processes_fly_through_the_wire(pair_factory):
    pr = pair_factory("5")
    st = pr.station
    hb = st.wait("HEARTBEAT", lambda m: m.base_mode & mav.MAV_MODE_FLAG_SAFETY_ARMED)
    assert (hb.type, hb.autopilot, hb.custom_mode) == (mav.MAV_TYPE_FIXED_WING,
                                                       mav.MAV_AUTOPILOT_GENERIC, 1)
    assert hb.system_status == mav.MAV_STATE_ACTIVE
    att = st.wait("ATTITUDE")
    assert abs(att.roll) < 0.1
    # parameters
    st.send(mav.MAVLink_param_request_list_message(1, 1))
    from autopilot.control.params import PARAM_TABLE

    values = {}
    for m in st.messages(30.0):  # liveness bound; breaks as soon as the list is complete
        if m.get_type() == "PARAM_VALUE":
            values[m.param_id] = m
            if len(values) == len(PARAM_TABLE):
                break
    assert len(values) == len(PARAM_TABLE)
    st.send(mav.MAVLink_param_set_message(1, 1, b"BS_K1", 6.0, mav.MAV_PARAM_TYPE_REAL32))
    assert st.wait("PARAM_VALUE", lambda m: m.param_id == "BS_K1").param_value == 6.0
    st.send(mav.MAVLink_param_set_message(1, 1, b"BS_K1", 99.0, mav.MAV_PARAM_TYPE_REAL32))
    assert st.wait("PARAM_VALUE", lambda m: m.param_id == "BS_K1").param_value == 6.0
    # modes and targets
    assert st.command(mav.MAV_CMD_DO_SET_MODE, 1, 3) == mav.MAV_RESULT_ACCEPTED
    st.wait("HEARTBEAT", lambda m: m.custom_mode == 3)
    start_alt = st.wait("VFR_HUD").alt
    assert st.command(mav.MAV_CMD_DO_CHANGE_ALTITUDE, start_alt + 150.0, 0) \
        == mav.MAV_RESULT_ACCEPTED
    assert st.command(mav.MAV_CMD_DO_CHANGE_SPEED, 0, 180.0, -1) == mav.MAV_RESULT_ACCEPTED
    assert st.command(mav.MAV_CMD_DO_CHANGE_SPEED, 0, math.nan) == mav.MAV_RESULT_DENIED
    assert st.command(4242) == mav.MAV_RESULT_UNSUPPORTED
    ref = st.wait("NAMED_VALUE_FLOAT", lambda m: m.name == "ALT_REF"
                  and m.value > start_alt + 40.0, timeout=10.0)
    assert ref.value <= start_alt + 150.5
    hud = st.wait("VFR_HUD", lambda m: m.alt > start_alt + 20.0, timeout=10.0)
    assert hud.climb > 0.0
    rc_ap, rc_plant = pr.close()
    assert rc_ap == 0 and rc_plant == 0


def test_garbage_over_udp_is_counted_and_telemetry_flows(pair_factory):
    pr = pair_factory("2")
    st = pr.station
    st.wait("ATTITUDE")
    rng = random.Random(3)
    good = mav.MAVLink_param_request_read_message(1, 1, b"BS_K1", -1).pack(st.mav)
    for i in range(2000):
        kind = i % 3
        if kind == 0:
            data = bytes(rng.randrange(256) for _ in range(rng.randrange(1, 120)))
        elif kind == 1:
            data = good[:-1] + bytes([good[-1] ^ 0x55])
        else:
            data = good[: rng.randrange(1, len(good))]
        st.send_raw(data)
        if i % 50 == 49:
            time.sleep(0.005)  # stay below the socket's receive buffer: count, not overflow
    msgs = st.collect(1.0)
    att = [m for m in msgs if m.get_type() == "ATTITUDE"]
    assert len(att) >= 20, "ATTITUDE keeps flowing (40/s at 2x)"
    ss = st.wait("SYS_STATUS", lambda m: m.errors_comm >= 1900, timeout=3.0)
    assert ss.errors_count2 >= 1900 and ss.drop_rate_comm > 0
    assert pr.ap.p.poll() is None


def test_plant_loss_is_reported_and_held(pair_factory):
    pr = pair_factory("1")
    st = pr.station
    st.wait("ATTITUDE")
    assert pr.plant.stop(signal.SIGTERM) == 0
    txt = st.wait("STATUSTEXT", lambda m: "plant link lost" in m.text, timeout=10.0)
    # declared after the 1 s (wall) silence the autopilot measured, never earlier
    silence = re.search(r"no frame for (\d+\.\d) s \(wall\)", txt.text)  # 50-char text
    assert silence is not None and float(silence.group(1)) >= 1.0, txt.text
    assert txt.severity == mav.MAV_SEVERITY_CRITICAL
    hb = st.wait("HEARTBEAT", lambda m: m.system_status == mav.MAV_STATE_CRITICAL, timeout=3.0)
    assert hb.custom_mode == 1
    ss = st.wait("SYS_STATUS", timeout=3.0)
    assert ss.errors_count4 == 1 and not ss.onboard_control_sensors_health & 1
    assert pr.ap.p.poll() is None, "the autopilot keeps running"


def _sim_time_of(text: str) -> float:
    return float(re.search(r"t = (-?[\d.]+)", text).group(1))


def test_kill_9_of_the_autopilot_holds_and_a_new_one_resets_at_the_current_state():
    """The plant holds the last controls and says so; a new autopilot process takes over
    from the state the plant is in (its first frame is the held sample, not t = 0)."""
    plant = Proc([PY, "-m", "sitl.cli", "serve", "--altitude-m", "4500", "--airspeed-mps",
                  "175", "--listen", "127.0.0.1:0", "--speed", "5", "--status-interval-s", "0",
                  "--peer-timeout-s", "0.5"])
    st1, st2 = Station(), Station()
    aps: list[Proc] = []
    try:
        port = int(plant.wait_line(LISTENING.pattern).group(2))
        sim = ("--sim", f"127.0.0.1:{port}")
        ap1, _ = start_autopilot(*sim, "--gcs", f"127.0.0.1:{st1.port}")
        aps.append(ap1)
        st1.wait("ATTITUDE", lambda m: m.time_boot_ms >= 1000)  # 1 s of flight
        os.killpg(ap1.p.pid, signal.SIGKILL)
        ap1.p.wait(5)
        lost = plant.wait_line(r"peer (\S+) lost at t=([\d.]+) s \(no valid reply.*"
                               r"holding controls \(throttle ([\d.]+)")
        t_lost = float(lost.group(2))
        assert t_lost >= 1.0 and 0.0 < float(lost.group(3)) < 1.0
        ap2, _ = start_autopilot(*sim, "--gcs", f"127.0.0.1:{st2.port}")
        aps.append(ap2)
        took = plant.wait_line(r"peer \S+ replaces (\S+) at t=([\d.]+) s")
        assert took.group(1) == lost.group(1)
        assert float(took.group(2)) == t_lost, "held: no simulation time passed meanwhile"
        up = st2.wait("STATUSTEXT", lambda m: "plant link up" in m.text)
        assert abs(_sim_time_of(up.text) - t_lost) < 0.0051, "reset at the current state"
        att = st2.wait("ATTITUDE", lambda m: m.time_boot_ms > (t_lost + 0.5) * 1000)
        assert abs(att.roll) < 0.1, "flies on, wings level"
        assert plant.p.poll() is None and ap2.p.poll() is None
    finally:
        for ap in aps:
            ap.stop(signal.SIGKILL)
        plant.stop(signal.SIGINT)
        st1.close()
        st2.close()


def test_kill_9_of_the_plant_is_reported_and_a_new_plant_process_resets_the_autopilot():
    """Loss reported within the timeout (STATUSTEXT, HEARTBEAT CRITICAL, SYS_STATUS), ground
    stations still served, and a new plant on the same port (a new session id) is flown from
    its own t = 0 after a reset in the present mode."""
    cond = ["--altitude-m", "4500", "--airspeed-mps", "175", "--speed", "5", "--quiet"]
    plant1 = Proc([PY, "-m", "sitl.cli", "serve", *cond, "--listen", "127.0.0.1:0",
                   "--session-id", "111"])
    st = Station()
    plants = [plant1]
    ap = None
    try:
        port = int(plant1.wait_line(LISTENING.pattern).group(2))
        ap, _ = start_autopilot("--sim", f"127.0.0.1:{port}", "--gcs", f"127.0.0.1:{st.port}",
                                "--plant-timeout-s", "0.5")
        st.wait("ATTITUDE", lambda m: m.time_boot_ms >= 2000)
        assert st.command(mav.MAV_CMD_DO_SET_MODE, 1, 3) == mav.MAV_RESULT_ACCEPTED
        st.wait("HEARTBEAT", lambda m: m.custom_mode == 3)
        os.killpg(plant1.p.pid, signal.SIGKILL)
        plant1.p.wait(5)
        txt = st.wait("STATUSTEXT", lambda m: "plant link lost" in m.text, timeout=5.0)
        assert txt.severity == mav.MAV_SEVERITY_CRITICAL
        st.wait("HEARTBEAT", lambda m: m.system_status == mav.MAV_STATE_CRITICAL)
        ss = st.wait("SYS_STATUS", lambda m: not m.onboard_control_sensors_health & 1)
        assert ss.errors_count4 == 1
        # still a ground-station endpoint: commands answered, parameters served
        assert st.command(mav.MAV_CMD_REQUEST_MESSAGE, mav.MAVLINK_MSG_ID_AUTOPILOT_VERSION) \
            == mav.MAV_RESULT_ACCEPTED
        st.send(mav.MAVLink_param_request_read_message(1, 1, b"BS_K1", -1))
        st.wait("PARAM_VALUE", lambda m: m.param_id == "BS_K1")
        plant2 = Proc([PY, "-m", "sitl.cli", "serve", *cond, "--listen",
                       f"127.0.0.1:{port}", "--session-id", "222"])
        plants.append(plant2)
        plant2.wait_line(LISTENING.pattern)
        back = st.wait("STATUSTEXT", lambda m: "plant link regained" in m.text, timeout=15.0)
        reset = st.wait("STATUSTEXT", lambda m: "restarted (new session)" in m.text)
        assert _sim_time_of(back.text) == _sim_time_of(reset.text) == 0.0  # its own time base
        hb = st.wait("HEARTBEAT", lambda m: m.system_status == mav.MAV_STATE_ACTIVE)
        assert hb.custom_mode == 3, "reset in the present mode"
        st.wait("ATTITUDE", lambda m: m.time_boot_ms >= 500)
        assert ap.p.poll() is None
    finally:
        if ap is not None:
            ap.stop(signal.SIGKILL)
        for p in plants:
            p.stop(signal.SIGKILL)
        st.close()


def test_manual_control_failsafe_runs_on_sim_time(pair_factory):
    pr = pair_factory("10")
    st = pr.station
    st.wait("ATTITUDE")
    assert st.command(mav.MAV_CMD_DO_SET_MODE, 1, 2) == mav.MAV_RESULT_ACCEPTED
    end = time.monotonic() + 0.3
    while time.monotonic() < end:
        st.send(mav.MAVLink_manual_control_message(1, 0, 0, 32767, 0, 0))
        time.sleep(0.01)
    txt = st.wait("STATUSTEXT", lambda m: m.text.startswith("failsafe:"), timeout=10.0)
    # 1 s of simulation time after the last MANUAL_CONTROL (at 10x a wall-clock timer would
    # have let 10 s of simulation pass)
    assert txt.text.startswith("failsafe: MANUAL_CONTROL lost 1.0 s (sim): AUTOPIL"), txt.text
    st.wait("HEARTBEAT", lambda m: m.custom_mode == 3, timeout=3.0)


def test_gcs_listen_serves_stations_that_connect_out():
    ap, port = start_autopilot("--sim", f"127.0.0.1:{free_udp_port()}", "--gcs", "none",
                               "--gcs-listen", "127.0.0.1:0")
    a, b = Station(), Station()
    try:
        for s in (a, b):
            s.send(mav.MAVLink_heartbeat_message(6, 8, 0, 0, 4, 3), ("127.0.0.1", port))
        for s in (a, b):
            hb = s.wait("HEARTBEAT", timeout=5.0)
            assert hb.system_status == mav.MAV_STATE_STANDBY, "no plant: standby"
            assert s.command(mav.MAV_CMD_REQUEST_MESSAGE, mav.MAVLINK_MSG_ID_AUTOPILOT_VERSION) \
                == mav.MAV_RESULT_ACCEPTED
            assert s.wait("AUTOPILOT_VERSION").capabilities & \
                mav.MAV_PROTOCOL_CAPABILITY_MAVLINK2
        assert ap.stop(signal.SIGINT) == 0
    finally:
        ap.stop(signal.SIGKILL)
        a.close()
        b.close()


def test_port_taken_is_a_clear_error():
    blocker = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    blocker.bind(("127.0.0.1", 0))
    port = blocker.getsockname()[1]
    try:
        p = subprocess.run([PY, "-m", "autopilot.cli", "--gcs", "none", "--gcs-listen",
                            f"127.0.0.1:{port}"], capture_output=True, text=True, timeout=30)
        assert p.returncode not in (0, None)
        assert "cannot bind" in p.stderr and str(port) in p.stderr
        assert "Traceback" not in p.stderr
    finally:
        blocker.close()


def test_bad_arguments_exit_2():
    p = subprocess.run([PY, "-m", "autopilot.cli", "--sim", "nohostport"],
                       capture_output=True, text=True, timeout=30)
    assert p.returncode == 2 and "HOST:PORT" in p.stderr


def test_instance_shifts_ports():
    from autopilot.cli import build_parser, config_from_args

    cfg = config_from_args(build_parser().parse_args(["--instance", "2"]))
    assert cfg.node.sim_addr == ("127.0.0.1", 4580)
    assert cfg.node.gcs.targets == (("127.0.0.1", 14570), ("127.0.0.1", 14560))
    cfg = config_from_args(build_parser().parse_args(
        ["--instance", "1", "--gcs", "127.0.0.1:20000", "--gcs-listen", "0.0.0.0:0"]))
    assert cfg.node.gcs.targets == (("127.0.0.1", 20010),)
    assert cfg.gcs_listen == ("0.0.0.0", 0)


def test_write_mode_map(tmp_path):
    from autopilot.cli import main

    target = tmp_path / ".pymavlink" / "custom_mode_map.json"
    target.parent.mkdir()
    target.write_text('{"2": {"0": "STABILIZE"}}')
    assert main(["--write-mode-map", str(target)]) == 0
    import json

    assert json.loads(target.read_text()) == {
        "2": {"0": "STABILIZE"},
        "1": {"1": "ATTITUDE", "2": "PILOT", "3": "AUTOPILOT", "4": "MISSION"}}


def test_the_autopilot_compiles_its_control_kernels_before_it_listens():
    """``serve`` loads the control kernels before it binds its sockets (a cold numba cache
    must not stall the first plant frames while the buffers fill): the warm-up comes before
    the start-up line that gives the ground-station port, once."""
    import asyncio

    from autopilot.app import AppConfig, make_node, serve
    from autopilot.mavlink.gcs.config import GcsConfig
    from autopilot.mavlink.node import NodeConfig

    config = AppConfig(node=NodeConfig(sim_addr=("127.0.0.1", free_udp_port()),
                                       gcs=GcsConfig(targets=())))
    node = make_node(config, time.time())
    events: list[str] = []
    warm_up = node.core.warm_up

    def recorded() -> None:
        events.append("warm_up")
        warm_up()

    node.core.warm_up = recorded  # type: ignore[method-assign]

    async def run() -> int:
        stop = asyncio.Event()

        def log(line: str) -> None:
            events.append("listening" if "ground-station port" in line else line)
            stop.set()

        return await serve(config, stop, node, log)

    assert asyncio.run(run()) == 0
    assert events == ["warm_up", "listening"]


def test_manual_control_y_is_a_roll_rate_with_pilot_roll_mode_1(pair_factory):
    """PILOT_ROLL_MODE 1 over the real UDP path: MANUAL_CONTROL y = 500 is half of
    PILOT_ROLL_RATE (180 deg/s), a 90 deg/s roll; y = 0 then holds the wings. Windows and
    bounds on the frames' simulation time (ATTITUDE time_boot_ms), never the wall clock."""
    pr = pair_factory("5")
    st = pr.station
    st.wait("ATTITUDE")
    st.send(mav.MAVLink_param_set_message(1, 1, b"PILOT_ROLL_MODE", 1.0,
                                          mav.MAV_PARAM_TYPE_REAL32))
    st.wait("PARAM_VALUE", lambda m: m.param_id == "PILOT_ROLL_MODE" and m.param_value == 1.0)
    assert st.command(mav.MAV_CMD_DO_SET_MODE, 1, 2) == mav.MAV_RESULT_ACCEPTED

    def fly(y: int, sim_s: float) -> tuple[list[Any], int]:
        seen: list[Any] = []
        deadline = time.monotonic() + 60.0  # a liveness bound only
        while time.monotonic() < deadline:
            st.send(mav.MAVLink_manual_control_message(1, 0, y, 32767, 0, 0))
            seen += [m for m in st.messages(0.01) if m.get_type() == "ATTITUDE"]
            if seen and seen[-1].time_boot_ms - seen[0].time_boot_ms >= 1000 * sim_s:
                return seen, seen[0].time_boot_ms
        raise AssertionError(f"no {sim_s} s of ATTITUDE frames")

    rolling, t0 = fly(500, 4.0)  # one full roll
    steady = [math.degrees(m.rollspeed) for m in rolling if m.time_boot_ms - t0 >= 1500]
    assert steady and all(81.0 <= p <= 99.0 for p in steady), steady
    held, t1 = fly(0, 4.0)
    late = [m for m in held if m.time_boot_ms - t1 >= 2000]
    roll = [math.degrees(m.roll) for m in late]
    assert max(roll) - min(roll) < 1.0, roll
    assert all(abs(math.degrees(m.rollspeed)) < 1.0 for m in late)
