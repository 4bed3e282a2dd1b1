"""The plant side of the sky: air-relative aerodynamics, model error, faults, environment file.

Physics facts on simulation time only: zero wind is bit-identical to no wind, a steady wind
moves the air-relative velocity by exactly C_bn w, a trimmed aircraft in a steady wind is the
still-air flight translated by the wind (Galilean invariance over a flat earth), an updraft
changes alpha by atan(w/V), and each model-error factor changes the coefficient it names.
"""

from __future__ import annotations

import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from sitl import plant as pl
from sitl.environment import (
    Environment,
    EnvironmentConfigError,
    PlantEnvironment,
    Uncertainty,
    parse_environment,
)
from sitl.eom import dcm_nb, quat_from_euler
from sitl.sensors import datagram_from_values, frame_values, plant_datagram
from sitl.sky.wind import SteadyWind, shear_factor, wind_ned
from sitl.trim import TrimTarget, trim

DT = pl.DEFAULT_PLANT_DT_S
PERIOD_S = 0.01


@pytest.fixture(scope="module")
def trimmed() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    params = pl.build_params(pl.PlantConfig())
    r = trim(TrimTarget(4500.0, 175.0), params=params)
    return params, r.state.copy(), np.asarray(r.controls, dtype=float).copy()


def _extended(u: np.ndarray, wind_n: tuple[float, float, float] = (0.0, 0.0, 0.0),
              rates: tuple[float, float, float] = (0.0, 0.0, 0.0)) -> np.ndarray:
    return np.concatenate([u, wind_n, rates])


def _env(data: dict, params: np.ndarray) -> PlantEnvironment:
    return PlantEnvironment(parse_environment(data), params, DT, PERIOD_S,
                            pl.Geometry().span_m)


# -- wind in the plant -----------------------------------------------------------------------


def test_zero_wind_is_bit_identical_to_no_wind(trimmed):
    params, x, u = trimmed
    x = x.copy()
    x[11] += 0.01  # off trim: every table really interpolated
    u11 = _extended(u)
    assert np.array_equal(pl.plant_xdot(0.0, x, u11, params), pl.plant_xdot(0.0, x, u, params))
    assert np.array_equal(pl.plant_outputs(x, u11, params), pl.plant_outputs(x, u, params))
    assert np.array_equal(pl.plant_advance(x, u11, DT, 400, params),
                          pl.plant_advance(x, u, DT, 400, params))
    assert (datagram_from_values(10_000, frame_values(x, u11, params), 7)
            == plant_datagram(10_000, x, u, params, 7))


def test_nominal_environment_is_inactive(trimmed):
    params, _, _ = trimmed
    env = PlantEnvironment(Environment(), params, DT, PERIOD_S, 9.144)
    assert not env.active and env.sky is None and env.sensors is None
    assert Uncertainty().plant_config(pl.PlantConfig()) == pl.PlantConfig()


def test_steady_wind_shifts_the_air_relative_velocity_exactly(trimmed):
    params, x, u = trimmed
    x = x.copy()
    x[6:10] = quat_from_euler(0.1, 0.05, 0.7)
    wind = (12.0, -7.0, 3.0)
    y = pl.plant_outputs(x, _extended(u, wind), params)
    c_nb = np.array(dcm_nb(*x[6:10])).reshape(3, 3)
    ua, va, wa = x[3:6] - c_nb.T @ np.array(wind)
    vt = math.sqrt(ua * ua + va * va + wa * wa)
    assert y[pl.Y_VT] == pytest.approx(vt, rel=1e-14)
    assert y[pl.Y_ALPHA] == pytest.approx(math.atan2(wa, ua), rel=1e-13)
    assert y[pl.Y_BETA] == pytest.approx(math.asin(va / vt), rel=1e-13)
    # the climb rate and the navigation stay inertial
    y0 = pl.plant_outputs(x, u, params)
    assert y[pl.Y_CLIMB] == y0[pl.Y_CLIMB]
    assert np.array_equal(pl.plant_xdot(0.0, x, _extended(u, wind), params)[0:3],
                          pl.plant_xdot(0.0, x, u, params)[0:3])


def test_updraft_changes_alpha_by_atan_w_over_v(trimmed):
    params, x, u = trimmed
    x = x.copy()
    x[6:10] = (1.0, 0.0, 0.0, 0.0)
    x[3:6] = (175.0, 0.0, 0.0)
    updraft = 5.0
    env_wind = wind_ned(SteadyWind(vertical_mps=updraft), 4500.0)
    y = pl.plant_outputs(x, _extended(u, tuple(env_wind)), params)
    assert y[pl.Y_ALPHA] == pytest.approx(math.atan(updraft / 175.0), rel=1e-14)


def test_angular_gusts_subtract_from_the_body_rates(trimmed):
    params, x, u = trimmed
    x = x.copy()
    x[10:13] = (0.05, 0.02, -0.01)
    gust = (0.01, -0.03, 0.02)
    y = pl.plant_outputs(x, _extended(u, rates=gust), params)
    x_rel = x.copy()
    x_rel[10:13] = x[10:13] - np.array(gust)
    y_rel = pl.plant_outputs(x_rel, u, params)
    for i in (pl.Y_CX, pl.Y_CY, pl.Y_CZ, pl.Y_CL, pl.Y_CM, pl.Y_CN):
        assert y[i] == y_rel[i]


def test_trim_in_steady_wind_holds_airspeed_and_ground_speed_differs_by_the_wind(trimmed):
    params, x, u = trimmed
    env = _env({"disturbances": {"wind": {"speed_mps": 20.0, "from_deg": 90.0}}}, params)
    assert env.active
    xw = env.initial_state(x)
    n = int(20.0 / PERIOD_S)
    still = x.copy()
    for _ in range(n):
        xw = env.advance(xw, u, 2)
        still = pl.plant_advance(still, u, DT, 2, params)
    yw = pl.plant_outputs(xw, env.inputs(u), params)
    ys = pl.plant_outputs(still, u, params)
    assert yw[pl.Y_VT] == pytest.approx(ys[pl.Y_VT], abs=1e-6)
    assert yw[pl.Y_VT] == pytest.approx(175.0, abs=0.05)
    assert yw[pl.Y_ALT] == pytest.approx(ys[pl.Y_ALT], abs=1e-5)

    def v_ned(xx):
        return np.array(dcm_nb(*(xx[6:10] / np.linalg.norm(xx[6:10])))).reshape(3, 3) @ xx[3:6]

    # a wind from the east moves the air (and the aircraft with it) west
    assert np.allclose(v_ned(xw) - v_ned(still), (0.0, -20.0, 0.0), atol=1e-6)
    assert xw[1] == pytest.approx(still[1] - 20.0 * 20.0, abs=1e-3)


def test_turbulent_flight_starts_in_the_air_of_its_first_step(trimmed):
    """The trim is flown in the first step's air (steady wind + the turbulence's stationary
    first sample): alpha, beta and airspeed at t = 0 are the trim's, no gust step hits the
    aircraft; the inertial velocity carries the air's, and the first step holds that air."""
    params, x, u = trimmed
    env = _env({"disturbances": {"seed": 3, "wind": {"speed_mps": 10.0, "from_deg": 45.0},
                                 "turbulence": {"level": "moderate"}}}, params)
    x0 = env.initial_state(x)
    w0 = env.wind_ned_mps
    assert np.linalg.norm(w0 - wind_ned(SteadyWind(10.0, 45.0), 4500.0)) > 0.5  # turbulence
    y0 = pl.plant_outputs(x0, env.inputs(u), params)
    ys = pl.plant_outputs(x, u, params)
    for i in (pl.Y_ALPHA, pl.Y_BETA, pl.Y_VT):
        assert y0[i] == pytest.approx(ys[i], abs=1e-9)
    c_nb = np.array(dcm_nb(*(x[6:10] / np.linalg.norm(x[6:10])))).reshape(3, 3)
    assert np.allclose(c_nb @ (x0[3:6] - x[3:6]), w0, atol=1e-9)
    env.advance(x0, u, 1)
    assert np.array_equal(env.wind_ned_mps, w0)  # held over the first step, not redrawn
    env.advance(x0, u, 1)
    assert not np.array_equal(env.wind_ned_mps, w0)


def test_shear_profiles():
    w = SteadyWind(speed_mps=10.0, shear="power")
    assert shear_factor(w, 6.096) == pytest.approx(1.0)
    assert shear_factor(w, 6.096 * 2**7) == pytest.approx(2.0)
    log = SteadyWind(speed_mps=10.0, shear="log")
    assert shear_factor(log, 6.096 * 10.0) == pytest.approx(
        math.log(60.96 / 0.6096) / math.log(6.096 / 0.6096))
    assert np.allclose(wind_ned(SteadyWind(speed_mps=10.0, from_deg=0.0), 100.0),
                       (-10.0, 0.0, 0.0))


# -- model error ------------------------------------------------------------------------------

COEFFS = {"cx": pl.Y_CX, "cy": pl.Y_CY, "cz": pl.Y_CZ, "cl": pl.Y_CL, "cm": pl.Y_CM,
          "cn": pl.Y_CN}


@pytest.mark.parametrize("name", sorted(COEFFS))
def test_each_coefficient_factor_changes_only_its_coefficient(trimmed, name):
    params, x, u = trimmed
    x = x.copy()
    x[4] += 3.0  # some sideslip so CY, Cl, Cn are not zero
    x[10:13] += (0.02, 0.01, 0.01)
    nominal = pl.plant_outputs(x, u, params)
    err = pl.PlantConfig(model_error=pl.ModelError(**{name: 1.3}))
    y = pl.plant_outputs(x, u, pl.build_params(err))
    for other, i in COEFFS.items():
        expected = 1.3 * nominal[i] if other == name else nominal[i]
        assert y[i] == pytest.approx(expected, rel=1e-15, abs=0.0), other
    assert y[pl.Y_THRUST] == nominal[pl.Y_THRUST]


def test_offsets_and_thrust_factor(trimmed):
    params, x, u = trimmed
    nominal = pl.plant_outputs(x, u, params)
    y = pl.plant_outputs(x, u, pl.build_params(pl.PlantConfig(model_error=pl.ModelError(
        cm_offset=0.01, cn_offset=-0.002, thrust=0.9))))
    assert y[pl.Y_CM] == pytest.approx(nominal[pl.Y_CM] + 0.01, abs=1e-15)
    assert y[pl.Y_CN] == pytest.approx(nominal[pl.Y_CN] - 0.002, abs=1e-15)
    assert y[pl.Y_THRUST] == pytest.approx(0.9 * nominal[pl.Y_THRUST], rel=1e-15)
    assert y[pl.Y_CX] == nominal[pl.Y_CX]


@pytest.mark.parametrize("surface,index", [("elevator", 14), ("aileron", 15), ("rudder", 16)])
def test_surface_effectiveness_scales_the_deflection_the_tables_see(trimmed, surface, index):
    params, x, u = trimmed
    x = x.copy()
    x[index] = 0.1
    scaled = x.copy()
    scaled[index] = 0.1 * 0.6
    y = pl.plant_outputs(x, u, pl.build_params(pl.PlantConfig(
        model_error=pl.ModelError(**{surface: 0.6}))))
    y_ref = pl.plant_outputs(scaled, u, params)
    for i in COEFFS.values():  # equal but for the order of two roundings
        assert y[i] == pytest.approx(y_ref[i], rel=1e-12, abs=1e-15)


def test_unit_factors_are_bit_identical(trimmed):
    params, x, u = trimmed
    p1 = pl.build_params(Uncertainty(CX=1.0, Cm_offset=0.0).plant_config(pl.PlantConfig()))
    assert np.array_equal(p1, params)


def test_mass_inertia_and_xcg_uncertainty():
    cfg = Uncertainty(mass=1.1, inertia=0.9, xcg=0.3).plant_config(pl.PlantConfig())
    base = pl.PlantConfig().mass
    assert cfg.mass.mass_kg == pytest.approx(1.1 * base.mass_kg)
    assert cfg.mass.jy_kg_m2 == pytest.approx(0.9 * base.jy_kg_m2)
    assert cfg.mass.x_cg == 0.3


@pytest.mark.parametrize("data,where", [
    ({"uncertainty": {"Cm": -1.0}}, "uncertainty.Cm"),
    ({"uncertainty": {"mass": float("nan")}}, "uncertainty.mass"),
    ({"uncertainty": {"elevator": 0.0}}, "uncertainty.elevator"),
    ({"uncertainty": {"Cq": 1.0}}, "uncertainty.Cq"),
    ({"disturbances": {"wind": {"speed_mps": -3.0}}}, "disturbances.wind.speed_mps"),
    ({"disturbances": {"turbulence": {"level": "moderate", "sigma_mps": 2.0}}},
     "disturbances.turbulence"),
    ({"disturbances": {"turbulence": {"level": "extreme"}}}, "disturbances.turbulence.level"),
    ({"disturbances": {"actuator_faults": [{"surface": "elevator", "kind": "effectiveness"}]}},
     "disturbances.actuator_faults[0]"),
    ({"disturbances": {"gusts": [{"axis": "x", "amplitude_mps": 1, "length_m": 100,
                                  "start_s": 0}]}}, "disturbances.gusts[0].axis"),
    ({"disturbances": {"sensors": {"gyro": {"noise": -1.0}}}},
     "disturbances.sensors.SensorsSpec.gyro.noise"),
])
def test_validation_errors_name_the_key(data, where):
    with pytest.raises(EnvironmentConfigError, match=r"environment: " + where.replace(
            ".", r"\.").replace("[", r"\[").replace("]", r"\]")):
        parse_environment(data)


def test_delay_must_be_whole_control_periods(trimmed):
    with pytest.raises(EnvironmentConfigError, match="disturbances.delay_s"):
        _env({"disturbances": {"delay_s": 0.015}}, trimmed[0])


# -- actuator faults ----------------------------------------------------------------------------


def _fly(env: PlantEnvironment, x: np.ndarray, u_of_t, seconds: float) -> list[np.ndarray]:
    xs = []
    for k in range(round(seconds / PERIOD_S)):
        x = env.advance(x, u_of_t(k * PERIOD_S), 2)
        xs.append(x)
    return xs


def test_stuck_surface_freezes_and_hardover_goes_to_its_position(trimmed):
    params, x, u = trimmed

    def doublet(t):
        v = u.copy()
        v[1] = u[1] + (0.05 if t < 1.0 else -0.05)
        return v

    env = _env({"disturbances": {"actuator_faults": [
        {"surface": "elevator", "kind": "stuck", "start_s": 0.5}]}}, params)
    xs = _fly(env, x.copy(), doublet, 2.0)
    frozen = xs[50][14]
    assert all(s[14] == frozen for s in xs[50:])
    assert frozen != x[14]
    assert np.array_equal(params, pl.build_params(pl.PlantConfig()))  # caller's untouched

    env = _env({"disturbances": {"actuator_faults": [
        {"surface": "aileron", "kind": "stuck", "position_deg": 5.0, "start_s": 0.2}]}}, params)
    xs = _fly(env, x.copy(), lambda t: u, 1.5)
    assert xs[-1][15] == pytest.approx(math.radians(5.0), abs=1e-9)


def test_loss_of_effectiveness_rate_limit_and_bandwidth(trimmed):
    params, x, u = trimmed
    env = _env({"disturbances": {"actuator_faults": [
        {"surface": "rudder", "kind": "effectiveness", "scale": 0.5},
        {"surface": "elevator", "kind": "rate_limit", "rate_deg_s": 10.0},
        {"surface": "aileron", "kind": "bandwidth", "bandwidth_rps": 5.0}]}}, params)
    step = u.copy()
    step[1] += math.radians(5.0)
    step[2] += math.radians(0.001)
    xs = _fly(env, x.copy(), lambda t: step, 0.2)
    # elevator at 10 deg/s for 0.2 s: 2 deg, not the 5 deg the 60 deg/s actuator reaches
    assert xs[-1][14] - x[14] == pytest.approx(math.radians(2.0), rel=1e-9)
    # aileron lag at 5 1/s: 1 - exp(-1) of the step after 0.2 s (RK4 of a linear lag)
    assert (xs[-1][15] - x[15]) / math.radians(0.001) == pytest.approx(1 - math.exp(-1.0),
                                                                      rel=1e-6)
    xr = x.copy()
    xr[16] = 0.1
    half = xr.copy()
    half[16] = 0.05
    y = pl.plant_outputs(xr, u, env.params)
    assert y[pl.Y_CN] == pytest.approx(pl.plant_outputs(half, u, params)[pl.Y_CN], rel=1e-12)


# -- sensors ---------------------------------------------------------------------------------


def _channel(data: dict, seed: int = 0):
    env = _env({"disturbances": {"seed": seed, **data}}, pl.build_params(pl.PlantConfig()))
    assert env.sensors is not None
    return env.sensors


def test_sensor_noise_bias_and_random_walk_statistics():
    from sitl.sensors import V_P, V_PS

    ch = _channel({"sensors": {"gyro": {"noise": 0.01, "bias": 0.002},
                               "static_pressure": {"bias": -30.0}}})
    v = np.zeros(31)
    v[V_PS] = 50_000.0
    out = np.array([ch.apply(v) for _ in range(20_000)])
    assert out[:, V_P].std() == pytest.approx(0.01, rel=0.03)
    assert out[:, V_P].mean() == pytest.approx(0.002, abs=4 * 0.01 / math.sqrt(20_000))
    assert np.all(out[:, V_PS] == 50_000.0 - 30.0)
    # random walk: the spread over independent runs grows as sigma sqrt(t)
    finals = {100: [], 400: []}
    for seed in range(300):
        ch = _channel({"sensors": {"accel": {"bias_walk": 0.5}}}, seed)
        for k in range(1, 401):
            o = ch.apply(np.zeros(31))
            if k in finals:
                finals[k].append(o[13])  # V_AX
    # the error at sample k is the walk after k-1 increments of 0.01 s
    for k, vals in finals.items():
        assert np.std(vals) == pytest.approx(0.5 * math.sqrt((k - 1) * PERIOD_S), rel=0.15)


def test_sensor_delay_in_control_periods():
    ch = _channel({"delay_s": 0.03})
    outs = [ch.apply(np.full(31, float(k)))[0] for k in range(10)]
    assert outs == [0.0, 0.0, 0.0, 0.0, 1.0, 2.0, 3.0, 4.0, 5.0, 6.0]


def test_sensors_are_reproducible_from_the_seed(trimmed):
    params, x, u = trimmed

    def datagrams(seed: int) -> list[bytes]:
        env = _env({"disturbances": {"seed": seed, "sensors": "realistic",
                                     "wind": {"speed_mps": 5.0}}}, params)
        xx = env.initial_state(x)
        out = []
        for k in range(20):
            out.append(env.datagram(k * 10_000, xx, u, k, 1, 1))
            xx = env.advance(xx, u, 2)
        return out

    a, b, c = datagrams(3), datagrams(3), datagrams(4)
    assert a == b and a != c
    env = _env({}, params)
    assert not env.active


# -- the serve command -----------------------------------------------------------------------


def _serve(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "sitl.cli", "serve", "--altitude-m", "4500",
                           "--airspeed-mps", "175", "--listen", "127.0.0.1:0",
                           "--duration-s", "0", "--quiet", *args],
                          capture_output=True, text=True, timeout=300)


def test_serve_environment_file_parses_and_bad_files_exit_naming_the_field(tmp_path: Path):
    good = tmp_path / "good.yaml"
    good.write_text("disturbances:\n  seed: 4\n  wind: {speed_mps: 10, from_deg: 270}\n"
                    "  sensors: realistic\nuncertainty:\n  Cm: 1.1\n", encoding="utf-8")
    r = _serve("--environment", str(good), "--wind-mps", "12")
    assert r.returncode == 0, r.stderr
    bad = tmp_path / "bad.yaml"
    bad.write_text("disturbances:\n  wind: {speed_mps: 10, from_degs: 270}\n", encoding="utf-8")
    r = _serve("--environment", str(bad))
    assert r.returncode != 0
    assert "disturbances.wind.from_degs" in r.stderr
    r = _serve("--wind-mps", "-5")
    assert r.returncode != 0 and "disturbances.wind.speed_mps" in r.stderr


# -- the Sky's composition (turbulence and gust models replaced by probes) -------------------


class _ProbeTurbulence:
    """Stands in for ``sitl.sky.turbulence``: a constant body gust, the calls recorded."""

    calls: list[tuple] = []

    class TurbulenceIntensity:
        def __init__(self, *args):
            self.args = args

    class DrydenTurbulence:
        def __init__(self, dt_s, span_m, seed, intensity=None, level=None, model="8785c"):
            _ProbeTurbulence.calls.append((dt_s, span_m, seed, intensity, level, model))

        def step(self, airspeed_mps, altitude_m):
            _ProbeTurbulence.calls.append(("step", airspeed_mps, altitude_m))
            return np.array([1.0, 2.0, 3.0]), np.array([0.1, 0.2, 0.3])


class _ProbeGust:
    class DiscreteGust:
        def __init__(self, axis, amplitude_mps, length_m, start_s):
            self.axis, self.start_s = axis, start_s

        def velocity_mps(self, distance_m):
            return distance_m  # the distance flown since the start, to check it


def test_sky_composes_wind_turbulence_and_gusts_in_ned(monkeypatch):
    from sitl.sky import sky as sky_mod

    monkeypatch.setattr(sky_mod, "_sky_module", lambda name: {
        "turbulence": _ProbeTurbulence, "gust": _ProbeGust}[name])
    _ProbeTurbulence.calls.clear()
    config = sky_mod.SkyConfig(
        wind=SteadyWind(speed_mps=10.0, from_deg=180.0),
        turbulence=sky_mod.TurbulenceConfig(level="moderate"),
        gusts=(sky_mod.GustConfig("w", 5.0, 100.0, 0.01),))
    sky = sky_mod.Sky(config, 0.005, 9.0, seed=11)
    assert _ProbeTurbulence.calls[0] == (0.005, 9.0, 11, None, "moderate", "8785c")
    q = np.array(quat_from_euler(0.0, 0.0, math.pi / 2))  # heading east: body x = east
    winds = [sky.step(3000.0, 200.0, q) for _ in range(4)]
    assert _ProbeTurbulence.calls[1] == ("step", 200.0, 3000.0)
    # wind from the south blows north (+10 N); body u, v, w = east, south, down
    w0, r0 = winds[0]
    assert np.allclose(w0, (10.0 - 2.0, 1.0, 3.0)) and np.allclose(r0, (0.1, 0.2, 0.3))
    # the gust starts at 0.01 s: steps 2 and 3 see 0 m and 1 m flown into it (200 m/s)
    assert np.allclose(winds[2][0], (8.0, 1.0, 3.0))
    assert np.allclose(winds[3][0], (8.0, 1.0, 4.0))


def test_turbulence_off_constructs_no_filter(monkeypatch):
    from sitl.sky import sky as sky_mod

    def fail(name):
        raise AssertionError(f"{name} imported with the turbulence off")

    monkeypatch.setattr(sky_mod, "_sky_module", fail)
    sky = sky_mod.Sky(sky_mod.SkyConfig(wind=SteadyWind(speed_mps=3.0)), 0.005, 9.0, seed=0)
    w, r = sky.step(1000.0, 150.0, np.array([1.0, 0.0, 0.0, 0.0]))
    assert np.allclose(w, (-3.0, 0.0, 0.0)) and not r.any()


def test_server_applies_the_environment_per_step(trimmed):
    """Lockstep with wind, faults and sensor errors: the server's samples are the
    environment's, step for step, and the same seed gives the same bytes."""
    from pymavlink.dialects.v20 import ardupilotmega as mavlink

    from autopilot.mavlink.codec import encode_actuator_controls
    from sitl.clock import MAX_SPEED, PacingConfig
    from sitl.link import ActuatorDecoder, ActuatorFrame
    from sitl.server import PlantServer, ServerConfig

    params, x0, u0 = trimmed
    data = {"disturbances": {"seed": 9, "sensors": "realistic", "delay_s": 0.02,
                             "wind": {"speed_mps": 15.0, "from_deg": 45.0, "vertical_mps": 1.0},
                             "actuator_faults": [{"surface": "rudder", "kind": "stuck",
                                                  "start_s": 0.03}]}}
    addr = ("127.0.0.1", 50_000)
    SID = 0x1234  # fixed: a drawn session id would make two servers' bytes differ

    def serve() -> list[bytes]:
        env = _env(data, params)
        s = PlantServer(ServerConfig(pacing=PacingConfig(speed=MAX_SPEED), session_id=SID),
                        params, env.initial_state(x0), u0, 0.0, env)
        mav = mavlink.MAVLink(None, 1, 1)
        hello = bytes(mavlink.MAVLink_heartbeat_message(1, 8, 161, 3, 4, 3).pack(mav))
        s.on_datagram(hello, addr, 0.01)
        out = [d for d, _ in s.datagrams_to_send()]
        for k in range(6):
            s.on_datagram(encode_actuator_controls(k * 10_000, u0[1], u0[2], u0[3], u0[0], k),
                          addr, 0.02)
            out += [d for d, _ in s.datagrams_to_send()]
        return out

    got = serve()
    assert got == serve() and len(got) == 7
    env = _env(data, params)
    x = env.initial_state(x0)
    (f,) = [e for e in ActuatorDecoder().feed(encode_actuator_controls(
        0, u0[1], u0[2], u0[3], u0[0], 0)) if isinstance(e, ActuatorFrame)]
    u = np.array((f.throttle, f.elevator_rad, f.aileron_rad, f.rudder_rad))
    want = [env.datagram(0, x, u0, 0, 1, 51, SID)]
    for k in range(6):
        x = env.advance(x, u, 2)
        want.append(env.datagram((k + 1) * 10_000, x, u, 4 * (k + 1), 1, 51, SID))
    assert got == want


def test_gps_position_and_ground_velocity_are_held_at_the_fix_rate_with_latency():
    """10 Hz fixes 30 ms old: the fix taken at sample f is published from sample f + 3 until
    the next one arrives (the first one before that); everything else passes; the held NED
    velocity is published in the body axes of the present attitude."""
    from sitl.sensors import N_VALUES, V_N, V_P, V_PALT, V_Q0, V_Q3, V_U, V_W

    ch = _channel({"sensors": {"gps": {"rate_hz": 10.0, "latency_s": 0.03}}})
    got = []
    for k in range(30):
        v = np.zeros(N_VALUES)
        v[V_Q0] = 1.0
        v[V_N] = v[V_U] = v[V_P] = v[V_PALT] = float(k)
        out = ch.apply(v)
        got.append(out[V_N])
        assert out[V_U] == out[V_N] and out[V_P] == out[V_PALT] == float(k)
    assert got == [0.0] * 13 + [10.0] * 10 + [20.0] * 7
    # a yaw of 90 deg since the fix: the body velocity turns, the NED velocity is the fix's
    ch = _channel({"sensors": {"gps": {"rate_hz": 5.0}}})
    v = np.zeros(N_VALUES)
    v[V_Q0], v[V_U] = 1.0, 100.0
    ch.apply(v)
    v[V_Q0:V_Q3 + 1] = quat_from_euler(0.0, 0.0, math.pi / 2)
    v[V_U:V_W + 1] = (0.0, -100.0, 0.0)  # the same motion north, seen from the turned body
    out = ch.apply(v)
    c_nb = np.array(dcm_nb(*out[V_Q0:V_Q3 + 1])).reshape(3, 3)
    assert np.allclose(c_nb @ out[V_U:V_W + 1], (100.0, 0.0, 0.0), atol=1e-9)


def test_gps_hold_in_the_published_frame_and_its_checks(trimmed):
    """The realistic preset's 5 Hz / 110 ms GPS as the autopilot decodes it: north and the
    altitude change only every 20 samples and are the true values of 11 samples before
    they arrive (float32); the barometric altitude of HIL_SENSOR is not held. A fix period or
    a latency that is not a whole number of control periods is refused, naming the field."""
    from pymavlink.dialects.v20 import all as mav

    from autopilot.mavlink.codec import PlantFrameDecoder
    from autopilot.nav import NavState
    from autopilot.protocol import PLANT_COMPID, PLANT_SYSID
    from sitl.sensors import REALISTIC_SENSORS

    assert (REALISTIC_SENSORS.gps.rate_hz, REALISTIC_SENSORS.gps.latency_s) == (5.0, 0.11)
    params, x0, u = trimmed
    env = _env({"disturbances": {"sensors": {"gps": {"rate_hz": 5.0, "latency_s": 0.11}},
                                 "wind": {"speed_mps": 0.0, "vertical_mps": 2.0}}}, params)
    x = env.initial_state(x0)
    dec = PlantFrameDecoder()
    true_n, true_alt, got_n, got_alt, baro = [], [], [], [], []
    for k in range(75):
        true_n.append(x[0])
        true_alt.append(-x[2])
        datagram = env.datagram(k * 10_000, x, u, k & 0xFF, PLANT_SYSID, PLANT_COMPID)
        nav = next(e for e in dec.feed(datagram) if isinstance(e, NavState))
        got_n.append(nav.north_m)
        got_alt.append(nav.altitude_m)
        hil = [m for m in mav.MAVLink(None).parse_buffer(datagram) or []
               if m.get_type() == "HIL_SENSOR"]
        baro.append(hil[0].pressure_alt)
        x = env.advance(x, u, 2)
    f32 = lambda a: float(np.float32(a))  # noqa: E731
    for k in range(75):
        fix = 0 if k < 11 else (k - 11) // 20 * 20
        assert got_n[k] == f32(true_n[fix]) and got_alt[k] == -f32(-true_alt[fix]), k
    assert len(set(got_n)) == 4  # fixes 0, 20, 40 and 60
    assert baro == [f32(h) for h in true_alt]  # the barometer climbs every sample
    for bad, field in (({"rate_hz": 3.0}, "gps.rate_hz"), ({"latency_s": 0.015}, "gps.latency_s")):
        with pytest.raises(EnvironmentConfigError, match=field):
            _env({"disturbances": {"sensors": {"gps": bad}}}, params)
