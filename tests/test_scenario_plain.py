"""The pydantic-free reading of plain scenarios (``gcs_tools.flight.scenario_plain``) is the
models' reading: on every scenario file of the repository and on mutated and random
documents it either declines (the models then judge) or gives the same values of the same
types; it never accepts what the models refuse; and ``f16-gcs simulate`` of a plain scenario
imports no pydantic (nor pymavlink's dialect, nor numba with the ahead-of-time build
current) and writes the bytes the models' scenario gives."""

from __future__ import annotations

import copy
import math
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest
import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from gcs_tools.flight.scenario import ScenarioError, load_scenario, parse_scenario
from gcs_tools.flight.scenario_plain import TARGET_KEYS, PlainScenario, plain_scenario

ROOT = Path(__file__).resolve().parents[1]
FILES = sorted([*(ROOT / "scenarios").glob("*.yaml"), *(ROOT / "benchmarks" / "scenarios")
                .glob("*.yaml"), *(ROOT / "missions").glob("*.yaml")])
PAPER = ("paper-attitude", "paper-load-factor", "paper-altitude", "paper-velocity")
STEP_FIELDS = ("at_s", "mode", *TARGET_KEYS, "params")

RICH = {
    "name": "plain.rich-1",
    "aircraft": {"aero": "lofi", "xcg": 0.3},
    "controller": "lqr",
    "trim": {"altitude_m": 4500, "airspeed_mps": 175.5, "turn_rate_deg_s": 3},
    "duration_s": 10,
    "commands": [
        {"at_s": 0, "mode": "ATTITUDE", "params": {"SPD_FILT_S": 5, "PILOT_ROLL_MODE": 1}},
        {"at_s": 1, "alpha_deg": 5, "roll_deg": 30, "beta_deg": 0},
        {"after_s": 0.5, "alpha_delta_deg": -1.5},
        {"at_s": 2, "mode": "PILOT", "nz_g": 2, "roll_rate_dps": 10},
        {"after_s": 1, "mode": "AUTOPILOT", "altitude_m": 4000, "climb_rate_mps": -20},
        {"at_s": 4, "airspeed_mps": 200, "heading_deg": -90, "beta_deg": None},
    ],
    "expect": [],
    "disturbances": None,
}


def view(s: Any) -> tuple[Any, ...]:
    """What the offline loop reads of a scenario, values by ``repr`` (their types show)."""
    steps = [tuple(repr(getattr(c, k)) for k in STEP_FIELDS) for c in s.commands]
    return (s.name, repr(s.aircraft.model_dump()), s.aircraft.aero, repr(s.aircraft.xcg),
            s.aircraft.plant, s.controller, repr(s.trim.model_dump()), str(s.trim),
            repr(s.trim.altitude_m), repr(s.trim.airspeed_mps), repr(s.trim.turn_rate_deg_s),
            repr(s.duration_s), steps, s.disturbed, s.disturbances, s.uncertainty,
            list(s.expect))


def models(doc: Any) -> Any:
    """The models' scenario of ``doc``, or None when they refuse it."""
    try:
        return parse_scenario(copy.deepcopy(doc))
    except ScenarioError:
        return None


def check_same(doc: Any) -> PlainScenario | None:
    """Declined, or read exactly as the models read it; never accepted where they refuse."""
    plain = plain_scenario(copy.deepcopy(doc))
    if plain is None:
        return None
    ref = models(doc)
    assert ref is not None, f"accepted what the models refuse: {doc!r}"
    try:
        ref_view = view(ref)
    except ScenarioError:  # a wait step: plain_scenario never accepts one
        pytest.fail(f"accepted a scenario with a wait step: {doc!r}")
    assert view(plain) == ref_view
    return plain


@pytest.mark.parametrize("path", FILES, ids=lambda p: p.name)
def test_every_scenario_file_reads_as_the_models_read_it(path: Path) -> None:
    doc = yaml.safe_load(path.read_text(encoding="utf-8"))
    plain = check_same(doc)
    if path.stem in PAPER or path.stem == "long-300s":
        assert plain is not None  # the paper runs and the benchmark take the plain path


def test_a_rich_plain_scenario_and_its_defaults() -> None:
    plain = check_same(RICH)
    assert plain is not None and len(plain.commands) == 6
    assert plain.commands[2].at_s == 1.5 and plain.commands[4].at_s == 3.0
    bare = {k: RICH[k] for k in ("name", "trim", "duration_s")}
    plain = check_same(bare)
    assert plain is not None and plain.commands == [] and plain.aircraft.xcg == 0.35


def _with(path: tuple[Any, ...], value: object) -> dict[str, Any]:
    d = copy.deepcopy(RICH)
    node: Any = d
    for key in path[:-1]:
        node = node[key]
    node[path[-1]] = value
    return d


DECLINED = [  # each refused by the models, or outside what the plain reading reads
    _with(("colour",), "red"), _with(("name",), "a b"), _with(("name",), "x\n"),
    _with(("name",), "x" * 101), _with(("name",), ""), _with(("controller",), "pid"),
    _with(("aircraft", "plant"), "jsbsim"), _with(("aircraft", "xcg"), 0.51),
    _with(("aircraft", "xcg"), True), _with(("aircraft",), None),
    _with(("trim", "altitude_m"), "4500"), _with(("trim", "airspeed_mps"), 2**60),
    _with(("trim", "turn_rate_deg_s"), None), _with(("trim",), {"altitude_m": 4500}),
    _with(("duration_s",), 0), _with(("duration_s",), math.inf), _with(("duration_s",), 3601),
    _with(("commands",), None), _with(("commands", 1, "alpha_deg"), math.nan),
    _with(("commands", 1, "alpha_deg"), 30.000001), _with(("commands", 0, "mode"), "attitude"),
    _with(("commands", 0, "params"), {}), _with(("commands", 0, "params"), {"NOPE": 1}),
    _with(("commands", 0, "params"), {"SPD_FILT_S": math.nan}),
    _with(("commands", 2), {"after_s": 1, "at_s": 3, "roll_deg": 1}),
    _with(("commands", 3, "roll_rate_dps"), 400), _with(("commands", 4, "climb_rate_mps"), 0),
    _with(("commands", 5), {"at_s": 2.5, "airspeed_mps": 200}),
    _with(("commands", 5), {"at_s": 11, "airspeed_mps": 200}),
    _with(("commands", 5), {"at_s": 5}), _with(("commands", 5), {"wait": {}, "timeout_s": 1}),
    _with(("expect",), [{"field": "mode", "equals": "PILOT"}]), _with(("expect",), None),
    _with(("disturbances",), {"seed": 1}), _with(("uncertainty",), {"Cm": 1.1}), [RICH], 42,
]


@pytest.mark.parametrize("doc", DECLINED)
def test_declined_documents_go_to_the_models(doc: Any) -> None:
    assert plain_scenario(copy.deepcopy(doc)) is None


_scalars = st.one_of(st.none(), st.booleans(), st.integers(-10**6, 10**6),
                     st.integers(-2**70, 2**70),
                     st.floats(allow_nan=True, allow_infinity=True), st.text(max_size=8),
                     st.sampled_from(["ATTITUDE", "PILOT", "AUTOPILOT", "hifi", "lofi", "lqr",
                                      "ndi", "tp1538", "jsbsim", "at_s", "SPD_FILT_S"]),
                     st.sampled_from([0, 0.0, -0.0, 0.2, 0.5, 100, 15000, 80, 400, -10, 30,
                                      3600, 1e-300, 5e-324]))
_keys = st.one_of(st.sampled_from(["name", "aircraft", "trim", "duration_s", "commands",
                                   "controller", "expect", "disturbances", "uncertainty",
                                   "at_s", "after_s", "wait", "mode", "params", "plant",
                                   *TARGET_KEYS, "aero", "xcg", "turn_rate_deg_s"]),
                  st.text(max_size=6))
_values = st.recursive(_scalars, lambda inner: st.one_of(
    st.lists(inner, max_size=4), st.dictionaries(_keys, inner, max_size=5)), max_leaves=20)
_paths = st.sampled_from([
    ("name",), ("controller",), ("duration_s",), ("commands",), ("expect",), ("aircraft",),
    ("aircraft", "aero"), ("aircraft", "xcg"), ("aircraft", "plant"), ("trim",),
    ("trim", "altitude_m"), ("trim", "airspeed_mps"), ("trim", "turn_rate_deg_s"),
    *[("commands", i, k) for i in range(6) for k in ("at_s", "after_s", "mode", "params",
                                                        "wait", "bogus", *TARGET_KEYS)],
    ("commands", 0, "params", "SPD_FILT_S"), ("commands", 0, "params", "SPD_KV"),
])


@settings(max_examples=400, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(_paths, st.one_of(_scalars, _values))
def test_mutated_documents_read_as_the_models_read_them(path: tuple[Any, ...],
                                                        value: object) -> None:
    check_same(_with(path, value))


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.one_of(_values, st.dictionaries(_keys, _values, max_size=6)))
def test_garbage_is_never_accepted(doc: object) -> None:
    check_same(doc)


SIMULATE = """
import sys
from gcs_tools.cli import main
code = main(sys.argv[1:])
assert code == 0, code
heavy = [m for m in ("pydantic", "importlib.metadata", "sitl.environment", "pymavlink", "numba")
         if m in sys.modules]
assert not heavy, heavy
print("ok")
"""


def test_simulate_of_a_plain_scenario_imports_no_pydantic_and_writes_the_same_bytes(
        tmp_path: Path) -> None:
    from gcs_tools.flight.aot import loader
    from gcs_tools.flight.simulate import simulate, write_outputs

    assert loader.status() == "current", "run `make aot` (tests/test_aot.py says so too)"

    doc = dict(RICH, aircraft={"aero": "hifi", "xcg": 0.35}, duration_s=4.5)
    doc["trim"] = {"altitude_m": 4500, "airspeed_mps": 175}
    scenario = tmp_path / "plain.yaml"
    scenario.write_text(yaml.safe_dump(doc), encoding="utf-8")
    out = subprocess.run([sys.executable, "-c", SIMULATE, "simulate", str(scenario), "--out",
                          str(tmp_path / "cli"), "--no-progress", "--no-figures"],
                         capture_output=True, text=True, check=False)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip().endswith("ok")
    write_outputs(simulate(load_scenario(scenario)), tmp_path / "models", figures=False)
    for name in ("timeseries.csv", "metrics.json"):
        assert ((tmp_path / "cli" / name).read_bytes()
                == (tmp_path / "models" / name).read_bytes()), name
