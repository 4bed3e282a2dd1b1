"""Soak: a long flight of the real processes under random valid commands and garbage.

    python benchmarks/soak.py [--sim-s 1800] [--seed 0] [--json FILE]
                              [--garbage N] [--garbage-rate-hz R]

``f16-sitl serve --speed max`` (trim 6000 m, 200 m/s) and ``f16-autopilot --mode AUTOPILOT``
fly ``--sim-s`` of simulation time while

- two ground stations (``benchmarks/soak_gcs.py``, child processes on THE ground-station
  client ``gcs_tools.link``) send random valid commands and parameter sets, one action per
  simulated second each: station 0 listens where the autopilot sends (``--gcs``), station 1
  connects out to its ``--gcs-listen`` port; the plant starts (and with it the flight) only
  once both have heard the autopilot's HEARTBEAT, so both see the flight from t = 0;
- a sender in this process puts ``--garbage`` datagrams (random bytes, truncated and
  corrupted MAVLink frames; each checked to hold no valid frame) on each of the three
  sockets: the plant's, the autopilot's plant socket and its ground-station socket, at
  ``--garbage-rate-hz`` per socket (wall clock), from the first simulated step (before it
  an autopilot still loading its compiled laws reads nothing and the kernel drops what it
  cannot queue) until 90 % of the flight. 127.0.0.1 only.

Checked, and printed (and with ``--json`` written as one JSON object):

- memory: VmRSS (``/proc/PID/status``) of the four processes at 10 % and at 100 % of the
  flight (the autopilot and the stations: just after it); growth <= ``--rss-growth-mb``
  (10) each;
- telemetry: the largest step of ATTITUDE ``time_boot_ms`` (simulation time) each station
  received <= 1 s, none backwards, the first within 10 % of the flight, the last within 1 s
  of the end;
- commands: every one answered (COMMAND_ACK of its id; PARAM_VALUE with the value or
  PARAM_ERROR for a PARAM_SET), none DENIED or UNSUPPORTED (they are valid: a
  TEMPORARILY_REJECTED is a target for the mode a station last saw, which the other may have
  changed, or a mode guard);
- processes: the plant ran to its end (exit 0) and the autopilot was alive then (SIGTERM ->
  exit 0), one peer for the plant throughout (no peer loss), no STATUSTEXT of severity
  ERROR or worse during the flight (the autopilot's "plant link lost" once the plant has
  ended is expected);
- no datagram dropped by the kernel on any of the sockets (``/proc/net/udp`` drops: the
  counts below can only match if every datagram sent was read);
- counters against the garbage sent, computed with the processes' own decoders: the
  plant's ``malformed`` = the garbage datagrams sent to it; SYS_STATUS ``errors_comm`` = the
  pieces the autopilot's plant and ground-station decoders reject in the garbage sent to it
  (and errors_count1 / errors_count2 each); it saturates at 65535, so keep ``--garbage``
  below ~10,000.

Seeded (``--seed``): the garbage, the commands and parameter values; what happens when
depends on the scheduler, so the counts of results vary from run to run. Exit status 0 when
every check passed.
"""

from __future__ import annotations

import argparse
import json
import os
import random
import re
import select
import signal
import socket
import subprocess
import sys
import threading
import time
from collections import Counter
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from gcs_tools.flight.launcher import LISTENING  # noqa: E402 - the plant's start-up line

HOST = "127.0.0.1"
TRIM = ("--altitude-m", "6000", "--airspeed-mps", "200")
"""The plant's initial trim (straight and level)."""
_STATUS_T = re.compile(r"\b(status|final): t=([\d.]+)s")
_AP_PORTS = re.compile(r"\(local [\d.]+:(\d+)\).*ground-station port [\d.]+:(\d+)")


@dataclass(frozen=True)
class SoakConfig:
    """One soak run."""

    sim_s: float = 1800.0
    """Simulation time flown [s]."""
    seed: int = 0
    garbage_per_socket: int = 2000
    """Garbage datagrams sent to each of the three sockets at most."""
    garbage_rate_hz: float = 5.0
    """Garbage datagrams per second per socket [1/s, wall]."""
    command_period_s: float = 1.0
    """Simulation time between two actions of one station [s]."""
    rss_growth_mb: float = 10.0
    """Largest VmRSS growth between 10 % and 100 % of the flight, per process [MB]."""
    max_gap_s: float = 1.0
    """Largest telemetry gap a station may see [s, simulation time]."""
    wall_timeout_s: float = 3600.0
    """Give up after this long [s, wall]."""


# === garbage =============================================================================
def _frames(rng: random.Random) -> list[bytes]:
    """Valid MAVLink 2 frames of the kinds the sockets carry (to truncate or corrupt)."""
    from pymavlink.dialects.v20 import all as mav

    enc = mav.MAVLink(None, rng.randrange(1, 256), rng.randrange(0, 256))
    enc.seq = rng.randrange(256)
    msgs = [
        mav.MAVLink_heartbeat_message(mav.MAV_TYPE_GCS, mav.MAV_AUTOPILOT_INVALID, 0, 0, 4, 3),
        mav.MAVLink_command_long_message(1, 1, mav.MAV_CMD_DO_SET_MODE, 0, 1, 3, 0, 0, 0, 0, 0),
        mav.MAVLink_param_set_message(1, 1, b"BS_K1", 5.0, mav.MAV_PARAM_TYPE_REAL32),
        mav.MAVLink_hil_actuator_controls_message(rng.randrange(2**40), [0.1] * 16, 0, 0),
        mav.MAVLink_set_mode_message(1, 1, 2),
        mav.MAVLink_hil_state_quaternion_message(rng.randrange(2**40), [1, 0, 0, 0], 0, 0, 0,
                                                 0, 0, 6000000, 20000, 0, 0, 20000, 20000,
                                                 0, 0, 0),
    ]
    return [bytes(m.pack(enc)) for m in msgs]


class Garbage:
    """Seeded garbage datagrams, each holding no valid frame by the processes' decoders."""

    def __init__(self, seed: int) -> None:
        from autopilot.protocol.wire import Deframer, LinkStats

        self.rng = random.Random(f"soak-garbage/{seed}")
        self._deframer = Deframer(LinkStats())
        self.kinds: Counter[str] = Counter()

    def _draw(self) -> tuple[str, bytes]:
        r = self.rng
        kind = r.choice(("random", "truncated", "corrupted"))
        if kind == "random":
            return kind, r.randbytes(r.randrange(1, 96))
        frame = r.choice(_frames(r))
        if kind == "truncated":
            return kind, frame[: r.randrange(1, len(frame))]
        data = bytearray(frame)
        for _ in range(r.randrange(1, 4)):
            data[r.randrange(len(data))] ^= r.randrange(1, 256)
        return kind, bytes(data)

    def next(self) -> bytes:
        while True:
            kind, data = self._draw()
            if not self._deframer.split(data)[0]:  # no frame with a good CRC in it
                self.kinds[kind] += 1
                return data


@dataclass
class GarbageTally:
    """What was sent to each socket and what the receivers must count for it."""

    sent: dict[str, int] = field(default_factory=lambda: {"plant": 0, "ap_plant": 0,
                                                          "ap_gcs": 0})
    plant_malformed: int = 0
    """Datagrams the plant counts as malformed (every garbage datagram)."""
    ap_plant_pieces: int = 0
    """Pieces the autopilot's plant decoder rejects (SYS_STATUS errors_count1)."""
    ap_gcs_pieces: int = 0
    """Pieces the autopilot's ground-station deframer rejects (errors_count2)."""


def expected_counts(tally: GarbageTally, target: str, data: bytes) -> None:
    """Add what the receiver of ``data`` counts, by the processes' own decoders."""
    from autopilot.mavlink.codec import PlantFrameDecoder
    from autopilot.protocol.wire import Deframer, LinkStats, Rejected, RejectReason
    from sitl.link import ActuatorDecoder

    tally.sent[target] += 1
    if target == "plant":
        evs = ActuatorDecoder().feed(data)
        tally.plant_malformed += any(isinstance(e, Rejected) and e.reason is not
                                     RejectReason.NAN_CONTROL for e in evs)
    elif target == "ap_plant":
        tally.ap_plant_pieces += sum(isinstance(e, Rejected)
                                     for e in PlantFrameDecoder().feed(data))
    else:
        tally.ap_gcs_pieces += len(Deframer(LinkStats()).split(data)[1])


# === processes ===========================================================================
def _rss_kb(pid: int) -> int | None:
    try:
        for line in Path(f"/proc/{pid}/status").read_text().splitlines():
            if line.startswith("VmRSS:"):
                return int(line.split()[1])
    except OSError:
        return None
    return None


def udp_drops(ports: dict[str, int]) -> dict[str, int]:
    """The kernel's receive-drop counter (``/proc/net/udp``, last column) of each loopback
    UDP socket bound to one of ``ports`` (name -> port; 127.0.0.1 or, for a socket that
    only sends first, 0.0.0.0); missing sockets are left out."""
    by_port = {p: n for n, p in ports.items()}
    out: dict[str, int] = {}
    try:
        lines = Path("/proc/net/udp").read_text().splitlines()[1:]
    except OSError:
        return out
    for line in lines:
        cols = line.split()
        if len(cols) >= 13 and cols[1][:9] in ("0100007F:", "00000000:"):
            name = by_port.get(int(cols[1].split(":")[1], 16))
            if name is not None:
                out[name] = int(cols[-1])
    return out


def _free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind((HOST, 0))
        return int(s.getsockname()[1])


class _Lines:
    """Drains a child's text stream in a thread (a full pipe would stop the child)."""

    def __init__(self, stream: Any, keep: int = 200) -> None:
        self.lines: list[str] = []
        self.last_t_s = 0.0
        self._keep = keep
        self._first = threading.Event()
        self.thread = threading.Thread(target=self._run, args=(stream,), daemon=True)
        self.thread.start()

    def _run(self, stream: Any) -> None:
        for line in stream:
            m = _STATUS_T.search(line)
            if m:
                self.last_t_s = float(m.group(2))
                if m.group(1) == "final":
                    self.lines.append(line.rstrip())
                continue
            self.lines.append(line.rstrip())
            self.lines = self.lines[-self._keep:]
            self._first.set()

    def wait_for(self, pattern: re.Pattern[str], timeout_s: float) -> re.Match[str]:
        end = time.monotonic() + timeout_s
        while time.monotonic() < end:
            for line in self.lines:
                m = pattern.search(line)
                if m:
                    return m
            time.sleep(0.05)
        raise RuntimeError(f"no line matching {pattern.pattern!r}: {self.lines[-5:]}")


def _station(endpoint: str, index: int, cfg: SoakConfig) -> tuple[subprocess.Popen[str], int]:
    arg = json.dumps({"endpoint": endpoint, "index": index, "seed": cfg.seed,
                      "period_s": cfg.command_period_s})
    p = subprocess.Popen([sys.executable, str(ROOT / "benchmarks" / "soak_gcs.py"), arg],
                         stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True,
                         start_new_session=True)
    assert p.stdout is not None
    line = p.stdout.readline()
    if not line.startswith("port "):
        raise RuntimeError(f"ground station {index} did not start: {line!r}")
    return p, int(line.split()[1])


def _final_fields(line: str) -> dict[str, float]:
    out: dict[str, float] = {}
    for tok in line.split("final:", 1)[-1].split():
        k, sep, v = tok.partition("=")
        if sep:
            try:
                out[k] = float(v.rstrip("s"))
            except ValueError:
                pass
    return out


@dataclass
class _Run:
    """The processes of one soak and what the monitor saw."""

    procs: dict[str, subprocess.Popen[str]] = field(default_factory=dict)
    plant_out: _Lines | None = None
    ap_out: _Lines | None = None
    rss_kb: dict[str, dict[str, int | None]] = field(default_factory=dict)
    """``{"10%": {name: kB}, "100%": {...}}``."""
    rss_at_s: dict[str, float] = field(default_factory=dict)
    died: list[str] = field(default_factory=list)
    ports: dict[str, int] = field(default_factory=dict)
    """Loopback UDP ports of the sockets garbage goes to, and of the stations'."""
    drops: dict[str, int] = field(default_factory=dict)
    """Their kernel receive drops, last seen."""

    def sample_rss(self, label: str, t_s: float) -> None:
        """VmRSS of every process now; a process that has just exited (a zombie has no
        VmRSS) keeps the value of the label's previous sample."""
        old = self.rss_kb.get(label, {})
        self.rss_kb[label] = {n: _rss_kb(p.pid) or old.get(n) for n, p in self.procs.items()}
        self.rss_at_s[label] = t_s

    def stop_all(self) -> None:
        for p in self.procs.values():
            if p.poll() is None:
                os.killpg(p.pid, signal.SIGKILL)
                p.wait(5)


def _send_garbage(cfg: SoakConfig, targets: dict[str, tuple[str, int]], run: _Run,
                  tally: GarbageTally, gen: Garbage, stop: threading.Event) -> None:
    """Garbage to every target at ``garbage_rate_hz`` each, until the count or 90 % of the
    flight; from one extra loopback socket (a sender nobody talks to). It starts once the
    flight has (the plant's simulation time moved): before, an autopilot still loading its
    compiled laws reads nothing and the kernel would drop what it cannot queue."""
    assert run.plant_out is not None
    while run.plant_out.last_t_s <= 0.0 and not stop.wait(0.05):
        pass
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
        sock.bind((HOST, 0))
        period_s = 1.0 / cfg.garbage_rate_hz
        next_wall = time.monotonic()
        while not stop.is_set():
            if run.plant_out.last_t_s >= 0.9 * cfg.sim_s or \
                    min(tally.sent.values()) >= cfg.garbage_per_socket:
                return
            for name, addr in targets.items():
                data = gen.next()
                try:
                    sock.sendto(data, addr)
                except OSError:
                    continue
                expected_counts(tally, name, data)
            next_wall += period_s
            stop.wait(max(0.0, next_wall - time.monotonic()))


def _wait_heard(p: subprocess.Popen[str], index: int, timeout_s: float) -> None:
    """Until ground station ``index`` prints ``heard`` (the vehicle's first HEARTBEAT)."""
    assert p.stdout is not None
    end = time.monotonic() + timeout_s
    while (left := end - time.monotonic()) > 0.0:
        # the pipe holds nothing else yet: its "port" line was read before the autopilot
        # existed, so select sees what TextIOWrapper has not buffered
        if select.select([p.stdout], [], [], left)[0]:
            line = p.stdout.readline()
            if line.strip() == "heard":
                return
            if not line:
                break
    raise RuntimeError(f"ground station {index} did not hear the autopilot within "
                       f"{timeout_s:g} s (exit {p.poll()})")


def _start(cfg: SoakConfig, run: _Run) -> dict[str, tuple[str, int]]:
    """Start the four processes; the addresses garbage goes to. The autopilot compiles its
    control kernels before it opens its sockets (``autopilot.app.serve``), so a cold cache
    cannot stall its first frames while the garbage fills them.

    The plant comes last, once both stations have heard the autopilot: the flight starts
    when the plant is up (``--speed max``, ~10-15x real time), so a station still finding
    the autopilot would miss a wall-clock-dependent stretch of simulated flight. Its port is
    reserved by a socket of ours until just before it starts (the autopilot's heartbeats to
    it land there meanwhile)."""
    gcs0, port0 = _station(f"udpin:{HOST}:0", 0, cfg)
    run.procs["gcs0"] = gcs0
    run.ports["gcs0"] = port0
    listen_port = _free_udp_port()
    gcs1, port1 = _station(f"udpout:{HOST}:{listen_port}", 1, cfg)
    run.procs["gcs1"] = gcs1
    run.ports["gcs1"] = port1
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as plant_reserve:
        plant_reserve.bind((HOST, 0))
        plant_port = int(plant_reserve.getsockname()[1])
        ap = subprocess.Popen(
            [sys.executable, "-m", "autopilot.cli", "--sim", f"{HOST}:{plant_port}",
             "--gcs", f"{HOST}:{port0}", "--gcs-listen", f"{HOST}:{listen_port}",
             "--mode", "AUTOPILOT"],
            stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
            text=True, start_new_session=True, cwd=ROOT)
        run.procs["autopilot"] = ap
        run.ap_out = _Lines(ap.stderr)
        m = run.ap_out.wait_for(_AP_PORTS, 120.0)
        _wait_heard(gcs0, 0, 60.0)
        _wait_heard(gcs1, 1, 60.0)
    plant = subprocess.Popen(
        [sys.executable, "-m", "sitl.cli", "serve", *TRIM, "--listen", f"{HOST}:{plant_port}",
         "--speed", "max", "--duration-s", str(cfg.sim_s), "--status-interval-s", "0.2"],
        stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
        text=True, start_new_session=True, cwd=ROOT)
    run.procs["plant"] = plant
    run.plant_out = _Lines(plant.stderr)
    run.plant_out.wait_for(LISTENING, 120.0)
    run.ports.update(plant=plant_port, ap_plant=int(m.group(1)), ap_gcs=int(m.group(2)))
    return {"plant": (HOST, plant_port), "ap_plant": (HOST, int(m.group(1))),
            "ap_gcs": (HOST, int(m.group(2)))}


def _monitor(cfg: SoakConfig, run: _Run) -> None:
    """Until the plant ends: VmRSS at 10 % of the flight and then at every poll (the last
    one is 100 %); note any process that dies."""
    assert run.plant_out is not None
    plant = run.procs["plant"]
    t_end = time.monotonic() + cfg.wall_timeout_s
    while plant.poll() is None:
        if time.monotonic() > t_end:
            raise RuntimeError(f"the flight did not end within {cfg.wall_timeout_s} s wall")
        t = run.plant_out.last_t_s
        if "10%" not in run.rss_kb and t >= 0.1 * cfg.sim_s:
            run.sample_rss("10%", t)
        elif t >= 0.1 * cfg.sim_s:
            run.sample_rss("100%", t)
        for name, p in run.procs.items():
            if name != "plant" and p.poll() is not None and name not in run.died:
                run.died.append(name)
        run.drops.update(udp_drops(run.ports))
        time.sleep(0.2)
    run.plant_out.thread.join(10)


def _finish(run: _Run) -> tuple[dict[str, Any], list[dict[str, Any]], int | None]:
    """Stop the stations (their summaries) and the autopilot (its exit status)."""
    stations = []
    for name in ("gcs0", "gcs1"):
        p = run.procs[name]
        try:
            out, _ = p.communicate("stop\n", timeout=30)
            stations.append(json.loads(out.strip().splitlines()[-1]))
        except (subprocess.TimeoutExpired, ValueError, IndexError, BrokenPipeError) as e:
            stations.append({"index": int(name[-1]), "error": repr(e)})
    ap = run.procs["autopilot"]
    ap_rc = None
    if ap.poll() is None:
        ap.send_signal(signal.SIGTERM)
        try:
            ap_rc = ap.wait(30)
        except subprocess.TimeoutExpired:
            ap_rc = None
    assert run.plant_out is not None
    finals = [ln for ln in run.plant_out.lines if "final: t=" in ln]
    plant = _final_fields(finals[-1]) if finals else {}
    return plant, stations, ap_rc


def run_soak(cfg: SoakConfig) -> dict[str, Any]:
    """Fly one soak; the summary (``checks``: name -> (passed, detail))."""
    run = _Run()
    tally = GarbageTally()
    gen = Garbage(cfg.seed)
    stop = threading.Event()
    wall0 = time.monotonic()
    try:
        targets = _start(cfg, run)
        sender = threading.Thread(target=_send_garbage,
                                  args=(cfg, targets, run, tally, gen, stop), daemon=True)
        sender.start()
        _monitor(cfg, run)
        stop.set()
        sender.join(10)
        run.sample_rss("end", run.plant_out.last_t_s if run.plant_out else 0.0)
        plant, stations, ap_rc = _finish(run)
    finally:
        stop.set()
        run.stop_all()
    wall_s = time.monotonic() - wall0
    summary: dict[str, Any] = {
        "config": asdict(cfg), "wall_s": wall_s, "plant_final": plant,
        "plant_rc": run.procs["plant"].returncode, "autopilot_rc": ap_rc,
        "died_early": run.died, "udp_drops": run.drops, "rss_kb": run.rss_kb,
        "rss_at_s": run.rss_at_s,
        "garbage": {"sent": tally.sent, "kinds": dict(gen.kinds),
                    "plant_malformed_expected": tally.plant_malformed,
                    "ap_plant_pieces_expected": tally.ap_plant_pieces,
                    "ap_gcs_pieces_expected": tally.ap_gcs_pieces},
        "stations": stations,
        "autopilot_stderr_tail": run.ap_out.lines[-10:] if run.ap_out else [],
    }
    summary["checks"] = checks(cfg, summary)
    return summary


def _growth_mb(summary: dict[str, Any], name: str) -> float | None:
    rss = summary["rss_kb"]
    start = rss.get("10%", {}).get(name)
    end = rss.get("end", {}).get(name) or rss.get("100%", {}).get(name)
    return None if start is None or end is None else (end - start) / 1024.0


def checks(cfg: SoakConfig, s: dict[str, Any]) -> dict[str, tuple[bool, str]]:
    """Every check of the soak: name -> (passed, what was seen)."""
    out: dict[str, tuple[bool, str]] = {}
    plant, g = s["plant_final"], s["garbage"]
    out["plant ran to the end"] = (
        s["plant_rc"] == 0 and plant.get("t") == round(cfg.sim_s, 3),
        f"exit {s['plant_rc']}, t={plant.get('t')} s")
    out["autopilot alive to the end"] = (
        s["autopilot_rc"] == 0 and not s["died_early"],
        f"SIGTERM -> exit {s['autopilot_rc']}, died early: {s['died_early'] or 'none'}")
    out["one plant peer, never lost"] = (
        plant.get("peers") == 1 and plant.get("peer_losses") == 0,
        f"peers={plant.get('peers')} peer_losses={plant.get('peer_losses')}")
    for name in ("plant", "autopilot", "gcs0", "gcs1"):
        mb = _growth_mb(s, name)
        out[f"RSS growth {name}"] = (mb is not None and mb <= cfg.rss_growth_mb,
                                     "unknown" if mb is None else f"{mb:+.2f} MB")
    out["plant malformed = garbage sent"] = (
        plant.get("malformed") == g["plant_malformed_expected"] == g["sent"]["plant"],
        f"malformed={plant.get('malformed')} sent={g['sent']['plant']}")
    drops = s["udp_drops"]
    out["no datagram dropped by the kernel"] = (
        not any(drops.values()) and len(drops) == 5, f"receive drops {drops}")
    want_pieces = g["ap_plant_pieces_expected"] + g["ap_gcs_pieces_expected"]
    for st in s["stations"]:
        i = st["index"]
        if "error" in st:
            out[f"station {i}"] = (False, st["error"])
            continue
        out[f"station {i} telemetry gap <= {cfg.max_gap_s:g} s"] = (
            st["max_gap_s"] <= cfg.max_gap_s and st["backwards"] == 0
            and st["first_t_s"] is not None and st["first_t_s"] <= 0.1 * cfg.sim_s
            and st["last_t_s"] >= cfg.sim_s - cfg.max_gap_s,
            f"max gap {st['max_gap_s']:.3f} s (at t={st['max_gap_at_s']}), "
            f"{st['samples']} samples t={st['first_t_s']}..{st['last_t_s']}, "
            f"backwards {st['backwards']}")
        early = [f"t={t}: {text}" for t, text in st["error_texts"]
                 if t is None or t < cfg.sim_s - cfg.max_gap_s]
        out[f"station {i} no ERROR/CRITICAL STATUSTEXT in flight"] = (
            not early, "; ".join(early) or "none (the plant-link loss after the end is "
                                             "expected)")
        sent = sum(st["sent"].values())
        res = st["results"]
        out[f"station {i} every command answered"] = (
            not st["unanswered"] and st["answered"] == sent > 0
            and not any(res.get(k) for k in ("DENIED", "UNSUPPORTED", "FAILED")),
            f"{st['answered']}/{sent} answered ({st['resends']} resends): "
            + ", ".join(f"{k} {v}" for k, v in sorted(res.items())))
        out[f"station {i} SYS_STATUS errors_comm = garbage pieces"] = (
            st["errors_comm"] == want_pieces
            and st["errors_count1"] == g["ap_plant_pieces_expected"]
            and st["errors_count2"] == g["ap_gcs_pieces_expected"],
            f"errors_comm={st['errors_comm']} (plant link {st['errors_count1']}, ground "
            f"link {st['errors_count2']}) expected {want_pieces} "
            f"({g['ap_plant_pieces_expected']}, {g['ap_gcs_pieces_expected']})")
    return out


def report(s: dict[str, Any]) -> str:
    """The human-readable figures."""
    cfg, p = s["config"], s["plant_final"]
    lines = [f"soak: {cfg['sim_s']:g} s simulated in {s['wall_s']:.1f} s wall "
             f"(plant mean {p.get('mean_steps/s', 0):.0f} steps/s), seed {cfg['seed']}"]
    for name in ("plant", "autopilot", "gcs0", "gcs1"):
        a = s["rss_kb"].get("10%", {}).get(name)
        b = s["rss_kb"].get("end", {}).get(name) or s["rss_kb"].get("100%", {}).get(name)
        lines.append(f"  VmRSS {name:9s} {a} kB at 10 % -> {b} kB at 100 %")
    g = s["garbage"]
    lines.append(f"  garbage sent {g['sent']} ({g['kinds']})")
    lines.append(f"  plant: stale={p.get('stale')} resent={p.get('resent')} "
                 f"timeouts={p.get('timeouts')} ignored={p.get('ignored')}")
    for st in s["stations"]:
        if "error" not in st:
            lines.append(f"  station {st['index']}: sent {st['sent']}, recoveries "
                         f"{st['recoveries']}, lost by seq {st['lost_by_seq']}, "
                         f"STATUSTEXT {st['statustext_by_severity']}")
    for name, (ok, detail) in s["checks"].items():
        lines.append(f"  [{'ok' if ok else 'FAIL'}] {name}: {detail}")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    d = SoakConfig()
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--sim-s", type=float, default=d.sim_s,
                    help=f"simulation time [s] ({d.sim_s:g})")
    ap.add_argument("--seed", type=int, default=d.seed)
    ap.add_argument("--garbage", type=int, default=d.garbage_per_socket,
                    help=f"garbage datagrams per socket at most ({d.garbage_per_socket})")
    ap.add_argument("--garbage-rate-hz", type=float, default=d.garbage_rate_hz,
                    help=f"per socket [1/s, wall] ({d.garbage_rate_hz:g})")
    ap.add_argument("--rss-growth-mb", type=float, default=d.rss_growth_mb)
    ap.add_argument("--json", type=Path, default=None, metavar="FILE",
                    help="write the summary as JSON")
    args = ap.parse_args(argv)
    cfg = SoakConfig(sim_s=args.sim_s, seed=args.seed, garbage_per_socket=args.garbage,
                     garbage_rate_hz=args.garbage_rate_hz, rss_growth_mb=args.rss_growth_mb)
    s = run_soak(cfg)
    print(report(s))
    if args.json is not None:
        args.json.write_text(json.dumps(s, indent=1) + "\n")
    return 0 if all(ok for ok, _ in s["checks"].values()) else 1


if __name__ == "__main__":
    sys.exit(main())
