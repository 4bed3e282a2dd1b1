"""PILOT's lateral input as a roll-rate stick (issue 13; ``PILOT_ROLL_MODE`` 1, off by
default), on offline closed-loop flights (``gcs_tools.flight.simulate``: the plant, the wire
codec and the laws, no sockets) asserted on simulation time:

- a roll rate commanded about the velocity vector is flown at that rate (stability-axis roll
  rate p cos(alpha) + r sin(alpha), steady within 10 %) at 90 and 180 deg/s, hi-fi and
  lo-fi, 4500 m / 175 m/s (measured 90.0 and 179.4 deg/s hi-fi);
- zero rate holds the wings where they are: the bank of the velocity vector drifts < 1 deg in
  5 s of a ~33 deg turn at 1.41 g (measured 0.1 deg);
- the loop of ``scenarios/envelope-loop.yaml`` flown with the rate stick centred stays wings
  level through the vertical (no Euler angle in the hold): the bank of the velocity vector,
  where it is defined (|gamma| < 45 deg), within 2 deg of upright or inverted (measured
  0.92 deg hi-fi, 0.00 lo-fi), hi-fi and lo-fi.

The MANUAL_CONTROL y axis as a rate over the real UDP path is in
``tests/test_autopilot_process.py``; the handler's refusals in
``tests/test_modes_commands.py``.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from autopilot.control.backstepping import gravity_direction, velocity_bank
from tests.test_envelope_flight import _fly

RATE_MODE = {"PILOT_ROLL_MODE": 1}


def _stability_roll_rate_dps(c: dict[str, np.ndarray]) -> np.ndarray:
    a = np.radians(c["alpha_deg"])
    return c["p_deg_s"] * np.cos(a) + c["r_deg_s"] * np.sin(a)


def _bank_deg(c: dict[str, np.ndarray], sel: np.ndarray) -> np.ndarray:
    return np.degrees([velocity_bank(a, b, gravity_direction(ph, th))[0] for a, b, ph, th in zip(
        np.radians(c["alpha_deg"][sel]), np.radians(c["beta_deg"][sel]),
        np.radians(c["phi_deg"][sel]), np.radians(c["theta_deg"][sel]), strict=True)])


@pytest.mark.parametrize("aero", ["hifi", "lofi"])
def test_roll_rate_stick_rates_and_hold(aero: str) -> None:
    """``scenarios/envelope-roll-rate.yaml``: full rolls at 90 deg/s (4 s) and -180 deg/s
    (2 s) at 1 g, then a bank rolled in at 30 deg/s and held with the stick centred in a
    turn at 1.41 g."""
    r = _fly("envelope-roll-rate", aero)
    c = r.columns
    t = c["t_s"]
    assert r.completed
    p_s = _stability_roll_rate_dps(c)
    for start, end, rate in ((1.0, 5.0, 90.0), (7.0, 9.0, -180.0)):
        steady = (t >= start + 1.0) & (t < end)
        assert float(np.max(np.abs(p_s[steady] - rate))) <= 0.1 * abs(rate), (start, rate)
    assert float(np.max(np.abs(c["beta_deg"]))) <= 2.0
    hold = (t >= 14.0) & (t <= 19.0)
    bank = _bank_deg(c, hold)
    # released where the reference is (45 deg commanded, less its lag 2 zeta R / omega =
    # 12 deg, plus its braking): measured 32.6 deg hi-fi
    assert 25.0 <= float(np.mean(bank)) <= 40.0
    assert float(np.max(bank) - np.min(bank)) < 1.0


@pytest.mark.parametrize("aero", ["hifi", "lofi"])
def test_loop_with_the_rate_stick_centred_stays_wings_level(aero: str) -> None:
    commands = [{"at_s": 0, "mode": "PILOT", "params": RATE_MODE},
                {"at_s": 2, "nz_g": 6, "roll_rate_dps": 0}]
    r = _fly("envelope-loop", aero, duration_s=27.0, commands=commands)
    c = r.columns
    assert r.completed
    assert float(np.max(c["theta_deg"])) > 85.0  # through the vertical
    assert float(np.max(np.abs(c["beta_deg"]))) <= 2.0
    gamma = np.arcsin(np.clip(c["climb_rate_mps"] / c["airspeed_mps"], -1.0, 1.0))
    defined = np.abs(gamma) < math.radians(45.0)
    bank = _bank_deg(c, defined)
    # wings level (upright) or level inverted over the top: never rolled
    off_level = np.minimum(np.abs(bank), 180.0 - np.abs(bank))
    assert float(np.max(off_level)) <= 2.0
