"""Campaign specs, sampling and judging without flying: bad specs refused with the key named,
the design (seeded, crossed with the grid), resolved scenarios, seeds, targets."""

from __future__ import annotations

import copy
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from gcs_tools.campaign.results import flatten, run_targets
from gcs_tools.campaign.sampling import (
    check_resolution,
    design,
    resolve_run,
    resolve_runs,
    run_seed,
    write_scenario,
)
from gcs_tools.campaign.spec import CampaignError, load_campaign, parse_campaign
from gcs_tools.cli import main
from gcs_tools.flight.scenario import load_scenario

BASE: dict[str, Any] = {
    "name": "base",
    "trim": {"altitude_m": 4500, "airspeed_mps": 175},
    "duration_s": 2,
    "commands": [{"at_s": 0, "mode": "AUTOPILOT"}, {"at_s": 1, "altitude_m": 4600,
                                                    "climb_rate_mps": 10}],
}
SCENARIOS = Path(__file__).resolve().parents[1] / "scenarios"
CAMPAIGNS = Path(__file__).resolve().parents[1] / "campaigns"


def spec(**kw: Any) -> dict[str, Any]:
    s: dict[str, Any] = {"name": "t", "scenario": copy.deepcopy(BASE), "runs": 4, "seed": 1,
                         "vary": {"uncertainty.Cm": {"uniform": [0.8, 1.2]}}}
    s.update(kw)
    return s


@pytest.mark.parametrize(("changes", "named"), [
    ({"vary": {"uncertainty.Cmm": {"uniform": [0.8, 1.2]}}}, "vary.uncertainty.Cmm"),
    ({"vary": {"trim.altitude_m.x": {"uniform": [1, 2]}}}, "vary.trim.altitude_m.x"),
    ({"vary": {"commands.5.altitude_m": {"grid": [4000]}}}, "vary.commands.5.altitude_m"),
    ({"vary": {"uncertainty.Cm": {"uniform": [1.2, 0.8]}}}, "vary.uncertainty.Cm: uniform"),
    ({"vary": {"uncertainty.Cm": {"normal": [1.0, 0.0]}}}, "vary.uncertainty.Cm: normal"),
    ({"vary": {"uncertainty.Cm": {"uniform": [0.8, 1.2], "grid": [1]}}}, "vary.uncertainty.Cm"),
    ({"vary": {"uncertainty.Cm": {"beta": [1, 2]}}}, "vary.uncertainty.Cm.beta"),
    ({"vary": {"uncertainty.Cm": {"choice": []}}}, "vary.uncertainty.Cm.choice"),
    ({"vary": {"uncertainty.Cm": {"uniform": [0.1, 1.2]}}}, "vary.uncertainty.Cm: 0.1"),
    ({"vary": {"trim.airspeed_mps": {"grid": [100, 500]}}}, "vary.trim.airspeed_mps: 500"),
    ({"vary": {"x": {"offset": ["trim.altitude_m", 1]}}}, "vary.x.offset"),
    ({"runs": 0}, "runs"),
    ({"runs": -3}, "runs"),
    ({"runs": 3, "vary": {"trim.altitude_m": {"grid": [1000, 2000]}}}, "runs: 3"),
    ({"sampling": "halton"}, "sampling"),
    ({"scenario": "nowhere.yaml"}, "scenario"),
    ({"scenario": dict(BASE, duration_s=-1)}, "duration_s"),
    ({"colour": "red"}, "colour"),
    ({"targets": {"x": {"metric": "a.b"}}}, "targets.x"),
])
def test_bad_spec_refused_with_the_key_named(changes: dict[str, Any], named: str,
                                             tmp_path: Path) -> None:
    with pytest.raises(CampaignError) as e:
        parse_campaign(spec(**changes), "spec.yaml", tmp_path)
    assert named in str(e.value)


def test_bad_spec_refused_by_the_cli_before_anything_runs(tmp_path: Path,
                                                          capsys: pytest.CaptureFixture) -> None:
    import yaml

    path = tmp_path / "bad.yaml"
    path.write_text(yaml.safe_dump(spec(vary={"uncertainty.Cmm": {"uniform": [0.8, 1.2]}})))
    assert main(["campaign", str(path), "--out", str(tmp_path / "out")]) == 2
    assert "vary.uncertainty.Cmm" in capsys.readouterr().err
    assert not (tmp_path / "out").exists()


def test_design_is_seeded_in_the_unit_cube_and_crossed_with_the_grid() -> None:
    vary = {"uncertainty.Cm": {"uniform": [0.8, 1.2]}, "uncertainty.mass": {"normal": [1, 0.05]},
            "trim.altitude_m": {"grid": [3000, 4500, 6000]},
            "aircraft.aero": {"choice": ["hifi", "lofi"]}}
    for sampling in ("sobol", "lhs", "random"):
        c = parse_campaign(spec(runs=24, sampling=sampling, vary=vary))
        m = design(c)
        assert m.shape == (8, 3) and np.all((m >= 0) & (m < 1))
        np.testing.assert_array_equal(m, design(parse_campaign(spec(runs=24, sampling=sampling,
                                                                    vary=vary))))
        assert not np.array_equal(m, design(parse_campaign(spec(runs=24, seed=2,
                                                                sampling=sampling, vary=vary))))
        runs = resolve_runs(c)
        cells = [r.params["trim.altitude_m"] for r in runs]
        assert cells[:3] == [3000, 4500, 6000] and sorted(cells) == sorted([3000, 4500, 6000] * 8)
        for k in range(0, 24, 3):  # each design point flown in every cell
            same = {(r.params["uncertainty.Cm"], r.params["aircraft.aero"]) for r in runs[k:k + 3]}
            assert len(same) == 1
        assert all(0.8 <= r.params["uncertainty.Cm"] <= 1.2 for r in runs)
    short, full = (design(parse_campaign(spec(runs=n, vary=vary))) for n in (6, 24))
    np.testing.assert_array_equal(short, full[:2])  # Sobol: a sequence
    lhs = parse_campaign(spec(runs=10, sampling="lhs", vary={"uncertainty.Cm":
                                                            {"uniform": [0.8, 1.2]}}))
    bins = sorted(int((r.params["uncertainty.Cm"] - 0.8) / 0.04) for r in resolve_runs(lhs))
    assert bins == list(range(10))  # Latin hypercube: one point per stratum


def test_experiments_offsets_and_seeds(tmp_path: Path) -> None:
    vary = {"trim.altitude_m": {"grid": [3000, 6000]},
            "commands.1.altitude_m": {"offset": ["trim.altitude_m", 100]},
            "disturbances.turbulence.level": {"choice": ["light", "moderate"]}}
    c = parse_campaign(spec(scenario=[str(SCENARIOS / "paper-altitude.yaml"),
                                      str(SCENARIOS / "paper-velocity.yaml")],
                            runs=8, vary=vary), "s", tmp_path)
    runs = resolve_runs(c)
    assert [r.params["scenario"] for r in runs[:4]] == ["paper-altitude", "paper-velocity"] * 2
    for r in runs:
        assert r.params["commands.1.altitude_m"] == r.params["trim.altitude_m"] + 100
        assert r.document["disturbances"]["seed"] == r.seed == run_seed(1, r.run)
        assert check_resolution(r) is None
    assert len({r.seed for r in runs}) == 8
    seeded = parse_campaign(spec(runs=2, vary={"disturbances.seed": {"grid": [11, 12]}}))
    assert [r.document["disturbances"]["seed"] for r in resolve_runs(seeded)] == [11, 12]
    with pytest.raises(CampaignError, match="disturbances.seed"):
        parse_campaign(spec(vary={"disturbances.seed": {"uniform": [1, 5]}}))


def test_resolved_scenario_file_is_the_run(tmp_path: Path) -> None:
    c = parse_campaign(spec(runs=3, vary={"uncertainty.Cm": {"uniform": [0.8, 1.2]},
                                          "disturbances.wind.speed_mps": {"normal": [10, 3]}}))
    for r in resolve_runs(c):
        path = write_scenario(c, r, tmp_path)
        assert path == tmp_path / str(r.run) / "scenario.yaml"
        assert load_scenario(path) == r.scenario()
        assert load_scenario(path).uncertainty.Cm == r.params["uncertainty.Cm"]  # exact float


def test_scenario_text_is_safe_dumps_whatever_the_emitter() -> None:
    """libyaml's emitter (when PyYAML has it) writes the text of the pure-Python one."""
    import yaml

    from gcs_tools.campaign.sampling import safe_dumper, scenario_yaml

    specs = [*sorted(CAMPAIGNS.glob("*.yaml")),
             CAMPAIGNS.parent / "benchmarks" / "campaigns" / "scale-1000x60s.yaml"]
    for p in specs:
        c = load_campaign(p)
        for k in range(0, c.spec.runs, max(1, c.spec.runs // 16)):
            r = resolve_run(c, k)
            text = scenario_yaml(c, r)
            assert text.endswith(yaml.safe_dump(r.document, sort_keys=False,
                                                default_flow_style=None, width=100))
    assert safe_dumper() is (yaml.CSafeDumper if yaml.__with_libyaml__ else yaml.SafeDumper)


def test_a_sample_outside_the_bounds_is_a_failed_run_not_a_refused_spec() -> None:
    c = parse_campaign(spec(runs=64, vary={"uncertainty.mass": {"normal": [1.0, 1.0]}}))
    why = [check_resolution(resolve_run(c, k)) for k in range(64)]
    bad = [w for w in why if w is not None]
    assert bad and all("uncertainty.mass" in w for w in bad)
    assert len(bad) < 64


def test_targets_from_the_spec_and_from_the_demo_table() -> None:
    metrics = {"steps": [{"final_abs_error_m": 0.4, "x": None}], "experiment": {"v": -3.0}}
    assert flatten(metrics) == {"steps.0.final_abs_error_m": 0.4, "steps.0.x": None,
                                "experiment.v": -3.0}
    c = parse_campaign(spec(targets={
        "final": {"metric": "steps.0.final_abs_error_m", "max": 0.5},
        "v": {"metric": "experiment.v", "max": 2.0, "abs": True},
        "missing": {"metric": "steps.0.x", "min": 0.0}}))
    got = {t.name: (t.value, t.passed) for t in run_targets(c, "base", metrics)}
    assert got == {"final": (0.4, True), "v": (-3.0, False), "missing": (None, False)}
    demo = parse_campaign(spec())  # no targets: the demo's table of the experiment
    surfaces = {k: {"position_limit_s": 0.0, "rate_limit_s": 0.1}
                for k in ("elevator", "aileron", "rudder")}
    flown = {"steps": [{"variable": "altitude", "target": 4000.0, "at_s": 5.0,
                        "max_climb_rate_error_mps": 0.5, "max_climb_rate_error_vs_ref_mps": 2.0,
                        "final_abs_error_m": 0.2, "overshoot_abs": 0.1}],
             "experiment": {"surfaces": surfaces, "rate_limit_total_s": 0.3}}
    from gcs_tools.flight.demo import checks_for

    got = [(t.name, t.value, t.limit, t.passed) for t in run_targets(demo, "paper-altitude",
                                                                      flown)]
    assert got == [(ch.label, ch.value, ch.limit, ch.passed)
                   for ch in checks_for("paper-altitude", flown)]
    assert [g[3] for g in got] == [True, False, True, True, True, True, True, False]


def test_example_specs_are_valid() -> None:
    sizes = {}
    for p in sorted(CAMPAIGNS.glob("*.yaml")):
        c = load_campaign(p)
        sizes[c.spec.name] = c.spec.runs
        assert all(check_resolution(resolve_run(c, k)) is None for k in range(min(8, c.spec.runs)))
    assert sizes["robustness-paper"] >= 1000
    assert {"robustness-paper", "turbulence", "envelope"} <= set(sizes)


def test_resume_reuses_a_record_only_for_the_same_scenario(tmp_path: Path) -> None:
    from gcs_tools.campaign.engine import document_digest, read_records, write_record

    c = parse_campaign(spec(runs=2))
    runs = resolve_runs(c)
    digests = [document_digest(r.document) for r in runs]
    for r in runs:
        write_record(tmp_path, {"run": r.run, "scenario_sha256": digests[r.run], "metrics": None,
                                "error": "x", "time_flight_s": 0.0})
    assert sorted(read_records(tmp_path, digests)) == [0, 1]
    changed = resolve_runs(parse_campaign(spec(runs=2, seed=9)))  # another spec, same DIR
    assert read_records(tmp_path, [document_digest(r.document) for r in changed]) == {}
    (tmp_path / "1" / "record.json").write_text("{half a rec")  # unreadable: not finished
    assert sorted(read_records(tmp_path, digests)) == [0]


def test_table_summary_and_plots_from_records(tmp_path: Path) -> None:
    """Judging works on records alone: an envelope grid where some trims failed."""
    import pyarrow as pa

    from gcs_tools.campaign.plots import write_plots
    from gcs_tools.campaign.results import judge, summary, table

    c = parse_campaign(spec(runs=4, vary={"trim.altitude_m": {"grid": [1000, 9000]},
                                          "trim.airspeed_mps": {"grid": [150, 250]}},
                            targets={"final": {"metric": "steps.0.final_abs_error_m",
                                               "max": 1.0}}))
    runs = resolve_runs(c)
    records = {r.run: {"run": r.run, "metrics": {"steps": [{"final_abs_error_m": 0.5 * r.run}]},
                       "error": None, "time_flight_s": 0.1} for r in runs}
    records[3] = {"run": 3, "metrics": None, "error": "cannot trim", "time_flight_s": 0.0}
    rows, names = judge(c, runs, records)
    tab = table(c, rows, names)
    assert tab.column_names == ["run", "seed", "param.trim.altitude_m", "param.trim.airspeed_mps",
                                "metric.steps.0.final_abs_error_m", "pass.final", "passed",
                                "error", "time.flight_s"]
    assert tab.column("passed").to_pylist() == [True, True, True, False]
    assert tab.schema.field("passed").type == pa.bool_()
    doc = summary(c, rows, names, {})
    assert doc["pass_rate"] == 0.75 and doc["targets"]["final"]["worst"][0]["run"] == 3
    assert doc["sensitivity"]["trim.altitude_m"]["pass_rate_upper_half"] == 0.5
    files = {p.name for p in write_plots(c, rows, names, tmp_path)}
    assert {"envelope.png", "pass_rate.png", "scatter_final.png"} <= files


def test_plant_and_controller_are_campaign_keys() -> None:
    """Issue 15: ``aircraft.plant`` varies like any key (and issue 14's ``controller``); a
    batch of both plants flies each run as ``simulate`` does."""
    from gcs_tools.campaign.engine import _fly_batch
    from gcs_tools.flight.simulate import SimulationResult, simulate

    c = parse_campaign(spec(runs=6, vary={"aircraft.plant": {"grid": ["tp1538", "jsbsim"]},
                                          "controller": {"grid": ["backstepping", "lqr",
                                                                  "ndi"]}}))
    runs = resolve_runs(c)
    pairs = {(r.scenario().aircraft.plant, r.scenario().controller) for r in runs}
    assert pairs == {(p, law) for p in ("tp1538", "jsbsim")
                     for law in ("backstepping", "lqr", "ndi")}
    mixed = [r.scenario() for r in runs if r.scenario().controller == "backstepping"]
    flown = _fly_batch(mixed)
    for scenario, res in zip(mixed, flown, strict=True):
        assert isinstance(res, SimulationResult), res
        assert repr(res.metrics) == repr(simulate(scenario).metrics)
