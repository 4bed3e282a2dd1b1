"""The command handler (never raises; NaN/inf/out-of-envelope DENIED; wrong mode
TEMPORARILY_REJECTED), the mode table and guards, and bumpless mode switching on the
autopilot's own design model."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
from control_sim_helpers import nav_of, rk4, trim
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from autopilot import commands as C
from autopilot.control.params import PARAM_TABLE, ControlParams
from autopilot.core import AutopilotCore
from autopilot.modes import TRANSITIONS, LateralMode, guard
from autopilot.protocol import CustomMode

R = C.Result
DT = 0.01


@pytest.fixture(scope="module")
def trimmed():
    return trim(4500.0, 175.0)


def fresh_core(trimmed, mode=CustomMode.ATTITUDE):
    x, thr = trimmed
    core = AutopilotCore(ControlParams())
    core.reset(nav_of(x, 0.0, thr), mode)
    return core


# ---------------------------------------------------------------------------------------
# garbage never crashes; non-finite is DENIED
# ---------------------------------------------------------------------------------------

garbage = st.one_of(
    st.none(), st.booleans(), st.integers(-10**30, 10**30),
    st.floats(allow_nan=True, allow_infinity=True), st.text(max_size=20),
    st.binary(max_size=8), st.lists(st.floats(), max_size=3), st.complex_numbers(),
    st.just(object()), st.just(np.float32("nan")), st.just(np.int64(3)),
    st.just(np.array([1.0, 2.0])),
)

commands = st.one_of(
    st.builds(C.SetMode, garbage),
    st.builds(C.SetAttitudeTarget, garbage, garbage, garbage),
    st.builds(C.SetLoadFactor, garbage, garbage, garbage),
    st.builds(C.SetAltitude, garbage, garbage),
    st.builds(C.SetAirspeed, garbage),
    st.builds(C.SetHeading, garbage),
    st.builds(C.SetParam, st.one_of(st.sampled_from(sorted(PARAM_TABLE)), garbage), garbage),
    garbage,
)


@settings(max_examples=400, deadline=None,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])
@given(st.lists(commands, min_size=1, max_size=5), st.sampled_from(list(CustomMode)[:3]))
def test_garbage_never_raises(trimmed, cmds, mode):
    core = fresh_core(trimmed)
    C.handle(core, C.SetMode(int(mode)))
    x, thr = trimmed
    for cmd in cmds:
        res = C.handle(core, cmd)
        assert isinstance(res, C.CommandResult)
        assert isinstance(res.result, C.Result) and isinstance(res.reason, str)
        assert res.accepted == (res.result == R.ACCEPTED)
    # the core still flies with whatever was accepted
    out, diag = core.step(nav_of(x, 0.0, thr))
    assert all(math.isfinite(v) for v in (out.elevator_rad, out.aileron_rad, out.rudder_rad,
                                          out.throttle))


bad = st.sampled_from([math.nan, math.inf, -math.inf])


@settings(max_examples=100, deadline=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(bad, st.sampled_from(["alpha", "beta", "roll", "nz", "nzroll", "alt", "climb", "speed",
                             "heading", "mode", "param"]))
def test_nan_and_inf_are_denied_in_every_mode(trimmed, value, field):
    for mode in (CustomMode.ATTITUDE, CustomMode.PILOT, CustomMode.AUTOPILOT):
        core = fresh_core(trimmed, mode)
        cmd = {"alpha": C.SetAttitudeTarget(alpha_deg=value),
               "beta": C.SetAttitudeTarget(beta_deg=value),
               "roll": C.SetAttitudeTarget(roll_deg=value),
               "nz": C.SetLoadFactor(value), "nzroll": C.SetLoadFactor(2.0, value),
               "alt": C.SetAltitude(value), "climb": C.SetAltitude(4000.0, value),
               "speed": C.SetAirspeed(value), "heading": C.SetHeading(value),
               "mode": C.SetMode(value), "param": C.SetParam("BS_K1", value)}[field]
        before = core.targets, core.params
        res = C.handle(core, cmd)
        assert res.result == R.DENIED, (mode, field, res)
        assert "finite" in res.reason
        assert (core.targets, core.params) == before


def test_out_of_envelope_is_denied_with_the_field_named(trimmed):
    core = fresh_core(trimmed)
    for cmd, name in ((C.SetAttitudeTarget(alpha_deg=60.0), "alpha_deg"),
                      (C.SetAttitudeTarget(beta_deg=-25.0), "beta_deg"),
                      (C.SetAttitudeTarget(roll_deg=120.0), "roll_deg"),
                      (C.SetAirspeed(20.0), "airspeed_mps")):
        res = C.handle(core, cmd)
        assert res.result == R.DENIED and name in res.reason
    C.handle(core, C.SetMode(CustomMode.PILOT))
    assert C.handle(core, C.SetLoadFactor(12.0)).result == R.DENIED
    assert C.handle(core, C.SetLoadFactor(-4.0)).result == R.DENIED
    C.handle(core, C.SetMode(CustomMode.AUTOPILOT))
    assert C.handle(core, C.SetAltitude(50000.0)).result == R.DENIED
    assert C.handle(core, C.SetAltitude(4000.0, 500.0)).result == R.DENIED
    assert C.handle(core, C.SetAltitude(4000.0, 0.0)).result == R.DENIED
    # the AUTOPILOT bank limit is tighter than the ATTITUDE roll limit
    res = C.handle(core, C.SetAttitudeTarget(roll_deg=45.0))
    assert res.result == R.DENIED and "roll_deg" in res.reason


# ---------------------------------------------------------------------------------------
# mode table, wrong-mode targets, guards
# ---------------------------------------------------------------------------------------


def test_before_reset_only_params_are_accepted():
    core = AutopilotCore(ControlParams())
    assert C.handle(core, C.SetMode(CustomMode.PILOT)).result == R.TEMPORARILY_REJECTED
    assert C.handle(core, C.SetAirspeed(200.0)).result == R.TEMPORARILY_REJECTED
    assert C.handle(core, C.SetParam("BS_K1", 6.0)).accepted
    assert core.params.k1 == 6.0


def test_mode_table(trimmed):
    core = fresh_core(trimmed)
    assert core.mode == CustomMode.ATTITUDE
    assert C.handle(core, C.SetMissionTargets(roll_rad=0.1)).result == R.TEMPORARILY_REJECTED
    assert C.handle(core, C.SetMode(99)).result == R.DENIED
    assert C.handle(core, C.SetMode(2.5)).result == R.DENIED
    res = C.handle(core, C.SetMode(CustomMode.ATTITUDE))
    assert res.accepted and "already" in res.reason
    for a in TRANSITIONS:
        for b in TRANSITIONS[a]:
            core = fresh_core(trimmed, a)
            assert C.handle(core, C.SetMode(int(b))).accepted, (a, b)
            assert core.mode == b
    assert C.handle(core, "not a command").result == R.UNSUPPORTED


def test_mission_mode_takes_only_guidance_targets(trimmed):
    core = fresh_core(trimmed, CustomMode.AUTOPILOT)
    assert C.handle(core, C.SetMode(CustomMode.MISSION)).accepted
    assert core.targets.lateral == LateralMode.ROLL_HOLD
    assert C.handle(core, C.SetAltitude(5000.0)).result == R.TEMPORARILY_REJECTED
    assert C.handle(core, C.SetHeading(90.0)).result == R.TEMPORARILY_REJECTED
    assert C.handle(core, C.SetAttitudeTarget(roll_deg=10.0)).result == R.TEMPORARILY_REJECTED
    res = C.handle(core, C.SetMissionTargets(roll_rad=2.0, altitude_m=3200.0,
                                             climb_rate_mps=10.0, airspeed_mps=190.0))
    assert res.accepted
    t = core.targets
    assert t.roll_rad == pytest.approx(core.params.mission_bank_max_rad)  # limited
    assert (t.altitude_m, t.climb_rate_mps, t.airspeed_mps) == (3200.0, 10.0, 190.0)
    assert C.handle(core, C.SetMissionTargets(altitude_m=1e6)).result == R.DENIED
    assert C.handle(core, C.SetMissionTargets(airspeed_mps=math.nan)).result == R.DENIED
    assert C.handle(core, C.SetAirspeed(200.0)).accepted


def test_targets_in_the_wrong_mode_are_temporarily_rejected(trimmed):
    core = fresh_core(trimmed)  # ATTITUDE
    for cmd in (C.SetLoadFactor(2.0), C.SetAltitude(4000.0), C.SetHeading(90.0)):
        res = C.handle(core, cmd)
        assert res.result == R.TEMPORARILY_REJECTED and "mode" in res.reason
    assert C.handle(core, C.SetAttitudeTarget(alpha_deg=5.0, roll_deg=30.0)).accepted
    assert core.targets.alpha_rad == pytest.approx(math.radians(5.0))
    assert C.handle(core, C.SetAirspeed(190.0)).accepted
    C.handle(core, C.SetMode(CustomMode.PILOT))
    assert C.handle(core, C.SetAttitudeTarget(alpha_deg=5.0)).result == R.TEMPORARILY_REJECTED
    assert C.handle(core, C.SetAttitudeTarget(roll_deg=20.0)).accepted
    assert C.handle(core, C.SetLoadFactor(2.0, 10.0)).accepted
    assert core.targets.nz_g == 2.0 and core.targets.roll_rad == pytest.approx(math.radians(10))
    assert core.targets.airspeed_mps == 190.0  # the speed target survives mode changes
    C.handle(core, C.SetMode(CustomMode.AUTOPILOT))
    assert C.handle(core, C.SetLoadFactor(2.0)).result == R.TEMPORARILY_REJECTED
    assert C.handle(core, C.SetAltitude(4000.0, -20.0)).accepted
    assert core.targets.climb_rate_mps == 20.0  # a magnitude
    assert C.handle(core, C.SetHeading(450.0)).accepted
    assert core.targets.heading_rad == pytest.approx(math.radians(90.0))


def test_guards(trimmed):
    x, thr = trimmed
    core = fresh_core(trimmed)
    nav = nav_of(x, 0.0, thr)
    p = ControlParams()
    assert guard(CustomMode.PILOT, nav, p) is None
    assert "alpha" in guard(CustomMode.PILOT, replace(nav, alpha_rad=math.radians(50)), p)
    assert "airspeed" in guard(CustomMode.PILOT, replace(nav, airspeed_mps=40.0), p)
    assert "roll" in guard(CustomMode.AUTOPILOT, replace(nav, phi_rad=math.radians(75)), p)
    core.step(replace(nav, alpha_rad=math.radians(50)))
    res = C.handle(core, C.SetMode(CustomMode.PILOT))
    assert res.result == R.TEMPORARILY_REJECTED and "alpha" in res.reason
    assert core.mode == CustomMode.ATTITUDE


def test_mission_to_autopilot_in_a_steep_turn_rolls_out(trimmed):
    """A MISSION turn at its 60 deg bank limit (beyond 2x AUTOPILOT's 30 deg): the switch to
    AUTOPILOT is accepted and its entry holds the present heading at most LIM_BANK (it rolls
    out); from PILOT the same bank is refused."""
    x, thr = trimmed
    p = ControlParams()
    steep = replace(nav_of(x, 0.0, thr), phi_rad=math.radians(62.0), psi_rad=0.7)
    assert guard(CustomMode.AUTOPILOT, steep, p, CustomMode.MISSION) is None
    assert "roll" in guard(CustomMode.AUTOPILOT, steep, p, CustomMode.PILOT)
    core = AutopilotCore(p)
    core.reset(steep, CustomMode.MISSION)
    assert C.handle(core, C.SetMode(CustomMode.AUTOPILOT)).accepted
    t = core.targets
    assert core.mode == CustomMode.AUTOPILOT and t.lateral == LateralMode.HEADING_HOLD
    assert t.heading_rad == pytest.approx(0.7) and abs(t.roll_rad) <= p.bank_max_rad
    core = AutopilotCore(p)
    core.reset(steep, CustomMode.PILOT)
    res = C.handle(core, C.SetMode(CustomMode.AUTOPILOT))
    assert res.result == R.TEMPORARILY_REJECTED and "roll" in res.reason


def test_set_param(trimmed):
    core = fresh_core(trimmed)
    assert C.handle(core, C.SetParam("BS_K2", 12.0)).accepted and core.params.k2 == 12.0
    assert C.handle(core, C.SetParam("bs_k2", 11.0)).accepted and core.params.k2 == 11.0
    assert C.handle(core, C.SetParam("BS_K2", 1000.0)).result == R.DENIED
    assert C.handle(core, C.SetParam("NO_SUCH_PARAM", 1.0)).result == R.DENIED
    assert C.handle(core, C.SetParam("PF_SUBSTEPS", 2.5)).result == R.DENIED
    assert C.handle(core, C.SetParam("PF_SUBSTEPS", 2.0)).accepted
    assert core.params.prefilter_substeps == 2 and isinstance(core.params.prefilter_substeps, int)
    res = C.handle(core, C.SetParam("LIM_BANK", math.radians(85)))  # > roll limit
    assert res.result == R.DENIED and "bank_max_rad" in res.reason


def test_a_range_end_sent_as_float32_is_that_end(trimmed):
    """PARAM_SET carries float32: 0.02, BS_MBIAS_TAU's lower end, arrives as 0.0199999995
    and is the end itself; a float32 value just outside an end is refused; the scenario
    check judges a value as the handler will."""
    from gcs_tools.flight.scenario import check_params

    core = fresh_core(trimmed)
    lo = PARAM_TABLE["BS_MBIAS_TAU"].min_value
    sent = float(np.float32(lo))
    assert sent < lo
    assert C.handle(core, C.SetParam("BS_MBIAS_TAU", sent)).accepted
    assert core.params.moment_bias_tau_s == lo
    below = float(np.nextafter(np.float32(lo), np.float32(0.0)))
    res = C.handle(core, C.SetParam("BS_MBIAS_TAU", below))
    assert res.result == R.DENIED and "BS_MBIAS_TAU" in res.reason
    check_params({"BS_MBIAS_TAU": lo})
    with pytest.raises(ValueError, match="BS_MBIAS_TAU"):
        check_params({"BS_MBIAS_TAU": below})


def test_param_table_is_consistent():
    p = ControlParams().validate()
    for name, spec in PARAM_TABLE.items():
        assert len(name) <= 16 and name == name.upper()
        assert hasattr(p, spec.field), name
        assert spec.min_value <= getattr(p, spec.field) <= spec.max_value, name
    assert {s.field for s in PARAM_TABLE.values()} == set(p.__dataclass_fields__)


def test_params_validate_names_the_field():
    with pytest.raises(ValueError, match="k1"):
        replace(ControlParams(), k1=-1.0).validate()
    with pytest.raises(ValueError, match="alpha_zeta"):
        replace(ControlParams(), alpha_zeta=0.0).validate()
    with pytest.raises(ValueError, match="nz_min_g"):
        replace(ControlParams(), nz_min_g=10.0).validate()
    with pytest.raises(ValueError, match="ki_beta"):
        replace(ControlParams(), ki_beta=math.nan).validate()


# ---------------------------------------------------------------------------------------
# timing on the simulation clock
# ---------------------------------------------------------------------------------------


def test_steps_on_the_simulation_clock(trimmed):
    x, thr = trimmed
    core = fresh_core(trimmed)
    nav = nav_of(x, 0.0, thr)
    c0, d0 = core.step(nav)
    c1, d1 = core.step(replace(nav, time_s=0.005))  # between control instants: held
    assert c1 is c0 and d1 is d0
    c2, d2 = core.step(replace(nav, time_s=0.010))
    assert d2.time_s == 0.010
    c3, d3 = core.step(replace(nav, time_s=0.0))  # time went back: the plant restarted
    assert d3.time_s == 0.0 and core.mode == CustomMode.ATTITUDE
    c4, _ = core.step(replace(nav, time_s=0.02, alpha_rad=math.nan))  # bad frame: held
    assert c4 is c3
    # a bad very first frame does not crash either: the measured surfaces are held
    fresh = AutopilotCore(ControlParams())
    c5, d5 = fresh.step(replace(nav, airspeed_mps=math.inf))
    assert not fresh.is_reset and c5.elevator_rad == nav.elevator_rad
    assert math.isnan(d5.alpha_ref_rad)


# ---------------------------------------------------------------------------------------
# bumpless switching on the design model
# ---------------------------------------------------------------------------------------


def fly(trimmed, schedule, t_end):
    """Closed loop on the on-board-model 6-DOF; schedule: {step index: [commands]}."""
    x, thr = trimmed
    x = x.copy()
    core = AutopilotCore(ControlParams())
    core.reset(nav_of(x, 0.0, thr))
    cmd = (thr, x[13], x[14], x[15])
    us, nzs, modes = [], [], []
    for k in range(int(round(t_end / DT))):
        nav = nav_of(x, k * DT, cmd[0])
        for c in schedule.get(k, []):
            res = C.handle(core, c)
            assert res.accepted, (k, c, res)
        out, diag = core.step(nav)
        cmd = (out.throttle, out.elevator_rad, out.aileron_rad, out.rudder_rad)
        us.append(cmd[1:])
        nzs.append(nav.nz_g)
        modes.append(diag.mode)
        x = rk4(rk4(x, cmd, DT / 2), cmd, DT / 2)
    return np.array(us), np.array(nzs), modes


def test_bumpless_mode_switches(trimmed):
    """Switch ATTITUDE -> PILOT -> AUTOPILOT -> ATTITUDE while manoeuvring: the surface
    commands stay continuous (no larger step than the manoeuvre itself produces) and the
    load factor stays where it was when PILOT takes over."""
    k = lambda t: int(round(t / DT))  # noqa: E731
    schedule = {
        k(0.5): [C.SetAttitudeTarget(alpha_deg=6.0, roll_deg=20.0)],
        k(3.0): [C.SetMode(CustomMode.PILOT)],
        k(4.0): [C.SetLoadFactor(1.5, 0.0)],
        k(7.0): [C.SetMode(CustomMode.AUTOPILOT)],
        k(11.0): [C.SetMode(CustomMode.ATTITUDE)],
    }
    us, nzs, modes = fly(trimmed, schedule, 13.0)
    du = np.abs(np.diff(us, axis=0))
    # steps right after a reference step (0.5 s, 4 s) are the manoeuvre's own scale
    manoeuvre = max(du[k(0.5):k(0.5) + 20].max(), du[k(4.0):k(4.0) + 20].max())
    rate_step = np.radians([60.0, 80.0, 120.0]) * DT  # what the actuators follow in a step
    for t_switch in (3.0, 7.0, 11.0):
        i = k(t_switch)
        around = du[i - 1:i + 30]
        assert np.all(around <= 0.75 * rate_step), (t_switch, np.degrees(around.max(axis=0)))
        assert around.max() < manoeuvre
        assert modes[i] != modes[i - 1]
    # PILOT takes the present load factor as its target: n_z holds through the switch
    i = k(3.0)
    assert np.max(np.abs(nzs[i:i + 100] - nzs[i - 1])) < 0.05
    assert np.all(np.isfinite(us))


def test_roll_rate_stick_commands(trimmed):
    """PILOT_ROLL_MODE: changed only outside PILOT; in mode 1 the lateral input is a roll
    rate (a roll angle is refused with the reason), in mode 0 a roll angle (a rate is)."""
    core = fresh_core(trimmed)
    assert C.handle(core, C.SetParam("PILOT_ROLL_MODE", 1.0)).accepted
    assert C.handle(core, C.SetMode(int(CustomMode.PILOT))).accepted
    assert core.targets.roll_rate_rad_s == 0.0  # entry: the wings held
    res = C.handle(core, C.SetParam("PILOT_ROLL_MODE", 0.0))
    assert res.result == R.TEMPORARILY_REJECTED and "outside PILOT" in res.reason
    assert C.handle(core, C.SetLoadFactor(2.0, None, 90.0)).accepted
    assert core.targets.roll_rate_rad_s == pytest.approx(math.radians(90.0))
    assert C.handle(core, C.SetLoadFactor(2.0, None, 181.0)).result == R.DENIED
    res = C.handle(core, C.SetLoadFactor(2.0, 30.0))
    assert res.result == R.DENIED and "roll_rate_dps" in res.reason
    assert C.handle(core, C.SetAttitudeTarget(None, None, 30.0)).result == R.DENIED
    assert C.handle(core, C.SetMode(int(CustomMode.ATTITUDE))).accepted
    assert C.handle(core, C.SetParam("PILOT_ROLL_MODE", 0.0)).accepted
    assert C.handle(core, C.SetMode(int(CustomMode.PILOT))).accepted
    res = C.handle(core, C.SetLoadFactor(2.0, None, 10.0))
    assert res.result == R.DENIED and "PILOT_ROLL_MODE 1" in res.reason
