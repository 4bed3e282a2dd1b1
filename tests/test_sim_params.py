"""The plant's live ``SIM_*`` parameters (``sitl.simparams``) and their routing through the
autopilot (``autopilot.mavlink.gcs.routing``).

Sans-IO first: the table's validation, the plant server answering and flying a change from
the next control-period boundary (and staying byte-identical while every value is 0), the
ground-station endpoint forwarding by target system and component. Then real processes on
127.0.0.1: ``f16-sitl serve --sim-params`` and ``f16-autopilot``; a pymavlink ground station
and ``f16-gcs param --component 51`` on the autopilot's ports set SIM_WIND_SPD on the
plant's component, read it back, are refused NaN and out-of-range values with a reason, and
the plant's state log holds the wind from the sample the plant named on.
"""

from __future__ import annotations

import csv
import math
import re
import signal
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from pymavlink.dialects.v20 import all as mav
from test_autopilot_process import LISTENING, Proc, Station, start_autopilot

from autopilot import protocol
from autopilot.control.params import ControlParams
from autopilot.core import AutopilotCore
from autopilot.mavlink.codec import encode_actuator_controls
from autopilot.mavlink.gcs import GcsEndpoint
from sitl.clock import MAX_SPEED, PacingConfig
from sitl.environment import Environment, PlantEnvironment
from sitl.plant import DEFAULT_PLANT_DT_S, N_INPUT, PlantConfig
from sitl.server import PlantServer, ServerConfig
from sitl.simparams import ParamRequest, SimParamTable
from sitl.trim import TrimTarget, trim

PY = sys.executable
A = ("127.0.0.1", 40001)
PERIOD_US = 10_000
PLANT = (protocol.PLANT_SYSID, protocol.PLANT_COMPID)


def _set(name: str, value: float) -> ParamRequest:
    return ParamRequest("PARAM_SET", *PLANT, param_id=name, param_value=value)


def _decoded(out: list[tuple[bytes, object]]) -> list[object]:
    dec = mav.MAVLink(None)
    msgs = []
    for data, _addr in out:
        msgs += [m for m in dec.parse_buffer(data) or [] if m.get_type() != "BAD_DATA"]
    return msgs


# --- the table ---------------------------------------------------------------------------
def test_table_validates_and_counts():
    t = SimParamTable.still()
    names = [m.param_id for m in t.handle(ParamRequest("PARAM_REQUEST_LIST", *PLANT), 0)]
    assert names == ["SIM_WIND_SPD", "SIM_WIND_DIR", "SIM_WIND_Z", "SIM_WIND_TURB"]
    for name, bad in (("SIM_WIND_SPD", math.nan), ("SIM_WIND_SPD", 150.0),
                      ("SIM_WIND_SPD", -1.0), ("SIM_WIND_TURB", 1.5), ("SIM_WIND_TURB", 4.0),
                      ("SIM_WIND_DIR", math.inf)):
        value, text = t.handle(_set(name, bad), 0)
        assert value.param_value == 0.0, "the old value goes back"
        assert text.severity == mav.MAV_SEVERITY_WARNING and "refused" in text.text
    assert t.counters.refused == 6 and not t.pending and t.take_change() is None
    (text,) = t.handle(_set("SIM_NOPE", 1.0), 0)
    assert "unknown" in text.text and t.counters.unknown == 1
    value, text = t.handle(_set("SIM_WIND_SPD", 12.5), 1_230_000)
    assert value.param_value == 12.5 and text.text == "SIM_WIND_SPD=12.5 from t=1.230s"
    t.handle(_set("SIM_WIND_TURB", 2.0), 1_230_000)
    wind, turbulence = t.take_change()
    assert (wind.speed_mps, turbulence.level) == (12.5, "moderate") and not t.pending
    (read,) = t.handle(ParamRequest("PARAM_REQUEST_READ", *PLANT, param_index=3), 0)
    assert (read.param_id, read.param_value) == ("SIM_WIND_TURB", 2.0)


# --- the plant server --------------------------------------------------------------------
@pytest.fixture(scope="module")
def trimmed(hifi_params):
    config = PlantConfig(aero="hifi")
    r = trim(TrimTarget(4500.0, 175.0), config, hifi_params)
    return hifi_params, r.state.copy(), np.asarray(r.controls, dtype=float).copy(), config


def _server(trimmed, live: bool) -> PlantServer:
    params, x0, u0, config = trimmed
    env = PlantEnvironment(Environment(), params, DEFAULT_PLANT_DT_S, PERIOD_US * 1e-6,
                           config.geometry.span_m)
    return PlantServer(ServerConfig(pacing=PacingConfig(speed=MAX_SPEED), record=True,
                                    live_params=live, session_id=7),
                       params, x0, u0, 0.0, env)


def _param_set(name: str, value: float) -> bytes:
    enc = mav.MAVLink(None, 255, 190)
    return bytes(mav.MAVLink_param_set_message(*PLANT, name.encode(), value,
                                               mav.MAV_PARAM_TYPE_REAL32).pack(enc))


def _fly(s: PlantServer, u0: np.ndarray, steps: int, sets: dict[int, bytes]
         ) -> tuple[list[bytes], list[tuple[bytes, object]]]:
    """Answer ``steps`` samples with ``u0``, ``sets[k]`` sent before the k-th answer: (the
    samples, the other datagrams)."""
    frames, others = [], []
    hello = mav.MAVLink_heartbeat_message(6, 8, 0, 0, 4, 3).pack(mav.MAVLink(None, 1, 1))
    s.on_datagram(bytes(hello), A, 0.0)
    for k in range(steps):
        out = s.datagrams_to_send()
        frames += [d for d, _ in out if len(d) > 200]  # the samples
        others += [(d, a) for d, a in out if len(d) <= 200]
        if k in sets:
            s.on_datagram(sets[k], A, 0.0)
        s.on_datagram(encode_actuator_controls(k * PERIOD_US, u0[1], u0[2], u0[3], u0[0],
                                               0), A, 0.0)
    return frames, others


def test_server_is_byte_identical_while_still_and_flies_a_change_from_the_boundary(trimmed):
    _, _, u0, _ = trimmed
    plain = _server(trimmed, live=False)
    live = _server(trimmed, live=True)
    assert _fly(plain, u0, 20, {})[0] == _fly(live, u0, 20, {})[0], "no change: same bytes"
    assert live.sim_params is not None
    live.on_datagram(_param_set("SIM_WIND_SPD", 0.0), A, 0.0)  # a no-op set: answered
    kinds = [m.get_type() for m in _decoded(live.datagrams_to_send())][-2:]
    assert kinds == ["PARAM_VALUE", "STATUSTEXT"] and not live.sim_params.pending
    s = _server(trimmed, live=True)
    _, out = _fly(s, u0, 30, {10: _param_set("SIM_WIND_SPD", 20.0),
                              12: _param_set("SIM_WIND_DIR", 90.0),
                              14: _param_set("SIM_WIND_SPD", math.nan)})
    texts = [m.text for m in _decoded(out) if m.get_type() == "STATUSTEXT"]
    assert "SIM_WIND_SPD=20 from t=0.100s" in texts and "SIM_WIND_DIR=90 from t=0.120s" in texts
    assert any(t.startswith("SIM_WIND_SPD refused: nan") for t in texts)
    assert s.sim_params.counters.refused == 1 and s.counters.ignored == 1  # the hello
    log = s.take_released()
    assert all(len(u) == N_INPUT for _, _, u in log)
    wind = {t: u[4:7] for t, _, u in log}
    assert np.all(wind[100_000] == 0.0), "the sample at the change: still air before it"
    assert wind[110_000] == pytest.approx([-20.0, 0.0, 0.0]), "from the north, from t=0.1 s"
    assert wind[130_000] == pytest.approx([0.0, -20.0, 0.0], abs=1e-12), "from the east"
    assert wind[290_000] == pytest.approx([0.0, -20.0, 0.0], abs=1e-12), "NaN refused"


# --- routing in the autopilot's ground-station endpoint ----------------------------------
def test_endpoint_routes_by_target_component_and_answers_the_asker():
    gcs = GcsEndpoint(AutopilotCore(ControlParams()))
    station = ("127.0.0.1", 14550)
    gcs.feed(_param_set("SIM_WIND_SPD", 5.0), station, 0.0, 0.0)
    (fwd,) = gcs.take_for_plant()
    (m,) = mav.MAVLink(None).parse_buffer(fwd)
    assert (m.get_type(), m.param_id, m.param_value) == ("PARAM_SET", "SIM_WIND_SPD", 5.0)
    assert (m.get_srcSystem(), m.get_srcComponent()) == (255, 190), "sender kept"
    assert gcs.routed_to_plant == 1
    # addressed to the autopilot itself: handled here, nothing for the plant
    enc = mav.MAVLink(None, 255, 190)
    gcs.feed(bytes(mav.MAVLink_param_request_read_message(1, 1, b"BS_K1", -1).pack(enc)),
             station, 0.0, 0.0)
    assert gcs.take_for_plant() == []
    gcs.datagrams_to_send()
    value = mav.MAVLink_param_value_message(b"SIM_WIND_SPD", 5.0, mav.MAV_PARAM_TYPE_REAL32,
                                            4, 0)
    plant = mav.MAVLink(None, *PLANT)
    back = mav.MAVLink(None).parse_buffer(bytes(value.pack(plant)))[0]
    assert gcs.from_plant(back, *PLANT, back.get_seq())
    (data, addr), = gcs.datagrams_to_send()
    (m,) = mav.MAVLink(None).parse_buffer(data)
    assert addr == station and (m.get_srcComponent(), m.param_value) == (PLANT[1], 5.0)
    assert not gcs.from_plant(back, 1, 1, 0), "only the plant's own answers"


# --- real processes ----------------------------------------------------------------------
def _wait_param(st: Station, value: float | None = None, timeout_s: float = 30.0):
    # timeout_s: a liveness bound (wall clock) for a loaded machine, not a measurement
    return st.wait("PARAM_VALUE", lambda m: m.get_srcComponent() == PLANT[1]
                   and m.param_id == "SIM_WIND_SPD"
                   and (value is None or m.param_value == value), timeout=timeout_s)


def _read_plant_wind(st: Station) -> float:
    """SIM_WIND_SPD read through the autopilot (asked again if an answer was lost: UDP)."""
    for _attempt in range(3):
        st.send(mav.MAVLink_param_request_read_message(*PLANT, b"SIM_WIND_SPD", -1))
        try:
            return float(_wait_param(st, timeout_s=10.0).param_value)
        except AssertionError:
            continue
    raise AssertionError("no SIM_WIND_SPD from the plant")


def test_set_the_plant_wind_through_the_autopilot(tmp_path: Path):
    log_path = tmp_path / "plant.csv"
    plant = Proc([PY, "-m", "sitl.cli", "serve", "--altitude-m", "4500",
                  "--airspeed-mps", "175", "--listen", "127.0.0.1:0", "--speed", "4",
                  "--sim-params", "--log-csv", str(log_path), "--quiet"])
    ap = None
    st = Station()
    try:
        plant_port = int(plant.wait_line(LISTENING.pattern).group(2))
        ap, ap_port = start_autopilot("--sim", f"127.0.0.1:{plant_port}",
                                "--gcs", f"127.0.0.1:{st.port}")
        st.wait("HEARTBEAT", timeout=30.0)
        st.wait("ATTITUDE", timeout=30.0)  # flying
        st.send(mav.MAVLink_param_set_message(*PLANT, b"SIM_WIND_SPD", 15.0,
                                              mav.MAV_PARAM_TYPE_REAL32))
        assert _wait_param(st, 15.0).param_value == 15.0
        text = st.wait("STATUSTEXT", lambda m: m.text.startswith("SIM_WIND_SPD=15"))
        t_change_us = round(float(re.search(r"t=([\d.]+)s", text.text).group(1)) * 1e6)
        st.send(mav.MAVLink_param_set_message(*PLANT, b"SIM_WIND_SPD", 500.0,
                                              mav.MAV_PARAM_TYPE_REAL32))
        reason = st.wait("STATUSTEXT", lambda m: m.text.startswith("SIM_WIND_SPD refused"))
        assert "500 not in 0..100 m/s" in reason.text
        # f16-gcs param on the plant's component, through the autopilot's port
        gcs = [PY, "-m", "gcs_tools.cli", "param", "--connect", f"udpout:127.0.0.1:{ap_port}",
               "--component", str(PLANT[1])]
        got = subprocess.run([*gcs, "get", "SIM_WIND_SPD"], capture_output=True, text=True,
                             timeout=60)
        assert (got.returncode, got.stdout.strip()) == (0, "15"), got.stderr
        bad = subprocess.run([*gcs, "set", "SIM_WIND_SPD", "nan"], capture_output=True,
                             text=True, timeout=60)
        assert bad.returncode == 1 and "refused: SIM_WIND_SPD refused: nan" in bad.stderr
        st.collect(1.0)  # the telemetry queued while f16-gcs ran: room for the answer
        assert _read_plant_wind(st) == 15.0, "the refused values changed nothing"
        # the autopilot's own parameters are still its own
        st.send(mav.MAVLink_param_request_read_message(1, 1, b"BS_K1", -1))
        own = st.wait("PARAM_VALUE", lambda m: m.param_id == "BS_K1", timeout=30.0)
        assert own.get_srcComponent() == protocol.AUTOPILOT_COMPID
    finally:
        rc_plant = plant.stop(signal.SIGINT)
        if ap is not None:
            ap.stop(signal.SIGTERM)
        st.close()
    assert rc_plant == 0
    final = next(line for line in plant.lines if "final:" in line)
    assert "sim_set=1 " in final and "sim_refused=2 " in final
    with log_path.open() as f:
        rows = [(int(r["time_usec"]), float(r["u4"]), float(r["u5"]))
                for r in csv.DictReader(f)]
    assert rows[-1][0] > t_change_us + PERIOD_US
    for t_us, wind_n, wind_e in rows:
        if t_us <= t_change_us:
            assert wind_n == 0.0 and wind_e == 0.0, t_us
        else:  # the step from the named sample on flies in 15 m/s from the north
            assert wind_n == pytest.approx(-15.0) and wind_e == pytest.approx(0.0), t_us
