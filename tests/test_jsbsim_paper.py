"""The paper's experiments on JSBSim's F-16 (issue 15), default gains: the targets met are
asserted with the README table's limits (``tests/test_paper_experiments.py``'s checks), the
misses the README lists are asserted to be misses, by the amount it states.

Short flights, in-process (``simulate``, the path ``f16-gcs simulate`` takes): the attitude
and load-factor experiments as in ``scenarios/paper-*.yaml``, the altitude experiment as a
300 m descent at 20 m/s (15 s of ramp instead of 25 s). The full-length runs and the
velocity experiment are the README's table (``f16-gcs simulate`` with ``aircraft.plant:
jsbsim``).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import yaml

from gcs_tools.flight.scenario import parse_scenario
from gcs_tools.flight.simulate import simulate, write_outputs
from tests.test_paper_experiments import (
    TARGETS,
    Flight,
    check_altitude,
    check_surfaces,
)

ROOT = Path(__file__).resolve().parents[1]


def _jsbsim(name: str, **changes: Any) -> dict[str, Any]:
    doc = yaml.safe_load((ROOT / "scenarios" / f"{name}.yaml").read_text())
    doc["aircraft"] = {"plant": "jsbsim"}
    doc["name"] = f"jsbsim-{name}"
    doc.update(changes)
    return doc


def _fly(doc: dict[str, Any], out: Path) -> Flight:
    write_outputs(simulate(parse_scenario(doc)), out, figures=False)
    return Flight(doc["name"], out / "scenario.yaml", out)


def _steps(f: Flight, variable: str) -> list[dict[str, Any]]:
    m = f.metrics
    assert m["completed"] is True and m["aircraft"]["plant"] == "jsbsim"
    assert all(c["result"] == "ACCEPTED" for c in m["commands"])
    return [s for s in m["steps"] if s["variable"] == variable]


def test_attitude_alpha_beta_and_roll_rise_met_roll_overshoot_missed(tmp_path: Path) -> None:
    f = _fly(_jsbsim("paper-attitude"), tmp_path)
    alpha, roll = _steps(f, "alpha"), _steps(f, "roll")
    for s in alpha:
        assert s["rise_time_s"] <= TARGETS["alpha_rise_s"], s
        assert s["overshoot_pct"] <= TARGETS["alpha_overshoot_pct"], s
        assert abs(s["error_at_2s"]) <= TARGETS["alpha_error_2s_deg"], s
    assert f.metrics["experiment"]["max_abs_beta_deg"] <= TARGETS["beta_deg"]
    assert [round(s["step"]) for s in roll] == [45, -90, 45]
    for s in roll:
        assert s["rise_time_s"] <= TARGETS["roll_rise_s"], s
        # the miss (README): 18.7 / 15.1 / 16.3 % against 3 %: JSBSim's F-16 gives 0.29 of
        # the on-board model's roll acceleration per aileron degree
        assert 14.0 < s["overshoot_pct"] < 20.0, s
    check_surfaces(f)  # no surface on a position limit (with JSBSim's actuators at 5 ms)


def test_load_factor_met_but_the_rise_by_0_02_s(tmp_path: Path) -> None:
    f = _fly(_jsbsim("paper-load-factor"), tmp_path)
    up, back = _steps(f, "nz")
    assert (up["target"], back["target"]) == (3.0, 1.0)
    assert TARGETS["nz_rise_s"] < up["rise_time_s"] < TARGETS["nz_rise_s"] + 0.03  # miss
    assert up["overshoot_pct"] <= TARGETS["nz_overshoot_pct"]
    assert abs(up["error_at_3s"]) <= TARGETS["nz_error_3s_g"]
    assert back["overshoot_pct"] <= TARGETS["nz_back_overshoot_pct"]
    check_surfaces(f)


def test_altitude_ramp_every_target_met(tmp_path: Path) -> None:
    doc = _jsbsim("paper-altitude", duration_s=32)
    doc["commands"][1] = {"at_s": 5, "altitude_m": 4200, "climb_rate_mps": -20}
    f = _fly(doc, tmp_path)
    check_altitude(f)
    check_surfaces(f)


JSBSIM_TUNING = {"RPF_ZETA": 2.0, "RPF_OMEGA": 7.0, "NZPF_OMEGA": 9.0}
"""Documented MAVLink parameters that fix the misses on JSBSim's F-16 (README): a more
damped, faster roll prefilter and a faster load-factor prefilter."""


def test_documented_prefilter_parameters_fix_the_roll_and_nz_misses(tmp_path: Path) -> None:
    doc = _jsbsim("paper-attitude", duration_s=10)  # the +45 and -90 deg roll steps
    doc["commands"] = [c for c in doc["commands"] if c["at_s"] < 10]
    doc["commands"][0]["params"] = JSBSIM_TUNING
    f = _fly(doc, tmp_path / "attitude")
    assert len(_steps(f, "roll")) == 2
    for s in _steps(f, "roll"):
        assert s["rise_time_s"] <= TARGETS["roll_rise_s"], s
        assert s["overshoot_pct"] <= TARGETS["roll_overshoot_pct"], s
    for s in _steps(f, "alpha"):
        assert s["rise_time_s"] <= TARGETS["alpha_rise_s"], s
        assert s["overshoot_pct"] <= TARGETS["alpha_overshoot_pct"], s
    check_surfaces(f)
    doc = _jsbsim("paper-load-factor", duration_s=5)  # the 3 g step
    doc["commands"] = [c for c in doc["commands"] if c["at_s"] < 5]
    doc["commands"][0]["params"] = JSBSIM_TUNING
    f = _fly(doc, tmp_path / "load-factor")
    (up,) = [s for s in _steps(f, "nz") if s["target"] == 3.0]
    assert up["rise_time_s"] <= TARGETS["nz_rise_s"], up
    assert up["overshoot_pct"] <= TARGETS["nz_overshoot_pct"], up
