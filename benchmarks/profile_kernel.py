"""Per-piece cost of the compiled closed loop (``gcs_tools.flight.kernel``), in us per call.

    .venv/bin/python benchmarks/profile_kernel.py [--scenario PATH] [--repeats 3] [--clock cpu]
    NUMBA_NRT_STATS=1 .venv/bin/python benchmarks/profile_kernel.py   # + allocations per row

Flies the scenario once through the kernel with the true state of every row kept, then
times, each in a compiled loop over those rows: the observation (``plant_outputs``, the
divergence checks, the float32 sensor frame and its decoding), the control step (``law_nav``
and ``law.control_step``, the controller memory carried from row to row), the command's wire
round trip, the record row, and the two RK4 steps of ``plant_advance``; then the whole flight
through ``simulate`` (the kernel between command times). Wall-clock figures: the best of
``--repeats``; noisy on a loaded machine (compare pieces measured in the same run).
"""

from __future__ import annotations

import argparse
import os
import time
from pathlib import Path

import numba as nb
import numpy as np

import sitl.plant as sp
from autopilot.control import law
from gcs_tools.flight import fleet as fl
from gcs_tools.flight import kernel as kn
from sitl.plant import plant_advance, plant_outputs

HERE = Path(__file__).resolve().parent


@nb.njit(cache=True)
def t_outputs(xs, us, params, n):
    acc = 0.0
    for k in range(n):
        y = plant_outputs(xs[k], us[k], params)
        acc += y[0]
    return acc

@nb.njit(cache=True)
def t_observe(xs, us, params, period_usec, n, y, w, nav):
    v = np.empty(kn.sn.N_VALUES)
    acc = 0.0
    for k in range(n):
        kn._observe(k, period_usec, xs[k], us[k], params, y, w, nav, v)
        acc += nav[0]
    return acc

@nb.njit(cache=True)
def t_control(xs, us, params, period_usec, n, y, w, navs, P, coef, ac, eng, mem0, tgt,
              clock0, period):
    # the frames first (not timed), then the law over them with the memory carried
    nav = np.empty(navs.shape[1])
    v = np.empty(kn.sn.N_VALUES)
    for k in range(n):
        kn._observe(k, period_usec, xs[k], us[k], params, y, w, nav, v)
        navs[k] = nav
    mem = mem0.copy()
    clock = clock0.copy()
    a = np.empty(law.N_N)
    o = np.empty(law.O_N)
    acc = 0.0
    for k in range(n):
        clock[0] = np.nan if k == 0 else navs[k - 1, 0]
        ok, mem_next = kn._control(P, coef, ac, eng, mem, tgt, period, clock, navs[k], a, o)
        mem = mem_next
        acc += o[0]
    return acc

@nb.njit(cache=True)
def t_law_only(a_rows, P, coef, ac, eng, mem0, tgt, period, n):
    mem = mem0.copy()
    acc = 0.0
    for k in range(n):
        mem, o = law.control_step(P, coef, ac, eng, mem, a_rows[k], tgt, period)
        acc += o[0]
    return acc

@nb.njit(cache=True)
def t_wire_command(outs, n):
    u_next = np.empty(4)
    acc = 0.0
    for k in range(n):
        kn.wire_command(outs[k], u_next)
        acc += u_next[1]
    return acc

@nb.njit(cache=True)
def t_record(data, cols, xs, us, ys, navs, outs, dc, di, ds, n):
    for k in range(n):
        kn._record(data[k], cols, xs[k], us[k], ys[k], navs[k], outs[k], dc, di, ds)
    return data[n - 1, 0]

@nb.njit(cache=True)
def t_advance(xs, us, dt, steps, params, n):
    acc = 0.0
    for k in range(n):
        x = plant_advance(xs[k], us[k], dt, steps, params)
        acc += x[0]
    return acc


@nb.njit(cache=True)
def t_loads(xs, us, params, n):
    acc = 0.0
    for k in range(n):
        acc += sp.plant_loads(xs[k], us[k], params)[9]
    return acc


@nb.njit(cache=True)
def t_advance_kernel(xs, us, dt, steps, params, n):
    # as fly_segment advances: in place, the first derivative from the row's loads
    work = np.empty((5, xs.shape[1]))
    x = np.empty(xs.shape[1])
    acc = 0.0
    for k in range(n):
        x[:] = xs[k]
        loads = sp.plant_loads(x, us[k], params)
        sp.plant_xdot_from_loads(x, us[k], params, loads, work[0])
        sp.plant_advance_in_place_k1(x, us[k], dt, steps, params, work)
        acc += x[0]
    return acc


CLOCK = time.perf_counter
"""The clock of :func:`best_of` (``--clock cpu``: this thread's CPU time, steadier on a
shared machine)."""


def best_of(repeats: int, fn, *args) -> float:  # noqa: ANN001
    fn(*args)  # compile / warm
    best = float("inf")
    for _ in range(repeats):
        t0 = CLOCK()
        fn(*args)
        best = min(best, CLOCK() - t0)
    return best


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--scenario", default=str(HERE / "scenarios" / "long-300s.yaml"))
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--rows", type=int, default=10000, help="rows timed per piece")
    parser.add_argument("--clock", choices=("wall", "cpu"), default="wall",
                        help="wall: perf_counter; cpu: the thread's CPU time")
    args = parser.parse_args()
    global CLOCK
    CLOCK = time.thread_time if args.clock == "cpu" else time.perf_counter

    import yaml

    from gcs_tools.flight.scenario import parse_scenario
    from gcs_tools.flight.simulate import Flight, simulate
    from sitl.plant import DEFAULT_PLANT_DT_S
    from sitl.state import N_STATE

    doc = yaml.safe_load(Path(args.scenario).read_text())
    scenario = parse_scenario(doc)
    # one flight with its true states kept (the kernel fills them when the fleet has rows)
    flight = Flight(scenario)
    fleet = fl.CompiledFleet([flight])
    fleet.srow0 = np.array([0, flight.n_rows], dtype=np.int64)
    fleet.states = np.full((flight.n_rows, N_STATE), np.nan)
    t0 = time.perf_counter()
    (err,) = fleet.fly()
    first = time.perf_counter() - t0
    assert err is None, err
    n = min(args.rows, flight.n_rows - 1)
    xs = fleet.states[:n].copy()
    # the applied controls of row k are those of row k - 1's command: rebuild from the record
    col = {c: j for j, c in enumerate(kn.PLANT_COLUMNS)}
    cols, dc, di, ds = fl.record_maps()
    data = flight.data
    us = np.zeros((n, 4))
    us[:, 0] = data[:n, cols[col["throttle"]]]
    us[1:, 1] = data[: n - 1, cols[col["elevator_cmd_deg"]]] * np.pi / 180.0
    us[1:, 2] = data[: n - 1, cols[col["aileron_cmd_deg"]]] * np.pi / 180.0
    us[1:, 3] = data[: n - 1, cols[col["rudder_cmd_deg"]]] * np.pi / 180.0
    us[0, 1:] = us[1, 1:]
    params = fleet.params[0]
    st = flight.core.compiled_state()
    period = st.period_s
    h = globals()
    y = np.zeros(len(fleet.ys[0]))
    w = np.zeros(kn._NW)
    nav = np.zeros(kn.NV_N)
    navs = np.zeros((n, kn.NV_N))
    clock0 = np.array([np.nan, -np.inf, 0.0, period])
    mem0 = st.memory.copy()
    rep = args.repeats
    res: dict[str, float] = {}
    res["plant_outputs"] = best_of(rep, h["t_outputs"], xs, us, params, n)
    res["observe (outputs+frame)"] = best_of(rep, h["t_observe"], xs, us, params,
                                             fleet.period_usec, n, y, w, nav)
    tc = best_of(rep, h["t_control"], xs, us, params, fleet.period_usec, n, y, w, navs,
                 st.law_params, st.coefficients, st.constants, st.engine, mem0, st.targets,
                 clock0, period)
    res["control (law_nav+control_step)"] = tc - res["observe (outputs+frame)"]
    a_rows = np.zeros((n, law.N_N))
    for k in range(n):
        kn.law_nav(navs[k], a_rows[k])
    res["control_step alone"] = best_of(rep, h["t_law_only"], a_rows, st.law_params,
                                        st.coefficients, st.constants, st.engine, mem0,
                                        st.targets, period, n)
    outs = np.zeros((n, law.O_N))
    outs[:, law.O_DE] = us[:, 1]
    outs[:, law.O_DA] = us[:, 2]
    outs[:, law.O_DR] = us[:, 3]
    outs[:, law.O_THR] = us[:, 0]
    res["wire_command"] = best_of(rep, h["t_wire_command"], outs, n)
    ys = np.zeros((n, len(y)))
    rec = np.zeros((n, data.shape[1]))
    res["record row"] = best_of(rep, h["t_record"], rec, cols, xs, us, ys, navs, outs, dc, di,
                                ds, n)
    res["plant_advance (2 RK4)"] = best_of(rep, h["t_advance"], xs, us, DEFAULT_PLANT_DT_S, 2,
                                           params, n)
    if hasattr(sp, "plant_advance_in_place_k1"):  # the kernel's way (after issue 12's k)
        t_ld = best_of(rep, h["t_loads"], xs, us, params, n)
        res["advance as the kernel (loads shared)"] = best_of(
            rep, h["t_advance_kernel"], xs, us, DEFAULT_PLANT_DT_S, 2, params, n) - t_ld
    print(f"{scenario.name}: {n} rows per piece, best of {rep}")
    for k, v in res.items():
        print(f"  {k:34s} {v / n * 1e6:7.2f} us")
    walls = []
    for _ in range(rep):
        t0 = CLOCK()
        r = simulate(scenario)
        walls.append(CLOCK() - t0)
    print(f"  simulate (kernel + Python at commands): {min(walls) / r.rows * 1e6:7.2f} us/row"
          f" over {r.rows} rows ({min(walls):.3f} s; first flight {first:.3f} s)")
    if os.environ.get("NUMBA_NRT_STATS") == "1":  # numba counts its allocations then
        from numba.core.runtime import rtsys

        # numba's own kernel: the ahead-of-time build counts in its own runtime
        fl.aot_or = lambda name, dispatcher: dispatcher
        again = Flight(scenario)
        fleet = fl.CompiledFleet([again])
        fleet.fly()  # compiled (or loaded from the cache) first
        again = Flight(scenario)
        fleet = fl.CompiledFleet([again])
        s0 = rtsys.get_allocation_stats()
        fleet.fly()
        s1 = rtsys.get_allocation_stats()
        print(f"  numba allocations per row (the whole flight in the kernel): "
              f"{(s1.alloc - s0.alloc) / again.n_rows:.1f}")


if __name__ == "__main__":
    main()
