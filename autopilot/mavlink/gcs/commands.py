"""Ground-station commands: COMMAND_LONG, COMMAND_INT and SET_MODE -> COMMAND_ACK.

Command table (COMMAND_LONG and COMMAND_INT; each answered with COMMAND_ACK whose result is
the handler's MAV_RESULT; DENIED / TEMPORARILY_REJECTED come with a STATUSTEXT reason):

========================================= ===============================================
MAV_CMD_DO_SET_MODE (176)                 p1 base mode with CUSTOM_MODE_ENABLED, p2 custom
                                          mode (1 ATTITUDE, 2 PILOT, 3 AUTOPILOT, 4 MISSION)
SET_MODE message (11)                     same; acked with command = 11
MAV_CMD_DO_CHANGE_SPEED (178)             p1 speed type 0 airspeed, 1 ground speed (= air-
                                          speed: no wind), 2/3 climb/descent rate (AUTOPILOT);
                                          p2 speed [m/s], -1 no change, -2 the speed at the
                                          first frame; p3 throttle ignored (autothrottle)
MAV_CMD_DO_CHANGE_ALTITUDE (186)          p1 altitude [m], p2 frame GLOBAL(_INT) or
                                          GLOBAL_RELATIVE_ALT(_INT) (home is at 0 m MSL)
MAV_CMD_GUIDED_CHANGE_SPEED (43000)       p1 speed type (0/1), p2 speed [m/s]
MAV_CMD_GUIDED_CHANGE_ALTITUDE (43001)    p3 climb rate [m/s] (0 = LIM_CLIMB), p7 altitude
                                          [m]; COMMAND_INT frame as DO_CHANGE_ALTITUDE
MAV_CMD_GUIDED_CHANGE_HEADING (43002)     p1 heading type (COG = heading: no wind), p2
                                          heading [deg]
MAV_CMD_USER_1 (31010)                    attitude target: p1 alpha, p2 beta, p3 roll [deg],
                                          NaN keeps the present target
MAV_CMD_USER_2 (31011)                    load-factor target: p1 n_z [g], p2 roll [deg]
                                          (NaN keeps), p3 roll rate [deg/s] with
                                          PILOT_ROLL_MODE 1 (0 holds the wings)
MAV_CMD_SET_MESSAGE_INTERVAL (511)        p1 msg id, p2 interval [us] (-1 off, 0 default);
                                          p7 = 2 applies to every ground station and the
                                          default, otherwise to the requester only
MAV_CMD_GET_MESSAGE_INTERVAL (510)        answered with MESSAGE_INTERVAL
MAV_CMD_REQUEST_MESSAGE (512)             p1 msg id (AVAILABLE_MODES: p2 mode index, 0 all)
MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES    AUTOPILOT_VERSION (legacy)
MAV_CMD_COMPONENT_ARM_DISARM (400)        arm: ACCEPTED while flying (always armed);
                                          disarm: DENIED (a jet in flight)
MAV_CMD_MISSION_START (300)               p1 first item (NaN/0: current), p2 last item
                                          (NaN/0/-1: the last; the mission ends after
                                          it); MISSION mode
MAV_CMD_DO_SET_MISSION_CURRENT (224)      p1 item, p2 = 1 restart from 0
anything else                             UNSUPPORTED
========================================= ===============================================

Required command parameters that are NaN or infinite are DENIED with a STATUSTEXT reason;
optional selectors follow the MAVLink convention that NaN means "default" (DO_CHANGE_ALTITUDE
frame -> MSL, SET_MESSAGE_INTERVAL / REQUEST_MESSAGE response target -> requester,
REQUEST_MESSAGE mode index -> all, GUIDED_CHANGE_ALTITUDE rate -> the largest, heading type
-> heading). Commands addressed to another system or component are not answered.
"""

from __future__ import annotations

import struct
from collections import deque
from collections.abc import Callable, Iterable
from typing import Any

from pymavlink.dialects.v20 import all as mav

from autopilot import commands as cmds
from autopilot.commands import Result
from autopilot.mavlink import identity
from autopilot.mavlink.gcs.base import (
    ALT_FRAMES,
    COMMAND_REPEAT_WINDOW_S,
    SEV_INFO,
    SEV_WARNING,
    Cmd,
    CommandReply,
    Deny,
    EndpointBase,
    Peer,
    finite,
    integer,
    none_if_nan,
    optional,
)
from autopilot.protocol import CustomMode


def cmd_name(command: int) -> str:
    entry = mav.enums["MAV_CMD"].get(command)
    name = entry.name if entry is not None else str(command)
    return name[8:] if name.startswith("MAV_CMD_") else name



def repeat_of(recent: Iterable[tuple[int, tuple[int, bytes], Result, float]], seq: int,
              key: tuple[int, bytes], confirmation: int, wall_s: float) -> Result | None:
    """The result of the executed command that a COMMAND_LONG repeats (None: a new one).

    A ground station awaits each command's ACK before its next one and, when the ACK does
    not come, resends the command with ``confirmation`` raised (the MAVLink command
    protocol); its frame sequence numbers order all its attempts. So a frame with the same
    command and parameters as an executed one ``r``, and no other command executed between
    the two in sequence order, is an attempt of ``r``'s request when it is the same frame
    (a duplicated datagram), an earlier frame (a late attempt that the resend overtook), or a
    later frame with ``confirmation`` > 0 (a resend whose ACK was lost or late). A later frame
    with ``confirmation`` 0 is a new request."""
    def ahead(s: int) -> int:  # sequence distance of s after this frame, in [-128, 127]
        return (s - seq + 128) % 256 - 128

    live = [(ahead(s), k, res) for s, k, res, wall in recent
            if wall_s - wall <= COMMAND_REPEAT_WINDOW_S]
    for d, k, res in live:
        if k != key or (d < 0 and confirmation == 0):
            continue
        lo, hi = min(0, d), max(0, d)
        if not any(lo < d2 < hi and k2 != key for d2, k2, _ in live):
            return res
    return None


class CommandsMixin(EndpointBase):
    """Commands of the ground-station endpoint (see the module docstring)."""

    _commands: dict[int, Callable[[Peer, Cmd], CommandReply]]
    """MAV_CMD id -> handler (built by :class:`autopilot.mavlink.gcs.endpoint.GcsEndpoint`)."""
    handled_commands: deque[tuple[int, bool]]
    """(command id, repeat) of each command handled; the node drains it for its command
    log (set up by the endpoint)."""
    commands_repeated: int
    """Repeated COMMAND_LONGs answered and not executed again."""

    def _ack(self, peer: Peer, command: int, result: Result, sysid: int, compid: int) -> None:
        self._send(peer, mav.MAVLink_command_ack_message(
            command=command, result=int(result), progress=0, result_param2=0,
            target_system=sysid, target_component=compid))

    def _run_command(self, peer: Peer, c: Cmd, sysid: int, compid: int, label: str,
                     ack_id: int | None = None) -> Result:
        handler = self._commands.get(c.command)
        followups: list[Any] = []
        if handler is None:
            result, reason = Result.UNSUPPORTED, ""
        else:
            try:
                result, reason, followups = handler(peer, c)
            except Deny as e:
                result, reason = Result.DENIED, str(e)
            except (ValueError, OverflowError, TypeError) as e:
                result, reason = Result.DENIED, f"bad parameter: {e}"
        self._ack(peer, c.command if ack_id is None else ack_id, result, sysid, compid)
        if result != Result.ACCEPTED and reason:
            sev = SEV_WARNING if result != Result.UNSUPPORTED else SEV_INFO
            self._statustext(f"{label}: {reason}", sev, peer)
        elif result == Result.ACCEPTED:
            for m in followups:
                self._send(peer, m)
        self.handled_commands.append((c.command, False))
        return result

    def _on_command_long(self, peer: Peer, m: Any, sysid: int, compid: int) -> None:
        """A COMMAND_LONG, executed once per request: a repeat (:func:`repeat_of`) is
        answered with the first execution's result and not executed again."""
        c = Cmd(m.command, (m.param1, m.param2, m.param3, m.param4, m.param5, m.param6,
                             m.param7), None)
        seq, key, wall = int(m.get_seq()), (int(m.command), struct.pack("<7f", *c.p)), \
            peer.last_heard_wall
        seen = repeat_of(peer.recent_commands, seq, key, int(m.confirmation), wall)
        if seen is not None:
            self.commands_repeated += 1
            self.handled_commands.append((c.command, True))
            self._ack(peer, c.command, seen, sysid, compid)
            return
        result = self._run_command(peer, c, sysid, compid, cmd_name(m.command))
        peer.recent_commands.append((seq, key, result, wall))

    def _on_command_int(self, peer: Peer, m: Any, sysid: int, compid: int) -> None:
        c = Cmd(m.command, (m.param1, m.param2, m.param3, m.param4, float(m.x), float(m.y),
                             m.z), m.frame)
        self._run_command(peer, c, sysid, compid, cmd_name(m.command))

    def _on_set_mode(self, peer: Peer, m: Any, sysid: int, compid: int) -> None:
        c = Cmd(mav.MAV_CMD_DO_SET_MODE, (float(m.base_mode), float(m.custom_mode), 0.0, 0.0,
                                           0.0, 0.0, 0.0), None)
        self._run_command(peer, c, sysid, compid, "SET_MODE", ack_id=mav.MAVLINK_MSG_ID_SET_MODE)

    def _cmd_do_set_mode(self, peer: Peer, c: Cmd) -> CommandReply:
        base = integer("base mode (param1)", c.p[0])
        if not base & mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
            raise Deny("only custom modes: set MAV_MODE_FLAG_CUSTOM_MODE_ENABLED in param1 "
                        "and the mode (1 ATTITUDE, 2 PILOT, 3 AUTOPILOT, 4 MISSION) in param2")
        mode = integer("custom mode (param2)", c.p[1])
        if mode == CustomMode.MISSION and mode != self.core.mode and not self.mission.items:
            return Result.TEMPORARILY_REJECTED, "MISSION: no mission loaded", []
        return self._result(cmds.SetMode(mode), "DO_SET_MODE")

    def _cmd_do_change_speed(self, peer: Peer, c: Cmd) -> CommandReply:
        kind = integer("speed type (param1)", c.p[0])
        speed = finite("speed (param2)", c.p[1])
        if kind in (2, 3):  # climb / descent speed: the AUTOPILOT climb rate
            if speed == -1.0:
                return Result.ACCEPTED, "", []
            rate = self.core.params.climb_rate_default_mps if speed == -2.0 else speed
            return self._result(cmds.SetAltitude(self.core.targets.altitude_m, rate),
                                "DO_CHANGE_SPEED")
        if kind not in (0, 1):
            raise Deny(f"speed type {kind} unknown (0 airspeed, 1 ground speed, 2 climb, "
                        "3 descent)")
        return self._airspeed(speed, "DO_CHANGE_SPEED")

    def _airspeed(self, speed: float, why: str) -> CommandReply:
        if speed == -1.0:
            return Result.ACCEPTED, "", []
        if speed == -2.0:
            if self._trim_airspeed is None:
                return Result.TEMPORARILY_REJECTED, "no plant frame yet", []
            speed = self._trim_airspeed
        return self._result(cmds.SetAirspeed(speed), why)

    def _altitude_frame(self, frame: float | int | None, what: str) -> None:
        if frame is None:
            return
        f = integer(what, frame)
        if f not in ALT_FRAMES:
            raise Deny(f"{what} {f} unsupported: use GLOBAL (0/5) or GLOBAL_RELATIVE_ALT "
                        "(3/6); home is at 0 m MSL")

    def _cmd_do_change_altitude(self, peer: Peer, c: Cmd) -> CommandReply:
        alt = finite("altitude (param1)", c.p[0])
        self._altitude_frame(optional(c.p[1], mav.MAV_FRAME_GLOBAL), "frame (param2)")
        return self._result(cmds.SetAltitude(alt), "DO_CHANGE_ALTITUDE")

    def _cmd_guided_change_speed(self, peer: Peer, c: Cmd) -> CommandReply:
        kind = integer("speed type (param1)", c.p[0])
        if kind not in (0, 1):
            raise Deny(f"speed type {kind} unknown (0 airspeed, 1 ground speed)")
        return self._airspeed(finite("speed (param2)", c.p[1]), "GUIDED_CHANGE_SPEED")

    def _cmd_guided_change_altitude(self, peer: Peer, c: Cmd
                                    ) -> CommandReply:
        rate = finite("rate (param3)", optional(c.p[2], 0.0))
        alt = finite("altitude (param7)", c.p[6])
        if rate < 0.0:
            raise Deny("rate (param3) must be >= 0 (0 = the largest rate)")
        self._altitude_frame(c.frame, "frame")
        climb = self.core.params.climb_rate_max_mps if rate == 0.0 else rate
        return self._result(cmds.SetAltitude(alt, climb), "GUIDED_CHANGE_ALTITUDE")

    def _cmd_guided_change_heading(self, peer: Peer, c: Cmd
                                   ) -> CommandReply:
        kind = integer("heading type (param1)", optional(c.p[0], 0.0))
        if kind not in (0, 1):
            raise Deny(f"heading type {kind} unknown (0 course over ground, 1 heading)")
        return self._result(cmds.SetHeading(finite("heading (param2)", c.p[1])),
                            "GUIDED_CHANGE_HEADING")

    def _cmd_user_1(self, peer: Peer, c: Cmd) -> CommandReply:
        return self._result(cmds.SetAttitudeTarget(none_if_nan(c.p[0]), none_if_nan(c.p[1]),
                                                   none_if_nan(c.p[2])), "USER_1")

    def _cmd_user_2(self, peer: Peer, c: Cmd) -> CommandReply:
        roll, rate = none_if_nan(c.p[1]), none_if_nan(c.p[2])
        # a parameter left out of a COMMAND_LONG is 0: the one the mode does not use is
        # dropped when 0 (and refused with the reason otherwise)
        if self.core.params.pilot_roll_mode == 1:
            roll = None if roll == 0.0 else roll
        else:
            rate = None if rate == 0.0 else rate
        return self._result(cmds.SetLoadFactor(c.p[0], roll, rate), "USER_2")

    def _cmd_request_capabilities(self, peer: Peer, c: Cmd) -> CommandReply:
        return Result.ACCEPTED, "", [identity.autopilot_version(self.config.instance)]

    def _cmd_arm_disarm(self, peer: Peer, c: Cmd) -> CommandReply:
        arm = finite("arm (param1)", c.p[0])
        if arm == 1.0:
            if self._flying and not self._plant_lost:
                return Result.ACCEPTED, "", []
            return Result.TEMPORARILY_REJECTED, "arms itself when plant frames flow", []
        if arm == 0.0:
            raise Deny("cannot disarm: the aircraft is flying")
        raise Deny(f"param1 must be 0 or 1, got {arm:g}")
