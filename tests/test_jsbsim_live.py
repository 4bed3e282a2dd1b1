"""JSBSim's F-16 with the live ``SIM_*`` parameters (``sitl.simparams``) and trimmed in a
climb (the leftovers of issue 15).

Sans-IO first: the lockstep server in front of JSBSim answers PARAM_SET as on our plant and
JSBSim flies the new air from the named control-period boundary (its own air-relative speed
is the ground velocity less the wind set), turbulence drawn by our sky, still air again.
Then the real path on 127.0.0.1: ``f16-sitl serve --plant jsbsim --sim-params --gamma-deg
3`` and ``f16-autopilot``, a pymavlink ground station setting SIM_WIND_SPD through the
autopilot, the plant's log holding the wind from the sample the plant named. And the
climbing trim flown open loop. Simulation time and records only; no wall clock."""

from __future__ import annotations

import csv
import math
import re
import signal
import sys
from pathlib import Path

import numpy as np
import pytest
from pymavlink.dialects.v20 import all as mav
from test_autopilot_process import LISTENING, Proc, Station, start_autopilot

from autopilot import protocol
from autopilot.mavlink.codec import encode_actuator_controls
from sitl.clock import MAX_SPEED, PacingConfig
from sitl.eom import dcm_nb
from sitl.jsbsim.environment import N_JSBSIM_INPUT, JsbsimEnvironment
from sitl.jsbsim.plant import JsbsimPlant
from sitl.jsbsim.trim import trim_jsbsim
from sitl.plant import build_params
from sitl.server import PlantServer, ServerConfig
from sitl.trim import TrimTarget
from sitl.units import FT_TO_M, RAD_TO_DEG

PY = sys.executable
A = ("127.0.0.1", 40002)
PERIOD_US = 10_000
PLANT = (protocol.PLANT_SYSID, protocol.PLANT_COMPID)
ALT_M, VT_MPS = 4500.0, 175.0


@pytest.fixture(scope="module")
def params() -> np.ndarray:
    return build_params()


def _server(params: np.ndarray, live: bool) -> tuple[PlantServer, JsbsimEnvironment]:
    env = JsbsimEnvironment(TrimTarget(ALT_M, VT_MPS), params)
    x0 = env.initial_state(env.trim.state)
    s = PlantServer(ServerConfig(pacing=PacingConfig(speed=MAX_SPEED), record=True,
                                 live_params=live, session_id=7),
                    params, x0, np.asarray(env.trim.controls, dtype=float), 0.0, env)
    return s, env


def _param_set(name: str, value: float) -> bytes:
    enc = mav.MAVLink(None, 255, 190)
    return bytes(mav.MAVLink_param_set_message(*PLANT, name.encode(), value,
                                               mav.MAV_PARAM_TYPE_REAL32).pack(enc))


def _texts(out: list[tuple[bytes, object]]) -> list[str]:
    dec = mav.MAVLink(None)
    return [m.text for d, _ in out for m in dec.parse_buffer(d) or []
            if m.get_type() == "STATUSTEXT"]


def _fly(s: PlantServer, env: JsbsimEnvironment, steps: int, sets: dict[int, list[bytes]],
         probe: dict[int, tuple[float, ...]] | None = None
         ) -> tuple[list[bytes], list[tuple[bytes, object]]]:
    """Answer ``steps`` samples with the trim controls, ``sets[k]`` before the k-th answer;
    ``probe[k]``: JSBSim's wind NED [m/s] and true airspeed [m/s] after the k-th step."""
    u0 = env.trim.controls
    frames, others = [], []
    hello = mav.MAVLink_heartbeat_message(6, 8, 0, 0, 4, 3).pack(mav.MAVLink(None, 1, 1))
    s.on_datagram(bytes(hello), A, 0.0)
    f = env.plant.fdm
    for k in range(steps):
        out = s.datagrams_to_send()
        frames += [d for d, _ in out if len(d) > 200]  # the samples
        others += [(d, a) for d, a in out if len(d) <= 200]
        for data in sets.get(k, []):
            s.on_datagram(data, A, 0.0)
        s.on_datagram(encode_actuator_controls(k * PERIOD_US, u0[1], u0[2], u0[3], u0[0],
                                               0), A, 0.0)
        if probe is not None:
            probe[k] = tuple(float(f[f"atmosphere/wind-{a}-fps"]) * FT_TO_M
                             for a in ("north", "east", "down")) + (
                float(f["velocities/vtrue-fps"]) * FT_TO_M,)
    others += s.datagrams_to_send()
    return frames, others


def test_jsbsim_flies_the_live_sim_parameters_from_the_boundary(params) -> None:
    plain, env_plain = _server(params, live=False)
    live, env_live = _server(params, live=True)
    assert _fly(plain, env_plain, 10, {})[0] == _fly(live, env_live, 10, {})[0], \
        "no change: the same bytes as without live parameters"
    s, env = _server(params, live=True)
    probe: dict[int, tuple[float, ...]] = {}
    sets = {10: [_param_set("SIM_WIND_SPD", 20.0), _param_set("SIM_WIND_Z", 2.0)],
            30: [_param_set("SIM_WIND_TURB", 2.0)],
            40: [_param_set("SIM_WIND_SPD", math.nan)],
            50: [_param_set(n, 0.0) for n in ("SIM_WIND_SPD", "SIM_WIND_Z", "SIM_WIND_TURB")]}
    _, out = _fly(s, env, 60, sets, probe)
    texts = _texts(out)
    assert "SIM_WIND_SPD=20 from t=0.100s" in texts and "SIM_WIND_Z=2 from t=0.100s" in texts
    assert "SIM_WIND_TURB=2 from t=0.300s" in texts
    assert any(t.startswith("SIM_WIND_SPD refused: nan") for t in texts)
    assert s.sim_params is not None and s.sim_params.counters.refused == 1
    log = {t: (x, u) for t, x, u in s.take_released()}
    assert all(len(u) == N_JSBSIM_INPUT for _, u in log.values())  # + extras
    assert np.all(log[100_000][1][4:7] == 0.0), "the sample at the change: still air before"
    # from t = 0.1 s: 20 m/s from the north, 2 m/s up, in JSBSim's own wind, and JSBSim's
    # air-relative speed is |ground velocity - wind| (FGAuxiliary's vtrue)
    for k in (10, 20, 29):
        x, u = log[(k + 1) * PERIOD_US]
        assert u[4:7] == pytest.approx([-20.0, 0.0, -2.0], abs=1e-12)
        assert probe[k][:3] == pytest.approx([-20.0, 0.0, -2.0], abs=1e-9)
        v_ned = np.array(dcm_nb(*x[6:10])).reshape(3, 3) @ x[3:6]
        assert probe[k][3] == pytest.approx(float(np.linalg.norm(v_ned - u[4:7])), abs=1e-6)
    # moderate Dryden turbulence from t = 0.3 s (our sky's draw), flown by JSBSim
    gusty = np.array([log[(k + 1) * PERIOD_US][1][4:7] for k in range(30, 50)])
    assert np.std(gusty, axis=0).min() > 1e-3 and np.all(gusty[:, 0] != -20.0)
    assert probe[49][:3] == pytest.approx(gusty[-1], abs=1e-9)
    # still air again from t = 0.5 s: no wind in JSBSim, a period flown in one call again
    for k in (50, 59):
        assert np.all(log[(k + 1) * PERIOD_US][1][4:10] == 0.0)
        assert probe[k][:3] == (0.0, 0.0, 0.0)
    assert env.sky is None


def _gamma_deg(x: np.ndarray) -> float:
    v_ned = np.array(dcm_nb(*x[6:10])).reshape(3, 3) @ x[3:6]
    return math.asin(-v_ned[2] / float(np.linalg.norm(v_ned))) * RAD_TO_DEG


def test_a_climbing_trim_holds_its_flight_path_open_loop(params) -> None:
    plant = JsbsimPlant()
    tr = trim_jsbsim(TrimTarget(ALT_M, VT_MPS, 5.0), plant, params)
    assert tr.residual < 1e-9
    assert _gamma_deg(tr.state) == pytest.approx(5.0, abs=1e-9)
    gammas = [_gamma_deg(plant.step(tr.controls, 100)) for _ in range(10)]  # 5 s at 5 ms
    # within 0.1 deg for 5 s with the controls held (measured 4.966 deg at 5 s: the climb
    # of 76 m into thinner air takes 0.8 % of the dynamic pressure, the path bends down)
    assert max(abs(g - 5.0) for g in gammas) < 0.1


def test_serve_jsbsim_climbing_with_live_wind_through_the_autopilot(tmp_path: Path) -> None:
    log_path = tmp_path / "plant.csv"
    plant = Proc([PY, "-m", "sitl.cli", "serve", "--plant", "jsbsim", "--altitude-m", "4500",
                  "--airspeed-mps", "175", "--gamma-deg", "3", "--listen", "127.0.0.1:0",
                  "--speed", "4", "--sim-params", "--log-csv", str(log_path), "--quiet"])
    ap = None
    st = Station()
    try:
        plant_port = int(plant.wait_line(LISTENING.pattern).group(2))
        ap, _ = start_autopilot("--sim", f"127.0.0.1:{plant_port}",
                                "--gcs", f"127.0.0.1:{st.port}")
        st.wait("HEARTBEAT", timeout=30.0)
        st.wait("ATTITUDE", timeout=30.0)  # flying
        st.send(mav.MAVLink_param_set_message(*PLANT, b"SIM_WIND_SPD", 15.0,
                                              mav.MAV_PARAM_TYPE_REAL32))
        # liveness bound for a loaded machine (wall clock), not a measurement
        answer = st.wait("PARAM_VALUE", lambda m: m.get_srcComponent() == PLANT[1]
                         and m.param_id == "SIM_WIND_SPD", timeout=30.0)
        assert answer.param_value == 15.0
        text = st.wait("STATUSTEXT", lambda m: m.text.startswith("SIM_WIND_SPD=15"))
        t_change_us = round(float(re.search(r"t=([\d.]+)s", text.text).group(1)) * 1e6)
        st.send(mav.MAVLink_param_set_message(*PLANT, b"SIM_WIND_TURB", 7.0,
                                              mav.MAV_PARAM_TYPE_REAL32))
        reason = st.wait("STATUSTEXT", lambda m: m.text.startswith("SIM_WIND_TURB refused"))
        assert "7 not in 0..3" in reason.text
        st.wait("ATTITUDE", lambda m: m.time_boot_ms > t_change_us / 1000 + 200, timeout=30.0)
    finally:
        rc_plant = plant.stop(signal.SIGINT)
        if ap is not None:
            ap.stop(signal.SIGTERM)
        st.close()
    assert rc_plant == 0
    final = next(line for line in plant.lines if "final:" in line)
    assert "sim_set=1 " in final and "sim_refused=1 " in final
    with log_path.open() as f:
        rows = list(csv.DictReader(f))
    x0 = np.array([float(rows[0][f"x{i}"]) for i in range(19)])
    assert _gamma_deg(x0) == pytest.approx(3.0, abs=1e-6), "served from the climbing trim"
    assert int(rows[-1]["time_usec"]) > t_change_us + PERIOD_US
    for r in rows:
        wind_n, wind_e = float(r["u4"]), float(r["u5"])
        if int(r["time_usec"]) <= t_change_us:
            assert wind_n == 0.0 and wind_e == 0.0, r["time_usec"]
        else:  # the step from the named sample on flies in 15 m/s from the north
            assert wind_n == pytest.approx(-15.0) and wind_e == pytest.approx(0.0)
