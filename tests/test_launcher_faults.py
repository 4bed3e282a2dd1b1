"""``f16-gcs run --launch`` through faulty links: the launcher's hold/command protocol
retransmits (adaptive timeout, ``confirmation`` raised), the autopilot executes each request
once, and the merged record is the clean offline run's, byte for byte.

Three seeded fault relays (``tests/relay.py``): launcher <-> plant (holds), launcher <->
autopilot (commands), autopilot <-> plant (lockstep). Also the launcher's tlog reads back, and
the endpoint's repeat rule (:func:`autopilot.mavlink.gcs.commands.repeat_of`) on its cases.
"""

from __future__ import annotations

import math
import struct
from pathlib import Path

import pytest

from autopilot.commands import Result
from autopilot.mavlink.gcs.commands import repeat_of
from gcs_tools.flight.launcher import LaunchConfig, launch
from gcs_tools.flight.scenario import parse_scenario
from gcs_tools.recording.tlog import iter_tlog
from tests.launch_checks import assert_same_outputs, write_record
from tests.relay import Faults, Relay

FAULTY = {
    "name": "faulty-launch",
    "aircraft": {"aero": "hifi", "xcg": 0.35},
    "trim": {"altitude_m": 4500.0, "airspeed_mps": 175.0},
    "duration_s": 2.0,
    "commands": [
        {"at_s": 0.0, "mode": "PILOT"},
        {"at_s": 0.3, "nz_g": 2.0},
        {"at_s": 0.4, "nz_g": 2.5},  # the same command id twice in a row
        {"at_s": 0.8, "nz_g": 2.0},
        {"at_s": 1.2, "mode": "ATTITUDE"},
        {"at_s": 1.5, "alpha_delta_deg": 1.3, "roll_deg": 10.0},
    ],
}


def _key(cmd: int, *p: float) -> tuple[int, bytes]:
    return cmd, struct.pack("<7f", *(list(p) + [0.0] * (7 - len(p))))


def test_repeat_rule_cases() -> None:
    x, y = _key(178, 0, 200), _key(186, 3000)
    ok = Result.ACCEPTED
    executed = [(10, x, ok, 0.0)]
    assert repeat_of(executed, 10, x, 0, 0.1) is ok  # a duplicated datagram
    assert repeat_of(executed, 9, x, 0, 0.1) is ok  # an earlier attempt, overtaken
    assert repeat_of(executed, 11, x, 1, 0.1) is ok  # a resend after a lost ACK
    assert repeat_of(executed, 11, x, 0, 0.1) is None  # a new request
    assert repeat_of(executed, 11, y, 1, 0.1) is None  # another command
    assert repeat_of(executed, 11, x, 1, 10.0) is None  # out of the window
    executed.append((12, y, ok, 0.0))
    assert repeat_of(executed, 11, x, 1, 0.1) is ok  # a late resend of x after y
    assert repeat_of(executed, 13, x, 1, 0.1) is None  # x again after y, attempt 0 lost
    assert repeat_of([(250, x, ok, 0.0)], 3, x, 2, 0.1) is ok  # sequence wraps at 256


@pytest.mark.parametrize("faults", [
    Faults(loss=0.08, seed=1),
    Faults(duplicate=0.1, reorder=0.1, seed=2),
    Faults(loss=0.05, duplicate=0.05, reorder=0.05, delay=0.05, burst=0.01, seed=3),
], ids=["loss", "dup-reorder", "mix"])
def test_launch_through_faulty_links_is_byte_identical(faults: Faults, tmp_path: Path
                                                       ) -> None:
    scenario = parse_scenario(FAULTY)
    offline = write_record(scenario, tmp_path / "offline")
    relays: list[Relay] = []

    def route(_name: str, addr: tuple[str, int]) -> tuple[str, int]:
        relays.append(Relay(addr, faults))
        return ("127.0.0.1", relays[-1].port)

    try:
        result = launch(scenario, tmp_path / "logs",
                        LaunchConfig(route=route, tlog=tmp_path / "launch.tlog"))
    finally:
        for r in relays:
            r.close()
    assert_same_outputs(write_record(result, tmp_path / "udp"), offline)
    assert len(relays) == 3
    faulted = sum(v for r in relays for d in r.counts.values() for k, v in d.items()
                  if k != "in")
    assert faulted > 0
    # the launcher is a ground station like any other: its tlog reads back
    kinds = {m.get_type() for _t, m in iter_tlog(tmp_path / "launch.tlog")}
    assert {"COMMAND_LONG", "COMMAND_ACK", "NAMED_VALUE_INT"} <= kinds


LATE_ACK = {
    "name": "late-ack",
    "aircraft": {"aero": "hifi", "xcg": 0.35},
    "trim": {"altitude_m": 4500.0, "airspeed_mps": 175.0},
    "duration_s": 0.6,
    "commands": [
        {"at_s": 0.0, "mode": "PILOT"},
        {"at_s": 0.2, "nz_g": 2.0},
        {"at_s": 0.3, "nz_g": 2.5},  # the same command (MAV_CMD_USER_2) as the one before
    ],
}


def test_a_late_ack_never_answers_the_next_command(tmp_path: Path) -> None:
    """The first COMMAND_ACK of ``nz 2.0`` is held back 0.3 s, so the launcher resends and
    the autopilot answers the resend (a repeat) first; ``nz 2.5`` -- the same MAV_CMD -- is
    then dropped until that late ACK has been delivered. Matched by command alone, the late
    ACK would answer ``nz 2.5``, which would never be executed; matched by the requesting
    component the ACK echoes (``REQUEST_COMPIDS``), it is ignored and ``nz 2.5`` is resent
    until it gets through: the offline record, byte for byte."""
    from pymavlink.dialects.v20 import ardupilotmega as mav

    scenario = parse_scenario(LATE_ACK)
    offline = write_record(scenario, tmp_path / "offline")
    parser = mav.MAVLink(None)
    state: dict[str, float] = {}

    def script(direction: str, data: bytes, now: float) -> float | None:
        for m in parser.parse_buffer(data) or ():
            kind = m.get_type()
            if kind == "COMMAND_LONG" and m.command == mav.MAV_CMD_USER_2:
                if m.param1 == 2.5 and now < state.get("late_ack_at", math.inf) + 0.05:
                    state["dropped"] = state.get("dropped", 0) + 1
                    return -1.0  # nz 2.5: lost until the late ACK has come
            elif (kind == "COMMAND_ACK" and m.command == mav.MAV_CMD_USER_2
                  and "late_ack_at" not in state):
                state["late_ack_at"] = now + 0.3
                return 0.3  # the first ACK of nz 2.0: late
        return None

    relays: list[Relay] = []

    def route(name: str, addr: tuple[str, int]) -> tuple[str, int]:
        if name != "autopilot":
            return addr
        relays.append(Relay(addr, Faults(script=script)))
        return ("127.0.0.1", relays[-1].port)

    try:
        result = launch(scenario, tmp_path / "logs", LaunchConfig(route=route))
    finally:
        for r in relays:
            r.close()
    udp = write_record(result, tmp_path / "udp")
    assert state.get("dropped", 0) >= 1 and "late_ack_at" in state  # the case happened
    assert_same_outputs(udp, offline)
