"""The figures of a 300 s flight: what they add to ``f16-gcs simulate``, whole processes, in
the same run as the simulate time (issue 12's goal: <= 1 s).

    .venv/bin/python benchmarks/bench_figures.py [--repeats 5]

Each repeat runs, as separate processes: (a) ``f16-gcs simulate`` on
``benchmarks/scenarios/long-300s.yaml`` with ``--no-figures`` and (b) the same with the
figures; and (c) one Python process that flies the same scenario in-process and then times,
in CPU seconds, the two parts of the figure step: importing matplotlib (its figure and Agg
canvas) and :func:`gcs_tools.flight.figures.write_figures` (laying out, drawing and writing
the five PNGs). Prints the medians: (a), (b), (b) - (a) and the parts of (c), CPU and wall.
CPU is the figure to read on a loaded machine (a loaded machine stretches the wall time much
more); CPU counts every thread (the PNG writer thread too), so a wall time below the CPU time
is work done in parallel. The step is measured warm (numba's cache and ``.pyc`` written by a
first run).
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
SCENARIO = HERE / "scenarios" / "long-300s.yaml"
IN_PROCESS = """
import json, sys, time
from pathlib import Path
from gcs_tools.flight.startup import preload_blas_for_numba
preload_blas_for_numba()
from gcs_tools.flight.scenario import load_scenario
from gcs_tools.flight.simulate import simulate
result = simulate(load_scenario(sys.argv[1]))
c0, w0 = time.process_time(), time.perf_counter()
import matplotlib.figure, matplotlib.backends.backend_agg
c1, w1 = time.process_time(), time.perf_counter()
from gcs_tools.flight.figures import write_figures
files = write_figures(result, Path(sys.argv[2]))
c2, w2 = time.process_time(), time.perf_counter()
print(json.dumps({"import": [w1 - w0, c1 - c0], "draw": [w2 - w1, c2 - c1],
                  "files": len(files)}))
"""


def children_cpu_s() -> float:
    """CPU time [s] (user + system) of this process's finished children so far."""
    r = resource.getrusage(resource.RUSAGE_CHILDREN)
    return r.ru_utime + r.ru_stime


def timed(cmd: list[str]) -> tuple[float, float, str]:
    """Wall and CPU time [s] of ``cmd`` and its standard output."""
    env = {k: v for k, v in os.environ.items() if k != "PYTHONDONTWRITEBYTECODE"}
    c0, t0 = children_cpu_s(), time.perf_counter()
    done = subprocess.run(cmd, check=True, capture_output=True, text=True, env=env)
    return time.perf_counter() - t0, children_cpu_s() - c0, done.stdout


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args()
    gcs = str(Path(sys.executable).with_name("f16-gcs"))
    with tempfile.TemporaryDirectory() as out:
        plain = [gcs, "simulate", str(SCENARIO), "--out", f"{out}/a", "--no-progress"]
        inproc = [sys.executable, "-c", IN_PROCESS, str(SCENARIO), out]
        timed([*plain, "--no-figures"])  # warm the numba cache and the .pyc once
        runs: dict[str, list[tuple[float, float]]] = {"a": [], "b": [], "import": [],
                                                       "draw": []}
        for _ in range(args.repeats):
            runs["a"].append(timed([*plain, "--no-figures"])[:2])
            runs["b"].append(timed(plain)[:2])
            parts = json.loads(timed(inproc)[2])
            assert parts["files"] == 5, parts
            runs["import"].append(tuple(parts["import"]))
            runs["draw"].append(tuple(parts["draw"]))
    med = {k: (statistics.median(w for w, _ in v), statistics.median(c for _, c in v))
           for k, v in runs.items()}
    print(f"300 s flight ({SCENARIO.name}), medians of {args.repeats}:")
    print(f"f16-gcs simulate --no-figures : {med['a'][0]:5.2f} s wall, CPU {med['a'][1]:5.2f} s")
    print(f"f16-gcs simulate (figures)    : {med['b'][0]:5.2f} s wall, CPU {med['b'][1]:5.2f} s")
    print(f"difference, the figure step   : {med['b'][0] - med['a'][0]:5.2f} s wall, "
          f"CPU {med['b'][1] - med['a'][1]:5.2f} s (goal <= 1 s)")
    for i, what in ((1, "CPU "), (0, "wall")):
        step = med["import"][i] + med["draw"][i]
        print(f"in-process figure step, {what}  : {step:5.2f} s = matplotlib import "
              f"{med['import'][i]:.2f} s + write_figures {med['draw'][i]:.2f} s (5 PNGs)")


if __name__ == "__main__":
    main()
