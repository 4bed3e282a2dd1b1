"""The launcher's own cost: ``f16-gcs run --launch`` against the same two processes alone.

    python benchmarks/bench_launcher.py [--scenario YAML] [--runs R]

Both fly the same 300 s scenario (``benchmarks/scenarios/long-300s.yaml``) at ``--speed
max``, both whole processes from spawn to exit:

- bare: ``f16-sitl serve`` of the scenario's trim (``--duration-s`` the scenario's,
  no log, no holds) and ``f16-autopilot --mode AUTOPILOT`` (no log, a silent ground
  station): the lockstep alone;
- launcher: :func:`gcs_tools.flight.launcher.launch` (both processes with their logs, the
  holds and commands, the merge) and ``write_outputs`` without figures, as ``f16-gcs run
  SCENARIO --launch --no-figures`` does.

R rounds interleaved (bare, launcher) so that a drifting machine biases neither; the figure
is the median of launcher / bare. The launcher's record is checked against the offline
``simulate`` byte for byte. Figures for this machine, not test assertions; the goal (issue
10) is <= 1.5x.
"""

from __future__ import annotations

import argparse
import socket
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from gcs_tools.flight.launcher import LaunchConfig, launch, read_listening  # noqa: E402
from gcs_tools.flight.scenario import load_scenario  # noqa: E402
from gcs_tools.flight.simulate import simulate, write_outputs  # noqa: E402

HOST = "127.0.0.1"


def bare(scenario, timeout_s: float = 600.0) -> float:  # noqa: ANN001
    """Wall time [s] of the two processes alone flying ``scenario.duration_s``."""
    t0 = time.perf_counter()
    plant = subprocess.Popen(
        [sys.executable, "-m", "sitl.cli", "serve", "--altitude-m",
         repr(scenario.trim.altitude_m), "--airspeed-mps", repr(scenario.trim.airspeed_mps),
         "--xcg", repr(scenario.aircraft.xcg), "--aero", scenario.aircraft.aero,
         "--listen", f"{HOST}:0", "--speed", "max", "--duration-s", str(scenario.duration_s),
         "--quiet", "--status-interval-s", "0"],
        stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    assert plant.stderr is not None
    port = read_listening(plant.stderr)[1]
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as gcs:
        gcs.bind((HOST, 0))
        ap = subprocess.Popen(
            [sys.executable, "-m", "autopilot.cli", "--sim", f"{HOST}:{port}", "--gcs",
             f"{HOST}:{gcs.getsockname()[1]}", "--mode", "AUTOPILOT"],
            stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        plant.communicate(timeout=timeout_s)
        ap.terminate()
        ap.wait(10)
    return time.perf_counter() - t0


def launched(scenario, out: Path) -> float:  # noqa: ANN001
    """Wall time [s] of ``f16-gcs run --launch --no-figures`` (launch + outputs)."""
    t0 = time.perf_counter()
    write_outputs(launch(scenario, out / "logs", LaunchConfig()), out, figures=False)
    return time.perf_counter() - t0


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--scenario", type=Path,
                    default=ROOT / "benchmarks" / "scenarios" / "long-300s.yaml")
    ap.add_argument("--runs", type=int, default=2, help="rounds (2)")
    args = ap.parse_args()
    scenario = load_scenario(args.scenario)
    ratios = []
    with tempfile.TemporaryDirectory() as tmp:
        offline = Path(tmp) / "offline"
        write_outputs(simulate(scenario), offline, figures=False)
        for i in range(args.runs):
            t_bare = bare(scenario)
            out = Path(tmp) / f"launch-{i}"
            t_launch = launched(scenario, out)
            same = all((out / n).read_bytes() == (offline / n).read_bytes()
                       for n in ("timeseries.csv", "metrics.json"))
            ratios.append(t_launch / t_bare)
            print(f"round {i}: bare {t_bare:.2f} s, launcher {t_launch:.2f} s "
                  f"(x{t_launch / t_bare:.2f}); byte-identical to offline: {same}", flush=True)
            if not same:
                print("ERROR: the launcher's record differs from the offline run",
                      file=sys.stderr)
                return 1
    print(f"median launcher / bare wall time: {statistics.median(ratios):.2f}x over "
          f"{args.runs} rounds of {scenario.name} ({scenario.duration_s:g} s; goal <= 1.5x)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
