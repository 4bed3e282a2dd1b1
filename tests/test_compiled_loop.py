"""The compiled closed loop (issue 12): the kernel's records are the Python loop's bit for bit
(paper scenarios cut short, a model-error scenario with its wind columns, a divergence and a
refusal handed back to Python), its wire emulation is the real codec's, and ``fly_many`` of
a mixed batch is ``simulate`` of each scenario."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml

from autopilot.mavlink.codec import PlantFrameDecoder, encode_actuator_controls
from autopilot.nav import NavState
from gcs_tools.flight import fleet as fl
from gcs_tools.flight import kernel as kn
from gcs_tools.flight import simulate as sim
from gcs_tools.flight.batch import fly_many
from gcs_tools.flight.scenario import Scenario, parse_scenario
from sitl.link import ActuatorDecoder, ActuatorFrame
from sitl.plant import build_params, plant_outputs
from sitl.sensors import frame_values, plant_datagram
from sitl.trim import TrimTarget, trim

ROOT = Path(__file__).resolve().parents[1]
PAPER = ("paper-attitude", "paper-load-factor", "paper-altitude", "paper-velocity")


def paper(name: str, duration_s: float, **changes: Any) -> Scenario:
    """A paper scenario cut to ``duration_s`` (its commands up to then)."""
    doc = yaml.safe_load((ROOT / "scenarios" / f"{name}.yaml").read_text())
    doc["duration_s"] = duration_s
    doc["commands"] = [c for c in doc["commands"] if c["at_s"] <= duration_s]
    doc["name"] = f"{name}-{duration_s:g}s" + "".join(f"-{k}" for k in changes)
    doc.update(changes)
    return parse_scenario(doc)


def same_floats(a: np.ndarray, b: np.ndarray) -> bool:
    """Equal bit for bit (NaN where NaN, the sign of zero)."""
    return a.shape == b.shape and a.tobytes() == b.tobytes()


def assert_same(r: sim.SimulationResult, ref: sim.SimulationResult) -> None:
    assert r.rows == ref.rows and r.completed == ref.completed
    assert r.columns.keys() == ref.columns.keys()
    for c in ref.columns:
        assert same_floats(r.columns[c], ref.columns[c]), c
    for f in ref.wire:
        assert same_floats(r.wire[f], ref.wire[f]), f
    assert r.modes == ref.modes
    assert r.applied == ref.applied and r.steps == ref.steps
    assert repr(r.metrics) == repr(ref.metrics)


SHORT = [paper("paper-attitude", 2.5), paper("paper-load-factor", 2.5),
         paper("paper-altitude", 2.5), paper("paper-velocity", 2.5)]
MODEL_ERROR = paper("paper-load-factor", 2.0, uncertainty={"Cm": 1.15, "CZ": 0.9, "mass": 1.05})
LOFI = paper("paper-attitude", 2.0, aircraft={"aero": "lofi", "xcg": 0.3})
DIVERGING = parse_scenario({  # banked and nose down at 300 m: into the sea at 6.2 s
    "name": "diverging", "trim": {"altitude_m": 300, "airspeed_mps": 250}, "duration_s": 8,
    "commands": [{"at_s": 0, "mode": "ATTITUDE"},
                 {"at_s": 0.2, "roll_deg": 60, "alpha_delta_deg": -3}]})
REFUSED = parse_scenario({  # an altitude in PILOT mode is refused by the handler at 1 s
    "name": "refused", "trim": {"altitude_m": 3000, "airspeed_mps": 200}, "duration_s": 2,
    "commands": [{"at_s": 0, "mode": "PILOT"}, {"at_s": 1, "altitude_m": 3100}]})
TURBULENT = paper("paper-attitude", 1.5, disturbances={
    "seed": 3, "turbulence": {"level": "light"}, "sensors": "realistic"})


@pytest.fixture(scope="module")
def python_results() -> dict[str, sim.SimulationResult | sim.SimulationError]:
    out: dict[str, sim.SimulationResult | sim.SimulationError] = {}
    for s in [*SHORT, MODEL_ERROR, LOFI, DIVERGING, REFUSED, TURBULENT]:
        try:
            out[s.name] = sim.simulate_python(s)
        except sim.SimulationError as e:
            out[s.name] = e
    return out


@pytest.mark.parametrize("scenario", [*SHORT, MODEL_ERROR, LOFI], ids=lambda s: s.name)
def test_kernel_record_is_the_python_loops(scenario: Scenario, python_results) -> None:
    ref = python_results[scenario.name]
    assert isinstance(ref, sim.SimulationResult)
    assert sim.plant_environment(scenario, sim.trim_scenario(scenario)[0]) is None
    assert_same(sim.simulate(scenario), ref)


def test_model_error_run_has_still_air_wind_columns(python_results) -> None:
    r = sim.simulate(MODEL_ERROR)
    assert "wind_n_mps" in r.columns and np.all(r.columns["wind_n_mps"] == 0.0)
    assert np.all(np.isfinite(r.columns["ground_speed_mps"]))


@pytest.mark.parametrize("scenario", [DIVERGING, REFUSED], ids=lambda s: s.name)
def test_errors_come_from_the_python_loop_with_the_same_partial_record(
        scenario: Scenario, python_results) -> None:
    ref = python_results[scenario.name]
    assert isinstance(ref, sim.SimulationError) and ref.result is not None
    with pytest.raises(sim.SimulationError) as info:
        sim.simulate(scenario)
    assert str(info.value) == str(ref)
    assert info.value.result is not None
    assert_same(info.value.result, ref.result)
    assert ("diverged" in str(ref)) == (scenario is DIVERGING)


def test_fly_many_is_simulate_of_each(python_results) -> None:
    bad_trim = parse_scenario({"name": "no-trim", "trim": {"altitude_m": 12000,
                               "airspeed_mps": 80}, "duration_s": 1, "commands": []})
    batch = [*SHORT, MODEL_ERROR, TURBULENT, LOFI, DIVERGING, bad_trim, REFUSED, SHORT[1]]
    results = fly_many(batch)
    assert len(results) == len(batch)
    for s, r in zip(batch, results, strict=True):
        if s is bad_trim:
            assert isinstance(r, sim.SimulationError) and r.result is None
            assert "cannot trim" in str(r)
            continue
        ref = python_results[s.name]
        assert type(r) is type(ref), s.name
        if isinstance(ref, sim.SimulationError):
            assert isinstance(r, sim.SimulationError) and str(r) == str(ref)
            assert r.result is not None and ref.result is not None
            assert_same(r.result, ref.result)
        else:
            assert isinstance(r, sim.SimulationResult)
            assert_same(r, ref)


def _trimmed() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    params = build_params()
    tr = trim(TrimTarget(4500.0, 175.0), params=params)
    return params, np.array(tr.state, dtype=float), np.array(tr.controls, dtype=float)


def test_wire_emulation_is_the_codec() -> None:
    """The kernel's float32 frame and decode against plant_datagram + PlantFrameDecoder, on
    perturbed trim states (large rates, attitudes, positions)."""
    rng = np.random.default_rng(12)
    params, x0, u0 = _trimmed()
    decoder = PlantFrameDecoder()
    w = np.empty(39)
    nav = np.empty(kn.NV_N)
    for i in range(40):
        x = x0.copy()
        x[0:3] += rng.normal(0.0, 5e4, 3)
        x[3:6] += rng.normal(0.0, 40.0, 3)
        x[6:10] = rng.normal(0.0, 1.0, 4) * (1.0 + i)  # not unit: the decoder normalises
        x[10:13] = rng.normal(0.0, 2.0, 3)
        x[13:18] += rng.normal(0.0, 0.1, 5)
        t_usec = 10_000 * i
        y = plant_outputs(x, u0, params)
        assert same_floats(kn.frame_values_of(x, u0, y), frame_values(x, u0, params))
        assert kn.wire_values(x, u0, y, w)
        kn.decode_nav(t_usec, w, nav)
        (ref,) = [e for e in decoder.feed(plant_datagram(t_usec, x, u0, params, i & 0xFF))
                  if isinstance(e, NavState)]
        assert fl.nav_state(nav) == ref
    x = x0.copy()
    x[0] = 1e39  # beyond float32: the datagram overflows, the kernel says so
    with pytest.raises(OverflowError):
        plant_datagram(0, x, u0, params, 0)
    assert not kn.wire_values(x, u0, plant_outputs(x, u0, params), w)


@pytest.mark.parametrize("command", [
    (0.1, -0.2, 0.05, 0.7), (1.0, -1.0, 2.0, 1.5), (-0.0, 0.0, -0.0, -0.0), (0.5, 0.1, 0.2, -0.0),
    (1e40, -1e40, 0.1, 0.2), (3.5e38, 0.0, 0.0, 0.5), (math.inf, 0.0, 0.0, 0.5),
    (math.nan, 0.0, 0.0, 0.5), (0.1, 0.1, 0.1, math.nan)])
def test_actuator_emulation_is_the_codec(command: tuple[float, float, float, float]) -> None:
    """``wire_command`` against encode_actuator_controls + ActuatorDecoder, clamping, float32
    overflow, NaN and signed zeros included."""
    from autopilot.control import law

    out = np.zeros(law.O_N)
    out[law.O_DE], out[law.O_DA], out[law.O_DR], out[law.O_THR] = command
    u = np.full(4, 9.0)
    ok = kn.wire_command(out, u)
    frames = [e for e in ActuatorDecoder().feed(encode_actuator_controls(0, *command, 0))
              if isinstance(e, ActuatorFrame)]
    assert ok == (len(frames) == 1)
    if ok:
        f = frames[0]
        ref = np.array([f.throttle, f.elevator_rad, f.aileron_rad, f.rudder_rad])
        assert same_floats(u, ref)


def test_constants_agree_with_simulate() -> None:
    assert kn._MIN_AIRSPEED_MPS == sim.MIN_AIRSPEED_MPS
    assert kn._G0 == sim._G0
    assert set(kn.PLANT_COLUMNS) | {c for c, _, _ in (
        (sim._NUMERIC[j], n, s) for j, n, s in sim._DIAG_COLUMNS)} | {"mode"} == set(sim.COLUMNS)


def test_trim_cache_gives_the_solvers_trim(tmp_path: Path, monkeypatch) -> None:
    """A remembered trim (memory, disk, a corrupt entry solved again) is the solver's bit for
    bit; off, nothing is written."""
    from gcs_tools.flight import trim_cache as tc

    params = build_params()
    target = TrimTarget(3000.0, 190.0)
    ref = trim(target, params=params)
    monkeypatch.setenv("F16_TRIM_CACHE", str(tmp_path))
    tc._MEMORY.clear()

    def same(r: Any) -> None:
        assert same_floats(r.state, ref.state) and same_floats(r.controls, ref.controls)
        for k in tc._SCALARS:
            assert getattr(r, k) == getattr(ref, k), k

    same(tc.cached_trim(target, None, params))  # solved, stored
    (entry,) = tmp_path.glob("*.json")
    tc._MEMORY.clear()
    same(tc.cached_trim(target, None, params))  # from disk
    entry.write_text("{not json")
    tc._MEMORY.clear()
    same(tc.cached_trim(target, None, params))  # corrupt: solved again
    other = params.copy()
    other[0] += 1.0  # another plant (aero model index): another key
    assert tc._key(target, other) != tc._key(target, params)
    monkeypatch.setenv("F16_TRIM_CACHE", "off")
    assert tc.cache_dir() is None
    tc._MEMORY.clear()
    for p in tmp_path.glob("*.json"):
        p.unlink()
    same(tc.cached_trim(target, None, params))
    assert not list(tmp_path.glob("*.json"))
    tc._MEMORY.clear()


def test_still_air_wind_columns_are_fill_wind_columns() -> None:
    """The compiled ground velocity (used when this machine's numpy agrees, which the probe
    checks) fills the columns fill_wind_columns fills, bit for bit."""
    rng = np.random.default_rng(5)
    states = rng.normal(size=(300, 19))
    states[:, 3:6] *= 200.0
    states[:, 6:10] *= rng.uniform(0.9, 1.1, size=(300, 1))
    got, ref = sim.new_record(300)[0], sim.new_record(300)[0]
    kn.fill_still_air_wind_columns(got, states)
    for j in range(300):
        sim.fill_wind_columns(ref[j], states[j], np.zeros(3))
    assert same_floats(got, ref)
    assert isinstance(kn.ground_velocity_matches_numpy(), bool)
    assert isinstance(kn.course_matches_python(), bool)


def test_compiled_course_is_math_atan2() -> None:
    """The compiled course (CPython's atan2 special cases, then the C library's) is
    ``math.atan2(v_e, v_n) * RAD_TO_DEG`` on ordinary, zero, tiny, huge and non-finite
    velocities, signs included."""
    import math

    specials = [0.0, -0.0, 3.0, -3.0, 1e-310, -1e300, math.inf, -math.inf, math.nan]
    v = np.array([[a, b] for a in specials for b in specials])
    got = kn.ground_course_deg(v)
    for k, (a, b) in enumerate(v.tolist()):
        want = math.atan2(b, a) * kn.RAD_TO_DEG
        assert same_floats(np.array([got[k]]), np.array([want])), (a, b)
    assert kn.course_matches_python()
