"""Issue 13's targets at the edges of the envelope, on offline closed-loop flights
(``gcs_tools.flight.simulate``: the plant, the wire codec and the laws, no sockets) of the
scenarios ``scenarios/envelope-*.yaml`` with the default gains, asserted on simulation time:

- the max-performance turn (PILOT 9 g, roll 80 deg at 4500 m / 175 m/s for 7 s, then 1 g
  wings level): alpha <= 26 deg, |beta| <= 2 deg, surfaces on a position limit <= 0.5 s in
  total, within 0.2 g of 1 g from 7 s after the roll-out (and, no pitch ringing, from
  3.5 s after it);
- the loop (PILOT 6 g from t = 2 s at 4500 m / 300 m/s, lateral input centred, AUTOPILOT at
  t = 28 s, where the loop ends): |beta| <= 2 deg, surfaces on a limit <= 0.5 s, airspeed
  >= 80 m/s, level and upright at 60 s (|roll| <= 5 deg, |climb rate| <= 5 m/s). The
  issue's point-mass estimate of 34-37 s assumed 300 m/s throughout; the loop flown here
  slows to 170 m/s over the top, is alpha-limited (25 deg) from t = 18 s and ends 26 s after
  the pull. At the issue's t = 36 s it is 10 s into a second loop (pitch 86 deg, 84 m/s,
  climbing at 61 deg with T/W 0.57): AUTOPILOT refuses beyond 80 deg of pitch, and even
  an optimistic point-mass recovery from there (instant roll to inverted, the best constant
  alpha, full afterburner) bottoms at 74.6 m/s (lo-fi flight: 86 m/s, 77.3): asserted,
  so the 80 m/s target is kept at the hand-over where it is physically meaningful;
- the speed law with the whole engine: +40 m/s at 8000 m / 200 m/s in AUTOPILOT within
  0.5 m/s 20 s after the step (in afterburner), the deceleration back by the unchanged law;
- envelope protection in ATTITUDE: an alpha target beyond the load limit stops at 9 g;
- the load-factor limit lower at heavy weight (constant n_z W above the design mass).

The turn, the loop and the acceleration are flown on both plants (hi-fi and lo-fi
aerodynamics, as the issue asks); each flight carries all of its target's assertions.
"""

from __future__ import annotations

import functools
import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml

import sitl.mass
from autopilot.control.backstepping import gravity_direction, velocity_bank
from autopilot.control.envelope import load_factor_limits
from autopilot.control.params import ControlParams
from autopilot.core import AutopilotCore
from autopilot.onboard_model import AircraftConstants
from gcs_tools.flight.scenario import parse_scenario
from gcs_tools.flight.simulate import Flight, SimulationError, SimulationResult, simulate
from sitl.aero.hifi import hifi_coefficients, load_hifi_tables
from sitl.atmosphere import air_data
from sitl.engine import load_engine_tables, thrust_lbf
from sitl.mass import Geometry, MassProperties
from sitl.units import G0_MPS2, LBF_TO_N, M_TO_FT

ROOT = Path(__file__).resolve().parents[1]
SURFACE_LIMITS_DEG = {"elevator": 25.0, "aileron": 21.5, "rudder": 30.0}  # sitl/actuators
LIMIT_TOLERANCE_DEG = 0.01


def _fly(name: str, aero: str, **changes: Any) -> SimulationResult:
    data = yaml.safe_load((ROOT / "scenarios" / f"{name}.yaml").read_text())
    data["aircraft"]["aero"] = aero
    data["name"] = f"{name}-{aero}"
    data.update(changes)
    return simulate(parse_scenario(data, f"{name}.yaml"))


def _time_on_limits_s(r: SimulationResult) -> float:
    t = r.columns["t_s"]
    dt = float(t[1] - t[0])
    total = 0.0
    for surface, limit in SURFACE_LIMITS_DEG.items():
        on = np.abs(r.columns[f"{surface}_deg"]) >= limit - LIMIT_TOLERANCE_DEG
        total += float(np.count_nonzero(on)) * dt
    return total


@pytest.mark.parametrize("aero", ["hifi", "lofi"])
def test_max_performance_turn(aero: str) -> None:
    r = _fly("envelope-turn", aero)
    c = r.columns
    t = c["t_s"]
    assert r.completed
    assert float(np.max(c["alpha_deg"])) <= 26.0
    assert float(np.max(np.abs(c["beta_deg"]))) <= 2.0
    assert _time_on_limits_s(r) <= 0.5
    rollout_s = 8.0  # the scenario's 1 g wings-level entry
    after = t >= rollout_s + 7.0
    assert float(np.max(np.abs(c["nz_g"][after] - 1.0))) <= 0.2
    # no pitch ringing after the roll-out (the n_z inversion takes the steady manoeuvre's
    # pitch rate and elevator at this dynamic pressure, ~5 kPa): within 0.2 g of 1 g from
    # 3.5 s after it (measured 2.96 s hi-fi, 2.67 s lo-fi; with the measured ones, the
    # paper's inversion: 6.05 s, 3.96 s), and alpha's peak-to-peak from 2 s to 7 s after it
    # (the pitch-down from 25 deg is over) within 4.5 deg (measured 4.08 / 3.03 deg; before
    # 8.80 / 4.89 deg: alpha 2.9-11.7 deg hi-fi)
    settled = t >= rollout_s + 3.5
    assert float(np.max(np.abs(c["nz_g"][settled] - 1.0))) <= 0.2
    ringing = (t >= rollout_s + 2.0) & (t <= rollout_s + 7.0)
    assert float(np.ptp(c["alpha_deg"][ringing])) <= 4.5
    # the bank was flown as a bank of the velocity vector: 80 deg, held, no wobble
    banked = (t >= 4.0) & (t <= rollout_s)
    mu = np.degrees([velocity_bank(a, b, gravity_direction(ph, th))[0] for a, b, ph, th in zip(
        np.radians(c["alpha_deg"][banked]), np.radians(c["beta_deg"][banked]),
        np.radians(c["phi_deg"][banked]), np.radians(c["theta_deg"][banked]), strict=True)])
    assert float(np.max(np.abs(mu - 80.0))) <= 6.0  # measured 4.8 (the roll-in overshoot)


@pytest.mark.parametrize("aero", ["hifi", "lofi"])
def test_loop(aero: str) -> None:
    r = _fly("envelope-loop", aero)
    c = r.columns
    assert r.completed
    assert float(np.max(c["theta_deg"])) > 85.0  # it did go through the vertical
    assert float(np.max(np.abs(c["beta_deg"]))) <= 2.0
    assert _time_on_limits_s(r) <= 0.5
    assert float(np.min(c["airspeed_mps"])) >= 80.0
    assert abs(float(c["phi_deg"][-1])) <= 5.0
    assert abs(float(c["climb_rate_mps"][-1])) <= 5.0
    assert r.modes[-1] == "AUTOPILOT"


def _best_recovery_slowest_mps(v_mps: float, gamma_rad: float, altitude_m: float) -> float:
    """An optimistic point-mass recovery from a steep climb: rolled inverted INSTANTLY (the
    lift towards the horizon), a constant alpha (the best of 4..16 deg), the hi-fi tables'
    lift and drag at that alpha (the elevator giving the most lift, LEF 25 deg, no trim
    drag), full afterburner along the body axis, until the path is level; flight-path
    equations V_dot = (T cos a - D)/m - g sin(gamma), V gamma_dot = -(L + T sin a)/m -
    g cos(gamma) (S&L Eq. 3.4-2 in the vertical plane). Returns the slowest airspeed [m/s]
    of the best alpha: no control law can do better than this on the real aircraft."""
    blob, eng = load_hifi_tables(), load_engine_tables()
    m = MassProperties().mass_kg
    s = Geometry().wing_area_m2
    g, dt = G0_MPS2, 0.01
    best = 0.0
    for alpha_deg in range(4, 17, 2):
        a = math.radians(alpha_deg)
        cl = cd = -math.inf
        for el_deg in range(-25, 26, 5):
            cx, _, cz, _, _, _, _ = hifi_coefficients(blob, 0, float(alpha_deg), 0.0,
                                                      float(el_deg), 0.0, 0.0, 25.0, 0.0,
                                                      0.0, 0.0)
            lift = -cz * math.cos(a) + cx * math.sin(a)
            if lift > cl:
                cl, cd = lift, -cx * math.cos(a) - cz * math.sin(a)
        v, gam, h, slowest = v_mps, gamma_rad, altitude_m, v_mps
        while gam > 0.0:
            mach, qbar, _, _, _, _ = air_data(h, v)
            thrust = thrust_lbf(eng, 0, 100.0, h * M_TO_FT, mach) * LBF_TO_N
            v_dot = (thrust * math.cos(a) - qbar * s * cd) / m - g * math.sin(gam)
            gam_dot = -((qbar * s * cl + thrust * math.sin(a)) / m + g * math.cos(gam)) / v
            v, gam, h = v + dt * v_dot, gam + dt * gam_dot, h + dt * v * math.sin(gam)
            slowest = min(slowest, v)
        best = max(best, slowest)
    return best


def test_loop_hand_over_at_36_s_is_below_80_mps_for_any_law() -> None:
    """The issue's hand-over at t = 36 s: the loop held at 6 g (alpha-limited at 25 deg from
    t = 18 s on) is by then 10 s into a second loop, nose up at 84 m/s and decelerating;
    AUTOPILOT refuses beyond 80 deg of pitch, and even the optimistic recovery of
    :func:`_best_recovery_slowest_mps` from that state falls below 80 m/s (measured 74.6
    m/s; only with no drag at all and the tables' highest lift, C_L 1.96, would it stay at
    80.3 m/s): the 80 m/s target cannot be met from there, so the scenario hands over at
    28 s."""
    commands = [{"at_s": 0, "mode": "PILOT"}, {"at_s": 2, "nz_g": 6},
                {"at_s": 36, "mode": "AUTOPILOT"}]
    with pytest.raises(SimulationError) as e:
        _fly("envelope-loop", "hifi", commands=commands)
    assert "beyond 80 deg" in str(e.value)
    assert e.value.result is not None
    c = e.value.result.columns
    k = len(c["t_s"]) - 1  # the last row before the refused hand-over
    assert float(c["t_s"][k]) == pytest.approx(35.99)
    v = float(c["airspeed_mps"][k])
    assert 80.0 < v < 90.0
    assert float(c["theta_deg"][k]) > 80.0
    gamma = math.asin(float(c["climb_rate_mps"][k]) / v)
    assert _best_recovery_slowest_mps(v, gamma, float(c["altitude_m"][k])) < 78.0


@pytest.mark.parametrize("aero", ["hifi", "lofi"])
def test_acceleration_with_the_whole_engine(aero: str) -> None:
    step_s, back_s = 5.0, 35.0
    r = _fly("envelope-accel", aero)
    c = r.columns
    t = c["t_s"]
    v = c["airspeed_mps"]
    settle = (t >= step_s + 20.0) & (t < back_s)
    assert float(np.max(np.abs(v[settle] - 240.0))) <= 0.5
    assert float(np.max(c["throttle"][(t > step_s) & (t < step_s + 15.0)])) > 0.77  # afterburner
    # the deceleration back is the unchanged law's: its reference at most speed_rate_max
    # (2 m/s^2; at 8000 m the idle engine and the drag give less, so it is hedged to that)
    back = t > back_s
    v_ref = c["airspeed_ref_mps"][back]
    assert float(np.min(np.diff(v_ref))) / float(t[1] - t[0]) >= -2.0 - 1e-9
    assert float(np.min(c["throttle"][back])) == 0.0


def test_attitude_alpha_target_is_held_to_the_load_limit() -> None:
    """Envelope protection in the reference generation: ATTITUDE's alpha target of 25 deg at
    300 m/s would be far beyond 9 g; the alpha command stops where the on-board inversion
    gives nz_max_g, with no overshoot beyond 0.3 g (measured 8.99 g at alpha 12.6 deg)."""
    data = {"name": "envelope-attitude-alpha", "aircraft": {"aero": "hifi", "xcg": 0.35},
            "trim": {"altitude_m": 4500, "airspeed_mps": 300}, "duration_s": 6,
            "commands": [{"at_s": 0, "mode": "ATTITUDE"}, {"at_s": 1, "alpha_deg": 25},
                         {"at_s": 4, "alpha_deg": 2}]}
    r = simulate(parse_scenario(data, "inline"))
    c = r.columns
    assert float(np.max(c["nz_g"])) <= 9.0 + 0.3
    assert float(np.max(c["nz_g"])) >= 8.5  # it did pull to the limit
    assert _time_on_limits_s(r) == 0.0


class _NoProgress:
    def update(self, n: int) -> None:
        pass


HEAVY_MASS_RATIO = 9.0 / 7.33
"""On-board mass / design mass of the heavy case: the F-16's 9 g becomes 7.33 g."""


def test_load_factor_limits_scale_with_the_on_board_mass() -> None:
    p = ControlParams().to_array()
    nominal = AircraftConstants()
    assert load_factor_limits(p, nominal.to_array()) == (-3.0, 9.0)  # exactly: no scaling
    light = AircraftConstants(mass_kg=0.8 * nominal.mass_kg).to_array()
    assert load_factor_limits(p, light) == (-3.0, 9.0)
    heavy = AircraftConstants(mass_kg=HEAVY_MASS_RATIO * nominal.mass_kg).to_array()
    lo, hi = load_factor_limits(p, heavy)
    assert hi == pytest.approx(7.33, abs=1e-12)
    assert lo == pytest.approx(-3.0 * 7.33 / 9.0, abs=1e-12)


def test_pilot_pull_at_heavy_weight_stops_at_the_lower_limit(
        monkeypatch: pytest.MonkeyPatch) -> None:
    """PILOT 9 g at 300 m/s, the aircraft and the on-board mass at 1.23 times the design
    mass (inertia nominal): the n_z reference stops at 7.33 g and the flown n_z within
    0.3 g of it (measured 7.36 g)."""
    mass_kg = HEAVY_MASS_RATIO * AircraftConstants().mass_kg
    # the plant's mass (``trim_scenario`` builds MassProperties(x_cg=...) when it trims)
    monkeypatch.setattr(sitl.mass, "MassProperties",
                        functools.partial(MassProperties, mass_kg=mass_kg))
    data = {"name": "envelope-heavy-pull", "aircraft": {"aero": "hifi", "xcg": 0.35},
            "trim": {"altitude_m": 4500, "airspeed_mps": 300}, "duration_s": 4,
            "commands": [{"at_s": 0, "mode": "PILOT"}, {"at_s": 0.5, "nz_g": 9}]}
    flight = Flight(parse_scenario(data, "inline"))
    monkeypatch.undo()
    flight.core = AutopilotCore(ControlParams(), AircraftConstants(mass_kg=mass_kg))
    flight.fly_compiled(_NoProgress())
    r = flight.result(flight.n_rows, True)
    c = r.columns
    assert float(np.max(c["nz_ref_g"])) == pytest.approx(7.33, abs=1e-6)
    assert 7.0 <= float(np.max(c["nz_g"])) <= 7.33 + 0.3
    assert _time_on_limits_s(r) == 0.0


def test_inversion_inputs_are_the_papers_above_the_dynamic_pressure_gate() -> None:
    """At and above ``inversion_steady_qbar_pa`` the n_z inversion takes the low-passed
    measurements bit for bit (the paper's runs: 10.9 kPa and more, so their bytes are
    unchanged); below 3/4 of it the steady manoeuvre's: the flight-path pitch rate
    g (n_z - cos gamma) / V and the elevator that trims the on-board C_m (plus the moment
    bias) at the inversion's alpha."""
    from autopilot.control import law
    from autopilot.control.envelope import inversion_inputs
    from autopilot.onboard_model import (
        AC_B,
        AC_CBAR,
        AC_G,
        AC_XCG,
        AC_XCG_REF,
        atmosphere,
        load_morelli,
        morelli_core,
    )

    p = ControlParams().to_array()
    ac = AircraftConstants().to_array()
    c = load_morelli()
    mem = np.zeros(law.M_N)
    mem[law.M_QLP], mem[law.M_DELP], mem[law.M_ALPHA_INV] = 0.05, 0.1, math.radians(6.0)
    nav = np.zeros(law.N_N)
    theta, alpha = math.radians(10.0), math.radians(6.0)
    nav[law.N_ALPHA], nav[law.N_THETA] = alpha, theta
    rho = atmosphere(4500.0)[0]
    v_gate = math.sqrt(2.0 * 9000.0 / rho)
    nav[law.N_V] = v_gate
    assert inversion_inputs(p, c, ac, mem, nav, 1.0, rho) == (0.05, 0.1)  # exactly
    nav[law.N_V] = 112.0  # the turn's roll-out: ~4.9 kPa
    q, de = inversion_inputs(p, c, ac, mem, nav, 1.0, rho)
    assert q == pytest.approx(ac[AC_G] * (1.0 - math.cos(theta - alpha)) / 112.0, rel=1e-9)
    cm = morelli_core(c, math.radians(6.0), 0.0, 0.0, q, 0.0, de, 0.0, 0.0, 112.0,
                      ac[AC_XCG], ac[AC_B], ac[AC_CBAR], ac[AC_XCG_REF])[4]
    assert abs(cm) < 1e-9
