"""The campaign scale figure: ``f16-gcs campaign`` as a whole process, timed.

    .venv/bin/python benchmarks/bench_campaign.py [--spec benchmarks/campaigns/scale-1000x60s.yaml]
        [--workers 2] [--figures]

Runs the real command (``--no-progress``; ``--no-figures`` unless ``--figures``) into a
temporary directory and prints its wall time (goal for 1000 runs of 60 s: <= 60 s on this
2-core machine), the CPU time of the whole process tree (the campaign process, its Dask
workers and their nannies: on a shared machine the wall time stretches with the other jobs,
the CPU time much less), the control steps flown per second of wall time, and the phases of
``summary.json``'s ``time`` (start-up before the first flight: resolving and cluster set-up,
goal <= 5 s; flying; table and plots). The trims of the runs are cached on disk after a
first run (``gcs_tools.flight.trim_cache``): run it twice for the warm figure.
"""

from __future__ import annotations

import argparse
import json
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent


def children_cpu_s() -> float:
    """CPU time [s] (user + system) of this process's finished children so far."""
    r = resource.getrusage(resource.RUSAGE_CHILDREN)
    return r.ru_utime + r.ru_stime


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--spec", type=Path, default=HERE / "campaigns" / "scale-1000x60s.yaml")
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--figures", action="store_true", help="write the plots too")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "campaign"
        cmd = [str(Path(sys.executable).parent / "f16-gcs"), "campaign", str(args.spec),
               "--out", str(out), "--workers", str(args.workers), "--no-progress"]
        if not args.figures:
            cmd.append("--no-figures")
        c0, t0 = children_cpu_s(), time.perf_counter()
        subprocess.run(cmd, check=False, stdout=subprocess.DEVNULL)
        wall = time.perf_counter() - t0
        cpu = children_cpu_s() - c0
        summary = json.loads((out / "summary.json").read_text(encoding="utf-8"))
        steps = 0
        for rec in (out / "runs").glob("*/record.json"):
            metrics = json.loads(rec.read_text(encoding="utf-8")).get("metrics") or {}
            steps += int(metrics.get("rows", 0))
    t = summary["time"]
    print(f"{args.spec.name}: {summary['runs']} runs, {steps:,} control steps, "
          f"{args.workers} workers, figures {'on' if args.figures else 'off'}")
    print(f"whole command: {wall:.1f} s wall (goal <= 60 s for 1000 x 60 s), CPU {cpu:.1f} s "
          f"(the process tree), {steps / wall:,.0f} steps/s of wall")
    setup = t.get("cluster_setup_s", 0.0)
    print(f"  start-up before the first flight: {max(t['resolve_s'], setup):.1f} s (resolving "
          f"{t['resolve_s']:.1f} s and the cluster's set-up {setup:.1f} s, side by side; "
          f"goal <= 5 s)")
    print(f"  flying {t.get('flying_s', 0):.1f} s ({steps / max(t.get('flying_s', 1), 1e-9):,.0f}"
          f" steps/s), table and plots {t['results_s']:.1f} s")


if __name__ == "__main__":
    main()
