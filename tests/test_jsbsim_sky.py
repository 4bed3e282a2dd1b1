"""The sky, sensors, actuator faults and model error on JSBSim's F-16 (issue 15).

Our ``Sky``'s wind is JSBSim's wind (``atmosphere/wind-*-fps``), its angular gusts are
subtracted from the rates JSBSim's aerodynamics reads, the sensor frame goes through our
plant's sensor channel, faults act on the derived FCS and ``uncertainty:`` is written into
the derived aircraft (``sitl.jsbsim.model_error``). Every figure asserted is simulation
physics or bytes; no wall clock.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from autopilot.mavlink.codec import PlantFrameDecoder
from autopilot.nav import NavState
from autopilot.protocol import PLANT_COMPID, PLANT_SYSID
from sitl import plant as pl
from sitl.environment import PlantEnvironment, parse_environment
from sitl.eom import dcm_nb
from sitl.jsbsim.environment import JsbsimEnvironment, jsbsim_values
from sitl.jsbsim.model_error import AERO_RATE_PROPERTY, XCG_REFERENCE, AircraftError
from sitl.jsbsim.plant import JsbsimConfig, JsbsimPlant
from sitl.trim import TrimTarget
from sitl.units import FT_TO_M

ALT_M, VT_MPS = 4500.0, 175.0
PERIOD_S = 0.01


@pytest.fixture(scope="module")
def params() -> np.ndarray:
    return pl.build_params()


@pytest.fixture(scope="module")
def nominal(params) -> JsbsimEnvironment:
    return JsbsimEnvironment(TrimTarget(ALT_M, VT_MPS), params)


def _env(params: np.ndarray, doc: dict[str, Any]) -> JsbsimEnvironment:
    return JsbsimEnvironment(TrimTarget(ALT_M, VT_MPS), params,
                             environment=parse_environment(doc))


def _fly(env: JsbsimEnvironment, seconds: float, controls=None) -> list[np.ndarray]:
    """States at every control period, the trim controls held (or ``controls(t)``)."""
    x = env.initial_state(env.trim.state)
    xs = [x]
    for k in range(round(seconds / PERIOD_S)):
        u = env.trim.controls if controls is None else controls(k * PERIOD_S)
        x = env.advance(x, np.asarray(u, dtype=float), 2)
        xs.append(x)
    return xs


def _ned(x: np.ndarray) -> np.ndarray:
    return np.array(dcm_nb(*(x[6:10] / np.linalg.norm(x[6:10])))).reshape(3, 3) @ x[3:6]


def test_steady_wind_is_jsbsims_wind_and_the_aircraft_drifts_with_it(params, nominal) -> None:
    wind = {"speed_mps": 20.0, "from_deg": 270.0, "vertical_mps": 2.0}  # blows east, up
    env = _env(params, {"disturbances": {"wind": wind}})
    f = env.plant.fdm
    still = JsbsimEnvironment(TrimTarget(ALT_M, VT_MPS), params)
    xs, xs0 = _fly(env, 5.0), _fly(still, 5.0)
    w_n = env.wind_ned_mps
    assert w_n == pytest.approx([0.0, 20.0, -2.0], abs=1e-12)
    # JSBSim's wind is the air mass velocity, NED, ft/s
    for axis, w in zip(("north", "east", "down"), w_n, strict=True):
        assert float(f[f"atmosphere/total-wind-{axis}-fps"]) * FT_TO_M == pytest.approx(
            w, abs=1e-12)
    x = xs[-1]
    u = np.asarray(env.trim.controls, dtype=float)
    y = env.outputs(x, u)
    # air-relative speed, alpha and beta: JSBSim's own equal ours from (x, wind)
    assert float(f["velocities/vt-fps"]) * FT_TO_M == pytest.approx(y[pl.Y_VT], rel=1e-12)
    assert float(f["aero/alpha-rad"]) == pytest.approx(y[pl.Y_ALPHA], abs=1e-9)
    assert float(f["aero/beta-rad"]) == pytest.approx(y[pl.Y_BETA], abs=1e-9)
    # ground velocity = air velocity + wind; the airspeed is the still-air flight's
    air_n = _ned(x) - w_n
    assert float(np.linalg.norm(air_n)) == pytest.approx(y[pl.Y_VT], rel=1e-12)
    y0 = still.outputs(xs0[-1], u)
    assert y[pl.Y_VT] == pytest.approx(y0[pl.Y_VT], abs=0.02)
    assert float(f["velocities/vg-fps"]) * FT_TO_M == pytest.approx(
        math.hypot(*_ned(x)[:2]), rel=1e-9)
    # drift over 5 s: 100 m east, 10 m up, relative to the same flight in still air
    assert x[1] - xs0[-1][1] == pytest.approx(100.0, abs=0.2)
    assert -x[2] + xs0[-1][2] == pytest.approx(10.0, abs=0.2)
    assert x[0] - xs0[-1][0] == pytest.approx(0.0, abs=0.2)
    # started in the air, not hit by it: no transient at t = 0
    assert abs(xs[1][10]) < 1e-4 and abs(y[pl.Y_BETA]) < 1e-3


def test_turbulence_moves_jsbsims_alpha_and_beta_by_the_dryden_gusts(params) -> None:
    sigma, length = 3.0, 50.0
    doc = {"disturbances": {"seed": 7, "turbulence": {"sigma_mps": sigma,
                                                      "length_m": length}}}
    env = _env(params, doc)
    f = env.plant.fdm
    x = env.initial_state(env.trim.state)
    u = np.asarray(env.trim.controls, dtype=float)
    gust_b, dbeta, dalpha, vts = [], [], [], []
    for _ in range(round(15.0 / PERIOD_S)):
        x = env.advance(x, u, 2)
        c_bn = np.array(dcm_nb(*(x[6:10] / np.linalg.norm(x[6:10])))).reshape(3, 3).T
        g = c_bn @ env.wind_ned_mps  # the gust in body axes (no steady wind)
        v = x[3:6]  # ground-relative: the angles without the gust
        gust_b.append(g)
        vts.append(float(f["velocities/vt-fps"]) * FT_TO_M)
        dalpha.append(float(f["aero/alpha-rad"]) - math.atan2(v[2], v[0]))
        dbeta.append(float(f["aero/beta-rad"]) - math.asin(v[1] / np.linalg.norm(v)))
        rates = env.air.gust_rates_rps
        for i, axis in enumerate("pqr"):  # the aerodynamics reads the rates minus ours
            assert float(f[AERO_RATE_PROPERTY[axis]]) == pytest.approx(
                float(f[f"velocities/{axis}-aero-rad_sec"]) - rates[i], abs=1e-15)
    gust = np.array(gust_b)
    vt = float(np.mean(vts))
    # the gusts fed in have the Dryden sigma (one 15 s record: 52 scale lengths)
    for i in range(3):
        assert gust[:, i].std() == pytest.approx(sigma, rel=0.3), i
    # and JSBSim's angles move by them: beta ~ -v_g/V, alpha ~ -w_g/V (air-relative)
    assert np.std(dbeta) == pytest.approx(gust[:, 1].std() / vt, rel=0.05)
    assert np.std(dalpha) == pytest.approx(gust[:, 2].std() / vt, rel=0.05)
    assert np.corrcoef(dbeta, gust[:, 1])[0, 1] < -0.99
    assert np.corrcoef(dalpha, gust[:, 2])[0, 1] < -0.99
    # bit-reproducible from the seed; another seed is another flight
    again = _fly(_env(params, doc), 0.5)
    other = _fly(_env(params, {"disturbances": {**doc["disturbances"], "seed": 8}}), 0.5)
    first = _fly(_env(params, doc), 0.5)
    assert all(np.array_equal(a, b) for a, b in zip(again, first, strict=True))
    assert not np.array_equal(again[-1], other[-1])


def test_an_angular_gust_is_a_body_rate_the_aerodynamics_does_not_see(nominal) -> None:
    plant: JsbsimPlant = nominal.plant
    f = plant.fdm
    x, u = nominal.trim.state.copy(), np.asarray(nominal.trim.controls, dtype=float)
    moments = ("moments/l-aero-lbsft", "moments/m-aero-lbsft", "moments/n-aero-lbsft")
    try:
        plant.set_air(np.zeros(3), np.array([0.05, 0.02, -0.03]))
        plant.set_initial(x, u)
        with_gust = [float(f[m]) for m in moments]
        plant.set_air(np.zeros(3), np.zeros(3))
        xr = x.copy()
        xr[10:13] = [-0.05, -0.02, 0.03]
        plant.set_initial(xr, u)
        rotating = [float(f[m]) for m in moments]
    finally:
        plant.set_air(np.zeros(3), np.zeros(3))
        plant.set_initial(nominal.trim.state, u)
    assert with_gust == pytest.approx(rotating, rel=1e-9, abs=1e-6)
    assert abs(with_gust[0]) > 1000.0  # roll damping of 0.05 rad/s: a real moment [lbf ft]


def test_sensor_frame_goes_through_our_plants_sensor_channel(params) -> None:
    doc = {"disturbances": {"seed": 5, "delay_s": 0.02,
                            "sensors": {"gyro": {"bias": 0.01, "noise": 0.001}}}}
    env = _env(params, doc)
    ours = PlantEnvironment(parse_environment(doc), params, 0.005, PERIOD_S, 9.144)
    decoder = PlantFrameDecoder()
    x = env.initial_state(env.trim.state)
    u = np.asarray(env.trim.controls, dtype=float)
    truth, navs = [], []
    for k in range(8):
        data = env.datagram(k * 10_000, x, u, k, PLANT_SYSID, PLANT_COMPID)
        # identical code: our plant's channel, the same seed, the same true values
        assert data == ours.publish(k * 10_000, jsbsim_values(x, env.inputs(u), params), k,
                                    PLANT_SYSID, PLANT_COMPID)
        (nav,) = [e for e in decoder.feed(data) if isinstance(e, NavState)]
        truth.append(x[10:13].copy())
        navs.append(nav)
        x = env.advance(x, u + np.array([0.0, 0.002 * k, 0.0, 0.0]), 2)
    for k in range(2, 8):  # two periods late, with the gyro bias and its noise
        assert navs[k].p_rps == pytest.approx(truth[k - 2][0] + 0.01, abs=0.005)
        assert navs[k].q_rps == pytest.approx(truth[k - 2][1] + 0.01, abs=0.005)
        assert navs[k].time_s == pytest.approx(k * PERIOD_S)


def test_actuator_faults_act_between_our_command_and_jsbsims_surfaces(params) -> None:
    faults = [{"surface": "elevator", "kind": "stuck", "start_s": 0.5},
              {"surface": "aileron", "kind": "effectiveness", "scale": 0.5},
              {"surface": "rudder", "kind": "stuck", "position_deg": 4.0, "start_s": 0.2}]
    env = _env(params, {"disturbances": {"actuator_faults": faults}})
    f = env.plant.fdm
    u0 = np.asarray(env.trim.controls, dtype=float)

    def controls(t: float) -> np.ndarray:
        return u0 + np.array([0.0, 0.03 if t < 1.0 else -0.03, 0.01, -0.05])

    xs = _fly(env, 2.0, controls)
    frozen = xs[50][14]
    assert frozen != xs[0][14] and all(x[14] == frozen for x in xs[50:])  # elevator
    assert xs[-1][16] == pytest.approx(math.radians(4.0), abs=1e-6)  # rudder runaway
    # the aileron moves as commanded, the tables see half of it (JSBSim's sign)
    assert xs[-1][15] == pytest.approx(u0[2] + 0.01, abs=1e-4)
    assert float(f["fcs/aileron-pos-rad"]) == pytest.approx(-0.5 * xs[-1][15], rel=1e-12)

    env = _env(params, {"disturbances": {"actuator_faults": [
        {"surface": "rudder", "kind": "rate_limit", "rate_deg_s": 10.0},
        {"surface": "aileron", "kind": "bandwidth", "bandwidth_rps": 5.0}]}})
    xs = _fly(env, 0.5, lambda t: u0 + np.array([0.0, 0.0, 0.05, 0.1]))
    rudder = np.array([x[16] for x in xs])
    assert np.max(np.abs(np.diff(rudder))) <= math.radians(10.0) * PERIOD_S * (1 + 1e-9)
    # 5 rad/s lag: 1 - exp(-5 x 0.2) = 63 % of the step after 0.2 s (20.2 1/s: 98 %)
    step = xs[20][15] - u0[2]
    assert step / 0.05 == pytest.approx(1.0 - math.exp(-1.0), abs=0.03)


def _pitch_moment_about_rp(plant: JsbsimPlant) -> float:
    """Sum of the PITCH axis functions [lbf ft]: JSBSim's moment about its reference."""
    import xml.etree.ElementTree as ET

    from sitl.jsbsim.aircraft import source_aircraft

    root = ET.parse(source_aircraft()).getroot()
    (axis,) = [a for a in root.iter("axis") if a.get("name") == "PITCH"]
    return sum(float(plant.fdm[str(fn.get("name"))]) for fn in axis.findall("function"))


def test_cm_error_moves_the_trim_elevator_as_jsbsims_moment_balance_predicts(
        params, nominal) -> None:
    k = 1.2
    erroneous = _env(params, {"uncertainty": {"Cm": k}})
    plant = nominal.plant
    x0, u0 = nominal.trim.state.copy(), np.asarray(nominal.trim.controls, dtype=float)
    try:
        plant.set_initial(x0, u0)
        m0 = _pitch_moment_about_rp(plant)
        du = np.array([0.0, 1e-4, 0.0, 0.0])
        plant.set_initial(x0, u0 + du)
        dm_de = (_pitch_moment_about_rp(plant) - m0) / 1e-4
    finally:
        plant.set_initial(x0, u0)
    # k M_rp(de') + M_cg-transfer = 0 with M_rp(de0) = -M_cg-transfer: to first order
    predicted = -(k - 1.0) * m0 / (k * dm_de)
    change = erroneous.trim.controls[1] - u0[1]
    assert abs(predicted) > math.radians(0.02)  # the CG is 0.018 c_bar ahead of the reference
    assert change == pytest.approx(predicted, rel=0.15)
    assert erroneous.trim.alpha_rad == pytest.approx(nominal.trim.alpha_rad, abs=math.radians(0.02))
    # the erroneous moment is the one the trim balanced
    erroneous.plant.set_initial(erroneous.trim.state, erroneous.trim.controls)
    assert abs(float(erroneous.plant.fdm["accelerations/qdot-rad_sec2"])) < 1e-5

    offset = _env(params, {"uncertainty": {"Cm_offset": 0.005}})
    qsc = (float(plant.fdm["aero/qbar-psf"]) * float(plant.fdm["metrics/Sw-sqft"])
           * float(plant.fdm["metrics/cbarw-ft"]))
    assert offset.trim.controls[1] - u0[1] == pytest.approx(-0.005 * qsc / dm_de, rel=0.15)


def test_force_factors_mass_cg_inertia_and_thrust_in_the_derived_aircraft(nominal) -> None:
    def loaded(error: AircraftError) -> JsbsimPlant:
        p = JsbsimPlant(JsbsimConfig(error=error))
        x = nominal.trim.state.copy()
        x[4] = 0.03 * x[3]  # some sideslip, so that every wind-axis force is in play
        p.set_initial(x, nominal.trim.controls)
        return p

    base = loaded(AircraftError())
    forces = [f"forces/fb{a}-aero-lbs" for a in "xyz"]
    f0 = np.array([float(base.fdm[n]) for n in forces])
    err = AircraftError(aero=pl.ModelError(cx=1.1, cy=0.8, cz=0.9, thrust=1.1))
    p = loaded(err)
    assert np.array([float(p.fdm[n]) for n in forces]) == pytest.approx(
        f0 * np.array([1.1, 0.8, 0.9]), rel=1e-9)
    thrust = float(p.fdm["propulsion/engine/thrust-lbs"])
    assert float(p.fdm["forces/fbx-external-lbs"]) == pytest.approx(0.1 * thrust, rel=1e-9)
    m = loaded(AircraftError(mass=1.1, xcg=0.38, inertia=1.2))
    assert float(m.fdm["inertia/weight-lbs"]) == pytest.approx(
        1.1 * float(base.fdm["inertia/weight-lbs"]), rel=1e-12)
    chord_in = float(base.fdm["metrics/cbarw-ft"]) * 12.0
    assert float(m.fdm["inertia/cg-x-in"]) - float(base.fdm["inertia/cg-x-in"]) == (
        pytest.approx((0.38 - XCG_REFERENCE) * chord_in, rel=1e-9))
    for axis in ("ixx", "iyy", "izz", "ixz"):
        name = f"inertia/{axis}-slugs_ft2"
        assert float(m.fdm[name]) == pytest.approx(1.2 * float(base.fdm[name]), rel=1e-9)


def test_jsbsim_scenario_with_a_sky_is_reproducible_and_offline_equals_udp(
        tmp_path: Path, capsys) -> None:
    from tests.launch_checks import check_launch_identity, write_record

    doc = {
        "name": "jsbsim-sky", "duration_s": 2.0,
        "aircraft": {"plant": "jsbsim"}, "trim": {"altitude_m": ALT_M, "airspeed_mps": VT_MPS},
        "commands": [{"at_s": 0.0, "mode": "ATTITUDE"},
                     {"at_s": 0.5, "alpha_delta_deg": 1.0, "roll_deg": 10.0}],
        "disturbances": {"seed": 3, "wind": {"speed_mps": 10.0, "from_deg": 30.0},
                         "turbulence": {"level": "moderate"}, "sensors": "realistic",
                         "actuator_faults": [{"surface": "rudder", "kind": "rate_limit",
                                              "rate_deg_s": 30.0, "start_s": 1.0}]},
        "uncertainty": {"Cm": 1.1, "Cl": 0.9, "mass": 1.05},
    }
    runs = []
    for name in ("a", "b"):
        runs.append((write_record(doc, tmp_path / name) / "timeseries.csv").read_bytes())
    assert runs[0] == runs[1]
    check_launch_identity(doc, tmp_path, capsys, speeds=("max",), offline=tmp_path / "a")
