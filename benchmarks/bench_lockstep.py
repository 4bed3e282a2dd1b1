"""Lockstep over UDP loopback: bare pymavlink ping-pong vs ``f16-sitl serve`` with a peer.

    python benchmarks/bench_lockstep.py [--quick] [--runs R] [--steps N] [--pin same|split]
                                        [--peer-cmd "f16-autopilot ... {host}:{port}"]
                                        [--signed]

(a) two processes, pymavlink's generated ``MAVLink`` class on both sides, no plant:
    HIL_STATE_QUATERNION one way (object + ``pack``), HIL_ACTUATOR_CONTROLS back,
    ``parse_buffer`` (which decodes) at each end; exchanges per second.
(b) ``f16-sitl serve --speed max`` for N control steps against a peer: by default the
    test-style peer in this process (``autopilot.mavlink.codec`` fast path, answers every
    sample with the controls it reads back from the frame, i.e. the trim); with ``--peer-cmd``
    any command (the real autopilot later) started with ``{host}``/``{port}`` replaced by the
    plant's address -- then the figure is the plant's own ``mean_steps/s``. Control steps per
    second, and the ratio (b)/(a) (goal >= 0.7).
(c) ``--speed 1``: wall interval between consecutive plant frames at the built-in peer
    (p50 / p99 / max) and the drift of sim time against wall time.

``--signed`` measures (d) instead: the plant link unsigned and signed with MAVLink 2 (``f16-sitl
serve --signing-key FILE``), in interleaved pairs. The peer is the real thing by default:
``f16-autopilot --sim {host}:{port} --gcs none`` (+ ``--sim-signing-key FILE`` when signed), its
laws and its plant-link framing and signing (``autopilot.protocol.framesign``); ``--trim-peer``
takes the built-in peer instead (the same framing and signing, no laws: the link's own cost,
the harshest ratio), ``--peer-cmd`` any command (``{signing}`` is replaced by the signing
option or nothing, ``{key}`` by the key file). Per pair: steps/s (plant's first to last step)
and CPU time per step of both processes (the plant's final ``cpu_us/step``, the autopilot's
``cpu_us/datagram``, the built-in peer's thread time), each the median over the pairs of
signed / unsigned (CPU: unsigned / signed, so that both read "goal >= 0.9"), and the least CPU
per step of each (interference only adds to it). On a loaded machine the wall ratio is noise
(pairs spread over 0.26..1.30 in one run); the CPU figures are the cost. Then the samples the
plant re-sent per run, the signing work of one step measured in this process in a tight loop
(least of 7 rounds), and the two sans-IO cores (``PlantServer``, ``AutopilotNode``) wired
together in this process, unsigned and signed (lower quartile of a step's time on each side):
what signing adds in the real code paths, whatever the load; the processes add to it the
sockets, the loop and the caches that went cold while the other process ran.

Medians of R runs, (a) and (b) interleaved so that a drifting machine biases neither; the
ratio is the median of the per-pair ratios. ``--pin same`` puts both processes of each pair
on CPU 0, ``--pin split`` on CPUs 0 and 1 (default: wherever the scheduler puts them). On a
small VM the placement dominates: a wake-up across cores costs ~100 us, on one core a
context switch. Figures for this machine, not test assertions.
"""

from __future__ import annotations

import argparse
import math
import os
import re
import shlex
import socket
import statistics
import subprocess
import sys
import threading
import time
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from gcs_tools.flight.launcher import LISTENING  # noqa: E402 - THE start-up line

HOST = "127.0.0.1"
_MEAN_RE = re.compile(r"mean_steps/s=([\d.]+)")


# -- (a) bare pymavlink ping-pong ----------------------------------------------------------

_PIN: dict[str, tuple[set[int], set[int]]] = {"same": ({0}, {0}), "split": ({0}, {1})}


def _popen(cmd: list[str], cpus: set[int] | None, **kw: Any) -> subprocess.Popen[str]:
    """Start a child, pinned to ``cpus`` when given."""
    if cpus is not None:
        kw["preexec_fn"] = lambda: os.sched_setaffinity(0, cpus)
    return subprocess.Popen(cmd, text=True, **kw)


def _pong(port: int) -> int:
    """Child process: answer every HIL_STATE_QUATERNION with HIL_ACTUATOR_CONTROLS."""
    from pymavlink.dialects.v20 import ardupilotmega as mavlink

    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind((HOST, port))
    rx = mavlink.MAVLink(None)
    tx = mavlink.MAVLink(None, 1, 1)
    controls = [0.01, -0.02, 0.0, 0.3] + [0.0] * 12
    print("ready", flush=True)
    while True:
        data, addr = sock.recvfrom(65536)
        if data == b"quit":
            return 0
        for m in rx.parse_buffer(data) or ():
            if m.get_msgId() == mavlink.MAVLINK_MSG_ID_HIL_STATE_QUATERNION:
                out = mavlink.MAVLink_hil_actuator_controls_message(
                    m.time_usec, controls, 161, 0).pack(tx)
                sock.sendto(out, addr)


def bench_pymavlink(n: int, cpus: set[int] | None = None) -> float:
    """Exchanges per second of the bare pymavlink ping-pong (two processes; the child on
    ``cpus``)."""
    from pymavlink.dialects.v20 import ardupilotmega as mavlink

    probe = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    probe.bind((HOST, 0))
    port = probe.getsockname()[1]
    probe.close()
    child = _popen([sys.executable, __file__, "--_pong", str(port)], cpus,
                   stdout=subprocess.PIPE)
    try:
        assert child.stdout is not None and child.stdout.readline().strip() == "ready"
        sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        sock.bind((HOST, 0))
        sock.settimeout(5.0)
        rx = mavlink.MAVLink(None)
        tx = mavlink.MAVLink(None, 1, 51)
        q = [0.999, 0.01, 0.03, 0.02]
        t0 = 0.0
        for i in range(n + 50):  # 50 warm-up exchanges
            if i == 50:
                t0 = time.perf_counter()
            t_us = i * 10_000
            msg = mavlink.MAVLink_hil_state_quaternion_message(
                t_us, q, 0.01, -0.02, 0.003, 473_000_000, 85_000_000, 4_500_000,
                17_000, 100, -50, 17_500, 17_500, 30, -20, 980)
            sock.sendto(msg.pack(tx), (HOST, port))
            while True:
                data, _ = sock.recvfrom(65536)
                msgs = rx.parse_buffer(data) or []
                if any(m.get_msgId() == mavlink.MAVLINK_MSG_ID_HIL_ACTUATOR_CONTROLS
                       and m.time_usec == t_us for m in msgs):
                    break
        rate = n / (time.perf_counter() - t0)
        sock.sendto(b"quit", (HOST, port))
        sock.close()
    finally:
        try:
            child.wait(timeout=5)
        except subprocess.TimeoutExpired:
            child.kill()
    return rate


# -- the plant process and the built-in (test-style) peer -----------------------------------

class Plant:
    """``f16-sitl serve`` as a subprocess; stderr collected by a thread."""

    def __init__(self, *args: str, cpus: set[int] | None = None) -> None:
        cmd = [sys.executable, "-m", "sitl.cli", "serve", "--altitude-m", "4500",
               "--airspeed-mps", "175", "--xcg", "0.35", "--listen", f"{HOST}:0", *args]
        self.proc = _popen(cmd, cpus, stderr=subprocess.PIPE, cwd=ROOT)
        self.lines: list[str] = []
        self._port: int | None = None
        self._ready = threading.Event()
        threading.Thread(target=self._read, daemon=True).start()
        if not self._ready.wait(60.0) or self._port is None:
            self.proc.kill()
            raise RuntimeError("plant did not start:\n" + "".join(self.lines))

    def _read(self) -> None:
        assert self.proc.stderr is not None
        for line in self.proc.stderr:
            self.lines.append(line)
            m = LISTENING.search(line)
            if m and self._port is None:
                self._port = int(m.group(2))
                self._ready.set()
        self._ready.set()

    @property
    def addr(self) -> tuple[str, int]:
        assert self._port is not None
        return (HOST, self._port)

    def wait(self, timeout: float = 30.0) -> int:
        rc = self.proc.wait(timeout)
        time.sleep(0.05)  # let the reader thread take the last lines
        return rc

    def final_rate(self) -> float:
        for line in reversed(self.lines):
            m = _MEAN_RE.search(line)
            if m:
                return float(m.group(1))
        return math.nan


def _cpu_s(pid: int) -> float:
    """CPU time (user + system) of process ``pid`` so far [s] (``/proc/PID/stat``)."""
    with open(f"/proc/{pid}/stat") as f:
        fields = f.read().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def trim_peer(sock: socket.socket, plant: tuple[str, int], stop_at_us: int,
              arrivals: list[float] | None = None, key_file: Path | None = None,
              cpu: dict[str, float] | None = None, plant_pid: int | None = None
              ) -> tuple[int, float, float]:
    """Answer every new plant sample with the controls it reports (the trim) until the sample
    at ``stop_at_us``: (samples answered, wall time of the first and of the last sample).
    With ``key_file``: every datagram verified and every answer signed, as the autopilot's
    plant side does. With ``cpu`` (and ``plant_pid``): the CPU time of this peer and of the
    plant between the first and the last sample go there (``peer_s``, ``plant_s``) -- the
    cost of a step, where wall time on a shared machine is mostly waiting."""
    from autopilot.mavlink.codec import PlantFrameDecoder, encode_actuator_controls, nav_time_usec
    from autopilot.nav import NavState

    dec = PlantFrameDecoder()
    signer = None
    if key_file is not None:
        from autopilot.protocol.framesign import FrameSigner
        from autopilot.protocol.signing import load_signing_key

        signer = FrameSigner(load_signing_key(key_file), now_unix_s=time.time())
    hello = encode_actuator_controls(2**63, 0.0, 0.0, 0.0, 0.0, 0)  # stale: a hello
    sock.sendto(hello if signer is None else signer.sign(hello), plant)
    seq, n, last_t = 0, 0, -1
    t_first = t_last = 0.0
    clock = time.perf_counter
    while True:
        data, addr = sock.recvfrom(65536)
        now = clock()
        if signer is not None and not signer.verify(data):
            continue
        for ev in dec.feed(data):
            if not isinstance(ev, NavState):
                continue
            t = nav_time_usec(ev)
            if t <= last_t:
                continue  # a re-sent sample (already answered)
            if n == 0:
                t_first = now
                if cpu is not None:
                    cpu["peer_s"] = -time.thread_time()
                    cpu["plant_s"] = -_cpu_s(plant_pid) if plant_pid is not None else 0.0
            last_t, t_last = t, now
            if arrivals is not None:
                arrivals.append(now)
            if t >= stop_at_us:
                if cpu is not None:
                    cpu["peer_s"] += time.thread_time()
                    cpu["plant_s"] += _cpu_s(plant_pid) if plant_pid is not None else 0.0
                return n, t_first, t_last
            reply = encode_actuator_controls(t, ev.elevator_rad, ev.aileron_rad, ev.rudder_rad,
                                             ev.throttle, seq)
            sock.sendto(reply if signer is None else signer.sign(reply), addr)
            seq = (seq + 1) & 0xFF
            n += 1


_CPU_RE = re.compile(r"cpu_us/(?:step|datagram)=([\d.]+)")
AUTOPILOT_CMD = (f"{shlex.quote(sys.executable)} -m autopilot.cli --sim {{host}}:{{port}} "
                 "--gcs none --gcs-listen 127.0.0.1:0 {signing}")
"""The real peer of (d): ``f16-autopilot`` on the plant (``{signing}``: its plant-link key)."""


_RESENT_RE = re.compile(r"final: .*?resent=(\d+)")


def _resent(text: str) -> float:
    """Samples the plant re-sent (its final line's ``resent=``): a reply later than the
    retransmission timeout, or lost."""
    found = _RESENT_RE.findall(text)
    return float(found[-1]) if found else math.nan


def _cpu_us(text: str) -> float:
    """The last ``cpu_us/step=`` / ``cpu_us/datagram=`` figure of a process's stderr."""
    found = _CPU_RE.findall(text)
    return float(found[-1]) if found else math.nan


def bench_plant(steps: int, peer_cmd: str | None, cpus: set[int] | None = None,
                key_file: Path | None = None, cpu: dict[str, float] | None = None) -> float:
    """Control steps per second of ``serve --speed max`` (on ``cpus``) for ``steps`` steps;
    with ``key_file``, the plant link signed with it. ``cpu`` receives the CPU time per step
    of the plant (``plant_us``, its final line) and of the peer (``peer_us``: the external
    peer's final ``cpu_us/...`` line, the built-in peer's thread time)."""
    duration = f"{steps * 0.01:.2f}"
    signing = ("--signing-key", str(key_file)) if key_file is not None else ()
    plant = Plant("--speed", "max", "--duration-s", duration, "--quiet", *signing, cpus=cpus)
    if peer_cmd is not None:
        host, port = plant.addr
        option = f"--sim-signing-key {shlex.quote(str(key_file))}" if key_file else ""
        cmd = shlex.split(peer_cmd.format(host=host, port=port, key=key_file or "",
                                          signing=option))
        peer = subprocess.Popen(cmd, stderr=subprocess.PIPE, text=True)
        try:
            plant.wait(timeout=600)
        finally:
            peer.terminate()
            _, err = peer.communicate(timeout=30)
        if cpu is not None:
            cpu["plant_us"] = _cpu_us("".join(plant.lines))
            cpu["peer_us"] = _cpu_us(err)
            cpu["resent"] = _resent("".join(plant.lines))
        return plant.final_rate()
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind((HOST, 0))
    sock.settimeout(10.0)
    own: dict[str, float] = {}
    try:
        n, t_first, t_last = trim_peer(sock, plant.addr, steps * 10_000, key_file=key_file,
                                       cpu=own, plant_pid=plant.proc.pid)
    finally:
        sock.close()
    plant.wait()
    if cpu is not None:
        cpu["plant_us"] = _cpu_us("".join(plant.lines))
        cpu["peer_us"] = own["peer_s"] / n * 1e6
        cpu["resent"] = _resent("".join(plant.lines))
    return n / (t_last - t_first)


def signing_work_us(reps: int = 7, n: int = 2000) -> tuple[float, str]:
    """(CPU time of the signing work of one lockstep step in this process [us], the SHA-256
    backend): a plant datagram signed and verified, an actuator frame signed and verified
    (what the two ends add per step), the minimum over ``reps`` runs of ``n`` steps -- the
    least-disturbed figure, which a loaded machine cannot inflate."""
    import numpy as np

    from autopilot.mavlink.codec import encode_actuator_controls
    from autopilot.protocol.framesign import FrameSigner
    from autopilot.protocol.signing import passphrase_to_key
    from sitl.plant import PlantConfig, build_params
    from sitl.sensors import plant_datagram
    from sitl.trim import TrimTarget, trim

    config = PlantConfig()
    params = build_params(config)
    tr = trim(TrimTarget(4500.0, 175.0), config, params)
    frame = plant_datagram(10_000, np.asarray(tr.state, float), np.asarray(tr.controls, float),
                           params, 0)
    reply = encode_actuator_controls(10_000, -0.05, 0.01, 0.0, 0.4, 0)
    key = passphrase_to_key("bench")
    plant, peer = FrameSigner(key, now_unix_s=time.time()), FrameSigner(key, now_unix_s=time.time())
    best = math.inf
    for _ in range(reps):
        t0 = time.process_time()
        for _ in range(n):
            peer.verify(plant.sign(frame))
            plant.verify(peer.sign(reply))
        best = min(best, (time.process_time() - t0) / n * 1e6)
    assert plant.counters.accepted == peer.counters.accepted == reps * n
    return best, plant.sha256_backend


def sansio_lockstep_us(steps: int = 1500, reps: int = 4) -> dict[bool, tuple[float, float]]:
    """{signed: (autopilot, plant) time of one lockstep step [us]} of the two sans-IO cores
    wired together in this process (``PlantServer`` <-> ``AutopilotNode``, the datagrams
    handed over without sockets), unsigned and signed (``FrameSigner`` both ends) in
    alternating runs: the lower quartile over the steps of each side's wall time per step.
    A step takes ~0.1 ms, so most steps are not preempted and the quartile is their CPU
    cost, whatever the load -- the cost of signing in the real code paths, interleaved with
    the plant's integration and the laws (a cache the laws have used is not a tight loop's)."""
    import numpy as np

    from autopilot.mavlink.node import AutopilotNode, NodeConfig
    from autopilot.protocol.framesign import FrameSigner
    from autopilot.protocol.signing import passphrase_to_key
    from sitl.clock import PacingConfig
    from sitl.plant import PlantConfig, build_params
    from sitl.server import PlantServer, ServerConfig
    from sitl.trim import TrimTarget, trim

    config = PlantConfig()
    params = build_params(config)
    tr = trim(TrimTarget(4500.0, 175.0), config, params)
    x0, u0 = np.asarray(tr.state, float), np.asarray(tr.controls, float)
    key = passphrase_to_key("bench")
    plant_addr, peer_addr = (HOST, 1), (HOST, 2)
    clock, tick = time.monotonic, time.perf_counter_ns
    times: dict[bool, tuple[list[int], list[int]]] = {False: ([], []), True: ([], [])}
    for i in range(reps):
        for signed in ((False, True) if i % 2 == 0 else (True, False)):
            signers = [FrameSigner(key, now_unix_s=time.time()) if signed else None
                       for _ in range(2)]
            server = PlantServer(ServerConfig(pacing=PacingConfig(speed=math.inf),
                                              duration_s=steps * 0.01, initial_peer=peer_addr),
                                 params, x0, u0, clock(), signer=signers[0])
            node = AutopilotNode(NodeConfig(), plant_signer=signers[1])
            node.core.warm_up()
            ap, pl = times[signed]
            while not server.done:
                t0 = tick()
                for data, _ in server.datagrams_to_send():
                    node.feed_plant(data, plant_addr, clock())
                t1 = tick()
                for data, _ in node.plant_datagrams():
                    server.on_datagram(data, peer_addr, clock())
                ap.append(t1 - t0)
                pl.append(tick() - t1)
    return {s: (float(np.percentile(a, 25)) / 1e3, float(np.percentile(p, 25)) / 1e3)
            for s, (a, p) in times.items()}


def _runs(xs: list[float]) -> str:
    return ", ".join(f"{x:.0f}" for x in xs)


def bench_signed(runs: int, steps: int, peer_cmd: str | None, cpus: set[int] | None) -> None:
    """(d): unsigned and signed plant links in interleaved pairs (which of the two goes first
    alternates); prints the medians and the per-pair ratios, wall and CPU."""
    import tempfile

    rate: dict[bool, list[float]] = {False: [], True: []}
    cost: dict[bool, list[dict[str, float]]] = {False: [], True: []}
    with tempfile.TemporaryDirectory() as tmp:
        key_file = Path(tmp) / "plant.key"
        key_file.write_text("bench lockstep signing passphrase\n")
        for i in range(runs):
            for signed in ((False, True) if i % 2 == 0 else (True, False)):
                cost[signed].append({})
                rate[signed].append(bench_plant(steps, peer_cmd, cpus,
                                                key_file if signed else None,
                                                cost[signed][-1]))
    plain, signed_ = rate[False], rate[True]
    ratios = [y / x for x, y in zip(plain, signed_, strict=True)]
    who = ("built-in trim peer" if peer_cmd is None else "peer f16-autopilot"
           if peer_cmd == AUTOPILOT_CMD else f"peer {peer_cmd!r}")
    print(f"(d) f16-sitl serve --speed max, {who}:\n"
          f"    unsigned {statistics.median(plain):8.0f} steps/s  (runs: {_runs(plain)})\n"
          f"    signed   {statistics.median(signed_):8.0f} steps/s  (runs: {_runs(signed_)})\n"
          f"    wall ratio signed/unsigned = {statistics.median(ratios):.2f}  (goal >= 0.9; "
          f"pairs: {', '.join(f'{r:.2f}' for r in ratios)})")

    def total(c: dict[str, float]) -> float:
        return c["plant_us"] + c["peer_us"]

    u = [total(c) for c in cost[False]]
    s = [total(c) for c in cost[True]]
    cr = [a / b for a, b in zip(u, s, strict=True)]
    for name, key in (("plant", "plant_us"), ("peer", "peer_us")):
        print(f"    CPU per step, {name:5s}: unsigned "
              f"{statistics.median(c[key] for c in cost[False]):6.1f} us, signed "
              f"{statistics.median(c[key] for c in cost[True]):6.1f} us")
    print(f"    CPU per step, plant + peer: unsigned {statistics.median(u):.0f} us, signed "
          f"{statistics.median(s):.0f} us; ratio unsigned/signed = {statistics.median(cr):.2f} "
          f"(goal >= 0.9; pairs: {', '.join(f'{r:.2f}' for r in cr)})")
    print(f"    CPU per step, plant + peer, least of the runs (a loaded machine only adds): "
          f"unsigned {min(u):.0f} us, signed {min(s):.0f} us; ratio {min(u) / min(s):.2f}")
    resent = {k: statistics.median(c["resent"] for c in cost[k]) for k in (False, True)}
    print(f"    re-sent samples per run (median; a reply later than the timeout, or lost): "
          f"unsigned {resent[False]:.0f}, signed {resent[True]:.0f} of {steps}")
    work, backend = signing_work_us()
    base = statistics.median(u)
    print(f"    signing work per step, in one process (sign + verify of a plant datagram and of "
          f"an actuator frame, min of 7 x 2000): {work:.1f} us ({backend} SHA-256); "
          f"unsigned / (unsigned + it) = {base / (base + work):.2f}")
    core = sansio_lockstep_us()
    (ua, up), (sa, sp) = core[False], core[True]
    print(f"    the sans-IO cores in one process, lower quartile of a step: autopilot "
          f"{ua:.1f} -> {sa:.1f} us signed, plant {up:.1f} -> {sp:.1f} us; signing adds "
          f"{sa + sp - ua - up:.1f} us per step in the real code paths (the processes add the "
          f"sockets, the loop, and caches gone cold while the other process ran)")


def bench_jitter(seconds: float, cpus: set[int] | None = None) -> dict[str, float]:
    """Wall intervals between frames at ``--speed 1`` (built-in peer) [ms]."""
    plant = Plant("--speed", "1", "--duration-s", f"{seconds:g}", "--quiet", cpus=cpus)
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind((HOST, 0))
    sock.settimeout(10.0)
    arrivals: list[float] = []
    try:
        n, t_first, t_last = trim_peer(sock, plant.addr, round(seconds * 1e6), arrivals)
    finally:
        sock.close()
    plant.wait()
    iv = sorted((b - a) * 1e3 for a, b in zip(arrivals, arrivals[1:], strict=False))

    def pct(p: float) -> float:
        return iv[min(len(iv) - 1, int(round(p / 100.0 * (len(iv) - 1))))]

    return {"frames": len(arrivals), "p50_ms": pct(50), "p99_ms": pct(99), "max_ms": iv[-1],
            "min_ms": iv[0], "sim_s": seconds, "wall_s": t_last - t_first,
            "drift_ms": ((t_last - t_first) - n * 0.01) * 1e3}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="fewer steps and runs")
    ap.add_argument("--runs", type=int, default=None, help="runs per figure (5; quick 3)")
    ap.add_argument("--steps", type=int, default=None, help="steps per run (5000; quick 2000)")
    ap.add_argument("--peer-cmd", default=None,
                    help="peer command for (b), {host} and {port} replaced by the plant's "
                    "address (default: the built-in trim peer)")
    ap.add_argument("--jitter-s", type=float, default=None, help="(c) duration (5; quick 2)")
    ap.add_argument("--pin", choices=sorted(_PIN), default=None,
                    help="CPU placement of the two processes (default: not pinned)")
    ap.add_argument("--signed", action="store_true",
                    help="(d) only: the plant link unsigned vs signed (MAVLink 2 signing)")
    ap.add_argument("--trim-peer", action="store_true",
                    help="(d): the built-in trim peer rather than f16-autopilot")
    ap.add_argument("--_pong", type=int, default=None, help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args._pong is not None:
        return _pong(args._pong)
    runs = args.runs or (3 if args.quick else 5)
    steps = args.steps or (2000 if args.quick else 5000)
    jitter_s = args.jitter_s or (2.0 if args.quick else 5.0)
    me, child = _PIN[args.pin] if args.pin else (None, None)
    if me is not None:
        os.sched_setaffinity(0, me)
    print(f"lockstep over UDP loopback, {os.cpu_count()} CPUs, placement "
          f"{args.pin or 'unpinned'}, median of {runs} runs, {steps} exchanges each",
          flush=True)
    if args.signed:
        peer = args.peer_cmd or (None if args.trim_peer else AUTOPILOT_CMD)
        bench_signed(runs, steps, peer, child)
        return 0
    a: list[float] = []
    b: list[float] = []
    for _ in range(runs):
        a.append(bench_pymavlink(steps, child))
        b.append(bench_plant(steps, args.peer_cmd, child))
    ratios = [y / x for x, y in zip(a, b, strict=True)]
    print(f"(a) bare pymavlink HIL_STATE_QUATERNION <-> HIL_ACTUATOR_CONTROLS: "
          f"{statistics.median(a):8.0f} exchanges/s  (runs: {', '.join(f'{x:.0f}' for x in a)})")
    who = "built-in trim peer" if args.peer_cmd is None else f"peer {args.peer_cmd!r}"
    print(f"(b) f16-sitl serve --speed max, {who}: {statistics.median(b):8.0f} steps/s  "
          f"(runs: {', '.join(f'{x:.0f}' for x in b)})")
    print(f"    ratio (b)/(a) = {statistics.median(ratios):.2f}  (goal >= 0.7; pairs: "
          f"{', '.join(f'{r:.2f}' for r in ratios)})")
    j: dict[str, Any] = bench_jitter(jitter_s, child)
    print(f"(c) --speed 1, {j['frames']} frames over {j['sim_s']:g} s sim: frame interval "
          f"p50 {j['p50_ms']:.3f} ms, p99 {j['p99_ms']:.3f} ms, max {j['max_ms']:.3f} ms, "
          f"min {j['min_ms']:.3f} ms; wall {j['wall_s']:.3f} s, drift {j['drift_ms']:+.1f} ms")
    return 0


if __name__ == "__main__":
    sys.exit(main())
