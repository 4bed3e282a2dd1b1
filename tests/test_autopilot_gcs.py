"""Sans-IO tests of the ground-station endpoint (``autopilot.mavlink.gcs`` via the node).

The ground stations are pymavlink ``MAVLink`` objects; the plant is the real plant stepped in
memory through the real wire (``sitl.sensors.plant_frame`` -> ``encode_plant_frame`` ->
``AutopilotNode.feed_plant`` -> HIL_ACTUATOR_CONTROLS -> ``ActuatorDecoder``), on a simulated
wall clock, so every timing below is exact and no socket is opened.
"""

from __future__ import annotations

import math
import random
import struct

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from pymavlink.dialects.v20 import all as mav

from autopilot.commands import Result
from autopilot.control.params import PARAM_TABLE
from autopilot.mavlink import identity
from autopilot.mavlink.gcs import DEFAULT_RATES_HZ, GcsConfig, manual_to_targets
from autopilot.mavlink.node import AutopilotNode, NodeConfig
from autopilot.protocol import CustomMode
from autopilot.telemetry import GeoOrigin, ned_to_geodetic, velocity_ned

A = ("127.0.0.1", 14550)
B = ("127.0.0.1", 14540)
PERIOD_US = 10_000


@pytest.fixture(scope="module")
def trimmed(hifi_params):
    from sitl.plant import PlantConfig
    from sitl.trim import TrimTarget, trim

    tr = trim(TrimTarget(4500.0, 175.0), PlantConfig(), hifi_params)
    return hifi_params, tr.state.copy(), tr.controls.copy()


class Harness:
    """Node + in-memory plant + pymavlink ground stations on a simulated wall clock."""

    def __init__(self, trimmed, targets=(A, B), mode=CustomMode.ATTITUDE, wall_per_frame=0.01,
                 **gcs_kw):
        from sitl.link import ActuatorDecoder

        self.params, x, u = trimmed
        self.x, self.u = x.copy(), u.copy()
        self.node = AutopilotNode(NodeConfig(gcs=GcsConfig(targets=tuple(targets), **gcs_kw),
                                             initial_mode=mode))
        self.core = self.node.core
        self.k = 0
        self.session = 0  # the plant session id carried in every frame
        self.wall = 100.0
        self.wall_per_frame = wall_per_frame
        self.seq = 0
        self.act = ActuatorDecoder()
        self.replies = 0
        self.stations: dict = {}
        self.inbox: dict = {}
        self.node.tick(self.wall)
        self._collect()

    @property
    def t(self) -> float:
        return self.k * PERIOD_US / 1e6

    def station(self, addr):
        if addr not in self.stations:
            gcs = mav.MAVLink(None, 255, 190)
            gcs.robust_parsing = True
            self.stations[addr] = gcs
            self.inbox.setdefault(addr, [])
        return self.stations[addr]

    def _collect(self) -> None:
        for data, addr in self.node.gcs_datagrams():
            parser = self.station(addr)
            for m in parser.parse_buffer(data) or []:
                if m.get_type() != "BAD_DATA":
                    self.inbox[addr].append(m)

    def frame(self, each=None) -> None:
        from sitl.link import ActuatorFrame, encode_plant_frame
        from sitl.plant import DEFAULT_PLANT_DT_S, plant_advance
        from sitl.sensors import plant_frame

        tu = self.k * PERIOD_US
        dg = encode_plant_frame(plant_frame(tu, self.x, self.u, self.params, self.session),
                                self.seq)
        self.seq = (self.seq + 4) & 0xFF
        self.node.feed_plant(dg, ("plant", 1), self.wall)
        frames = [e for data, _ in self.node.plant_datagrams() for e in self.act.feed(data)
                  if isinstance(e, ActuatorFrame)]
        assert len(frames) == 1 and frames[0].time_usec == tu
        self.replies += 1
        f = frames[0]
        self.u = np.array([f.throttle, f.elevator_rad, f.aileron_rad, f.rudder_rad])
        self.x = plant_advance(self.x, self.u, DEFAULT_PLANT_DT_S, 2, self.params)
        self.k += 1
        self.wall += self.wall_per_frame
        self.node.tick(self.wall)
        if each is not None:
            each(self)
        self._collect()

    def run(self, seconds: float, each=None) -> None:
        for _ in range(int(round(seconds * 1e6 / PERIOD_US))):
            self.frame(each)

    def wait_wall(self, seconds: float) -> None:
        """Wall time passes without plant frames (the plant stopped)."""
        end = self.wall + seconds
        while self.wall < end:
            self.wall += 0.02
            self.node.tick(self.wall)
        self._collect()

    def send(self, msg, addr=A, raw: bytes | None = None) -> None:
        data = raw if raw is not None else msg.pack(self.station(addr))
        if raw is None:
            self.station(addr).seq = (self.station(addr).seq + 1) % 256
        self.node.feed_gcs(data, addr, self.wall)
        self._collect()

    def take(self, addr=A, kind: str | None = None) -> list:
        msgs = self.inbox.setdefault(addr, [])
        if kind is None:
            self.inbox[addr] = []
            return msgs
        keep = [m for m in msgs if m.get_type() != kind]
        got = [m for m in msgs if m.get_type() == kind]
        self.inbox[addr] = keep
        return got

    def clear(self) -> None:
        for a in self.inbox:
            self.inbox[a] = []

    # --- ground-station helpers -------------------------------------------------------
    def command_long(self, command, *params, addr=A, target=(1, 1)):
        p = list(params) + [0.0] * (7 - len(params))
        self.send(mav.MAVLink_command_long_message(target[0], target[1], command, 0, *p), addr)
        return self.acks(addr)

    def command_int(self, command, p1=0.0, p2=0.0, p3=0.0, p4=0.0, x=0, y=0, z=0.0,
                    frame=mav.MAV_FRAME_GLOBAL_INT, addr=A):
        self.send(mav.MAVLink_command_int_message(1, 1, frame, command, 0, 0, p1, p2, p3, p4,
                                                  x, y, z), addr)
        return self.acks(addr)

    def acks(self, addr=A) -> list:
        return self.take(addr, "COMMAND_ACK")

    def texts(self, addr=A) -> list[str]:
        """STATUSTEXTs received, chunked ones reassembled."""
        out: list[str] = []
        parts: dict[int, list[str]] = {}
        for m in self.take(addr, "STATUSTEXT"):
            if m.id == 0:
                out.append(m.text)
                continue
            parts.setdefault(m.id, []).append(m.text)
            if len(m.text) < 50:
                out.append("".join(parts.pop(m.id)))
        return out

    def set_mode(self, mode: CustomMode, addr=A) -> Result:
        acks = self.command_long(mav.MAV_CMD_DO_SET_MODE,
                                 mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, int(mode), addr=addr)
        assert len(acks) == 1
        return Result(acks[0].result)


def one_ack(acks, command) -> Result:
    assert len(acks) == 1, acks
    assert acks[0].command == command
    return Result(acks[0].result)


@pytest.fixture
def h(trimmed):
    harness = Harness(trimmed)
    harness.run(0.2)
    harness.clear()
    return harness


# --- identity -------------------------------------------------------------------------
def test_heartbeat_before_and_after_frames(trimmed):
    hh = Harness(trimmed)
    hb = hh.take(A, "HEARTBEAT")
    assert hb and hh.take(B, "HEARTBEAT"), "both default targets get heartbeats at once"
    m = hb[-1]
    assert (m.type, m.autopilot) == (mav.MAV_TYPE_FIXED_WING, mav.MAV_AUTOPILOT_GENERIC)
    assert m.base_mode & mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
    assert not m.base_mode & mav.MAV_MODE_FLAG_SAFETY_ARMED
    assert m.system_status == mav.MAV_STATE_STANDBY
    assert m.get_srcSystem() == 1 and m.get_srcComponent() == 1
    assert hh.take(A, "SYS_STATUS"), "SYS_STATUS on the wall clock before the plant runs"
    hh.run(2.05)
    hb = hh.take(A, "HEARTBEAT")
    assert 2 <= len(hb) <= 3  # 1 Hz of wall time
    m = hb[-1]
    assert m.base_mode & mav.MAV_MODE_FLAG_SAFETY_ARMED
    assert m.custom_mode == CustomMode.ATTITUDE
    assert m.system_status == mav.MAV_STATE_ACTIVE
    assert m.get_header().seq != hb[0].get_header().seq


@pytest.mark.parametrize("legacy", [False, True])
def test_autopilot_version_capabilities(h, legacy):
    if legacy:
        acks = h.command_long(mav.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES, 1)
    else:
        acks = h.command_long(mav.MAV_CMD_REQUEST_MESSAGE, mav.MAVLINK_MSG_ID_AUTOPILOT_VERSION)
    cmd = mav.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES if legacy else mav.MAV_CMD_REQUEST_MESSAGE
    assert one_ack(acks, cmd) == Result.ACCEPTED
    (v,) = h.take(A, "AUTOPILOT_VERSION")
    for bit in (mav.MAV_PROTOCOL_CAPABILITY_MAVLINK2, mav.MAV_PROTOCOL_CAPABILITY_MISSION_INT,
                mav.MAV_PROTOCOL_CAPABILITY_COMMAND_INT):
        assert v.capabilities & bit
    encodings = [b for b in (mav.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE,
                             mav.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_C_CAST)
                 if v.capabilities & b]
    assert len(encodings) == 1
    assert v.flight_sw_version == identity.FLIGHT_SW_VERSION
    assert v.uid != 0
    assert h.take(B, "AUTOPILOT_VERSION") == [], "answered to the requester only"


def test_ack_comes_before_the_requested_message(h):
    h.send(mav.MAVLink_command_long_message(1, 1, mav.MAV_CMD_REQUEST_MESSAGE, 0,
                                            mav.MAVLINK_MSG_ID_AUTOPILOT_VERSION,
                                            0, 0, 0, 0, 0, 0))
    kinds = [m.get_type() for m in h.take(A) if m.get_type() in ("COMMAND_ACK",
                                                                  "AUTOPILOT_VERSION")]
    assert kinds == ["COMMAND_ACK", "AUTOPILOT_VERSION"]


def test_available_modes(h):
    acks = h.command_long(mav.MAV_CMD_REQUEST_MESSAGE, mav.MAVLINK_MSG_ID_AVAILABLE_MODES, 0)
    assert one_ack(acks, mav.MAV_CMD_REQUEST_MESSAGE) == Result.ACCEPTED
    modes = h.take(A, "AVAILABLE_MODES")
    assert [(m.mode_index, m.custom_mode, m.mode_name) for m in modes] == [
        (1, 1, "ATTITUDE"), (2, 2, "PILOT"), (3, 3, "AUTOPILOT"), (4, 4, "MISSION")]
    assert all(m.number_modes == 4 and m.standard_mode == 0 for m in modes)
    h.command_long(mav.MAV_CMD_REQUEST_MESSAGE, mav.MAVLINK_MSG_ID_AVAILABLE_MODES, 2)
    assert [m.mode_name for m in h.take(A, "AVAILABLE_MODES")] == ["PILOT"]
    acks = h.command_long(mav.MAV_CMD_REQUEST_MESSAGE, mav.MAVLINK_MSG_ID_AVAILABLE_MODES, 9)
    assert one_ack(acks, mav.MAV_CMD_REQUEST_MESSAGE) == Result.DENIED
    assert h.texts()


def test_current_mode_on_change_and_at_low_rate(h):
    h.run(4.0)
    cm = h.take(A, "CURRENT_MODE")
    assert 1 <= len(cm) <= 3 and cm[-1].custom_mode == CustomMode.ATTITUDE  # 0.5 Hz
    assert h.set_mode(CustomMode.AUTOPILOT) == Result.ACCEPTED
    (cm,) = h.take(A, "CURRENT_MODE")
    assert (cm.custom_mode, cm.intended_custom_mode) == (3, 3)
    assert h.take(B, "CURRENT_MODE"), "every ground station hears of a mode change"
    assert h.take(A, "HEARTBEAT")[-1].custom_mode == 3
    assert any("AUTOPILOT" in t for t in h.texts())


# --- parameters -----------------------------------------------------------------------
def test_param_list(h):
    h.send(mav.MAVLink_param_request_list_message(1, 1))
    values = h.take(A, "PARAM_VALUE")
    assert len(values) == len(PARAM_TABLE)
    assert sorted(v.param_index for v in values) == list(range(len(PARAM_TABLE)))
    assert {v.param_count for v in values} == {len(PARAM_TABLE)}
    assert {v.param_type for v in values} == {mav.MAV_PARAM_TYPE_REAL32}
    assert [v.param_id for v in values] == list(PARAM_TABLE)
    for v in values:
        expected = float(getattr(h.core.params, PARAM_TABLE[v.param_id].field))
        assert v.param_value == pytest.approx(expected, rel=1e-6)
    assert h.take(B, "PARAM_VALUE") == []


def test_param_read_by_name_and_index(h):
    h.send(mav.MAVLink_param_request_read_message(1, 1, b"BS_K1", -1))
    (v,) = h.take(A, "PARAM_VALUE")
    assert (v.param_id, v.param_value, v.param_index) == ("BS_K1", 5.0,
                                                         list(PARAM_TABLE).index("BS_K1"))
    h.send(mav.MAVLink_param_request_read_message(1, 1, b"", 2))
    (v,) = h.take(A, "PARAM_VALUE")
    assert v.param_id == list(PARAM_TABLE)[2]
    h.send(mav.MAVLink_param_request_read_message(1, 1, b"NO_SUCH", -1))
    assert h.take(A, "PARAM_VALUE") == [] and h.texts()
    assert h.take(A, "PARAM_ERROR")[0].error == mav.MAV_PARAM_ERROR_DOES_NOT_EXIST
    h.send(mav.MAVLink_param_request_read_message(1, 1, b"", 999))
    assert h.take(A, "PARAM_VALUE") == [] and h.texts()


def test_param_set_echo_to_every_station(h):
    h.send(mav.MAVLink_param_set_message(1, 1, b"BS_K1", 6.5, mav.MAV_PARAM_TYPE_REAL32))
    (v,) = h.take(A, "PARAM_VALUE")
    assert (v.param_id, v.param_value) == ("BS_K1", 6.5)
    assert [m.param_value for m in h.take(B, "PARAM_VALUE")] == [6.5]
    assert h.core.params.k1 == 6.5
    h.send(mav.MAVLink_param_set_message(1, 1, b"PF_SUBSTEPS", 8.0, mav.MAV_PARAM_TYPE_REAL32))
    assert h.core.params.prefilter_substeps == 8
    # bytewise encoding of an integer type
    raw = struct.unpack("<f", struct.pack("<i", 6))[0]
    h.send(mav.MAVLink_param_set_message(1, 1, b"PF_SUBSTEPS", raw, mav.MAV_PARAM_TYPE_INT32))
    assert h.core.params.prefilter_substeps == 6


@pytest.mark.parametrize("value", [1000.0, math.nan, math.inf, 0.0])
def test_param_set_rejected_returns_old_value(h, value):
    h.send(mav.MAVLink_param_set_message(1, 1, b"BS_K2", value, mav.MAV_PARAM_TYPE_REAL32))
    (v,) = h.take(A, "PARAM_VALUE")
    assert (v.param_id, v.param_value) == ("BS_K2", 11.0)
    (e,) = h.take(A, "PARAM_ERROR")
    assert (e.param_id, e.error) == ("BS_K2", mav.MAV_PARAM_ERROR_VALUE_OUT_OF_RANGE)
    assert h.core.params.k2 == 11.0
    texts = h.texts()
    assert texts and "BS_K2" in texts[0]
    assert h.take(B, "PARAM_VALUE") == [], "nothing changed: nothing broadcast"


def test_param_set_unknown_name(h):
    h.send(mav.MAVLink_param_set_message(1, 1, b"NOPE", 1.0, mav.MAV_PARAM_TYPE_REAL32))
    assert h.take(A, "PARAM_VALUE") == []
    assert any("unknown parameter" in t for t in h.texts())


# --- commands -------------------------------------------------------------------------
def test_set_mode_command_and_legacy_message(h):
    assert h.set_mode(CustomMode.PILOT) == Result.ACCEPTED and h.core.mode == CustomMode.PILOT
    assert h.set_mode(CustomMode.MISSION) == Result.TEMPORARILY_REJECTED  # no mission
    acks = h.command_long(mav.MAV_CMD_DO_SET_MODE, mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 7)
    assert one_ack(acks, mav.MAV_CMD_DO_SET_MODE) == Result.DENIED and h.texts()
    acks = h.command_long(mav.MAV_CMD_DO_SET_MODE, 0, 3)  # no custom-mode flag
    assert one_ack(acks, mav.MAV_CMD_DO_SET_MODE) == Result.DENIED and h.texts()
    acks = h.command_long(mav.MAV_CMD_DO_SET_MODE, math.nan, 3)
    assert one_ack(acks, mav.MAV_CMD_DO_SET_MODE) == Result.DENIED
    h.send(mav.MAVLink_set_mode_message(1, mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 3))
    assert one_ack(h.acks(), mav.MAVLINK_MSG_ID_SET_MODE) == Result.ACCEPTED
    assert h.core.mode == CustomMode.AUTOPILOT
    acks = h.command_int(mav.MAV_CMD_DO_SET_MODE, mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 1)
    assert one_ack(acks, mav.MAV_CMD_DO_SET_MODE) == Result.ACCEPTED
    assert h.core.mode == CustomMode.ATTITUDE


def test_change_speed(h):
    cmd = mav.MAV_CMD_DO_CHANGE_SPEED
    assert one_ack(h.command_long(cmd, 0, 200.0, -1), cmd) == Result.ACCEPTED
    assert h.core.targets.airspeed_mps == 200.0
    assert one_ack(h.command_long(cmd, 1, 190.0), cmd) == Result.ACCEPTED  # ground = air
    assert h.core.targets.airspeed_mps == 190.0
    assert one_ack(h.command_long(cmd, 0, -1.0), cmd) == Result.ACCEPTED
    assert h.core.targets.airspeed_mps == 190.0
    assert one_ack(h.command_long(cmd, 0, -2.0), cmd) == Result.ACCEPTED
    assert h.core.targets.airspeed_mps == pytest.approx(175.0, abs=0.01)
    for bad in ((0, math.nan), (0, math.inf), (0, 1000.0), (0, 10.0), (7, 200.0),
                (math.nan, 200.0)):
        assert one_ack(h.command_long(cmd, *bad), cmd) == Result.DENIED, bad
        assert h.texts(), bad
    assert h.core.targets.airspeed_mps == pytest.approx(175.0, abs=0.01)
    assert one_ack(h.command_int(cmd, 0, 210.0), cmd) == Result.ACCEPTED
    assert h.core.targets.airspeed_mps == 210.0
    g = mav.MAV_CMD_GUIDED_CHANGE_SPEED
    assert one_ack(h.command_long(g, 0, 205.0, 0), g) == Result.ACCEPTED
    assert h.core.targets.airspeed_mps == 205.0


def test_change_altitude(h):
    cmd = mav.MAV_CMD_DO_CHANGE_ALTITUDE
    assert one_ack(h.command_long(cmd, 5000.0, 0), cmd) == Result.TEMPORARILY_REJECTED
    assert any("AUTOPILOT" in t for t in h.texts())
    assert h.set_mode(CustomMode.AUTOPILOT) == Result.ACCEPTED
    assert h.core.targets.altitude_m == pytest.approx(4500.0, abs=5.0)
    assert one_ack(h.command_long(cmd, 5000.0, mav.MAV_FRAME_GLOBAL), cmd) == Result.ACCEPTED
    assert h.core.targets.altitude_m == 5000.0
    assert one_ack(h.command_int(cmd, 5200.0, mav.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT), cmd) \
        == Result.ACCEPTED
    assert h.core.targets.altitude_m == 5200.0
    for bad in ((5000.0, mav.MAV_FRAME_GLOBAL_TERRAIN_ALT), (math.nan, 0), (-math.inf, 0),
                (1e6, 0), (5000.0, math.inf)):
        assert one_ack(h.command_long(cmd, *bad), cmd) == Result.DENIED, bad
        assert h.texts()
    assert h.core.targets.altitude_m == 5200.0
    # an optional parameter at NaN takes its default (MAVLink convention): frame = MSL
    assert one_ack(h.command_long(cmd, 5100.0, math.nan), cmd) == Result.ACCEPTED
    assert h.core.targets.altitude_m == 5100.0


def test_guided_change_altitude_and_heading(h):
    ga, gh = mav.MAV_CMD_GUIDED_CHANGE_ALTITUDE, mav.MAV_CMD_GUIDED_CHANGE_HEADING
    assert one_ack(h.command_int(ga, p3=10.0, z=4800.0), ga) == Result.TEMPORARILY_REJECTED
    h.set_mode(CustomMode.AUTOPILOT)
    assert one_ack(h.command_int(ga, p3=10.0, z=4800.0,
                                 frame=mav.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT), ga) \
        == Result.ACCEPTED
    t = h.core.targets
    assert (t.altitude_m, t.climb_rate_mps) == (4800.0, 10.0)
    assert one_ack(h.command_long(ga, 0, 0, 0, 0, 0, 0, 4700.0), ga) == Result.ACCEPTED
    assert h.core.targets.climb_rate_mps == h.core.params.climb_rate_max_mps  # 0 = largest
    assert one_ack(h.command_int(ga, p3=-5.0, z=4800.0), ga) == Result.DENIED
    assert one_ack(h.command_int(ga, p3=5.0, z=4800.0, frame=mav.MAV_FRAME_LOCAL_NED), ga) \
        == Result.DENIED
    assert one_ack(h.command_long(gh, 1, 90.0), gh) == Result.ACCEPTED
    assert h.core.targets.heading_rad == pytest.approx(math.pi / 2)
    assert one_ack(h.command_long(gh, 0, 270.0), gh) == Result.ACCEPTED
    assert h.core.targets.heading_rad == pytest.approx(-math.pi / 2)
    assert one_ack(h.command_long(gh, 1, math.nan), gh) == Result.DENIED
    assert one_ack(h.command_long(gh, 5, 90.0), gh) == Result.DENIED


def test_user_1_attitude_target(h):
    u1 = mav.MAV_CMD_USER_1
    alpha0 = h.core.targets.alpha_rad
    assert one_ack(h.command_long(u1, math.nan, math.nan, 20.0), u1) == Result.ACCEPTED
    t = h.core.targets
    assert t.alpha_rad == alpha0 and t.roll_rad == pytest.approx(math.radians(20.0))
    assert one_ack(h.command_long(u1, 6.0, 1.0, math.nan), u1) == Result.ACCEPTED
    t = h.core.targets
    assert (math.degrees(t.alpha_rad), math.degrees(t.beta_rad)) == pytest.approx((6.0, 1.0))
    assert t.roll_rad == pytest.approx(math.radians(20.0))
    assert one_ack(h.command_long(u1, math.inf, 0, 0), u1) == Result.DENIED
    assert one_ack(h.command_long(u1, 60.0, 0, 0), u1) == Result.DENIED
    assert one_ack(h.command_long(u1, math.nan, math.nan, math.nan), u1) == Result.DENIED
    assert len(h.texts()) == 3
    h.set_mode(CustomMode.PILOT)
    assert one_ack(h.command_long(u1, 5.0, math.nan, math.nan), u1) \
        == Result.TEMPORARILY_REJECTED


def test_user_2_load_factor(h):
    u2 = mav.MAV_CMD_USER_2
    assert one_ack(h.command_long(u2, 2.0, 0.0), u2) == Result.TEMPORARILY_REJECTED
    h.set_mode(CustomMode.PILOT)
    assert one_ack(h.command_long(u2, 2.0, 30.0), u2) == Result.ACCEPTED
    t = h.core.targets
    assert t.nz_g == 2.0 and t.roll_rad == pytest.approx(math.radians(30.0))
    assert one_ack(h.command_long(u2, 1.5, math.nan), u2) == Result.ACCEPTED
    assert h.core.targets.roll_rad == pytest.approx(math.radians(30.0))
    for bad in ((20.0, 0.0), (math.nan, 0.0), (2.0, math.inf), (2.0, 100.0)):
        assert one_ack(h.command_long(u2, *bad), u2) == Result.DENIED, bad


def test_unknown_and_foreign_commands(h):
    assert one_ack(h.command_long(12345, 1, 2, 3), 12345) == Result.UNSUPPORTED
    assert one_ack(h.command_int(mav.MAV_CMD_NAV_TAKEOFF), mav.MAV_CMD_NAV_TAKEOFF) \
        == Result.UNSUPPORTED
    assert h.command_long(mav.MAV_CMD_DO_SET_MODE, 1, 2, target=(7, 1)) == []
    assert h.command_long(mav.MAV_CMD_DO_SET_MODE, 1, 2, target=(1, 99)) == []
    assert h.core.mode == CustomMode.ATTITUDE
    assert one_ack(h.command_long(mav.MAV_CMD_COMPONENT_ARM_DISARM, 1),
                   mav.MAV_CMD_COMPONENT_ARM_DISARM) == Result.ACCEPTED
    assert one_ack(h.command_long(mav.MAV_CMD_COMPONENT_ARM_DISARM, 0),
                   mav.MAV_CMD_COMPONENT_ARM_DISARM) == Result.DENIED


def test_ack_carries_the_requester_ids(h):
    (ack,) = h.command_long(mav.MAV_CMD_REQUEST_MESSAGE, 0)
    assert (ack.target_system, ack.target_component) == (255, 190)


def test_commands_before_the_first_frame(trimmed):
    hh = Harness(trimmed)
    acks = hh.command_long(mav.MAV_CMD_DO_SET_MODE, 1, 3)
    assert one_ack(acks, mav.MAV_CMD_DO_SET_MODE) == Result.TEMPORARILY_REJECTED
    acks = hh.command_long(mav.MAV_CMD_REQUEST_MESSAGE, mav.MAVLINK_MSG_ID_ATTITUDE)
    assert one_ack(acks, mav.MAV_CMD_REQUEST_MESSAGE) == Result.TEMPORARILY_REJECTED
    hh.send(mav.MAVLink_param_set_message(1, 1, b"BS_K1", 4.0, mav.MAV_PARAM_TYPE_REAL32))
    assert hh.core.params.k1 == 4.0, "parameters can be set before the plant runs"


# --- streams from the ground station --------------------------------------------------
def _quat(roll_deg: float) -> list[float]:
    r = math.radians(roll_deg) / 2
    return [math.cos(r), math.sin(r), 0.0, 0.0]


def test_set_attitude_target_roll(h):
    h.send(mav.MAVLink_set_attitude_target_message(0, 1, 1, 0, _quat(25.0), 0, 0, 0, 0.5))
    assert h.core.targets.roll_rad == pytest.approx(math.radians(25.0), abs=1e-6)
    h.send(mav.MAVLink_set_attitude_target_message(
        0, 1, 1, mav.ATTITUDE_TARGET_TYPEMASK_ATTITUDE_IGNORE, _quat(-10.0), 0, 0, 0, 0.5))
    assert h.core.targets.roll_rad == pytest.approx(math.radians(25.0), abs=1e-6)
    h.send(mav.MAVLink_set_attitude_target_message(0, 1, 1, 0, _quat(85.0), 0, 0, 0, 0.5))
    assert h.core.targets.roll_rad == pytest.approx(math.radians(25.0), abs=1e-6)
    assert h.texts()
    h.send(mav.MAVLink_set_attitude_target_message(0, 1, 1, 0, _quat(86.0), 0, 0, 0, 0.5))
    assert h.texts() == [], "stream rejections are rate-limited"
    h.set_mode(CustomMode.AUTOPILOT)
    h.send(mav.MAVLink_set_attitude_target_message(0, 1, 1, 0, _quat(15.0), 0, 0, 0, 0.5))
    assert h.core.targets.roll_rad == pytest.approx(math.radians(15.0), abs=1e-6)


def test_set_position_target_global_int_altitude(h):
    h.set_mode(CustomMode.AUTOPILOT)
    mask = 0b0000_1101_1111_1011 & ~mav.POSITION_TARGET_TYPEMASK_VZ_IGNORE  # z and vz used
    h.send(mav.MAVLink_set_position_target_global_int_message(
        0, 1, 1, mav.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, mask, 0, 0, 4900.0, 0, 0, -12.0,
        0, 0, 0, 0, 0))
    t = h.core.targets
    assert (t.altitude_m, t.climb_rate_mps) == (4900.0, 12.0)
    h.send(mav.MAVLink_set_position_target_global_int_message(
        0, 1, 1, mav.MAV_FRAME_GLOBAL_INT, mask | mav.POSITION_TARGET_TYPEMASK_Z_IGNORE,
        0, 0, 100.0, 0, 0, 0, 0, 0, 0, 0, 0))
    assert h.core.targets.altitude_m == 4900.0


def test_manual_control_scaling():
    f = manual_to_targets
    assert f(0, 0, 32767, -3, 9, 80, 90, 400) == (1.0, 0.0, None)
    assert f(1000, -1000, 1000, -3, 9, 80, 90, 400) == (9.0, -80.0, 400.0)
    assert f(-1000, 500, 0, -3, 9, 80, 90, 400) == (-3.0, 40.0, 90.0)
    assert f(32767, 32767, 32767, -3, 9, 80, 90, 400) == (None, None, None)
    with pytest.raises(ValueError):
        f(1001, 0, 0, -3, 9, 80, 90, 400)


def test_manual_control_flies_pilot_and_failsafe_on_sim_time(h):
    def stick(hh):
        hh.send(mav.MAVLink_manual_control_message(1, 125, 0, 32767, 0, 0))

    h.send(mav.MAVLink_manual_control_message(1, 125, 0, 32767, 0, 0))
    assert h.texts(), "MANUAL_CONTROL outside PILOT is refused with a reason"
    h.set_mode(CustomMode.PILOT)
    h.run(0.5, each=stick)
    assert h.core.targets.nz_g == pytest.approx(2.0)
    h.clear()
    t_last = h.t
    # the wall clock is irrelevant: run 0.9 s of sim time in 50 s of wall time
    h.wall_per_frame = 0.5
    h.run(0.9)
    assert h.core.mode == CustomMode.PILOT
    h.wall_per_frame = 0.01
    h.run(0.2)
    assert h.core.mode == CustomMode.AUTOPILOT
    texts = h.texts()
    assert any("failsafe" in t for t in texts), texts
    assert h.t - t_last <= 1.1
    t = h.core.targets
    assert t.altitude_m == pytest.approx(h.x[2] * -1, abs=50.0)
    cm = h.take(A, "CURRENT_MODE")[-1]
    assert (cm.custom_mode, cm.intended_custom_mode) == (3, 2)


def test_manual_control_failsafe_scales_with_speed_up(trimmed):
    """At 10x (wall 1 ms per 10 ms frame) the timeout is still 1 s of simulation time."""
    hh = Harness(trimmed, wall_per_frame=0.001)
    hh.run(0.1)
    hh.set_mode(CustomMode.PILOT)
    hh.send(mav.MAVLink_manual_control_message(1, 0, 0, 32767, 0, 0))
    hh.run(0.95)
    assert hh.core.mode == CustomMode.PILOT
    hh.run(0.1)
    assert hh.core.mode == CustomMode.AUTOPILOT


def test_manual_control_failsafe_levels_first_when_autopilot_cannot_engage(h):
    """AUTOPILOT's guard refuses |roll| > 2 LIM_BANK: the failsafe levels in PILOT first."""
    h.send(mav.MAVLink_param_set_message(1, 1, b"LIM_BANK", math.radians(5.0),
                                         mav.MAV_PARAM_TYPE_REAL32))
    h.set_mode(CustomMode.PILOT)

    def stick(hh):
        hh.send(mav.MAVLink_manual_control_message(1, 0, 375, 32767, 0, 0))  # 30 deg

    h.run(3.0, each=stick)
    assert math.degrees(h.core.last_nav.phi_rad) > 15.0
    h.clear()
    h.run(1.1)
    assert any("levelling" in t for t in h.texts())
    assert h.core.targets.roll_rad == 0.0 and h.core.targets.nz_g == 1.0
    h.run(4.0)
    assert h.core.mode == CustomMode.AUTOPILOT
    assert abs(math.degrees(h.core.last_nav.phi_rad)) < 10.0


def test_manual_control_failsafe_levels_with_the_roll_rate_stick(h):
    """PILOT_ROLL_MODE 1: the failsafe levels the wings through a roll rate (it cannot give
    a roll angle) until AUTOPILOT's guard (|roll| <= 2 LIM_BANK) lets it engage."""
    for name, value in ((b"LIM_BANK", math.radians(5.0)), (b"PILOT_ROLL_MODE", 1.0)):
        h.send(mav.MAVLink_param_set_message(1, 1, name, value, mav.MAV_PARAM_TYPE_REAL32))
    assert h.core.params.pilot_roll_mode == 1
    h.set_mode(CustomMode.PILOT)
    h.run(1.0, each=lambda hh: hh.send(mav.MAVLink_manual_control_message(1, 0, 167, 32767, 0,
                                                                          0)))  # 30 deg/s
    h.run(1.0, each=lambda hh: hh.send(mav.MAVLink_manual_control_message(1, 0, 0, 32767, 0,
                                                                          0)))  # held
    assert math.degrees(h.core.last_nav.phi_rad) > 15.0
    h.clear()
    h.run(1.1)
    assert any("levelling" in t for t in h.texts())
    assert h.core.targets.roll_rate_rad_s < 0.0 and h.core.targets.nz_g == 1.0
    h.run(4.0)
    assert h.core.mode == CustomMode.AUTOPILOT
    assert abs(math.degrees(h.core.last_nav.phi_rad)) < 10.0


def test_manual_control_throttle_sets_speed_once(h):
    h.set_mode(CustomMode.PILOT)
    h.send(mav.MAVLink_manual_control_message(1, 0, 0, 500, 0, 0))
    assert h.core.targets.airspeed_mps == pytest.approx(245.0)
    h.send(mav.MAVLink_command_long_message(1, 1, mav.MAV_CMD_DO_CHANGE_SPEED, 0, 0, 180.0,
                                            -1, 0, 0, 0, 0))
    h.send(mav.MAVLink_manual_control_message(1, 0, 0, 500, 0, 0))
    assert h.core.targets.airspeed_mps == 180.0, "an unchanged throttle does not override"
    h.send(mav.MAVLink_manual_control_message(1, 0, 0, 2000, 0, 0))
    assert h.core.targets.airspeed_mps == 180.0 and h.texts()


# --- telemetry ------------------------------------------------------------------------
def test_default_stream_rates_on_sim_time(h):
    h.wall_per_frame = 0.001  # 10x faster than real time: rates are per simulated second
    h.run(2.0)
    counts: dict[str, int] = {}
    for m in h.take(A):
        counts[m.get_type()] = counts.get(m.get_type(), 0) + 1
    for name, hz in DEFAULT_RATES_HZ.items():
        n = counts.get(name, 0)
        if name == "NAMED_VALUE_FLOAT":
            n //= 11
        if name == "SYS_STATUS":
            continue
        assert abs(n - 2.0 * hz) <= 1, (name, n, hz)
    assert counts.get("SYS_STATUS", 0) in (2, 3)


def test_telemetry_content(h):
    h.run(5.1)
    att = h.take(A, "ATTITUDE")[-1]
    assert att.time_boot_ms == pytest.approx(h.t * 1000.0, abs=60)
    assert abs(att.pitch - math.radians(3.0)) < math.radians(2.0)
    gpi = h.take(A, "GLOBAL_POSITION_INT")[-1]
    assert gpi.alt == pytest.approx(4500e3, abs=20e3) and gpi.relative_alt == gpi.alt
    lat, lon = ned_to_geodetic(h.x[0], h.x[1], GeoOrigin())
    assert gpi.lat == pytest.approx(lat * 1e7, abs=3e3)
    assert gpi.vx == pytest.approx(17500, abs=100)
    hud = h.take(A, "VFR_HUD")[-1]
    assert hud.airspeed == pytest.approx(175.0, abs=1.0)
    home = h.take(A, "HOME_POSITION")[-1]
    assert (home.latitude, home.longitude, home.altitude) == (349054000, -1178837000, 0)
    aoa = h.take(A, "AOA_SSA")[-1]
    assert 1.0 < aoa.AOA < 5.0
    names = {m.name for m in h.take(A, "NAMED_VALUE_FLOAT")}
    assert {"NZ", "V1", "V2", "ALPHA_REF", "ROLL_REF", "SPD_REF"} <= names
    servo = h.take(A, "SERVO_OUTPUT_RAW")[-1]
    assert 1000 <= servo.servo2_raw <= 2000 and 1000 <= servo.servo4_raw <= 2000
    for kind in ("ATTITUDE_TARGET", "NAV_CONTROLLER_OUTPUT", "GPS_RAW_INT", "SYS_STATUS",
                 "LOCAL_POSITION_NED", "EXTENDED_SYS_STATE"):
        assert h.take(A, kind), kind


def test_velocity_ned_matches_the_plant(trimmed):
    hh = Harness(trimmed)
    hh.run(0.3)
    nav = hh.core.last_nav
    vn, ve, vd = velocity_ned(nav)
    assert vd == pytest.approx(-nav.climb_rate_mps, abs=1e-3)
    assert math.hypot(vn, ve, vd) == pytest.approx(nav.airspeed_mps, rel=1e-6)


def test_set_message_interval_per_station_and_global(h):
    smi = mav.MAV_CMD_SET_MESSAGE_INTERVAL
    assert one_ack(h.command_long(smi, mav.MAVLINK_MSG_ID_ATTITUDE, 200_000), smi) \
        == Result.ACCEPTED
    h.clear()
    h.run(2.0)
    assert abs(len(h.take(A, "ATTITUDE")) - 10) <= 1
    assert abs(len(h.take(B, "ATTITUDE")) - 40) <= 1, "the other station keeps its rate"
    assert one_ack(h.command_long(smi, mav.MAVLINK_MSG_ID_VFR_HUD, -1), smi) == Result.ACCEPTED
    assert one_ack(h.command_long(smi, mav.MAVLINK_MSG_ID_AOA_SSA, 50_000, 0, 0, 0, 0, 2), smi) \
        == Result.ACCEPTED
    h.command_long(mav.MAV_CMD_GET_MESSAGE_INTERVAL, mav.MAVLINK_MSG_ID_ATTITUDE)
    (mi,) = h.take(A, "MESSAGE_INTERVAL")
    assert (mi.message_id, mi.interval_us) == (mav.MAVLINK_MSG_ID_ATTITUDE, 200_000)
    h.clear()
    h.run(1.0)
    assert h.take(A, "VFR_HUD") == [] and h.take(B, "VFR_HUD")
    assert abs(len(h.take(A, "AOA_SSA")) - 20) <= 1
    assert abs(len(h.take(B, "AOA_SSA")) - 20) <= 1
    assert one_ack(h.command_long(smi, mav.MAVLINK_MSG_ID_ATTITUDE, 0), smi) == Result.ACCEPTED
    h.clear()
    h.run(1.0)
    assert abs(len(h.take(A, "ATTITUDE")) - 20) <= 1, "0 restores the default"
    for bad in ((mav.MAVLINK_MSG_ID_PARAM_VALUE, 1000), (math.nan, 1000),
                (mav.MAVLINK_MSG_ID_ATTITUDE, math.nan), (mav.MAVLINK_MSG_ID_ATTITUDE, -5),
                (mav.MAVLINK_MSG_ID_ATTITUDE, 1e12), (1e9, 1000)):
        assert one_ack(h.command_long(smi, *bad), smi) == Result.DENIED, bad
    # param7 (response target) is optional: NaN is the default (MAVSDK sends NaN)
    assert one_ack(h.command_long(smi, mav.MAVLINK_MSG_ID_ATTITUDE, 100_000, math.nan,
                                  math.nan, math.nan, math.nan, math.nan), smi) \
        == Result.ACCEPTED


def test_request_message_of_a_stream(h):
    rm = mav.MAV_CMD_REQUEST_MESSAGE
    assert one_ack(h.command_long(rm, mav.MAVLINK_MSG_ID_HOME_POSITION), rm) == Result.ACCEPTED
    assert len(h.take(A, "HOME_POSITION")) == 1
    assert one_ack(h.command_long(rm, mav.MAVLINK_MSG_ID_CURRENT_MODE), rm) == Result.ACCEPTED
    assert len(h.take(A, "CURRENT_MODE")) == 1
    assert one_ack(h.command_long(rm, mav.MAVLINK_MSG_ID_PARAM_VALUE), rm) == Result.DENIED


def test_missions_empty(h):
    h.send(mav.MAVLink_mission_request_list_message(1, 1, 0))
    (mc,) = h.take(A, "MISSION_COUNT")
    assert mc.count == 0 and mc.target_system == 255
    h.send(mav.MAVLink_mission_request_list_message(1, 1, mav.MAV_MISSION_TYPE_FENCE))
    (ma,) = h.take(A, "MISSION_ACK")
    assert ma.type == mav.MAV_MISSION_UNSUPPORTED
    h.send(mav.MAVLink_mission_count_message(1, 1, 3, mav.MAV_MISSION_TYPE_RALLY))
    (ma,) = h.take(A, "MISSION_ACK")
    assert ma.type == mav.MAV_MISSION_UNSUPPORTED


def _wp(seq, lat, lon, alt, radius=0.0, command=mav.MAV_CMD_NAV_WAYPOINT,
        frame=mav.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, p1=0.0, p3=0.0, p4=math.nan):
    return mav.MAVLink_mission_item_int_message(1, 1, seq, frame, command, 0, 1, p1, radius, p3,
                                                p4, round(lat * 1e7), round(lon * 1e7), alt, 0)


def _upload(h, items, addr=A):
    h.send(mav.MAVLink_mission_count_message(1, 1, len(items), 0), addr)
    for it in items:
        (rq,) = h.take(addr, "MISSION_REQUEST_INT")
        assert rq.seq == it.seq
        h.send(it, addr)
    return h.take(addr, "MISSION_ACK")


def _mission_items(origin, alt=4500.0):
    lat, lon = ned_to_geodetic(8000.0, 0.0, origin)
    lat2, lon2 = ned_to_geodetic(8000.0, 8000.0, origin)
    return [
        mav.MAVLink_mission_item_int_message(1, 1, 0, mav.MAV_FRAME_MISSION,
                                             mav.MAV_CMD_DO_CHANGE_SPEED, 0, 1, 0, 180.0, -1,
                                             0, 0, 0, 0.0, 0),
        _wp(1, lat, lon, alt, 1200.0),
        _wp(2, lat2, lon2, alt + 100.0, 0.0, frame=mav.MAV_FRAME_GLOBAL_INT),
    ]


def test_mission_upload_download_round_trip(h):
    items = _mission_items(h.node.gcs.config.origin)
    (ack,) = _upload(h, items)
    assert ack.type == mav.MAV_MISSION_ACCEPTED
    h.send(mav.MAVLink_mission_request_list_message(1, 1, 0))
    (mc,) = h.take(A, "MISSION_COUNT")
    assert mc.count == 3
    for it in items:
        h.send(mav.MAVLink_mission_request_int_message(1, 1, it.seq, 0))
        (got,) = h.take(A, "MISSION_ITEM_INT")
        for f in ("seq", "frame", "command", "autocontinue", "x", "y", "mission_type"):
            assert getattr(got, f) == getattr(it, f), f
        for f in ("param1", "param2", "param3", "param4", "z"):
            a, b = getattr(got, f), getattr(it, f)
            assert (math.isnan(a) and math.isnan(b)) or a == b, f
    h.send(mav.MAVLink_mission_request_message(1, 1, 1, 0))  # legacy float item
    (legacy,) = h.take(A, "MISSION_ITEM")
    assert legacy.x == pytest.approx(items[1].x * 1e-7, abs=1e-6)
    h.send(mav.MAVLink_mission_request_int_message(1, 1, 7, 0))
    (ma,) = h.take(A, "MISSION_ACK")
    assert ma.type == mav.MAV_MISSION_INVALID_SEQUENCE
    h.send(mav.MAVLink_mission_clear_all_message(1, 1, 0))
    (ma,) = h.take(A, "MISSION_ACK")
    assert ma.type == mav.MAV_MISSION_ACCEPTED
    h.send(mav.MAVLink_mission_request_list_message(1, 1, 0))
    assert h.take(A, "MISSION_COUNT")[0].count == 0


def test_mission_unsupported_item_refused_and_old_mission_kept(h):
    items = _mission_items(h.node.gcs.config.origin)
    assert _upload(h, items)[0].type == mav.MAV_MISSION_ACCEPTED
    bad = [items[0], _wp(1, 35.0, -117.0, 3000.0, command=mav.MAV_CMD_NAV_TAKEOFF)]
    h.send(mav.MAVLink_mission_count_message(1, 1, 2, 0))
    h.take(A, "MISSION_REQUEST_INT")
    h.send(bad[0])
    h.take(A, "MISSION_REQUEST_INT")
    h.send(bad[1])
    (ma,) = h.take(A, "MISSION_ACK")
    assert ma.type == mav.MAV_MISSION_UNSUPPORTED
    assert any("item 1" in t and "NAV_TAKEOFF" in t for t in h.texts())
    assert len(h.node.gcs.mission.items) == 3  # the old mission stays
    terrain = _wp(0, 35.0, -117.0, 3000.0, frame=mav.MAV_FRAME_GLOBAL_TERRAIN_ALT_INT)
    assert _upload(h, [terrain])[0].type == mav.MAV_MISSION_UNSUPPORTED_FRAME
    low = _wp(0, 35.0, -117.0, 10.0)
    assert _upload(h, [low])[0].type == mav.MAV_MISSION_INVALID_PARAM7


def test_mission_upload_timeouts_retries_and_busy(h):
    items = _mission_items(h.node.gcs.config.origin)
    h.send(mav.MAVLink_mission_count_message(1, 1, 3, 0))
    assert [r.seq for r in h.take(A, "MISSION_REQUEST_INT")] == [0]
    h.send(mav.MAVLink_mission_count_message(1, 1, 1, 0), B)  # another station: busy
    assert h.take(B, "MISSION_ACK")[0].type == mav.MAV_MISSION_DENIED
    h.send(items[0])
    h.take(A, "MISSION_REQUEST_INT")
    h.send(items[2])  # out of sequence: item 1 is asked again
    assert [r.seq for r in h.take(A, "MISSION_REQUEST_INT")] == [1]
    for _ in range(5):  # silence: re-requested every 1.5 s (wall), 5 times, then abandoned
        h.wait_wall(1.6)
        assert [r.seq for r in h.take(A, "MISSION_REQUEST_INT")] == [1]
    h.wait_wall(1.6)
    assert h.take(A, "MISSION_ACK")[0].type == mav.MAV_MISSION_OPERATION_CANCELLED
    assert h.node.gcs.mission.items == ()


def test_mission_flown_in_memory(h):
    """Start by MISSION_START: DO_CHANGE_SPEED and the first waypoint are sequenced, with
    MISSION_CURRENT / MISSION_ITEM_REACHED on the way."""
    items = _mission_items(h.node.gcs.config.origin)
    assert _upload(h, items)[0].type == mav.MAV_MISSION_ACCEPTED
    h.run(0.5)
    acks = h.command_long(mav.MAV_CMD_MISSION_START, 0, 0)
    assert one_ack(acks, mav.MAV_CMD_MISSION_START) == Result.ACCEPTED
    assert h.core.mode == CustomMode.MISSION
    h.run(1.0)
    reached = [m.seq for m in h.take(A, "MISSION_ITEM_REACHED")]
    assert reached == [0]
    assert h.core.targets.airspeed_mps == 180.0
    cur = h.take(A, "MISSION_CURRENT")
    assert cur and cur[-1].seq == 1 and cur[-1].total == 3 and cur[-1].mission_mode == 1
    assert cur[-1].mission_state == mav.MISSION_STATE_ACTIVE
    h.run(45.0)  # 8 km at 175 m/s
    assert [m.seq for m in h.take(A, "MISSION_ITEM_REACHED")] == [1]
    nav = h.core.last_nav
    assert abs(nav.altitude_m - 4500.0) < 120.0 and h.core.targets.altitude_m == 4600.0
    acks = h.command_long(mav.MAV_CMD_DO_SET_MISSION_CURRENT, 0, 1)  # restart
    assert one_ack(acks, mav.MAV_CMD_DO_SET_MISSION_CURRENT) == Result.ACCEPTED
    assert h.node.gcs.runner.current == 0
    assert h.set_mode(CustomMode.ATTITUDE) == Result.ACCEPTED
    h.send(mav.MAVLink_mission_set_current_message(1, 1, 2))
    assert h.take(A, "MISSION_CURRENT")[-1].seq == 2


def test_mission_start_first_and_last_item(h):
    """MISSION_START p1 = first item, p2 = last item: item 0 (the speed change) is skipped,
    the mission ends after item 1 (item 2 is never flown); bad ranges are DENIED."""
    origin = h.node.gcs.config.origin
    lat, lon = ned_to_geodetic(3000.0, 0.0, origin)
    items = _mission_items(origin)
    items[1] = _wp(1, lat, lon, 4500.0, 1200.0)
    assert _upload(h, items)[0].type == mav.MAV_MISSION_ACCEPTED
    h.run(0.5)
    for first, last in ((2, 1), (0, 3)):
        acks = h.command_long(mav.MAV_CMD_MISSION_START, first, last)
        assert one_ack(acks, mav.MAV_CMD_MISSION_START) == Result.DENIED
        assert any("last item (param2)" in t for t in h.texts())
    acks = h.command_long(mav.MAV_CMD_MISSION_START, 1, 1)
    assert one_ack(acks, mav.MAV_CMD_MISSION_START) == Result.ACCEPTED
    assert h.core.mode == CustomMode.MISSION and h.node.gcs.runner.current == 1
    h.run(15.0)  # 3 km at 175 m/s, reached 1.2 km before
    assert [m.seq for m in h.take(A, "MISSION_ITEM_REACHED")] == [1]
    assert h.node.gcs.runner.complete and h.node.gcs.runner.current == 2
    assert h.core.targets.airspeed_mps != 180.0  # item 0 was not flown
    assert h.take(A, "MISSION_CURRENT")[-1].mission_state == mav.MISSION_STATE_COMPLETE
    h.run(2.0)
    assert h.take(A, "MISSION_ITEM_REACHED") == [] and h.node.gcs.runner.current == 2


def test_long_statustext_is_chunked(h):
    gcs = h.node.gcs
    gcs._statustext("x" * 120, mav.MAV_SEVERITY_INFO)
    h._collect()
    chunks = h.take(A, "STATUSTEXT")
    assert [len(c.text) for c in chunks] == [50, 50, 20]
    assert len({c.id for c in chunks}) == 1 and chunks[0].id != 0
    assert [c.chunk_seq for c in chunks] == [0, 1, 2]


# --- robustness -----------------------------------------------------------------------
def _garbage(rng: random.Random, good: bytes) -> bytes:
    kind = rng.randrange(5)
    if kind == 0:
        return bytes(rng.randrange(256) for _ in range(rng.randrange(1, 300)))
    if kind == 1:  # bad CRC
        b = bytearray(good)
        b[-1] ^= 0xFF
        return bytes(b)
    if kind == 2:  # truncated
        return good[: rng.randrange(1, len(good))]
    if kind == 3:  # unknown message id with a plausible header
        return bytes([0xFD, 4, 0, 0, 0, 255, 190, 0x39, 0x30, 0x00, 1, 2, 3, 4, 0, 0])
    return b"\xfd" * rng.randrange(1, 40)  # frame starts only


def test_garbage_is_counted_and_telemetry_keeps_flowing(h):
    rng = random.Random(7)
    good = mav.MAVLink_param_request_read_message(1, 1, b"BS_K1", -1).pack(h.station(A))
    h.clear()
    sent = {"n": 0}

    def flood(hh):
        for _ in range(30):
            hh.send(None, addr=A, raw=_garbage(rng, good))
            sent["n"] += 1

    h.run(1.0, each=flood)
    att = h.take(A, "ATTITUDE")
    assert abs(len(att) - 20) <= 1, "telemetry keeps its rate under a flood"
    gcs = h.node.gcs
    assert gcs.stats.internal_errors == 0 and h.node.step_errors == 0
    # every garbage datagram is counted (one may hold several bad frames)
    assert gcs.rejected >= sent["n"] > 0
    h.command_long(mav.MAV_CMD_REQUEST_MESSAGE, mav.MAVLINK_MSG_ID_SYS_STATUS)
    ss = h.take(A, "SYS_STATUS")[-1]
    assert ss.errors_comm >= sent["n"] and ss.errors_count2 >= sent["n"]
    assert ss.drop_rate_comm > 0
    assert h.core.mode == CustomMode.ATTITUDE and h.core.params.k1 == 5.0


_SHARED_CORE: dict = {}


def _shared_core():
    """One core for the hypothesis tests (building one loads the on-board model)."""
    from autopilot.control.params import ControlParams
    from autopilot.core import AutopilotCore

    if "core" not in _SHARED_CORE:
        _SHARED_CORE["core"] = AutopilotCore(ControlParams())
    return _SHARED_CORE["core"]


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(data=st.binary(max_size=400))
def test_arbitrary_bytes_never_raise(data):
    from autopilot.mavlink.gcs import GcsEndpoint

    gcs = GcsEndpoint(_shared_core(), GcsConfig(targets=(A,)))
    gcs.feed(data, B, 1.0, 1.0)
    gcs.feed(b"\xfd" + data, B, 1.0, 1.0)
    gcs.datagrams_to_send()
    assert gcs.stats.internal_errors == 0


@settings(max_examples=200, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(cmd=st.sampled_from([176, 178, 186, 43000, 43001, 43002, 31010, 31011, 510, 511, 512,
                            520, 400, 0, 65535]),
       params=st.lists(st.floats(allow_nan=True, allow_infinity=True, width=32),
                       min_size=7, max_size=7))
def test_fuzzed_commands_are_always_acked(cmd, params):
    from autopilot.mavlink.gcs import GcsEndpoint

    gcs = GcsEndpoint(_shared_core(), GcsConfig())
    station = mav.MAVLink(None, 255, 190)
    data = mav.MAVLink_command_long_message(1, 1, cmd, 0, *params).pack(station)
    gcs.feed(data, A, 0.0, 0.0)
    parser = mav.MAVLink(None)
    acks = [m for d, _ in gcs.datagrams_to_send() for m in parser.parse_buffer(d) or []
            if m.get_type() == "COMMAND_ACK"]
    assert len(acks) == 1 and acks[0].command == cmd
    assert gcs.stats.internal_errors == 0


def test_plant_loss_and_recovery(trimmed):
    hh = Harness(trimmed)
    hh.run(0.5)
    hh.clear()
    hh.wait_wall(1.5)
    texts = hh.texts()
    assert any("plant link lost" in t for t in texts), texts
    assert hh.node.plant_lost
    assert hh.take(A, "HEARTBEAT")[-1].system_status == mav.MAV_STATE_CRITICAL
    ss = hh.take(A, "SYS_STATUS")[-1]
    assert not ss.onboard_control_sensors_health & 1 and ss.errors_count4 == 1
    assert hh.take(A, "ATTITUDE") == [], "sim time stopped: no sim-time telemetry"
    mode = hh.core.mode
    hh.run(0.2)
    assert not hh.node.plant_lost and hh.core.mode == mode
    assert any("regained" in t for t in hh.texts())
    assert hh.take(A, "HEARTBEAT")[-1].system_status == mav.MAV_STATE_ACTIVE


def test_plant_time_restart_resets(trimmed):
    hh = Harness(trimmed)
    hh.run(1.0)
    hh.set_mode(CustomMode.AUTOPILOT)
    hh.clear()
    hh.k = 0  # a new plant process: its clock starts again, under a new session id
    hh.session = 0x5EED
    hh.run(0.3)
    assert any("restarted (new session)" in t for t in hh.texts())
    assert hh.core.mode == CustomMode.AUTOPILOT
    assert hh.node.plant_sessions == 2 and hh.node.plant_stale == 0
    assert hh.take(A, "ATTITUDE"), "streams restart with the new time base"


def test_a_late_older_frame_is_stale_never_a_reset(trimmed):
    from sitl.link import encode_plant_frame
    from sitl.sensors import plant_frame

    hh = Harness(trimmed)
    old_x, old_u = hh.x.copy(), hh.u.copy()
    hh.run(1.0)
    hh.set_mode(CustomMode.AUTOPILOT)
    hh.clear()
    targets = hh.core.targets
    # a copy of the t = 0 frame, delayed on the wire, arrives after t = 1 s was flown
    late = encode_plant_frame(plant_frame(0, old_x, old_u, hh.params, hh.session), 200)
    hh.node.plant_datagrams()  # (the HEARTBEAT of the last tick)
    hh.node.feed_plant(late, ("plant", 1), hh.wall)
    assert hh.node.plant_datagrams() == [], "a stale frame is answered with nothing"
    assert hh.node.plant_stale == 1 and hh.node.plant_sessions == 1
    assert hh.core.targets == targets and hh.core.mode == CustomMode.AUTOPILOT
    hh.run(0.1)  # lockstep goes on where it was
    assert not any("restarted" in t for t in hh.texts())


def test_new_peer_is_served_then_forgotten(trimmed):
    hh = Harness(trimmed, targets=(A,))
    hh.run(0.2)
    c = ("127.0.0.1", 50000)
    hh.send(mav.MAVLink_heartbeat_message(6, 8, 0, 0, 0, 3), addr=c)
    assert c in hh.node.gcs.peers
    hh.run(0.5)
    assert hh.take(c, "ATTITUDE")
    hh.wait_wall(31.0)
    assert c not in hh.node.gcs.peers and A in hh.node.gcs.peers


def test_garbage_from_an_unknown_address_creates_no_peer(h):
    h.send(None, addr=("10.0.0.9", 9), raw=b"\x00" * 50)
    assert ("10.0.0.9", 9) not in h.node.gcs.peers
