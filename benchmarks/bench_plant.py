"""Plant step cost against JSBSim's F-16, and batch throughput, measured in the same run.

    .venv/bin/python benchmarks/bench_plant.py [--repeats 5]

Prints medians over repeats: our hi-fi RK4 step called from Python (the way a server steps
it), the same step inside a compiled loop, JSBSim's ``FGFDMExec.run()`` with its F-16 (dt
1/120 s) called from Python, the ratio ours/JSBSim, and batch aircraft-steps per second with
numba's parallel loop on all cores (and on one thread).
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np


def bench_ours(n: int) -> tuple[float, float]:
    from sitl.plant import DEFAULT_PLANT_DT_S, PlantConfig, build_params, plant_advance
    from sitl.trim import TrimTarget, trim

    params = build_params(PlantConfig(aero="hifi"))
    r = trim(TrimTarget(4500.0, 175.0), params=params)
    x, u = r.state.copy(), r.controls.copy()
    x[11] += 0.01  # off trim, so the tables are really interpolated between breakpoints
    plant_advance(x, u, DEFAULT_PLANT_DT_S, 1, params)
    t0 = time.perf_counter()
    y = x
    for _ in range(n):
        y = plant_advance(y, u, DEFAULT_PLANT_DT_S, 1, params)
    per_call = (time.perf_counter() - t0) / n
    t0 = time.perf_counter()
    plant_advance(x, u, DEFAULT_PLANT_DT_S, n, params)
    in_loop = (time.perf_counter() - t0) / n
    return per_call, in_loop


def bench_jsbsim(n: int) -> float:
    import jsbsim

    fdm = jsbsim.FGFDMExec(jsbsim.get_default_root_dir())
    fdm.set_debug_level(0)
    fdm.load_model("f16")
    fdm["ic/h-sl-ft"] = 4500.0 / 0.3048
    fdm["ic/vt-kts"] = 175.0 / 0.514444
    fdm["ic/gamma-deg"] = 0.0
    fdm.run_ic()
    fdm["propulsion/engine/set-running"] = 1
    for _ in range(10):
        fdm.run()
    t0 = time.perf_counter()
    for _ in range(n):
        fdm.run()
    return (time.perf_counter() - t0) / n


def bench_batch(n_aircraft: int, n_steps: int, threads: int | None) -> float:
    import numba

    from sitl.plant import DEFAULT_PLANT_DT_S, PlantConfig, build_params, plant_advance_batch
    from sitl.trim import TrimTarget, trim

    params = build_params(PlantConfig(aero="hifi"))
    r = trim(TrimTarget(4500.0, 175.0), params=params)
    rng = np.random.default_rng(0)
    xs = np.tile(r.state, (n_aircraft, 1))
    xs[:, 11] += rng.uniform(-0.02, 0.02, n_aircraft)
    us = np.tile(r.controls, (n_aircraft, 1))
    default = numba.get_num_threads()
    numba.set_num_threads(threads or default)
    try:
        plant_advance_batch(xs, us, DEFAULT_PLANT_DT_S, 1, params)
        t0 = time.perf_counter()
        plant_advance_batch(xs, us, DEFAULT_PLANT_DT_S, n_steps, params)
        return n_aircraft * n_steps / (time.perf_counter() - t0)
    finally:
        numba.set_num_threads(default)


def main() -> None:
    import numba

    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--steps", type=int, default=20000)
    args = parser.parse_args()
    ours_call, ours_loop, jsb, batch, batch1 = [], [], [], [], []
    for _ in range(args.repeats):
        a, b = bench_ours(args.steps)
        ours_call.append(a)
        ours_loop.append(b)
        jsb.append(bench_jsbsim(args.steps))
        batch.append(bench_batch(1000, 200, None))
        batch1.append(bench_batch(1000, 200, 1))
    med = statistics.median
    print(f"repeats {args.repeats}, {args.steps} steps each, numba threads "
          f"{numba.get_num_threads()}")
    print(f"ours, hifi RK4 step called from Python : {med(ours_call) * 1e6:7.2f} us")
    print(f"ours, hifi RK4 step in a compiled loop : {med(ours_loop) * 1e6:7.2f} us")
    print(f"JSBSim F-16 fdm.run() from Python      : {med(jsb) * 1e6:7.2f} us")
    print(f"ratio ours(called)/JSBSim              : {med(ours_call) / med(jsb):7.3f}")
    print(f"ratio ours(loop)/JSBSim                : {med(ours_loop) / med(jsb):7.3f}")
    print(f"batch, 1000 aircraft, all threads      : {med(batch) / 1e6:7.3f} M aircraft-steps/s")
    print(f"batch, 1000 aircraft, one thread       : {med(batch1) / 1e6:7.3f} M aircraft-steps/s")


if __name__ == "__main__":
    main()
