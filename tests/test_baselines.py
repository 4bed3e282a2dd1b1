"""Issue 14: the gain-scheduled PI-LQR and the NDI baselines beside backstepping.

- Each baseline meets issue 14's targets on the paper's attitude and load-factor experiments
  (hi-fi plant, offline, scenario key ``controller``): alpha error <= 0.3 deg 2-5 s after each
  step, overshoot <= 15 %, roll error <= 1 deg after 3 s, n_z error <= 0.2 g 2.5 s after the
  step (evaluated by ``benchmarks/compare_laws.py``'s functions, on simulation time).
- CTRL_LAW switches in steady flight without a bump (the LQR's first command is the last
  command exactly; NDI's and backstepping's are the measured surfaces up to the model's
  steady-state error), and is refused with a reason while a transient is in progress.
- The committed gain table is what ``python -m autopilot.control.lqr_design`` writes (one
  grid point re-designed), its closed loops are stable and slower than the actuators.
- The scenario key, ``--controller`` and the parameter range.
"""

from __future__ import annotations

import json
import math
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml
from control_sim_helpers import nav_of, rk4, trim

from autopilot import commands as ac
from autopilot.control import lqr, param_layout
from autopilot.control.params import CTRL_LAW_LQR, CTRL_LAW_NDI, ControlParams
from autopilot.core import AutopilotCore
from autopilot.protocol import CustomMode
from autopilot.units import DEG_TO_RAD

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "benchmarks"))

import compare_laws  # noqa: E402

ISSUE_TARGETS = {"alpha error 2-5 s [deg]", "alpha overshoot [%]", "roll error after 3 s [deg]",
                 "roll overshoot [%]", "n_z error after 2.5 s [g]", "n_z overshoot [%]"}


@pytest.mark.parametrize("law", ["lqr", "ndi"])
@pytest.mark.parametrize("experiment", ["paper-attitude", "paper-load-factor"])
def test_baseline_meets_issue_targets(experiment: str, law: str) -> None:
    from gcs_tools.flight.scenario import parse_scenario
    from gcs_tools.flight.simulate import simulate

    doc = dict(compare_laws.paper_doc(experiment), controller=law)
    r = simulate(parse_scenario(doc))
    m = r.metrics
    assert m["completed"] and m["controller"] == law
    # the law was selected through the command handler at t = 0, before the first step
    first = m["commands"][0]
    assert (first["index"], first["time_s"], first["result"]) == (-1, 0.0, "ACCEPTED")
    assert "CTRL_LAW" in first["command"]
    assert all(c["result"] == "ACCEPTED" for c in m["commands"])
    rows = compare_laws.evaluate(experiment, r.columns, m)
    issue = [(name, bound, value) for name, source, bound, value in rows if source == "issue"]
    assert {name for name, _b, _v in issue} <= ISSUE_TARGETS and len(issue) in (2, 4)
    for name, bound, value in issue:
        assert value <= bound, (experiment, law, name, value)
    # and it flew within the surfaces' position limits (the same clip as backstepping)
    assert m["experiment"]["position_limit_total_s"] == 0.0


# ------------------------------------------------------------------ switching in flight
def _fly(core: AutopilotCore, x: np.ndarray, thr: float, t0: float, seconds: float,
         record: list[tuple[float, float, float, float]]) -> tuple[np.ndarray, float, float]:
    """Fly the on-board-model aircraft ``seconds`` at 100 Hz; records (t, de, da, dr)."""
    t = t0
    for _ in range(round(seconds * 100)):
        cmd, _ = core.step(nav_of(x, t, thr))
        thr = cmd.throttle
        record.append((t, cmd.elevator_rad, cmd.aileron_rad, cmd.rudder_rad))
        x = rk4(x, (cmd.throttle, cmd.elevator_rad, cmd.aileron_rad, cmd.rudder_rad), 0.01)
        t = round(t + 0.01, 9)
    return x, thr, t


def test_law_switch_is_bumpless_in_steady_flight_and_refused_in_a_transient() -> None:
    x, thr = trim(4500.0, 175.0)
    core = AutopilotCore(ControlParams())
    core.reset(nav_of(x, 0.0, thr), CustomMode.ATTITUDE)
    rec: list[tuple[float, float, float, float]] = []
    x, thr, t = _fly(core, x, thr, 0.0, 0.5, rec)
    for law in (CTRL_LAW_LQR, CTRL_LAW_NDI, 0, CTRL_LAW_LQR, 0):
        n = len(rec)
        res = ac.handle(core, ac.SetParam("CTRL_LAW", float(law)))
        assert res.accepted, res.reason
        assert core.params.ctrl_law == law
        x, thr, t = _fly(core, x, thr, t, 0.5, rec)
        before, at = np.array(rec[n - 1][1:]), np.array(rec[n][1:])
        jump = np.max(np.abs(at - before))
        # from the LQR: exact (integrators back-calculated); otherwise the measured surfaces
        assert jump <= (1e-9 if law == CTRL_LAW_LQR else 0.02 * DEG_TO_RAD), (law, jump)
        steady = np.array(rec[n:])[:, 1:]
        assert np.max(np.abs(steady - before)) <= 0.1 * DEG_TO_RAD, law  # no transient after
    alpha0 = nav_of(x, t, thr).alpha_rad
    assert abs(alpha0 - trim(4500.0, 175.0)[0][4]) < 0.1 * DEG_TO_RAD
    # a step in progress: the switch is refused with the reason, the law stays
    assert ac.handle(core, ac.SetAttitudeTarget(alpha_deg=alpha0 / DEG_TO_RAD + 3.0)).accepted
    x, thr, t = _fly(core, x, thr, t, 0.2, rec)
    res = ac.handle(core, ac.SetParam("CTRL_LAW", float(CTRL_LAW_NDI)))
    assert res.result == ac.Result.TEMPORARILY_REJECTED
    assert "transient in progress" in res.reason and "CTRL_LAW" in res.reason
    assert core.params.ctrl_law == 0
    # settled again: accepted
    x, thr, t = _fly(core, x, thr, t, 3.0, rec)
    assert ac.handle(core, ac.SetParam("CTRL_LAW", float(CTRL_LAW_NDI))).accepted


def test_ctrl_law_parameter_range_and_lazy_table() -> None:
    core = AutopilotCore(ControlParams())
    for bad in (3.0, -1.0, 1.5, math.nan):
        res = ac.handle(core, ac.SetParam("CTRL_LAW", bad))
        assert res.result == ac.Result.DENIED, bad
    # the LQR's table rides at the end of the parameter array only when it is selected
    p0, p1 = ControlParams().to_array(), ControlParams(ctrl_law=CTRL_LAW_LQR).to_array()
    assert p1.size == p0.size + lqr.load_lqr_table().size
    differs = np.flatnonzero(p1[:p0.size] != p0)
    assert differs.tolist() == [param_layout.P_CTRL_LAW]
    with pytest.raises(ValueError, match="ndi_k_fast"):
        ControlParams(ndi_k_slow=5.0, ndi_k_fast=6.0).validate()


# ------------------------------------------------------------------ the design and its table
def test_committed_table_is_the_design_and_its_loops_are_sound() -> None:
    from autopilot.control import lqr_design

    data = json.loads((ROOT / "autopilot" / "data" / lqr.LQR_DATA_FILE).read_text())
    assert data["altitudes_m"] == list(lqr_design.ALTITUDES_M)
    assert data["airspeeds_mps"] == list(lqr_design.AIRSPEEDS_MPS)
    i = lqr_design.ALTITUDES_M.index(4500.0) * len(lqr_design.AIRSPEEDS_MPS) \
        + lqr_design.AIRSPEEDS_MPS.index(175.0)
    block, _ = lqr_design.design_point(4500.0, 175.0)
    assert np.allclose(block, data["blocks"][i], rtol=1e-7, atol=1e-9)
    for s in data["points"]:
        assert s["fastest_pole_rad_s"] < lqr_design.MAX_POLE_RAD_S
        assert s["slowest_pole_rad_s"] > 0.5 and s["min_damping"] >= 0.45, s
    # the schedule reproduces a grid point exactly and clamps outside the grid
    table = lqr.load_lqr_table()
    blk = lqr.lqr_schedule(table, 4500.0, block[lqr.B_QBAR])
    assert np.allclose(blk, block, rtol=1e-12, atol=1e-12)
    far = lqr.lqr_schedule(table, 30000.0, 1e7)
    assert np.allclose(far, data["blocks"][-1])


# ------------------------------------------------------------------ selection
def test_scenario_key_and_cli_flag() -> None:
    from autopilot.cli import build_parser, config_from_args
    from gcs_tools.flight.scenario import ScenarioError, parse_scenario
    from gcs_tools.flight.simulate import plan_commands

    doc = yaml.safe_load((ROOT / "scenarios" / "paper-attitude.yaml").read_text())
    default = parse_scenario(doc)
    assert default.controller == "backstepping"
    assert all(i >= 0 for i, *_ in plan_commands(default, 2.0))  # nothing added by default
    plans = plan_commands(parse_scenario(dict(doc, controller="ndi")), 2.0)
    assert plans[0][0] == -1 and plans[0][3] == [ac.SetParam("CTRL_LAW", 2.0)]
    with pytest.raises(ScenarioError, match="controller"):
        parse_scenario(dict(doc, controller="pid"))
    args = build_parser().parse_args(["--controller", "lqr"])
    assert config_from_args(args).node.params.ctrl_law == CTRL_LAW_LQR
    args = build_parser().parse_args([])
    assert config_from_args(args).node.params.ctrl_law == 0
