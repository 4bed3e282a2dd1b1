"""JSBSim's F-16 trimmed in a steady coordinated turn (issue 15): the trim of ``sitl.trim``
(S&L Sect. 3.6) on JSBSim's own accelerations, its bank against our plant's, the turn flown
open loop, and a scenario starting in it (offline and over UDP, byte for byte).
Simulation-time physics and records only; no wall clock."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from scipy.optimize import brentq

from gcs_tools.flight.scenario import parse_scenario
from gcs_tools.flight.simulate import simulate
from sitl.eom import euler_from_quat
from sitl.jsbsim.plant import E_AX, E_AY, E_AZ, TRIM_TOL_MPS2, JsbsimError, JsbsimPlant
from sitl.jsbsim.trim import trim_jsbsim
from sitl.plant import build_params
from sitl.trim import TrimTarget, trim
from sitl.units import DEG_TO_RAD, G0_MPS2, RAD_TO_DEG
from tests.launch_checks import check_launch_identity

ALT_M, VT_MPS, TURN_DEG_S = 4500.0, 175.0, 3.0
TURN = TrimTarget(ALT_M, VT_MPS, 0.0, TURN_DEG_S)


@pytest.fixture(scope="module")
def params() -> np.ndarray:
    return build_params()


def _coordinated_bank_rad(g_mps2: float, alpha: float, beta: float, theta: float) -> float:
    """The roll angle at which the body's lateral acceleration vanishes with no lateral
    specific force: ``g sin(phi) cos(theta) = psi_dot (u r/psi_dot - w p/psi_dot)``, i.e.
    ``v_dot = g sin(phi) cos(theta) + p w - r u = 0`` with S&L eq. 3.6-6's rates."""
    psi_dot = TURN_DEG_S * DEG_TO_RAD
    u = VT_MPS * math.cos(alpha) * math.cos(beta)
    w = VT_MPS * math.sin(alpha) * math.cos(beta)
    return brentq(lambda phi: g_mps2 * math.sin(phi) * math.cos(theta) - psi_dot * (
        math.cos(phi) * math.cos(theta) * u + math.sin(theta) * w), 0.0, 1.5, xtol=1e-15)


def test_a_coordinated_turn_trims_on_jsbsim_and_banks_as_ours(params) -> None:
    plant = JsbsimPlant()
    tr = trim_jsbsim(TURN, plant, params)
    # JSBSim's own six accelerations and its lateral specific force at the trim
    assert np.max(np.abs(plant.accelerations())) < TRIM_TOL_MPS2
    f_sp = plant.extras()[E_AX:E_AZ + 1]
    assert abs(f_sp[E_AY - E_AX]) < TRIM_TOL_MPS2
    x = tr.state
    phi, theta, _ = euler_from_quat(*x[6:10])
    assert phi == pytest.approx(tr.phi_rad, abs=1e-9)
    psi_dot = TURN_DEG_S * DEG_TO_RAD
    assert x[10:13] == pytest.approx(psi_dot * np.array(
        [-math.sin(theta), math.sin(phi) * math.cos(theta), math.cos(phi) * math.cos(theta)]),
        abs=1e-12)
    # the bank is the coordination relation's with JSBSim's effective gravity, read off
    # the trim (omega x v - specific force: its J2 gravitation at 4500 m less the earth's
    # centrifugal term at the equator, ~9.768 m/s^2 against our 32.17 ft/s^2 = 9.805)
    g_jsb = float(np.linalg.norm(np.cross(x[10:13], x[3:6]) - f_sp))
    assert 9.76 < g_jsb < 9.775
    assert tr.phi_rad == pytest.approx(
        _coordinated_bank_rad(g_jsb, tr.alpha_rad, tr.beta_rad, tr.theta_rad), abs=1e-9)
    ours = trim(TURN, None, params)
    assert ours.phi_rad == pytest.approx(
        _coordinated_bank_rad(G0_MPS2, ours.alpha_rad, ours.beta_rad, ours.theta_rad),
        abs=1e-9)
    # so the banks differ by 0.116 deg (43.244 vs 43.129): 0.111 deg the gravity, the rest
    # the two aircraft's alpha, beta (aerodynamic data) through theta and the rates
    assert abs(tr.phi_rad - ours.phi_rad) * RAD_TO_DEG < 0.15
    same_g = _coordinated_bank_rad(G0_MPS2, tr.alpha_rad, tr.beta_rad, tr.theta_rad)
    assert abs(same_g - ours.phi_rad) * RAD_TO_DEG < 0.01


def test_the_trimmed_turn_holds_open_loop(params) -> None:
    plant = JsbsimPlant()
    tr = trim_jsbsim(TURN, plant, params)
    x0 = tr.state
    x = plant.step(tr.controls, 1000)  # 5 s at 5 ms, the controls held
    phi0, _, psi0 = euler_from_quat(*x0[6:10])
    phi, _, psi = euler_from_quat(*x[6:10])
    turn = (psi - psi0) % (2.0 * math.pi)
    # heading rate within 0.2 % (measured 2.9984 deg/s): the slow modes, excited only by
    # JSBSim's round rotating earth, which the trim's flat-earth kinematics leave out
    assert turn * RAD_TO_DEG / 5.0 == pytest.approx(TURN_DEG_S, rel=2e-3)
    assert abs(phi - phi0) * RAD_TO_DEG < 0.02  # measured 0.0034 deg
    # altitude within 0.25 m (measured +0.065 m): the trim's rates are relative to the
    # earth, so the turn is flown level in the start point's tangent plane, which the round
    # earth falls away from by d^2 / (2 R) = 0.06 m at the 872 m chord after 5 s; the Eotvos
    # term 2 Omega V sin(psi) (0 heading north at the equator, 0.007 m/s^2 at 15 deg) adds
    # at most 0.04 m
    assert abs(-x[2] - ALT_M) < 0.25
    assert np.linalg.norm(x[3:6]) == pytest.approx(VT_MPS, abs=0.01)


TURNING = {
    "name": "jsbsim-turn",
    "aircraft": {"plant": "jsbsim"},
    "trim": {"altitude_m": ALT_M, "airspeed_mps": VT_MPS, "turn_rate_deg_s": TURN_DEG_S},
    "duration_s": 2.0,
    "commands": [],
}


def test_a_scenario_starts_in_the_turn_on_jsbsim(tmp_path: Path, capsys) -> None:
    scenario = parse_scenario(TURNING)
    r = simulate(scenario)
    c = r.columns
    assert scenario.trim.model_dump()["turn_rate_deg_s"] == TURN_DEG_S
    assert r.modes[0] == "ATTITUDE"
    # the attitude hold keeps the trim's bank (measured within 0.013 deg), so the turn goes
    # on at the trim's rate (measured 3.007 deg/s) and level (measured +3 mm)
    assert np.max(np.abs(np.asarray(c["phi_deg"]) - r.trim["phi_deg"])) < 0.05
    t = np.asarray(c["t_s"])
    rate = (c["psi_deg"][-1] - c["psi_deg"][0]) / (t[-1] - t[0])
    assert rate == pytest.approx(TURN_DEG_S, rel=1e-2)
    assert np.max(np.abs(np.asarray(c["altitude_m"]) - ALT_M)) < 0.1
    # a wings-level scenario's record does not name the turn rate (byte-identical to before)
    level = {**TURNING, "trim": {"altitude_m": ALT_M, "airspeed_mps": VT_MPS}}
    assert "turn_rate_deg_s" not in parse_scenario(level).trim.model_dump()
    # over UDP (``f16-sitl serve --plant jsbsim --turn-rate-deg-s 3``) the same bytes
    check_launch_identity(TURNING, tmp_path, capsys, speeds=("max",), offline=r)


def test_an_untrimmable_turn_names_its_residuals(params) -> None:
    with pytest.raises(JsbsimError, match=r"turn rate 25 deg/s: residuals left u_dot .*"
                                          r"lateral specific force"):
        trim_jsbsim(TrimTarget(ALT_M, VT_MPS, 0.0, 25.0), JsbsimPlant(), params)
