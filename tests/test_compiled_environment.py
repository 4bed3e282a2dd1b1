"""The plant environment in the compiled loop (issue 12): with wind, shear, Dryden turbulence
(MIL-F-8785C levels across the altitude bands, MIL-HDBK-1797 with a fixed sigma), 1-cosine
gusts on every axis, sensor noise / bias / bias walk / attitude error, the GPS hold and
latency, a transport delay and every kind of actuator fault, the kernel's record is the
Python loop's bit for bit; so it is when the flight goes back and forth between the kernel
and the Python loop at arbitrary rows, and in a mixed ``fly_many`` batch."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest
from test_compiled_loop import SHORT, assert_same, paper

from gcs_tools.flight import fleet as fl
from gcs_tools.flight import kernel as kn
from gcs_tools.flight import kernel_env as ke
from gcs_tools.flight import simulate as sim
from gcs_tools.flight.batch import fly_many
from gcs_tools.flight.scenario import Scenario

TURBULENT = paper("paper-attitude", 2.0, trim={"altitude_m": 400, "airspeed_mps": 250},
                  disturbances={"seed": 3, "turbulence": {"level": "moderate"},
                                "sensors": "realistic"})
"""8785C moderate between its low- and high-altitude bands (1312 ft), realistic sensors."""
GUSTY = paper("paper-altitude", 2.0, trim={"altitude_m": 250, "airspeed_mps": 200},
              disturbances={
    "seed": 5, "turbulence": {"level": "severe"},
    "wind": {"speed_mps": 12, "from_deg": 250, "vertical_mps": 1.5, "shear": "power"},
    "gusts": [{"axis": "w", "amplitude_mps": 6, "length_m": 120, "start_s": 0.5},
              {"axis": "v", "amplitude_mps": -3, "length_m": 60, "start_s": 0.0},
              {"axis": "u", "amplitude_mps": 4, "length_m": 30, "start_s": 1.2}],
    "actuator_faults": [
        {"surface": "aileron", "kind": "effectiveness", "scale": 0.6, "start_s": 0.3},
        {"surface": "rudder", "kind": "stuck", "position_deg": 2.0, "start_s": 0.8},
        {"surface": "elevator", "kind": "rate_limit", "rate_deg_s": 30, "start_s": 1.0}]})
"""Low-altitude severe turbulence, sheared wind, three gusts, three faults."""
DELAYED = paper("paper-load-factor", 2.0, disturbances={
    "seed": 7, "delay_s": 0.03,
    "turbulence": {"sigma_mps": 3.0, "length_m": 300, "model": "1797"},
    "wind": {"speed_mps": 8, "from_deg": 90, "shear": "log"},
    "sensors": {"gyro": {"noise": 1e-3, "bias": 1e-4, "bias_walk": 1e-4},
                "attitude": {"noise": 1e-3, "bias_walk": 1e-4}, "velocity": {"noise": 0.1},
                "static_pressure": {"bias": 30.0},
                "gps": {"rate_hz": 10, "latency_s": 0.05}},
    "actuator_faults": [
        {"surface": "elevator", "kind": "bandwidth", "bandwidth_rps": 10, "start_s": 0.0},
        {"surface": "aileron", "kind": "stuck", "start_s": 0.5}]})
"""1797 form with a fixed sigma, log shear, custom sensors, 10 Hz fixes 50 ms old, 3 periods
of delay, a bandwidth fault from the first step and a frozen aileron."""
STEADY = paper("paper-velocity", 1.5, disturbances={
    "wind": {"speed_mps": 15, "from_deg": -30, "vertical_mps": -2},
    "sensors": {"gps": {"latency_s": 0.02}}, "delay_s": 0.02})
"""Steady wind only (no random numbers at all), a delay and GPS latency without errors."""
FAULTED = paper("paper-velocity", 1.5, disturbances={"actuator_faults": [
    {"surface": "elevator", "kind": "stuck", "start_s": 0.5}]}).model_copy(
    update={"name": "paper-velocity-1.5s-fault-only"})
"""Only a fault: no sky, no sensor channel."""
CASES = (TURBULENT, GUSTY, DELAYED, STEADY, FAULTED)


@pytest.fixture(scope="module")
def python_results() -> dict[str, sim.SimulationResult]:
    assert len({s.name for s in CASES}) == len(CASES)
    return {s.name: sim.simulate_python(s) for s in CASES}


@pytest.mark.parametrize("scenario", CASES, ids=lambda s: s.name)
def test_kernel_flies_the_environment_as_the_python_loop(scenario: Scenario,
                                                         python_results) -> None:
    flight = sim.Flight(scenario)
    assert flight.env is not None and flight.compiles
    assert_same(sim.simulate(scenario), python_results[scenario.name])


def _fly_with_handovers(scenario: Scenario, python_rows: set[int]) -> sim.SimulationResult:
    """``simulate`` of ``scenario`` with the rows ``python_rows`` handed to the Python loop
    (as the kernel hands a row it will not fly): the environment's state goes to its Python
    objects and back each time."""
    f = sim.Flight(scenario)
    fleet = fl.CompiledFleet([f])
    f.python_row(0)
    fleet.ks[0] = 1
    fleet._build_envs()
    while not fleet.done[0]:
        k = int(fleet.ks[0])
        k_end = max(f.next_command_row(), k)
        k_end = min([k_end, *(r for r in python_rows if r >= k)])
        k_stop, status = fleet._call(np.array([0]), np.array([k_end]))
        st = int(status[0])
        if st == kn.REACHED and int(k_stop[0]) in python_rows:
            st = kn.PYTHON  # python_row applies the commands due itself
        fleet._continue(0, int(k_stop[0]), st, None)
        assert fleet.errors[0] is None
    return f.result(f.n_rows, True)


def test_handovers_between_kernel_and_python_keep_the_record(python_results,
                                                            monkeypatch) -> None:
    stored: list[int] = []
    real_store = ke.store

    def counted_store(env: Any, e: np.ndarray, params: np.ndarray) -> None:
        stored.append(int(e[ke.S_SAMPLE]))
        real_store(env, e, params)

    monkeypatch.setattr(ke, "store", counted_store)
    rows = {1, 37, 38, 40, 120, 121, 199}
    assert_same(_fly_with_handovers(DELAYED, rows), python_results[DELAYED.name])
    assert sorted(stored) == sorted(rows)  # sample k is the next to publish at row k
    assert_same(_fly_with_handovers(GUSTY, {2, 60, 110}), python_results[GUSTY.name])


def test_fly_many_mixes_environment_and_plain_flights(python_results) -> None:
    plain = SHORT[0]
    batch = [GUSTY, plain, DELAYED, TURBULENT]
    results = fly_many(batch)
    ref = {**python_results, plain.name: sim.simulate_python(plain)}
    for s, r in zip(batch, results, strict=True):
        assert isinstance(r, sim.SimulationResult), s.name
        assert_same(r, ref[s.name])


def test_pre_drawn_normals_are_the_generators_stream() -> None:
    """The pre-draw rests on this: one draw of n normals is n draws made call by call."""
    one, many = np.random.default_rng(11), np.random.default_rng(11)
    sizes = [3, 3, 1, 1, 1, 2, 3] * 40
    flat = one.standard_normal(sum(sizes))
    assert np.array_equal(flat, np.concatenate([many.standard_normal(n) for n in sizes]))
    one, many = np.random.default_rng(12), np.random.default_rng(12)
    blocks = one.standard_normal((3 * 1024, 8))
    assert np.array_equal(blocks, np.concatenate([many.standard_normal((1024, 8))
                                                  for _ in range(3)]))


def test_turbulence_refusal_is_the_python_error() -> None:
    """A non-finite airspeed (a state blown up within a step): the buffer records what
    ``DrydenTurbulence.step`` refuses, and the error raised is its error."""
    f = sim.Flight(TURBULENT)
    assert f.env is not None
    f.python_row(0)
    buf = ke.buffer(f.env, f.n_rows)
    x = f.x.copy()
    for bad_airspeed, bad_altitude in ((math.nan, 400.0), (250.0, math.inf)):
        ok = ke.sky_step(buf, bad_altitude, bad_airspeed, x, np.empty((1, 8)), np.empty(6))
        assert not ok
        with pytest.raises(ValueError) as python:
            f.env.sky._turbulence.step(np.float64(bad_airspeed), np.float64(bad_altitude))
        with pytest.raises(ValueError, match="turbulence") as kernel:
            ke.raise_env_error(buf)
        assert str(kernel.value) == str(python.value)


def test_other_plants_stay_on_the_python_loop() -> None:
    class NotThePlantEnvironment:
        pass

    env: Any = NotThePlantEnvironment()
    assert not ke.compilable(env)
    assert ke.blas_order_matches()  # this machine: the environment flights compile


def test_true_airspeed_is_the_plants() -> None:
    """The sky's airspeed per step (``kernel_env.true_airspeed``) is ``plant_outputs``'."""
    from sitl.plant import N_INPUT, Y_VT, build_params, plant_outputs

    params = build_params()
    rng = np.random.default_rng(5)
    x = np.zeros(19)
    ext = np.zeros(N_INPUT)
    for _ in range(300):
        x[:] = rng.normal(size=19)
        x[2] = -rng.uniform(10.0, 12_000.0)
        x[3:6] = rng.normal(size=3) * 150.0 + np.array([200.0, 0.0, 0.0])
        x[6:10] *= rng.uniform(0.9, 1.1)
        ext[:] = rng.normal(size=N_INPUT) * 20.0
        ext[0] = 0.5
        assert ke.true_airspeed(x, ext) == plant_outputs(x, ext, params)[Y_VT]
