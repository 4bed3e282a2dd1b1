"""A scenario trimmed in a steady coordinated turn and held in ATTITUDE stays the trimmed turn
(our plant, hi-fi): the hold keeps the trim's sideslip (``autopilot.modes.entry_sideslip``),
which the hi-fi tables need for zero lateral specific force (S&L Sect. 3.6). Simulation time
and the record only; no wall clock."""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import pytest

from autopilot.control.params import ControlParams
from autopilot.modes import TURN_HOLD_RATE_MIN_RAD_S, entry_sideslip, heading_rate_rad_s
from autopilot.protocol import CustomMode
from gcs_tools.flight.scenario import parse_scenario
from gcs_tools.flight.simulate import simulate
from sitl.units import DEG_TO_RAD

TURN_DEG_S = 3.0
TURN = {"name": "turn-hold", "aircraft": {"aero": "hifi", "xcg": 0.35},
        "trim": {"altitude_m": 4500.0, "airspeed_mps": 175.0, "turn_rate_deg_s": TURN_DEG_S},
        "duration_s": 10.0, "commands": []}


def _turn_rate_deg_s(c: dict, t0: float, t1: float) -> float:
    t = np.asarray(c["t_s"])
    psi = np.unwrap(np.asarray(c["psi_deg"]) * DEG_TO_RAD) / DEG_TO_RAD
    i, j = int(np.searchsorted(t, t0)), int(np.searchsorted(t, t1))
    return float((psi[j] - psi[i]) / (t[j] - t[i]))


def test_attitude_holds_the_trimmed_turn() -> None:
    r = simulate(parse_scenario(TURN))
    c = r.columns
    assert r.modes[0] == "ATTITUDE" and r.trim["beta_deg"] < -0.3  # measured -0.3406
    # the sideslip the trim needs is the hold's reference and stays (measured within 5e-5)
    assert np.max(np.abs(np.asarray(c["beta_ref_deg"]) - r.trim["beta_deg"])) < 1e-4
    assert np.max(np.abs(np.asarray(c["beta_deg"]) - r.trim["beta_deg"])) < 0.05
    # so the turn is the trim's: 3 deg/s within 1 % over the 10 s and over its first 2 s
    # (measured 3.000000 both; with the sideslip driven to 0 it was 2.85 over the first 2 s)
    assert _turn_rate_deg_s(c, 0.0, 10.0) == pytest.approx(TURN_DEG_S, rel=1e-2)
    assert _turn_rate_deg_s(c, 0.0, 2.0) == pytest.approx(TURN_DEG_S, rel=1e-2)
    assert np.max(np.abs(np.asarray(c["phi_deg"]) - r.trim["phi_deg"])) < 0.05
    assert np.max(np.abs(np.asarray(c["altitude_m"]) - 4500.0)) < 0.5


def test_a_zero_sideslip_command_leaves_the_trimmed_turn() -> None:
    """Why the hold keeps the trim's sideslip: with beta driven to 0 (alpha and roll held) the
    hi-fi F-16 has a lateral specific force and turns slower than the trim."""
    zero = {**TURN, "duration_s": 2.0, "commands": [{"at_s": 0, "beta_deg": 0}]}
    c = simulate(parse_scenario(zero)).columns
    assert abs(c["beta_deg"][-1]) < 0.05
    assert _turn_rate_deg_s(c, 0.0, 2.0) < 0.97 * TURN_DEG_S  # measured 2.85


def _nav(beta_deg: float, phi_deg: float, rate_deg_s: float) -> SimpleNamespace:
    """A state in a level turn at ``rate_deg_s`` (S&L eq. 3.6-6 rates, theta 0)."""
    phi = phi_deg * DEG_TO_RAD
    w = rate_deg_s * DEG_TO_RAD
    return SimpleNamespace(beta_rad=beta_deg * DEG_TO_RAD, phi_rad=phi, theta_rad=0.0,
                           p_rps=0.0, q_rps=w * math.sin(phi), r_rps=w * math.cos(phi))


def test_entry_sideslip_holds_the_present_sideslip_only_in_an_attitude_turn() -> None:
    p = ControlParams()
    assert heading_rate_rad_s(_nav(0.0, 40.0, 3.0)) == pytest.approx(3.0 * DEG_TO_RAD)
    assert entry_sideslip(CustomMode.ATTITUDE, _nav(-0.34, 43.0, 3.0), p) == pytest.approx(
        -0.34 * DEG_TO_RAD)
    assert entry_sideslip(CustomMode.ATTITUDE, _nav(-0.34, -43.0, -3.0), p) == pytest.approx(
        -0.34 * DEG_TO_RAD)
    slow = TURN_HOLD_RATE_MIN_RAD_S / DEG_TO_RAD * 0.99
    assert entry_sideslip(CustomMode.ATTITUDE, _nav(-0.34, 5.0, slow), p) == 0.0  # level
    assert entry_sideslip(CustomMode.ATTITUDE, _nav(-0.04, 0.0, 0.0), p) == 0.0
    for mode in (CustomMode.PILOT, CustomMode.AUTOPILOT, CustomMode.MISSION):
        assert entry_sideslip(mode, _nav(-0.34, 43.0, 3.0), p) == 0.0
    assert entry_sideslip(CustomMode.ATTITUDE, _nav(25.0, 43.0, 3.0), p) == p.beta_max_rad
