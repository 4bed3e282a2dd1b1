"""The incremental (sensor-based) setting of the backstepping laws' estimators
(``campaigns/robustness-paper-incremental.yaml``, docs/robustness.md): with the moment and
force-coefficient bias estimates at the actuators' time scale, a forward true CG that the
on-board model does not know no longer slows the alpha step beyond the paper's 0.6 s; with
the defaults it does. Short flights, judged on simulation time."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import yaml

from gcs_tools.campaign.spec import load_campaign, with_params
from gcs_tools.flight.batch import fly_many
from gcs_tools.flight.scenario import parse_scenario

CAMPAIGNS = Path(__file__).resolve().parents[1] / "campaigns"
SPEC = CAMPAIGNS / "robustness-paper-incremental.yaml"
ALPHA_RISE_TARGET_S = 0.6
"""The paper's alpha rise time (``gcs_tools.flight.demo``)."""


def _incremental_params() -> dict[str, float]:
    params = yaml.safe_load(SPEC.read_text(encoding="utf-8"))["params"]
    assert isinstance(params, dict) and params
    return params


def _alpha_step(xcg: float, params: dict[str, float] | None) -> Any:
    """The paper's attitude experiment cut to its first alpha step (+4 deg with the 45 deg
    roll at 1 s), flown with the true CG at ``xcg`` (plant only: the on-board model keeps
    0.35)."""
    doc: dict[str, Any] = {
        "name": "paper-attitude", "aircraft": {"aero": "hifi", "xcg": 0.35},
        "trim": {"altitude_m": 900, "airspeed_mps": 250}, "duration_s": 3.0,
        "commands": [{"at_s": 0, "mode": "ATTITUDE", "beta_deg": 0},
                     {"at_s": 1, "alpha_delta_deg": 4, "roll_deg": 45}],
        "uncertainty": {"xcg": xcg}}
    return parse_scenario(with_params(doc, params))


def _rise_and_overshoot(result: Any) -> tuple[float, float]:
    step = next(s for s in result.metrics["steps"] if s["variable"] == "alpha")
    return float(step["rise_time_s"]), float(step["overshoot_pct"])


def test_forward_cg_alpha_rise_met_with_incremental_estimates_missed_without() -> None:
    params = _incremental_params()
    defaults, incremental = fly_many([_alpha_step(0.30, None), _alpha_step(0.30, params)])
    rise_default, _ = _rise_and_overshoot(defaults)
    rise_incr, overshoot_incr = _rise_and_overshoot(incremental)
    assert rise_default > ALPHA_RISE_TARGET_S
    assert rise_incr <= ALPHA_RISE_TARGET_S
    assert overshoot_incr <= 5.0


def test_the_campaign_sets_its_params_in_every_resolved_run() -> None:
    from gcs_tools.campaign.sampling import resolve_run

    c = load_campaign(SPEC)
    base = load_campaign(CAMPAIGNS / "robustness-paper.yaml")
    assert c.spec.runs == base.spec.runs and c.spec.vary == base.spec.vary
    params = _incremental_params()
    for k in range(4):
        r = resolve_run(c, k)
        first = r.document["commands"][0]
        assert first["at_s"] == 0 and first["params"] == params
        assert r.params[f"params.{next(iter(params))}"] == next(iter(params.values()))
        # the same sample as the defaults' campaign, only the parameters added
        b = resolve_run(base, k)
        assert r.document["uncertainty"] == b.document["uncertainty"]
        assert r.scenario().commands[0].params == params


def test_spec_params_checked_and_inserted_before_anything_runs(tmp_path: Path) -> None:
    import pytest

    from gcs_tools.campaign.spec import CampaignError, parse_campaign

    scenario = {"name": "s", "trim": {"altitude_m": 4500, "airspeed_mps": 175},
                "duration_s": 2, "commands": [{"at_s": 1, "mode": "AUTOPILOT"}]}
    spec = {"name": "t", "scenario": scenario, "runs": 2,
            "vary": {"uncertainty.Cm": {"uniform": [0.8, 1.2]}}}
    for bad, named in (({"BS_NOPE": 1.0}, "params.BS_NOPE"),
                       ({"BS_MBIAS_TAU": 0.0}, "params.BS_MBIAS_TAU: 0 is outside")):
        with pytest.raises(CampaignError, match=named):
            parse_campaign(dict(spec, params=bad), "spec.yaml", tmp_path)
    c = parse_campaign(dict(spec, params={"BS_MBIAS_TAU": 0.1}), "spec.yaml", tmp_path)
    commands = c.experiments[0].document["commands"]
    assert commands[0] == {"at_s": 0, "params": {"BS_MBIAS_TAU": 0.1}}
    assert commands[1] == {"at_s": 1, "mode": "AUTOPILOT"}
    assert c.param_keys == ["uncertainty.Cm"]  # what the plots and the sensitivity vary
    assert c.column_keys == ["uncertainty.Cm", "params.BS_MBIAS_TAU"]
