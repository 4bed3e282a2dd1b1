"""The autopilot in a real sky (issue 11): scenario sections, record columns, the air data on
the wire, reproducibility from the seed, and the targets.

Targets (hi-fi plant, x_cg 0.35, 4500 m / 175 m/s, AUTOPILOT hold, moderate Dryden
turbulence, three seeds, ``TARGET_DURATION_S``), all asserted: altitude error RMS <= 3 m and
max <= 10 m, mean airspeed error <= 0.5 m/s, max |beta| <= 1.5 deg, no surface on its
position limit. The hold sets ``TURBULENCE_PARAMS`` first (a scenario entry's ``params``,
PARAM_SETs through the command handler): the autothrottle regulates the complementary-
filtered airspeed with an integral term; with the defaults (Eq. 30 on the measured airspeed,
the paper's runs byte-identical) it chases the gusts onto idle a quarter of the time and the
mean error is 0.6-0.8 m/s. The 600 s figures are the benchmark's
(``benchmarks/bench_sky_targets.py``, README). With CZ x0.8, Cm x1.2, Cl x0.8, Cn x0.8 the
paper's altitude experiment ends within 1 m (asserted).
"""

from __future__ import annotations

import copy
import math
from pathlib import Path

import numpy as np
import pytest

from gcs_tools.flight.scenario import ScenarioError, load_scenario, parse_scenario
from gcs_tools.flight.simulate import COLUMNS, DISTURBED_COLUMNS, simulate, write_csv

ROOT = Path(__file__).resolve().parents[1]

TARGET_DURATION_S = 120.0
"""Flight time of each target run [s]: 600 s costs ~30 s of CPU per run, 90 s for three,
beyond the suite's budget; the 600 s figures are the benchmark's (README)."""
SEEDS = (1, 2, 3)
TURBULENCE_PARAMS = {"SPD_FILT_S": 5.0, "SPD_KI": 0.1}
"""Autopilot parameters of the turbulent hold (as ``benchmarks/scenarios/sky-hold-moderate.yaml``
sets them): airspeed complementary filter 5 s, speed-error integral gain 0.1 1/s^2."""

ELEVATOR_LIMIT_DEG, AILERON_LIMIT_DEG, RUDDER_LIMIT_DEG = 25.0, 21.5, 30.0


def hold_scenario(duration_s: float, disturbances: dict | None = None,
                  uncertainty: dict | None = None, name: str = "sky-hold",
                  params: dict | None = None, altitude_m: float | None = None) -> dict:
    """AUTOPILOT altitude/airspeed hold at the paper's trim, with the given sections, the
    autopilot ``params`` set first and an explicit altitude target (else the mode's entry
    holds where the climb stops)."""
    entry: dict = {"at_s": 0.0, "mode": "AUTOPILOT"}
    if params is not None:
        entry["params"] = params
    if altitude_m is not None:
        entry["altitude_m"] = altitude_m
    doc: dict = {"name": name, "aircraft": {"aero": "hifi", "xcg": 0.35},
                 "trim": {"altitude_m": 4500.0, "airspeed_mps": 175.0},
                 "duration_s": duration_s, "commands": [entry]}
    if disturbances is not None:
        doc["disturbances"] = disturbances
    if uncertainty is not None:
        doc["uncertainty"] = uncertainty
    return doc


def hold_figures(columns: dict[str, np.ndarray]) -> dict[str, float]:
    """The target figures of an altitude/airspeed hold at 4500 m / 175 m/s."""
    alt_err = columns["altitude_m"] - 4500.0
    return {
        "altitude_rms_m": float(np.sqrt(np.mean(alt_err**2))),
        "altitude_max_m": float(np.max(np.abs(alt_err))),
        "airspeed_mean_error_mps": float(np.mean(columns["airspeed_mps"]) - 175.0),
        "beta_max_deg": float(np.max(np.abs(columns["beta_deg"]))),
        "elevator_max_deg": float(np.max(np.abs(columns["elevator_deg"]))),
        "aileron_max_deg": float(np.max(np.abs(columns["aileron_deg"]))),
        "rudder_max_deg": float(np.max(np.abs(columns["rudder_deg"]))),
    }


def test_sections_are_validated_with_entry_and_field_named() -> None:
    doc = hold_scenario(1.0, {"wind": {"speed_mps": -1.0}, "turbulence": {"level": "mild"}},
                        {"CZ": 0.0})
    with pytest.raises(ScenarioError) as e:
        parse_scenario(doc, "s.yaml")
    text = str(e.value)
    assert "s.yaml: disturbances.wind.speed_mps:" in text
    assert "disturbances.turbulence.level:" in text
    assert "uncertainty.CZ:" in text
    with pytest.raises(ScenarioError, match=r"disturbances\.actuator_faults\[0\]"):
        parse_scenario(hold_scenario(1.0, {"actuator_faults": [
            {"surface": "elevator", "kind": "effectiveness"}]}))
    assert not parse_scenario(hold_scenario(1.0)).disturbed
    assert parse_scenario(hold_scenario(1.0, uncertainty={"Cm": 1.1})).disturbed


def _csv(doc: dict, path: Path) -> bytes:
    write_csv(simulate(parse_scenario(doc)), path)
    return path.read_bytes()


def test_real_turbulence_is_reproducible_from_the_seed(tmp_path: Path) -> None:
    sky = {"seed": 5, "wind": {"speed_mps": 20.0, "from_deg": 270.0},
           "turbulence": {"level": "moderate"}, "sensors": "realistic"}
    a = _csv(hold_scenario(8.0, sky), tmp_path / "a.csv")
    b = _csv(hold_scenario(8.0, sky), tmp_path / "b.csv")
    c = _csv(hold_scenario(8.0, {**sky, "seed": 6}), tmp_path / "c.csv")
    assert a == b
    assert a != c
    header = a.decode().splitlines()[0].split(",")
    assert header == list(COLUMNS + DISTURBED_COLUMNS)


def test_wind_columns_and_air_relative_airspeed() -> None:
    """A steady 20 m/s wind from the west on a northbound aircraft: the wind columns are
    the wind, airspeed is relative to the air, the ground speed and course the inertial
    ones (v_ground = v_air + wind)."""
    r = simulate(parse_scenario(hold_scenario(5.0, {"wind": {"speed_mps": 20.0,
                                                             "from_deg": 270.0}})))
    c = r.columns
    assert np.allclose(c["wind_n_mps"], 0.0, atol=1e-9)
    assert np.allclose(c["wind_e_mps"], 20.0)
    assert np.allclose(c["wind_d_mps"], 0.0, atol=1e-9)
    assert abs(c["airspeed_mps"][0] - 175.0) < 1e-6
    # heading north, blown east: ground speed sqrt(175^2 + 20^2), course atan(20/175)
    assert abs(c["ground_speed_mps"][0] - math.hypot(175.0, 20.0)) < 0.5
    assert abs(c["course_deg"][0] - math.degrees(math.atan2(20.0, 175.0))) < 0.5
    assert c["east_m"][-1] > 90.0  # 5 s of 20 m/s drift
    # the autopilot held the airspeed, not the (inertial) ground speed
    assert abs(float(np.mean(c["airspeed_mps"])) - 175.0) < 0.2


def test_autopilot_reads_airspeed_from_the_air_data() -> None:
    """With wind the decoded airspeed is the air-relative one (HIL_SENSOR pitot-static),
    not |v_b| of ODOMETRY (inertial); with still air it is |v_b| exactly."""
    from autopilot.mavlink.codec import PlantFrameDecoder
    from autopilot.nav import NavState
    from autopilot.protocol import PLANT_COMPID, PLANT_SYSID
    from sitl.environment import Environment, PlantEnvironment
    from sitl.plant import DEFAULT_PLANT_DT_S, Y_VT, PlantConfig, build_params, plant_outputs
    from sitl.sensors import plant_datagram
    from sitl.trim import TrimTarget, trim

    config = PlantConfig()
    params = build_params(config)
    tr = trim(TrimTarget(4500.0, 175.0), config, params)
    env = PlantEnvironment(Environment.model_validate(
        {"disturbances": {"wind": {"speed_mps": 20.0, "from_deg": 300.0}}}), params,
        DEFAULT_PLANT_DT_S, 0.01, config.geometry.span_m)
    x = env.initial_state(np.array(tr.state))
    u = np.array(tr.controls)
    datagram = env.datagram(0, x, u, 0, PLANT_SYSID, PLANT_COMPID)
    nav = next(e for e in PlantFrameDecoder().feed(datagram) if isinstance(e, NavState))
    true_airspeed = plant_outputs(x, env.inputs(u), params)[Y_VT]
    assert abs(nav.airspeed_mps - true_airspeed) < 1e-3
    assert abs(nav.airspeed_mps - float(np.linalg.norm(x[3:6]))) > 5.0
    still = np.array(tr.state)
    nav0 = next(e for e in PlantFrameDecoder().feed(plant_datagram(0, still, u, params, 0))
                if isinstance(e, NavState))
    v32 = still[3:6].astype(np.float32).astype(float)
    assert nav0.airspeed_mps == math.sqrt(float(v32 @ v32))


@pytest.fixture(scope="module")
def moderate_runs() -> list[dict[str, float]]:
    return [hold_figures(simulate(parse_scenario(hold_scenario(
        TARGET_DURATION_S, {"seed": seed, "turbulence": {"level": "moderate"}},
        params=TURBULENCE_PARAMS, altitude_m=4500.0))).columns)
        for seed in SEEDS]


@pytest.mark.parametrize("i", range(len(SEEDS)))
def test_targets_in_moderate_turbulence(moderate_runs, i: int) -> None:
    f = moderate_runs[i]
    assert f["altitude_rms_m"] <= 3.0, f
    assert f["altitude_max_m"] <= 10.0, f
    assert abs(f["airspeed_mean_error_mps"]) <= 0.5, f
    assert f["beta_max_deg"] <= 1.5, f
    assert f["elevator_max_deg"] < ELEVATOR_LIMIT_DEG - 1e-6, f
    assert f["aileron_max_deg"] < AILERON_LIMIT_DEG - 1e-6, f
    assert f["rudder_max_deg"] < RUDDER_LIMIT_DEG - 1e-6, f


def test_paper_altitude_experiment_with_model_error_ends_within_1_m() -> None:
    s = load_scenario(ROOT / "scenarios" / "paper-altitude.yaml")
    doc = copy.deepcopy(s.model_dump(by_alias=True, exclude_none=True))
    doc["uncertainty"] = {"CZ": 0.8, "Cm": 1.2, "Cl": 0.8, "Cn": 0.8}
    r = simulate(parse_scenario(doc))
    assert r.completed
    assert abs(r.columns["altitude_m"][-1] - 4000.0) <= 1.0


def _fly_mission_in_wind(items: tuple, wind: dict, duration_s: float) -> dict[str, list]:
    """The offline loop's pieces (plant + environment, the wire both ways, the core, THE
    command handler) with the mission runner in MISSION mode, as the autopilot's ground-station
    endpoint drives it (``autopilot.mavlink.gcs.missions``); positions and reached items."""
    from autopilot import commands as ac
    from autopilot.control.params import ControlParams
    from autopilot.core import AutopilotCore
    from autopilot.guidance import MissionRunner
    from autopilot.mavlink.codec import (
        PlantFrameDecoder,
        encode_actuator_controls,
        nav_time_usec,
    )
    from autopilot.nav import NavState
    from autopilot.protocol import PLANT_COMPID, PLANT_SYSID, CustomMode
    from sitl.environment import Environment, PlantEnvironment
    from sitl.link import ActuatorDecoder, ActuatorFrame
    from sitl.plant import DEFAULT_PLANT_DT_S, PlantConfig, build_params
    from sitl.trim import TrimTarget, trim

    config = PlantConfig()
    params = build_params(config)
    tr = trim(TrimTarget(4500.0, 175.0), config, params)
    env = PlantEnvironment(Environment.model_validate({"disturbances": {"wind": wind}}),
                           params, DEFAULT_PLANT_DT_S, 0.01, config.geometry.span_m)
    x, u = env.initial_state(np.array(tr.state)), np.array(tr.controls)
    nav_dec, act_dec = PlantFrameDecoder(), ActuatorDecoder()
    core = AutopilotCore(ControlParams())
    runner = MissionRunner()
    runner.load(items)
    out: dict[str, list] = {"reached": [], "north": [], "east": [], "xtrack": []}
    for k in range(int(duration_s * 100) + 1):
        nav = next(e for e in nav_dec.feed(env.datagram(k * 10_000, x, u, k & 0xFF,
                                                        PLANT_SYSID, PLANT_COMPID))
                   if isinstance(e, NavState))
        if k == 0:
            core.reset(nav)
            assert ac.handle(core, ac.SetMode(int(CustomMode.MISSION))).accepted
            runner.start()
        g = runner.step(nav, (0.0, 0.0), core.params)
        out["reached"].extend((seq, nav.time_s) for seq in g.reached)
        out["xtrack"].append((g.current, g.xtrack_m))
        out["north"].append(nav.north_m)
        out["east"].append(nav.east_m)
        assert ac.handle(core, ac.SetMissionTargets(g.roll_rad, g.altitude_m,
                                                    g.climb_rate_mps, g.airspeed_mps)).accepted
        cmd, _diag = core.step(nav)
        af = next(e for e in act_dec.feed(encode_actuator_controls(
            nav_time_usec(nav), cmd.elevator_rad, cmd.aileron_rad, cmd.rudder_rad,
            cmd.throttle, k & 0xFF)) if isinstance(e, ActuatorFrame))
        u = np.array([af.throttle, af.elevator_rad, af.aileron_rad, af.rudder_rad])
        x = env.advance(x, u, 2)
    return out


def test_mission_reaches_its_waypoints_in_a_20_mps_crosswind() -> None:
    """Two 10 km legs (north, then east) and a third back south-west, in a 20 m/s wind
    from the west (a crosswind on the first leg, a head wind on the second): every waypoint
    is reached, and the ground track holds the leg (the aircraft crabs into the wind)."""
    from autopilot.guidance import Waypoint

    items = (Waypoint(0, 10_000.0, 0.0, 4500.0, 500.0),
             Waypoint(1, 10_000.0, 10_000.0, 4500.0, 500.0),
             Waypoint(2, 0.0, 5_000.0, 4500.0, 500.0))
    r = _fly_mission_in_wind(items, {"speed_mps": 20.0, "from_deg": 270.0}, 260.0)
    assert [seq for seq, _t in r["reached"]] == [0, 1, 2], r["reached"]
    # steady on the first leg (after its first 20 s): the cross-track error stays small
    # although the air carries the aircraft east at 20 m/s
    t_first = r["reached"][0][1]
    xt = [abs(e) for i, (cur, e) in enumerate(r["xtrack"]) if cur == 0 and 20.0 <= i / 100
          <= t_first - 5.0]
    assert xt and max(xt) < 30.0, max(xt)


def test_scenario_params_are_validated_and_set_through_the_handler() -> None:
    """An entry's ``params`` are checked against the autopilot's table (name, range, whole
    numbers) before flying, then sent first, as PARAM_SETs through THE command handler."""
    for bad, why in (({"SPD_NOPE": 1.0}, "params.SPD_NOPE: unknown"),
                     ({"SPD_FILT_S": -1.0}, "params.SPD_FILT_S: -1 is outside"),
                     ({"PF_SUBSTEPS": 2.5}, "params.PF_SUBSTEPS: must be a whole number"),
                     ({}, "params: give at least one")):
        with pytest.raises(ScenarioError, match=r"commands\[0\]") as e:
            parse_scenario(hold_scenario(1.0, params=bad), "s.yaml")
        assert why in str(e.value)
    r = simulate(parse_scenario(hold_scenario(0.05, params=TURBULENCE_PARAMS)))
    assert [(a.command, a.result) for a in r.applied] == [
        ("SetParam(name='SPD_FILT_S', value=5.0)", "ACCEPTED"),
        (f"SetParam(name='SPD_KI', value={float(np.float32(0.1))!r})", "ACCEPTED"),
        ("SetMode(mode=3)", "ACCEPTED")]


def test_complementary_airspeed_filter() -> None:
    """The filter follows what the accelerometer sees at once and the air data only with its
    time constant (a gust is not an acceleration of the aircraft); the along-path
    acceleration of steady level flight is zero."""
    from autopilot.control.outer import airspeed_filter_step, along_path_acceleration

    dt, tau, g = 0.01, 5.0, 9.80665
    theta = alpha = 0.04
    assert abs(along_path_acceleration(alpha, 0.0, 0.0, theta, g * math.sin(theta), 0.0,
                                       -g * math.cos(theta), g)) < 1e-12
    # a true acceleration of 2 m/s^2, seen by both sensors: tracked exactly
    v_hat = v_meas = 175.0
    for _ in range(500):
        v_meas += 2.0 * dt
        v_hat = airspeed_filter_step(v_hat, v_meas - 2.0 * dt, 2.0, dt, tau)
    assert v_hat == pytest.approx(v_meas, abs=1e-9)
    # a 3 m/s head-wind gust step, no acceleration: after tau only 1 - 1/e of it
    v_hat = 175.0
    for _ in range(int(tau / dt)):
        v_hat = airspeed_filter_step(v_hat, 178.0, 0.0, dt, tau)
    assert v_hat - 175.0 == pytest.approx(3.0 * (1.0 - math.exp(-1.0)), rel=1e-9)
