"""The plant environment in the compiled loop against the Python loop, in one process.

    .venv/bin/python benchmarks/bench_environment.py [--runs 12] [--seconds 0] [--threads 2]

Flies runs of ``campaigns/turbulence.yaml``'s factorial (the attitude and altitude
experiments, light / moderate / severe turbulence, seeds 1..; realistic sensors) through
``fly_many`` twice: compiled (the environment in the kernel, ``gcs_tools.flight.kernel_env``)
and with the environment flights sent to the Python loop (how they flew before), checks the
two records are identical bit for bit and prints the wall times, control steps per second
and the ratio. Then one environment flight alone through ``simulate`` and ``simulate_python``
(us per control step, set-up included). ``--seconds`` cuts every run to that duration (0:
the experiments' own 16 s and 60 s).
"""

from __future__ import annotations

import argparse
import itertools
import os
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=12)
    ap.add_argument("--seconds", type=float, default=0.0)
    ap.add_argument("--threads", type=int, default=2)
    args = ap.parse_args()
    os.environ.setdefault("NUMBA_NUM_THREADS", str(args.threads))
    import yaml

    from gcs_tools.flight import simulate as sim
    from gcs_tools.flight.batch import fly_many
    from gcs_tools.flight.scenario import parse_scenario

    def scenario(name: str, level: str, seed: int, seconds: float) -> sim.Scenario:
        doc = yaml.safe_load((ROOT / "scenarios" / f"{name}.yaml").read_text())
        if seconds > 0:
            doc["duration_s"] = seconds
            doc["commands"] = [c for c in doc["commands"] if c["at_s"] <= seconds]
        doc["name"] = f"{name}-{level}-{seed}"
        doc["disturbances"] = {"seed": seed, "turbulence": {"level": level},
                               "sensors": "realistic"}
        return parse_scenario(doc)

    cells = itertools.product(range(1, 11), ("light", "moderate", "severe"),
                              ("paper-attitude", "paper-altitude"))
    runs = [scenario(n, lv, sd, args.seconds)
            for sd, lv, n in itertools.islice(cells, args.runs)]
    fly_many([scenario("paper-attitude", "light", 1, 0.5)])  # warm: caches, threads
    steps = sum(sim.n_rows_of(s) for s in runs)
    t0 = time.perf_counter()
    compiled = fly_many(runs)
    t1 = time.perf_counter()
    real = sim.Flight.compiles
    setattr(sim.Flight, "compiles", property(lambda self: self.env is None))  # noqa: B010
    try:
        t2 = time.perf_counter()
        python = fly_many(runs)
        t3 = time.perf_counter()
    finally:
        setattr(sim.Flight, "compiles", real)  # noqa: B010
    for a, b in zip(compiled, python, strict=True):
        assert isinstance(a, sim.SimulationResult) and isinstance(b, sim.SimulationResult)
        for c in b.columns:
            assert a.columns[c].tobytes() == b.columns[c].tobytes(), (b.scenario.name, c)
        assert a.modes == b.modes and repr(a.metrics) == repr(b.metrics)
    fast, slow = t1 - t0, t3 - t2
    print(f"fly_many, {len(runs)} turbulence runs, {steps:,} control steps, "
          f"{args.threads} threads: compiled {fast:.2f} s ({steps / fast:,.0f} steps/s), "
          f"Python loop {slow:.2f} s ({steps / slow:,.0f} steps/s): {slow / fast:.1f}x; "
          "records identical")
    one = scenario("paper-altitude", "moderate", 1, args.seconds)
    t0 = time.perf_counter()
    r = sim.simulate(one)
    t1 = time.perf_counter()
    sim.simulate_python(one)
    t2 = time.perf_counter()
    print(f"one flight ({r.rows:,} control steps): simulate {(t1 - t0) / r.rows * 1e6:.1f} "
          f"us/step, simulate_python {(t2 - t1) / r.rows * 1e6:.1f} us/step: "
          f"{(t2 - t1) / (t1 - t0):.1f}x")
    sys.stdout.flush()


if __name__ == "__main__":
    main()
