"""Setpoint streams from a ground station and the MANUAL_CONTROL failsafe.

Streams: SET_ATTITUDE_TARGET (roll from the quaternion -> SetAttitudeTarget(roll); the
handler takes it in ATTITUDE, PILOT and AUTOPILOT), SET_POSITION_TARGET_GLOBAL_INT (alt in a
GLOBAL(_RELATIVE_ALT)_INT frame -> SetAltitude, |vz| as the climb rate unless ignored or 0;
lat/lon are not used), MANUAL_CONTROL (PILOT only, scaling in :func:`manual_to_targets`; z
is applied only when it changes, so a lever left alone does not override DO_CHANGE_SPEED).
Rejections of stream messages are reported by STATUSTEXT at most every
``statustext_interval_s`` per peer and message type.

Failsafe: once MANUAL_CONTROL has flown PILOT, ``manual_timeout_s`` of SIMULATION time
without one engages AUTOPILOT (it takes the present altitude and heading; the airspeed
target becomes the present airspeed), announced by a CRITICAL STATUSTEXT; CURRENT_MODE then
reports intended_custom_mode PILOT. If AUTOPILOT cannot engage (e.g. bank beyond its guard)
PILOT levels the wings at 1 g first and AUTOPILOT is retried at every frame.
"""

from __future__ import annotations

import math
from typing import Any

from pymavlink.dialects.v20 import all as mav

from autopilot import commands as cmds
from autopilot.mavlink.codec import quat_to_euler
from autopilot.mavlink.gcs.base import (
    ALT_FRAMES,
    SEV_CRITICAL,
    SEV_NOTICE,
    SEV_WARNING,
    EndpointBase,
    Peer,
)
from autopilot.nav import NavState
from autopilot.protocol import CustomMode

_INT16_MAX = 32767


def manual_to_targets(x: int, y: int, z: int, nz_min_g: float, nz_max_g: float,
                      roll_max_deg: float, v_min: float, v_max: float
                      ) -> tuple[float | None, float | None, float | None]:
    """MANUAL_CONTROL -> (n_z [g], roll [deg], airspeed [m/s]) targets of PILOT mode.

    - x (pitch stick, -1000..1000): n_z = 1 + x/1000 (nz_max - 1) for x >= 0 (full aft
      stick = LIM_NZ_MAX, 9 g), 1 + x/1000 (1 - nz_min) below (full forward = LIM_NZ_MIN,
      -3 g); centred stick = 1 g;
    - y (roll stick, -1000..1000): roll angle = y/1000 LIM_ROLL (80 deg), or with
      PILOT_ROLL_MODE 1 roll rate = y/1000 PILOT_ROLL_RATE (180 deg/s; the caller passes
      that scale as ``roll_max_deg``; centred: the wings held);
    - z (throttle, 0..1000): airspeed target from LIM_SPD_MIN (0) to LIM_SPD_MAX (1000);
    - r (rudder) is not used: PILOT holds zero sideslip.
    An axis at INT16_MAX (MAVLink's "invalid") gives None. Values beyond the ranges raise
    ``ValueError``.
    """
    nz = roll = speed = None
    if x != _INT16_MAX:
        if not -1000 <= x <= 1000:
            raise ValueError(f"MANUAL_CONTROL x {x} outside -1000..1000")
        nz = 1.0 + x / 1000.0 * ((nz_max_g - 1.0) if x >= 0 else (1.0 - nz_min_g))
    if y != _INT16_MAX:
        if not -1000 <= y <= 1000:
            raise ValueError(f"MANUAL_CONTROL y {y} outside -1000..1000")
        roll = y / 1000.0 * roll_max_deg
    if z != _INT16_MAX:
        if not 0 <= z <= 1000:
            raise ValueError(f"MANUAL_CONTROL z {z} outside 0..1000")
        speed = v_min + z / 1000.0 * (v_max - v_min)
    return nz, roll, speed



FAILSAFE_LEVEL_GAIN_PER_S = 1.0
"""The failsafe's levelling roll rate with the roll-rate stick: this gain times the roll
angle [1/s] (AUTOPILOT's guard, which the levelling serves, is on the roll angle) ..."""
FAILSAFE_LEVEL_RATE_MAX_DPS = 30.0
"""... limited to this [deg/s]."""


def _levelling_rate_dps(phi_rad: float) -> float:
    rate = -FAILSAFE_LEVEL_GAIN_PER_S * math.degrees(phi_rad)
    return min(max(rate, -FAILSAFE_LEVEL_RATE_MAX_DPS), FAILSAFE_LEVEL_RATE_MAX_DPS)


class ManualMixin(EndpointBase):
    """Manual of the ground-station endpoint (see the module docstring)."""

    def _manual_failsafe(self, nav: NavState) -> None:
        if self.core.mode != CustomMode.PILOT:
            self._manual_armed = False
            self._failsafe_pending = False
            return
        if not self._manual_armed:
            return
        silence = nav.time_s - self._manual_last_sim
        if silence < self.config.manual_timeout_s:
            return
        res = self._apply(cmds.SetMode(int(CustomMode.AUTOPILOT)), "MANUAL_CONTROL failsafe",
                          user=False)
        if res.accepted:
            p = self.core.params
            v = min(max(nav.airspeed_mps, p.airspeed_min_mps), p.airspeed_max_mps)
            self._apply(cmds.SetAirspeed(v), "MANUAL_CONTROL failsafe", user=False)
            self._manual_armed = False
            self._failsafe_pending = False
            self._failsafe_reported = False
            self._statustext(
                f"failsafe: MANUAL_CONTROL lost {silence:.1f} s (sim): AUTOPILOT holds "
                f"{self.core.targets.altitude_m:.0f} m, {v:.0f} m/s", SEV_CRITICAL)
            return
        # AUTOPILOT cannot engage here (e.g. bank too steep): level the wings in PILOT first
        # (the rate stick: a levelling roll rate, renewed at every frame until it engages)
        level = (cmds.SetLoadFactor(1.0, None, _levelling_rate_dps(nav.phi_rad))
                 if self.core.params.pilot_roll_mode == 1 else cmds.SetLoadFactor(1.0, 0.0))
        self._apply(level, "MANUAL_CONTROL failsafe", user=False)
        self._failsafe_pending = True
        if not self._failsafe_reported:
            self._failsafe_reported = True
            self._statustext(f"failsafe: MANUAL_CONTROL lost {silence:.1f} s (sim): "
                             f"levelling first ({res.reason})", SEV_CRITICAL)

    def _reject_stream(self, peer: Peer, key: str, reason: str) -> None:
        self._statustext(f"{key}: {reason}", SEV_WARNING, peer, key=key,
                         wall=peer.last_heard_wall)

    def _on_manual_control(self, peer: Peer, m: Any, sysid: int, compid: int) -> None:
        if self.core.mode != CustomMode.PILOT:
            self._reject_stream(peer, "MANUAL_CONTROL",
                                f"PILOT mode only (now {self.core.mode.name})")
            return
        p = self.core.params
        rate_stick = p.pilot_roll_mode == 1
        try:
            nz, roll, speed = manual_to_targets(
                m.x, m.y, m.z, p.nz_min_g, p.nz_max_g,
                math.degrees(p.pilot_roll_rate_max_rad_s if rate_stick else p.roll_max_rad),
                p.airspeed_min_mps, p.airspeed_max_mps)
        except ValueError as e:
            self._reject_stream(peer, "MANUAL_CONTROL", str(e))
            return
        if nz is None:
            nz = self.core.targets.nz_g
        cmd = cmds.SetLoadFactor(nz, None, roll) if rate_stick else cmds.SetLoadFactor(nz, roll)
        res = self._apply(cmd, "MANUAL_CONTROL")
        if not res.accepted:
            self._reject_stream(peer, "MANUAL_CONTROL", res.reason)
            return
        if speed is not None and m.z != self._manual_last_z:
            res = self._apply(cmds.SetAirspeed(speed), "MANUAL_CONTROL")
            if res.accepted:
                self._manual_last_z = m.z
            else:
                self._reject_stream(peer, "MANUAL_CONTROL", res.reason)
        self._manual_armed = True
        self._manual_last_sim = self._sim_time
        if self._failsafe_pending:
            self._failsafe_pending = False
            self._failsafe_reported = False
            self._statustext("MANUAL_CONTROL back: failsafe cancelled", SEV_NOTICE)

    def _on_set_attitude_target(self, peer: Peer, m: Any, sysid: int, compid: int) -> None:
        if m.type_mask & mav.ATTITUDE_TARGET_TYPEMASK_ATTITUDE_IGNORE:
            return
        q = m.q
        phi, _theta, _psi = quat_to_euler(q[0], q[1], q[2], q[3])
        roll = math.degrees(phi)
        res = self._apply(cmds.SetAttitudeTarget(roll_deg=roll), "SET_ATTITUDE_TARGET")
        if not res.accepted:
            self._reject_stream(peer, "SET_ATTITUDE_TARGET", res.reason)

    def _on_set_position_target_global_int(self, peer: Peer, m: Any, sysid: int,
                                           compid: int) -> None:
        key = "SET_POSITION_TARGET_GLOBAL_INT"
        if m.type_mask & mav.POSITION_TARGET_TYPEMASK_Z_IGNORE:
            return
        if m.coordinate_frame not in ALT_FRAMES:
            self._reject_stream(peer, key, f"frame {m.coordinate_frame} unsupported (use "
                                "GLOBAL_INT or GLOBAL_RELATIVE_ALT_INT)")
            return
        rate = None
        if not m.type_mask & mav.POSITION_TARGET_TYPEMASK_VZ_IGNORE and m.vz != 0.0:
            rate = abs(m.vz)
        res = self._apply(cmds.SetAltitude(m.alt, rate), key)
        if not res.accepted:
            self._reject_stream(peer, key, res.reason)
