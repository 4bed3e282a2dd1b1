"""JSBSim's F-16 as a second plant (issue 15): the derived aircraft, its trim and state
mapping, the two plants side by side, and the same wire offline and over UDP.

Every number asserted is simulation-time physics or a record compared byte for byte; no
wall clock. The side-by-side test names each difference between the plants that is not
aerodynamic data (mass, CG, gravity, thrust, frames) and checks it where it is.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from gcs_tools.flight.scenario import ScenarioError, parse_scenario
from sitl.jsbsim.aircraft import AIRCRAFT_NAME, derived_aircraft_xml, jsbsim_root
from sitl.jsbsim.environment import N_JSBSIM_INPUT, JsbsimEnvironment, jsbsim_outputs
from sitl.jsbsim.model_error import AERO_RATE_PROPERTY
from sitl.jsbsim.plant import E_AZ, JsbsimError
from sitl.mass import MassProperties
from sitl.plant import (
    DEFAULT_PLANT_DT_S,
    N_INPUT,
    Y_FZ,
    Y_THRUST,
    build_params,
    plant_advance,
    plant_outputs,
)
from sitl.sensors import V_AZ
from sitl.trim import TrimTarget, trim
from sitl.units import DEG_TO_RAD, FT_TO_M, RAD_TO_DEG, SLUG_FT2_TO_KG_M2, SLUG_TO_KG
from tests.launch_checks import check_launch_identity

ALT_M, VT_MPS = 4500.0, 175.0


@pytest.fixture(scope="module")
def params() -> np.ndarray:
    return build_params()


@pytest.fixture(scope="module")
def ours(params):
    return trim(TrimTarget(ALT_M, VT_MPS), None, params)


def _jsbsim(params) -> JsbsimEnvironment:
    return JsbsimEnvironment(TrimTarget(ALT_M, VT_MPS), params)


def test_derived_aircraft_has_our_fcs_and_none_of_jsbsims() -> None:
    import xml.etree.ElementTree as ET

    from sitl.actuators import ActuatorLimits

    source = jsbsim_root() / "aircraft" / "f16" / "f16.xml"
    root = ET.fromstring(derived_aircraft_xml(source, ActuatorLimits()))
    assert root.get("name") == AIRCRAFT_NAME
    (fcs,) = root.findall("flight_control")
    assert fcs.get("name") != "F-16 FC"
    names = {c.get("name") for c in fcs.iter("actuator")}
    assert {"fcs/sitl-elevator-actuator", "fcs/sitl-aileron-actuator",
            "fcs/sitl-rudder-actuator", "fcs/sitl-lef-actuator"} <= names
    declared = {p.text: float(p.get("value", "nan")) for p in fcs.findall("property")}
    for a in fcs.iter("actuator"):
        if a.get("name", "").endswith(("elevator-actuator", "aileron-actuator",
                                       "rudder-actuator")):
            assert declared[a.findtext("lag")] == 20.2  # an input a fault can change
    # no fly-by-wire PID of JSBSim's left; the aerodynamics are the installed file's, but
    # for the rates they read: relative to the air mass's rotation (angular gusts)
    assert not [c for c in fcs.iter() if c.tag == "pid"]
    ours_aero, installed_aero = (root.find("aerodynamics"),
                                 ET.parse(source).getroot().find("aerodynamics"))
    assert ours_aero is not None and installed_aero is not None
    routed = [f for f in ours_aero.findall("function")
              if f.get("name") in AERO_RATE_PROPERTY.values()]
    assert len(routed) == 3
    for f in routed:
        ours_aero.remove(f)
    for e in ours_aero.iter():
        for axis, name in AERO_RATE_PROPERTY.items():
            if e.text == name:
                e.text = f"velocities/{axis}-aero-rad_sec"
    assert ET.tostring(ours_aero) == ET.tostring(installed_aero)
    assert not (Path(__file__).resolve().parents[1] / "sitl" / "jsbsim" / "f16.xml").exists()


def test_trim_holds_and_the_state_maps_to_ours(params) -> None:
    env = _jsbsim(params)
    tr = env.trim
    assert np.max(np.abs(env.plant.accelerations())) < 1e-5
    x = env.initial_state(tr.state)
    assert -x[2] == pytest.approx(ALT_M, abs=1e-6)
    assert np.linalg.norm(x[3:6]) == pytest.approx(VT_MPS, rel=1e-9)
    assert math.atan2(x[5], x[3]) == pytest.approx(tr.alpha_rad, abs=1e-9)
    assert np.linalg.norm(x[6:10]) == pytest.approx(1.0, abs=1e-12)
    assert x[14] == pytest.approx(tr.controls[1], abs=1e-12)  # actuator settled on command
    assert x[18] == pytest.approx(tr.alpha_rad, abs=1e-9)  # LEF lag settled on alpha
    # the F-16's LEF law at its steady state: 1.38 alpha - 9.05 qbar/ps + 1.45 [deg]
    u = env.inputs(tr.controls)
    y = jsbsim_outputs(x, u, params)
    lef_deg = 1.38 * tr.alpha_rad * RAD_TO_DEG - 9.05 * y[4] / y[5] + 1.45
    assert x[17] * RAD_TO_DEG == pytest.approx(lef_deg, abs=1e-6)
    # 2 s hands off: a steady level flight (JSBSim's own integration)
    for _ in range(200):
        x = env.advance(x, tr.controls, 2)
    assert -x[2] == pytest.approx(ALT_M, abs=0.5)
    assert np.linalg.norm(x[3:6]) == pytest.approx(VT_MPS, abs=0.05)
    with pytest.raises(JsbsimError, match="its own state"):
        env.advance(tr.state + 1.0, tr.controls, 2)


def test_plants_side_by_side_at_trim_and_after_a_doublet(params, ours) -> None:
    """Same condition, same open-loop doublets on both plants; each difference that is not
    aerodynamic data is named and measured."""
    env = _jsbsim(params)
    f = env.plant.fdm
    # mass: TP-1538/nlplant 636.94 slug; JSBSim 17400 lb empty + pilot + 3000 lb fuel
    m_jsb = float(f["inertia/mass-slugs"]) * SLUG_TO_KG
    m_ours = MassProperties().mass_kg
    assert m_jsb / m_ours == pytest.approx(1.0067, abs=2e-3)
    # inertia: the same published empty-aircraft moments (9496, 55814, 63100, 982 slug
    # ft^2), but JSBSim adds its point masses and the fuel in the wing tanks (+-65 in):
    # Ixx +29 %, Iyy +2 %, Izz +6 %; its Ixz is the negated convention (sign opposite)
    m = MassProperties()
    for prop, ours_kg_m2, ratio in (("ixx", m.jx_kg_m2, 1.294), ("iyy", m.jy_kg_m2, 1.023),
                                    ("izz", m.jz_kg_m2, 1.063), ("ixz", m.jxz_kg_m2, -1.079)):
        jsb = float(f[f"inertia/{prop}-slugs_ft2"]) * SLUG_FT2_TO_KG_M2
        assert jsb / ours_kg_m2 == pytest.approx(ratio, abs=0.01), prop
    # CG: JSBSim's 2.4 in ahead of its aerodynamic reference point (0.018 c_bar; ours
    # sits on the tables' reference, 0.35 c_bar: no transfer)
    cg_ahead_in = float(f["inertia/cg-x-in"]) - (-189.5)
    assert -4.0 < cg_ahead_in < -1.0
    # gravity: ours 32.17 ft/s^2 flat; JSBSim's WGS84 J2 at 4.5 km, on the equator, 32.153
    assert float(f["accelerations/gravity-ft_sec2"]) == pytest.approx(32.153, abs=2e-3)
    tr = env.trim
    # at trim both hold 1 g: the accelerometer's -z specific force is g cos(theta) on our
    # flat earth; on JSBSim's rotating WGS84 earth (start point on the equator) the earth's
    # rotation takes omega^2 (R + h) = 0.034 m/s^2 off the apparent gravity
    x_j = env.initial_state(tr.state)
    y_j = jsbsim_outputs(x_j, env.inputs(tr.controls), params)
    y_o = plant_outputs(ours.state, ours.controls, params)
    assert -y_o[Y_FZ] == pytest.approx(32.17 * FT_TO_M * math.cos(ours.theta_rad), abs=1e-6)
    g_apparent = (float(f["accelerations/gravity-ft_sec2"]) * FT_TO_M
                  - 7.292115e-5**2 * (6378137.0 + ALT_M))
    assert -y_j[Y_FZ] == pytest.approx(g_apparent * math.cos(tr.theta_rad), abs=0.01)
    # thrust: JSBSim's drag is higher, its F100 needs more thrust (and throttle) to hold it
    assert y_j[Y_THRUST] > y_o[Y_THRUST]
    assert abs(tr.alpha_rad - ours.alpha_rad) * RAD_TO_DEG < 1.0  # lift: close data
    # doublets (elevator, aileron, rudder) on top of each trim: the rates answer with the
    # same sign (frames and surface signs mapped), and of a similar size (aero data)
    x_o = ours.state.copy()
    peaks: dict[str, list[float]] = {"o": [0.0, 0.0, 0.0], "j": [0.0, 0.0, 0.0]}
    for k in range(300):  # 3 s
        t = k * 0.01  # elevator in 0-1 s, aileron in 1-2 s, rudder in 2-3 s: +-2 deg
        u_o = ours.controls.copy()
        u_j = np.array(tr.controls, dtype=float)
        axis = min(int(t), 2)
        dd = 2.0 * DEG_TO_RAD * (1.0 if (t % 1.0) < 0.5 else -1.0)
        u_o[1 + axis] += dd
        u_j[1 + axis] += dd
        x_o = plant_advance(x_o, u_o, DEFAULT_PLANT_DT_S, 2, params)
        x_j = env.advance(x_j, u_j, 2)
        for i in range(3):
            for who, x in (("o", x_o), ("j", x_j)):
                if abs(x[10 + i]) > abs(peaks[who][i]):
                    peaks[who][i] = float(x[10 + i])
    for i in range(3):
        assert np.sign(peaks["o"][i]) == np.sign(peaks["j"][i]), (i, peaks)
        assert 0.3 < peaks["j"][i] / peaks["o"][i] < 3.0, (i, peaks)
    # and the accelerometer on the wire is JSBSim's, not our model's at JSBSim's state
    u = env.inputs(tr.controls)
    assert u.shape == (N_JSBSIM_INPUT,)
    from sitl.jsbsim.environment import jsbsim_values

    assert jsbsim_values(x_j, u, params)[V_AZ] == u[N_INPUT + E_AZ]


SHORT = {
    "name": "short-jsbsim",
    "aircraft": {"plant": "jsbsim"},
    "trim": {"altitude_m": ALT_M, "airspeed_mps": VT_MPS},
    "duration_s": 3.0,
    "commands": [
        {"at_s": 0.0, "mode": "PILOT"},
        {"at_s": 0.5, "nz_g": 3.0},
        {"at_s": 1.5, "mode": "ATTITUDE"},
        {"at_s": 2.0, "alpha_delta_deg": 1.3, "roll_deg": 10.0},
    ],
}


def test_offline_and_udp_are_byte_identical(tmp_path: Path, capsys) -> None:
    check_launch_identity(SHORT, tmp_path, capsys, speeds=("max",))


def test_scenario_key_is_checked() -> None:
    with pytest.raises(ScenarioError, match="aircraft.plant"):
        parse_scenario({**SHORT, "aircraft": {"plant": "x-plane"}})
    with pytest.raises(ScenarioError, match="JSBSim's own"):
        parse_scenario({**SHORT, "aircraft": {"plant": "jsbsim", "xcg": 0.3}})
    # the default plant's record does not name it (byte-identical to before)
    assert "plant" not in parse_scenario({**SHORT, "aircraft": {}}).aircraft.model_dump()


def test_serve_refuses_what_the_jsbsim_plant_does_not_carry(capsys) -> None:
    from sitl.cli import main as sitl_main

    base = ["serve", "--plant", "jsbsim", "--altitude-m", "4500", "--airspeed-mps", "175"]
    for extra in (["--xcg", "0.3"], ["--aero", "lofi"]):
        assert sitl_main(base + extra) == 2, extra
        assert "--plant jsbsim" in capsys.readouterr().err
