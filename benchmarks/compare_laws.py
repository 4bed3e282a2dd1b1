"""The paper's four experiments and their variants flown by each inner law (issue 14).

    python benchmarks/compare_laws.py [--laws backstepping,lqr,ndi] [--jobs 2] [--quick]

Flies ``scenarios/paper-*.yaml`` offline (``gcs_tools.flight.simulate``, the hi-fi plant)
and the variants of ``tests/test_paper_experiments.py`` (the lo-fi plant, x_cg 0.30 and 0.38,
the trims 8000 m / 300 m/s and 300 m / 300 m/s) with every law (scenario key
``controller``), and prints one markdown table: every target of the README's paper table
and of issue 14 per flight, one column per law, misses marked. ``--quick`` flies the
hi-fi paper runs only. The evaluation functions are shared with ``tests/test_baselines.py``.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

import numpy as np
import yaml

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

LAWS = ("backstepping", "lqr", "ndi")
PAPER = ("paper-attitude", "paper-load-factor", "paper-altitude", "paper-velocity")

# Issue 14's targets for each baseline (attitude and load-factor experiments).
ALPHA_ERROR_2_5S_DEG = 0.3
"""|alpha - target| from 2 s to 5 s after each alpha step [deg]."""
OVERSHOOT_PCT = 15.0
"""Overshoot of each alpha, roll and n_z step [%]."""
ROLL_ERROR_AFTER_3S_DEG = 1.0
"""|roll - target| from 3 s after each roll step to the next step [deg]."""
NZ_ERROR_AFTER_2_5S_G = 0.2
"""|n_z - target| from 2.5 s after each n_z step to the next step [g]."""


def _steps(m: dict[str, Any], variable: str) -> list[dict[str, Any]]:
    return [s for s in m["steps"] if s["variable"] == variable]


def window_error(columns: dict[str, np.ndarray], m: dict[str, Any], variable: str,
                 column: str, start_s: float, stop_s: float | None) -> float:
    """Largest |y - target| of ``variable``'s steps over ``[at + start_s, at + stop_s]``,
    cut at the step's segment end (the next target change) [the column's unit]."""
    t, y = columns["t_s"], columns[column]
    worst = 0.0
    for s in _steps(m, variable):
        lo = s["at_s"] + start_s
        hi = s["segment_end_s"] if stop_s is None else min(s["at_s"] + stop_s,
                                                            s["segment_end_s"])
        w = (t >= lo - 1e-9) & (t <= hi + 1e-9)
        if w.any():
            worst = max(worst, float(np.max(np.abs(y[w] - s["target"]))))
    return worst


def _worst(m: dict[str, Any], variable: str, key: str, pick: Callable[..., float] = max
           ) -> float:
    vals = [abs(s[key]) for s in _steps(m, variable) if s.get(key) is not None]
    return float(pick(vals)) if vals else float("nan")


def _attitude(c: dict[str, np.ndarray], m: dict[str, Any]) -> list[tuple[str, str, float, float]]:
    return [
        ("alpha error 2-5 s [deg]", "issue", ALPHA_ERROR_2_5S_DEG,
         window_error(c, m, "alpha", "alpha_deg", 2.0, 5.0)),
        ("alpha overshoot [%]", "issue", OVERSHOOT_PCT, _worst(m, "alpha", "overshoot_pct")),
        ("roll error after 3 s [deg]", "issue", ROLL_ERROR_AFTER_3S_DEG,
         window_error(c, m, "roll", "phi_deg", 3.0, None)),
        ("roll overshoot [%]", "issue", OVERSHOOT_PCT, _worst(m, "roll", "overshoot_pct")),
        ("alpha rise [s]", "paper", 0.6, _worst(m, "alpha", "rise_time_s")),
        ("alpha overshoot [%]", "paper", 5.0, _worst(m, "alpha", "overshoot_pct")),
        ("alpha error at 2 s [deg]", "paper", 0.1, _worst(m, "alpha", "error_at_2s")),
        ("roll rise [s]", "paper", 1.0, _worst(m, "roll", "rise_time_s")),
        ("roll overshoot [%]", "paper", 3.0, _worst(m, "roll", "overshoot_pct")),
        ("max abs beta [deg]", "paper", 0.5, float(m["experiment"]["max_abs_beta_deg"])),
    ]


def _load_factor(c: dict[str, np.ndarray], m: dict[str, Any]
                 ) -> list[tuple[str, str, float, float]]:
    up, back = _steps(m, "nz")
    return [
        ("n_z error after 2.5 s [g]", "issue", NZ_ERROR_AFTER_2_5S_G,
         window_error(c, m, "nz", "nz_g", 2.5, None)),
        ("n_z overshoot [%]", "issue", OVERSHOOT_PCT, _worst(m, "nz", "overshoot_pct")),
        ("n_z rise [s]", "paper", 0.8, float(up["rise_time_s"])),
        ("n_z overshoot (3 g step) [%]", "paper", 5.0, float(up["overshoot_pct"])),
        ("n_z error at 3 s [g]", "paper", 0.1, abs(float(up["error_at_3s"]))),
        ("n_z overshoot (back to 1 g) [%]", "paper", 20.0, float(back["overshoot_pct"])),
    ]


def _altitude(c: dict[str, np.ndarray], m: dict[str, Any]) -> list[tuple[str, str, float, float]]:
    (s,) = _steps(m, "altitude")
    return [
        ("climb-rate error on the ramp [m/s]", "paper", 1.0,
         float(s["max_climb_rate_error_mps"])),
        ("final altitude error [m]", "paper", 1.0, float(s["final_abs_error_m"])),
        ("altitude overshoot [m]", "paper", 3.0, float(s["overshoot_abs"])),
    ]


def _velocity(c: dict[str, np.ndarray], m: dict[str, Any]) -> list[tuple[str, str, float, float]]:
    acc, dec = _steps(m, "airspeed")
    band = [s["time_within_band_s"] for s in (acc, dec)]
    return [
        ("speed-up within 0.5 m/s after [s]", "paper", 20.0,
         float("inf") if band[0] is None else float(band[0])),
        ("slow-down within 0.5 m/s after [s]", "paper", 30.0,
         float("inf") if band[1] is None else float(band[1])),
        ("altitude hold [m]", "paper", 5.0, float(m["experiment"]["max_abs_altitude_change_m"])),
    ]


EVALUATE = {"paper-attitude": _attitude, "paper-load-factor": _load_factor,
            "paper-altitude": _altitude, "paper-velocity": _velocity}


def evaluate(experiment: str, columns: dict[str, np.ndarray], metrics: dict[str, Any]
             ) -> list[tuple[str, str, float, float]]:
    """``(target, source, bound, measured)`` rows of one flight (source ``issue`` or
    ``paper``), plus the surfaces' rate- and position-limited times (paper)."""
    e = metrics["experiment"]
    rows = EVALUATE[experiment](columns, metrics)
    rows += [("surfaces rate-limited [s]", "paper", 0.2, float(e["rate_limit_total_s"])),
             ("surfaces at a position limit [s]", "paper", 0.0,
              float(e["position_limit_total_s"]))]
    return rows


def paper_doc(name: str) -> dict[str, Any]:
    return yaml.safe_load((ROOT / "scenarios" / f"{name}.yaml").read_text())


def _variant(doc: dict[str, Any], aircraft: dict[str, Any] | None = None,
             trim: dict[str, float] | None = None) -> dict[str, Any]:
    out = json.loads(json.dumps(doc))
    out["aircraft"].update(aircraft or {})
    out["trim"].update(trim or {})
    return out


def conditions(quick: bool = False) -> dict[str, tuple[str, dict[str, Any]]]:
    """``key -> (experiment, scenario document)``: the paper runs, and unless ``quick`` the
    variants of ``tests/test_paper_experiments.py`` (same construction)."""
    out = {f"{n} hifi": (n, paper_doc(n)) for n in PAPER}
    if quick:
        return out
    for n in PAPER:
        out[f"{n} lofi"] = (n, _variant(paper_doc(n), {"aero": "lofi"}))
    for xcg in (0.30, 0.38):
        for n in PAPER:
            out[f"{n} xcg {xcg:.2f}"] = (n, _variant(paper_doc(n), {"xcg": xcg}))
    for alt in (8000.0, 300.0):
        trim = {"altitude_m": alt, "airspeed_mps": 300.0}
        tag = f"{alt:.0f} m / 300 m/s"
        for n in ("paper-attitude", "paper-load-factor"):
            out[f"{n} {tag}"] = (n, _variant(paper_doc(n), trim=trim))
        alt_doc = _variant(paper_doc("paper-altitude"), trim=trim)
        up = alt < 1000.0
        alt_doc["commands"][1] = {"at_s": 5, "altitude_m": alt + (500.0 if up else -500.0),
                                  "climb_rate_mps": 20.0 if up else -20.0}
        out[f"paper-altitude {tag}"] = ("paper-altitude", alt_doc)
        vel_doc = _variant(paper_doc("paper-velocity"), trim=trim)
        vel_doc["commands"][1] = {"at_s": 5, "airspeed_mps": 275.0}
        vel_doc["commands"][2] = {"at_s": 45, "airspeed_mps": 295.0}
        out[f"paper-velocity {tag}"] = ("paper-velocity", vel_doc)
    return out


def fly(experiment: str, doc: dict[str, Any], law: str
        ) -> tuple[list[tuple[str, str, float, float]] | None, str]:
    """One flight with ``law``: its evaluation, or None and why it failed."""
    from gcs_tools.flight.scenario import parse_scenario
    from gcs_tools.flight.simulate import SimulationError, simulate

    d = dict(doc, controller=law)
    try:
        r = simulate(parse_scenario(d))
    except SimulationError as e:
        return None, str(e).splitlines()[0]
    return evaluate(experiment, r.columns, r.metrics), ""


def _cell(value: float, bound: float) -> str:
    ok = value <= bound + 1e-12
    text = f"{value:.3g}" if np.isfinite(value) else str(value)
    return text if ok else f"**{text}** ✗"


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--laws", default=",".join(LAWS))
    p.add_argument("--jobs", type=int, default=1)
    p.add_argument("--quick", action="store_true")
    a = p.parse_args(argv)
    laws = tuple(a.laws.split(","))
    conds = conditions(a.quick)
    jobs = [(key, exp, doc, law) for key, (exp, doc) in conds.items() for law in laws]
    with ProcessPoolExecutor(max_workers=max(a.jobs, 1)) as pool:
        results = list(pool.map(fly, *zip(*[(exp, doc, law) for _k, exp, doc, law in jobs],
                                          strict=True)))
    by = {(key, law): res for (key, _e, _d, law), res in zip(jobs, results, strict=True)}
    print("| flight | target | bound | " + " | ".join(laws) + " |")
    print("| --- | --- | --- | " + " | ".join("---" for _ in laws) + " |")
    met = dict.fromkeys(laws, 0)
    total = dict.fromkeys(laws, 0)
    for key in conds:
        names: list[tuple[str, str, float]] = []
        for law in laws:
            rows, _ = by[(key, law)]
            if rows is not None:
                names = [(n, s, b) for n, s, b, _v in rows]
                break
        for i, (name, source, bound) in enumerate(names):
            cells = []
            for law in laws:
                rows, why = by[(key, law)]
                total[law] += 1
                if rows is None:
                    cells.append(f"failed: {why}" if i == 0 else "-")
                    continue
                value = rows[i][3]
                met[law] += int(value <= bound + 1e-12)
                cells.append(_cell(value, bound))
            print(f"| {key} | {name} | <= {bound:g} ({source}) | " + " | ".join(cells) + " |")
    print()
    print("targets met: " + ", ".join(f"{law} {met[law]}/{total[law]}" for law in laws))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
