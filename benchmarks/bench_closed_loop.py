"""Offline closed-loop real-time factor against JSBSim's open-loop F-16, whole processes,
and the batch kernel's throughput.

    .venv/bin/python benchmarks/bench_closed_loop.py [--repeats 5] [--aircraft 200]
        [--seconds 60] [--threads 2]

Each repeat runs, as separate processes and in the same run: (a) ``f16-gcs simulate`` on
``benchmarks/scenarios/long-300s.yaml`` (300 s of flight: plant, wire encode/decode and the
backstepping laws at 100 Hz, CSV/metrics written, figures skipped), and (b) a Python process
that imports JSBSim, loads its F-16 and flies 300 s open loop at its default 120 Hz. Prints
the medians of the wall times, the real-time factors and the ratio JSBSim time / ours (the
goal is >= 1: our plant and laws together no slower than JSBSim's plant alone).

The breakdown of (a), from the wall-clock stamps ``f16-gcs simulate`` writes when
``F16_GCS_TIMINGS`` names a file (``gcs_tools.cli.TIMINGS_ENV``; the outputs are the same):
start-up (process start to ``main``, then reading the scenario: NumPy and the scenario's
reader imported), flying (the plant's and the laws' imports, trim, the build's load, every
control step, metrics), writing (CSV, JSON) and exit; and
the time to the first step: the same process on a 10 ms cut of the scenario (two control
steps, one of them in the compiled kernel: every compiled function loaded), from process
start to its flight done (goal <= 0.5 s warm). Ours flies the ahead-of-time build of the
single-flight path when it is current (``make aot``; a line says whether it was used;
``--jit``: numba's JIT path instead, for the comparison).
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
JSBSIM_300S = """
import jsbsim
fdm = jsbsim.FGFDMExec(jsbsim.get_default_root_dir())
fdm.set_debug_level(0)
fdm.load_model("f16")
fdm["ic/h-sl-ft"] = 4500 / 0.3048
fdm["ic/vt-kts"] = 175 / 0.514444
fdm.run_ic()
n = int(300.0 / fdm.get_delta_t())
for _ in range(n):
    fdm.run()
"""


BATCH = """
import itertools, sys, time
import yaml
from gcs_tools.flight.batch import fly_many
from gcs_tools.flight.scenario import parse_scenario
from gcs_tools.flight.simulate import SimulationResult, simulate_python

n, seconds, root = int(sys.argv[1]), float(sys.argv[2]), sys.argv[3]
docs = [yaml.safe_load(open(f"{root}/scenarios/paper-{p}.yaml")) for p in
        ("attitude", "load-factor", "altitude", "velocity")]
grid = itertools.product(range(5), (0.0, 5.0, -5.0), range(4))
scenarios, ds = [], []
for i, (jx, dv, p) in zip(range(n), itertools.cycle(grid)):
    cmds = [c for c in docs[p]["commands"] if c["at_s"] <= seconds]
    ds.append(dict(docs[p], name=f"run-{i}", duration_s=seconds, commands=cmds,
                   aircraft={"aero": "hifi", "xcg": 0.30 + 0.02 * jx},
                   trim=dict(docs[p]["trim"], airspeed_mps=docs[p]["trim"]["airspeed_mps"] + dv)))
    scenarios.append(parse_scenario(ds[-1]))
fly_many(scenarios[:2])  # warm: numba cache, imports, threads
t0, c0 = time.perf_counter(), time.process_time()
results = fly_many(scenarios)
wall, cpu = time.perf_counter() - t0, time.process_time() - c0
steps = sum(r.rows for r in results if isinstance(r, SimulationResult))
ok = sum(isinstance(r, SimulationResult) and r.completed for r in results)
short_s = min(seconds, 10.0)
short = parse_scenario(dict(ds[min(1, n - 1)], duration_s=short_s,
                            commands=[c for c in ds[min(1, n - 1)]["commands"]
                                      if c["at_s"] <= short_s]))
t0 = time.perf_counter()
rows = simulate_python(short).rows
py_rate = rows / (time.perf_counter() - t0)
print(f"{n} {ok} {steps} {wall} {py_rate} {cpu}")
"""


def process_env(**extra: str) -> dict[str, str]:
    """The benchmark's processes' environment: this one, with bytecode caching on (a shell
    with ``PYTHONDONTWRITEBYTECODE`` set would have every process compile the project's
    sources again, ~0.1 s; an installed package has its ``.pyc``), plus ``extra``."""
    env = {k: v for k, v in os.environ.items() if k != "PYTHONDONTWRITEBYTECODE"}
    return env | extra


def children_cpu_s() -> float:
    """CPU time [s] (user + system) of this process's finished children so far."""
    import resource

    r = resource.getrusage(resource.RUSAGE_CHILDREN)
    return r.ru_utime + r.ru_stime


def timed(cmd: list[str], cpu: list[float] | None = None) -> float:
    """Wall time of ``cmd``; its CPU time appended to ``cpu`` (a loaded machine stretches
    the wall time, much less the CPU time)."""
    c0, t0 = children_cpu_s(), time.perf_counter()
    subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                   env=process_env())
    wall = time.perf_counter() - t0
    if cpu is not None:
        cpu.append(children_cpu_s() - c0)
    return wall


PHASES = (("start-up: interpreter, CLI import", "main"), ("start-up: imports, scenario", "loaded"),
          ("flying: trim, cache loads, steps, metrics", "flown"), ("writing: CSV, JSON", "written"))


def timed_phases(cmd: list[str], stamps: Path) -> dict[str, float]:
    """Wall time of ``cmd`` (an ``f16-gcs simulate``) split at its ``F16_GCS_TIMINGS``
    stamps: ``{phase: seconds}`` in :data:`PHASES` order, plus ``"exit"`` and ``"total"``."""
    env = process_env(F16_GCS_TIMINGS=str(stamps))
    c0 = children_cpu_s()
    t0 = time.time()
    subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                   env=env)
    t_end = time.time()
    marks = json.loads(stamps.read_text(encoding="utf-8"))
    out, last = {}, t0
    for name, key in PHASES:
        out[name], last = marks[key] - last, marks[key]
    out["exit"] = t_end - last
    out["total"] = t_end - t0
    out["cpu"] = children_cpu_s() - c0
    return out


def first_step_scenario(scenario: Path, directory: Path) -> Path:
    """``scenario`` cut to 10 ms of flight (two control steps), its t = 0 commands kept."""
    import yaml

    doc = yaml.safe_load(scenario.read_text(encoding="utf-8"))
    doc.update(name=f"{doc['name']}-first-step", duration_s=0.01,
               commands=[c for c in doc["commands"] if c["at_s"] <= 0.01])
    path = directory / "first-step.yaml"
    path.write_text(yaml.safe_dump(doc), encoding="utf-8")
    return path


def aot_status() -> str:
    """Whether ours flew the ahead-of-time build (``make aot``) or numba's JIT path, as a
    child process with this environment finds it."""
    code = "from gcs_tools.flight.aot import loader; print(loader.status())"
    st = subprocess.run([sys.executable, "-c", code], check=True, capture_output=True,
                        text=True, env=process_env()).stdout.strip()
    return ("used (current)" if st == "current"
            else f"not used ({st}): numba's JIT path")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--aircraft", type=int, default=200,
                        help="aircraft of the batch figure (0: skip it)")
    parser.add_argument("--seconds", type=float, default=60.0,
                        help="flight time of each aircraft of the batch [s]")
    parser.add_argument("--threads", type=int, default=2, help="numba threads of the batch")
    parser.add_argument("--jit", action="store_true",
                        help="fly ours on numba's JIT even when the ahead-of-time build is "
                             "current (F16_GCS_AOT=off)")
    args = parser.parse_args()
    if args.jit:
        os.environ["F16_GCS_AOT"] = "off"
    scenario = HERE / "scenarios" / "long-300s.yaml"
    ours, theirs, firsts, their_cpu, first_cpu = [], [], [], [], []
    with tempfile.TemporaryDirectory() as out:
        stamps = Path(out) / "stamps.json"
        sim = [sys.executable, "-m", "gcs_tools.cli", "simulate", str(scenario), "--out",
               str(Path(out) / "run"), "--no-progress", "--no-figures"]
        first = [sys.executable, "-m", "gcs_tools.cli", "simulate",
                 str(first_step_scenario(scenario, Path(out))), "--out",
                 str(Path(out) / "first"), "--no-progress", "--no-figures"]
        timed(sim)  # warm the numba cache (and .pyc) once, as a user's second run would
        timed(first)
        for _ in range(args.repeats):
            ours.append(timed_phases(sim, stamps))
            theirs.append(timed([sys.executable, "-c", JSBSIM_300S], their_cpu))
            f = timed_phases(first, stamps)
            firsts.append(f["total"] - f["writing: CSV, JSON"] - f["exit"])
            first_cpu.append(f["cpu"])
    a, b = statistics.median(o["total"] for o in ours), statistics.median(theirs)
    print(f"repeats {args.repeats}, 300 s of flight per process")
    print(f"ahead-of-time build (gcs_tools.flight.aot): {aot_status()}")
    a_cpu, b_cpu = statistics.median(o["cpu"] for o in ours), statistics.median(their_cpu)
    print(f"ours, f16-gcs simulate (closed loop): {a:6.2f} s wall, real-time factor {300 / a:.1f}"
          f" (CPU {a_cpu:.2f} s)")
    for phase in [p for p, _ in PHASES] + ["exit"]:
        print(f"  {phase:40s}: {statistics.median(o[phase] for o in ours):6.2f} s")
    print(f"JSBSim F-16 open loop              : {b:6.2f} s wall, real-time factor {300 / b:.1f}"
          f" (CPU {b_cpu:.2f} s)")
    print(f"ratio JSBSim / ours                : {b / a:6.2f}  (goal >= 1; of the CPU "
          f"times {b_cpu / a_cpu:.2f})")
    print(f"time to the first step (warm, 10 ms flight, process start to flown): "
          f"{statistics.median(firsts):.2f} s (goal <= 0.5; CPU of that whole process "
          f"{statistics.median(first_cpu):.2f} s)")
    if args.aircraft > 0:
        batch(args.aircraft, args.seconds, args.threads)


def batch(n: int, seconds: float, threads: int) -> None:
    """The batch throughput figure (see the module docstring)."""
    import os

    env = dict(os.environ, NUMBA_NUM_THREADS=str(threads))
    line = subprocess.run([sys.executable, "-c", BATCH, str(n), str(seconds),
                           str(HERE.parent)], check=True, capture_output=True, text=True,
                          env=env).stdout.split()
    runs, ok, steps, wall, py_rate, cpu = int(line[0]), int(line[1]), int(line[2]), *map(
        float, line[3:])
    rate = steps / wall
    print(f"batch fly_many: {runs} aircraft x {seconds:g} s ({ok} completed), {threads} "
          f"threads: {steps} control steps in {wall:.2f} s = {rate:,.0f} steps/s "
          f"(goal >= 100,000); CPU {cpu:.2f} s (all threads) = {cpu / steps * 1e6:.1f} us "
          f"per step (a loaded machine stretches the wall time, much less the CPU time)")
    print(f"Python loop (simulate_python), one flight: {py_rate:,.0f} steps/s; batch / Python "
          f"= {rate / py_rate:.1f}")


if __name__ == "__main__":
    main()
