"""Offline closed-loop real-time factor against JSBSim's open-loop F-16, whole processes.

    .venv/bin/python benchmarks/bench_closed_loop.py [--repeats 5]

Each repeat runs, as separate processes and in the same run: (a) ``f16-gcs simulate`` on
``benchmarks/scenarios/long-300s.yaml`` (300 s of flight: plant, wire encode/decode and the
backstepping laws at 100 Hz, CSV/metrics written, figures skipped), and (b) a Python process
that imports JSBSim, loads its F-16 and flies 300 s open loop at its default 120 Hz. Prints
the medians of the wall times, the real-time factors and the ratio JSBSim time / ours (the
goal is >= 1: our plant and laws together no slower than JSBSim's plant alone).
"""

from __future__ import annotations

import argparse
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


def timed(cmd: list[str]) -> float:
    t0 = time.perf_counter()
    subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    return time.perf_counter() - t0


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args()
    scenario = HERE / "scenarios" / "long-300s.yaml"
    ours, theirs = [], []
    with tempfile.TemporaryDirectory() as out:
        sim = [sys.executable, "-m", "gcs_tools.cli", "simulate", str(scenario), "--out",
               str(Path(out) / "run"), "--no-progress", "--no-figures"]
        timed(sim)  # warm the numba cache once, as a user's second run would
        for _ in range(args.repeats):
            ours.append(timed(sim))
            theirs.append(timed([sys.executable, "-c", JSBSIM_300S]))
    a, b = statistics.median(ours), statistics.median(theirs)
    print(f"repeats {args.repeats}, 300 s of flight per process")
    print(f"ours, f16-gcs simulate (closed loop): {a:6.2f} s wall, real-time factor {300 / a:.1f}")
    print(f"JSBSim F-16 open loop              : {b:6.2f} s wall, real-time factor {300 / b:.1f}")
    print(f"ratio JSBSim / ours                : {b / a:6.2f}  (goal >= 1)")


if __name__ == "__main__":
    main()
