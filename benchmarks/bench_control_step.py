"""Cost of one autopilot control step (``AutopilotCore.step``: modes, prefilters, compiled
laws) called from Python, in AUTOPILOT mode at 4500 m / 175 m/s.

    python benchmarks/bench_control_step.py [--steps 3000] [--repeats 5] [--laws all]

Prints microseconds per step (median of repeats; each repeat resets the core and steps it
``--steps`` times on simulation time 10 ms apart); with ``--laws all`` (or a comma list of
backstepping, lqr, ndi) once per inner law (CTRL_LAW), interleaved repeat by repeat so that
machine load affects each law alike, with the ratio to backstepping. This is where the
former test bound "< 200 us per step" lives: a wall-clock figure depends on the machine
and its load, so it is measured here, not asserted in the suite. About 10 us on the
development machine.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from dataclasses import replace
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "tests"))

from control_sim_helpers import nav_of, trim  # noqa: E402

from autopilot.control.params import ControlParams  # noqa: E402
from autopilot.core import AutopilotCore  # noqa: E402
from autopilot.protocol import CustomMode  # noqa: E402

DT_S = 0.01  # control period [s]


def us_per_step(steps: int, repeats: int, laws: tuple[str, ...] = ("backstepping",)
                ) -> dict[str, list[float]]:
    """Microseconds per ``AutopilotCore.step`` per law (``CTRL_LAW_NAMES``), per repeat."""
    from autopilot.control.params import CTRL_LAW_NAMES

    x, throttle = trim(4500.0, 175.0)
    nav = nav_of(x, 0.0, throttle)
    navs = [replace(nav, time_s=k * DT_S) for k in range(steps)]
    cores = {}
    for law in laws:
        core = AutopilotCore(ControlParams(ctrl_law=CTRL_LAW_NAMES[law]))
        core.reset(nav, CustomMode.AUTOPILOT)
        for n in navs[:50]:  # compile and warm up
            core.step(n)
        cores[law] = core
    out: dict[str, list[float]] = {law: [] for law in laws}
    for _ in range(repeats):
        for law, core in cores.items():
            core.reset(nav, CustomMode.AUTOPILOT)
            t0 = time.perf_counter()
            for n in navs:
                core.step(n)
            out[law].append((time.perf_counter() - t0) / steps * 1e6)
    return out


def kernel_us_per_step(steps: int, repeats: int, laws: tuple[str, ...]
                       ) -> dict[str, list[float]]:
    """Microseconds per compiled ``law.control_step`` alone (no Python around it) per law,
    AUTOPILOT mode at the trim state (the same frame each step, advancing time stamps)."""
    import numpy as np

    from autopilot.control import law as kernel
    from autopilot.control.params import CTRL_LAW_NAMES
    from autopilot.core import nav_to_array
    from autopilot.modes import Targets
    from autopilot.onboard_model import AircraftConstants, load_engine, load_morelli

    x, throttle = trim(4500.0, 175.0)
    nav = nav_of(x, 0.0, throttle)
    c, eng, ac = load_morelli(), load_engine(), AircraftConstants().to_array()
    tgt = Targets(mode=CustomMode.AUTOPILOT, airspeed_mps=175.0,
                  altitude_m=nav.altitude_m).to_array()
    frames = np.array([nav_to_array(replace(nav, time_s=k * DT_S)) for k in range(steps)])
    out: dict[str, list[float]] = {law: [] for law in laws}
    ps = {law: ControlParams(ctrl_law=CTRL_LAW_NAMES[law]).to_array() for law in laws}
    mem0 = kernel.reset_memory(ps[laws[0]], c, ac, eng, frames[0])
    for law in laws:  # compile and warm up
        mem = mem0
        for a in frames[:50]:
            mem, _ = kernel.control_step(ps[law], c, ac, eng, mem, a, tgt, DT_S)
    for _ in range(repeats):
        for law in laws:
            mem = mem0
            t0 = time.perf_counter()
            for a in frames:
                mem, _ = kernel.control_step(ps[law], c, ac, eng, mem, a, tgt, DT_S)
            out[law].append((time.perf_counter() - t0) / steps * 1e6)
    return out


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__)
    p.add_argument("--steps", type=int, default=3000)
    p.add_argument("--repeats", type=int, default=5)
    p.add_argument("--laws", default="backstepping",
                   help="inner laws to time: 'all' or a comma list (backstepping)")
    a = p.parse_args(argv)
    laws = ("backstepping", "lqr", "ndi") if a.laws == "all" else tuple(a.laws.split(","))
    timed = [("AutopilotCore.step", us_per_step(a.steps, a.repeats, laws))]
    if len(laws) > 1:
        timed.append(("law.control_step alone", kernel_us_per_step(a.steps, a.repeats, laws)))
    for what, by_law in timed:
        base = statistics.median(by_law[laws[0]])
        for law, runs in by_law.items():
            med = statistics.median(runs)
            tag = "" if len(laws) == 1 else f" [{law}; {med / base:.2f}x {laws[0]}]"
            print(f"{what}{tag}: {med:.1f} us per step "
                  f"(median of {a.repeats}; min {min(runs):.1f}, max {max(runs):.1f})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
