"""Autopilot side of the plant link, sans-IO: plant datagram -> NavState; actuators -> bytes.

The plant sends one datagram per control step holding HIL_SENSOR, ODOMETRY, AOA_SSA and
ACTUATOR_OUTPUT_STATUS with one ``time_usec`` (layout: ``sitl/link.py``'s docstring, the
README table and :mod:`autopilot.protocol.wire`). :class:`PlantFrameDecoder` turns it into
one :class:`autopilot.nav.NavState`; :func:`encode_actuator_controls` answers with
HIL_ACTUATOR_CONTROLS echoing that time. Both use the precompiled wire layouts of
``autopilot.protocol.wire`` (byte-identical to pymavlink); any other message in a datagram is
decoded by pymavlink and returned as :class:`OtherMessage` -- for the rest of
``autopilot.mavlink`` only: pymavlink objects do not travel past the link layer.

Where each NavState field comes from (all wire values are float32, converted in float64):

- time_s = time_usec / 1e6 (all four messages must agree; :func:`nav_time_usec` inverts it
  exactly);
- phi, theta, psi from ODOMETRY.q (body -> NED, 3-2-1 Euler; psi in (-pi, pi], theta from a
  well-conditioned atan2, phi = 0 at gimbal lock); p, q, r from ODOMETRY (HIL_SENSOR's gyro is
  the sensor copy of the same rates);
- north, east, altitude = -down from ODOMETRY.x, y, z; climb rate = -(C_nb v_b)_down with
  v_b = ODOMETRY.vx, vy, vz (inertial, as the message defines it); airspeed from the air
  data (:func:`air_data_airspeed_mps`: HIL_SENSOR diff_pressure, abs_pressure,
  temperature), not from the inertial velocity, which differs from it in wind;
- alpha, beta from AOA_SSA [deg]; specific force = HIL_SENSOR accelerometer; static
  pressure = HIL_SENSOR.abs_pressure * 100;
- surfaces, LEF, throttle, power, thrust, Mach, qbar from ACTUATOR_OUTPUT_STATUS
  (``protocol.ACT_*``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from autopilot import protocol
from autopilot.nav import NavState
from autopilot.protocol import wire as fp
from autopilot.protocol.wire import ZERO_CELSIUS_K, LinkStats, Rejected, RejectReason
from autopilot.units import DEG_TO_RAD, FT_TO_M, RANKINE_TO_K

__all__ = [
    "DEFAULT_MODE",
    "LinkStats",
    "OtherMessage",
    "PlantFrameDecoder",
    "air_data_airspeed_mps",
    "RejectReason",
    "Rejected",
    "encode_actuator_controls",
    "nav_time_usec",
    "quat_to_euler",
]

DEFAULT_MODE = (
    fp.MAV_MODE_FLAG_SAFETY_ARMED
    | fp.MAV_MODE_FLAG_HIL_ENABLED
    | fp.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
)
"""HIL_ACTUATOR_CONTROLS.mode: armed, hardware-in-the-loop, custom modes (= 161)."""

_F32_MAX = 3.4028234663852886e38  # largest finite float32
_ZERO_CONTROLS = (0.0,) * 12  # channels 4..15 unused
_GIMBAL_LOCK_COS2 = 1e-14  # cos(theta)^2 below which psi is ill-defined (|theta| ~ 90 deg)

_ID_SENSOR = fp.HIL_SENSOR.msgid
_ID_ODOMETRY = fp.ODOMETRY.msgid
_ID_AOA = fp.AOA_SSA.msgid
_ID_ACT = fp.ACTUATOR_OUTPUT_STATUS.msgid
_ID_CONTROLS = fp.HIL_ACTUATOR_CONTROLS.msgid
_A0 = 2  # ACTUATOR_OUTPUT_STATUS wire tuple: time_usec, active, actuator[0..31]
_A_END = _A0 + protocol.ACT_COUNT
_I_ELEVATOR_RAD = _A0 + protocol.ACT_ELEVATOR_RAD
_I_AILERON_RAD = _A0 + protocol.ACT_AILERON_RAD
_I_RUDDER_RAD = _A0 + protocol.ACT_RUDDER_RAD
_I_LEF_RAD = _A0 + protocol.ACT_LEF_RAD
_I_THROTTLE = _A0 + protocol.ACT_THROTTLE
_I_POWER_PCT = _A0 + protocol.ACT_POWER_PCT
_I_THRUST_N = _A0 + protocol.ACT_THRUST_N
_I_MACH = _A0 + protocol.ACT_MACH
_I_QBAR_PA = _A0 + protocol.ACT_QBAR_PA
_I_AERO_OUT_OF_RANGE = _A0 + protocol.ACT_AERO_OUT_OF_RANGE
_I_SESSION_ID = _A0 + protocol.ACT_SESSION_ID


def encode_actuator_controls(
    time_usec: int,
    elevator_rad: float,
    aileron_rad: float,
    rudder_rad: float,
    throttle: float,
    seq: int,
    *,
    mode: int = DEFAULT_MODE,
    flags: int = 0,
    sysid: int = protocol.AUTOPILOT_SYSID,
    compid: int = protocol.AUTOPILOT_COMPID,
) -> bytes:
    """HIL_ACTUATOR_CONTROLS (one MAVLink 2 frame) answering the plant sample ``time_usec``.

    Surfaces are normalised by the ``protocol`` limits into ``protocol.CH_*``; throttle is the
    lever 0..1. Nothing is clamped here: the plant clamps and counts. Byte-identical to
    pymavlink wherever pymavlink packs; where it would raise (a finite value beyond the float32
    range) the channel goes out as +-inf instead, so a wild law never crashes the autopilot.
    """
    controls = [0.0, 0.0, 0.0, 0.0]
    controls[protocol.CH_AILERON] = aileron_rad / fp.AILERON_LIMIT_RAD
    controls[protocol.CH_ELEVATOR] = elevator_rad / fp.ELEVATOR_LIMIT_RAD
    controls[protocol.CH_RUDDER] = rudder_rad / fp.RUDDER_LIMIT_RAD
    controls[protocol.CH_THROTTLE] = throttle
    try:
        return fp.pack_frame(
            fp.HIL_ACTUATOR_CONTROLS, seq, sysid, compid,
            int(time_usec), flags, *controls, *_ZERO_CONTROLS, mode,
        )  # fmt: skip
    except OverflowError:
        controls = [math.copysign(math.inf, c) if abs(c) > _F32_MAX else c for c in controls]
        return fp.pack_frame(
            fp.HIL_ACTUATOR_CONTROLS, seq, sysid, compid,
            int(time_usec), flags, *controls, *_ZERO_CONTROLS, mode,
        )  # fmt: skip


def nav_time_usec(nav: NavState) -> int:
    """The plant's ``time_usec`` of a decoded NavState (exact below 2**50 us, 35 years)."""
    return round(nav.time_s * 1_000_000)


R_AIR_J_KG_K = 1715.0 * FT_TO_M**2 / RANKINE_TO_K
"""Gas constant of the plant's atmosphere (Stevens & Lewis ADC: ps = 1715 rho T in ft, slug,
Rankine) [J/(kg K)] (286.8; the ISA's 287.05 would misread the plant's air by 0.1 %)."""
AIR_DATA_AGREEMENT = 1e-5
"""Relative agreement of the air-data and inertial speeds below which the air is still."""


def air_data_airspeed_mps(diff_pressure_hpa: float, abs_pressure_hpa: float,
                          temperature_degc: float, u_mps: float, v_mps: float,
                          w_mps: float) -> float:
    """True airspeed [m/s] of the air-data computer: V = sqrt(2 qbar R T / ps) from the
    pitot-static (HIL_SENSOR diff_pressure = qbar and abs_pressure [hPa]) and the air
    temperature [degC] (incompressible, as the plant's qbar = rho V^2 / 2).

    When it agrees with the inertial speed |v_b| of ODOMETRY to :data:`AIR_DATA_AGREEMENT`
    (still air and ideal sensors: the two are the same number, the air data only rounded
    through three float32 fields) |v_b| is returned, so a still-air run is bit for bit what
    it was before the air data were read. Air data that cannot be read (a pressure not
    positive, non-finite) fall back to |v_b| too."""
    v_inertial = math.sqrt(u_mps * u_mps + v_mps * v_mps + w_mps * w_mps)
    temperature_k = temperature_degc + ZERO_CELSIUS_K
    if not (abs_pressure_hpa > 0.0 and diff_pressure_hpa >= 0.0 and temperature_k > 0.0):
        return v_inertial
    v_air = math.sqrt(2.0 * diff_pressure_hpa * R_AIR_J_KG_K * temperature_k
                      / abs_pressure_hpa)
    if not math.isfinite(v_air) or abs(v_air - v_inertial) <= AIR_DATA_AGREEMENT * v_inertial:
        return v_inertial
    return v_air


def quat_to_euler(q0: float, q1: float, q2: float, q3: float) -> tuple[float, float, float]:
    """3-2-1 Euler angles (phi, theta, psi) [rad] of a body -> NED quaternion (scalar first).

    The quaternion need not be unit (it is float32 on the wire). theta = atan2(-C31,
    hypot(C11, C21)) stays accurate near +-90 deg where asin does not; phi is taken from the
    DCM de-rotated by psi, so (phi, theta, psi) reproduces the rotation even at gimbal lock,
    where psi absorbs the whole yaw/roll combination and phi is 0. psi in (-pi, pi].
    """
    nn = q0 * q0 + q1 * q1 + q2 * q2 + q3 * q3
    if not nn > 0.0:  # zero or NaN
        return math.nan, math.nan, math.nan
    s = 2.0 / nn
    # C_nb (body -> NED) elements used below
    c11 = 1.0 - s * (q2 * q2 + q3 * q3)
    c12 = s * (q1 * q2 - q0 * q3)
    c13 = s * (q1 * q3 + q0 * q2)
    c21 = s * (q1 * q2 + q0 * q3)
    c22 = 1.0 - s * (q1 * q1 + q3 * q3)
    c23 = s * (q2 * q3 - q0 * q1)
    c31 = s * (q1 * q3 - q0 * q2)
    cth2 = c11 * c11 + c21 * c21
    theta = math.atan2(-c31, math.sqrt(cth2))
    if cth2 > _GIMBAL_LOCK_COS2:
        psi = math.atan2(c21, c11)
    else:  # |theta| = 90 deg: only phi -+ psi is defined; choose phi = 0
        psi = math.atan2(-c12, c22)
    cp = math.cos(psi)
    sp = math.sin(psi)
    phi = math.atan2(sp * c13 - cp * c23, cp * c22 - sp * c12)
    return phi, theta, psi


@dataclass(frozen=True)
class OtherMessage:
    """A valid message that is not part of the plant frame (ground-station traffic).

    Carries the pymavlink message object: for ``autopilot.mavlink`` internals only, which turn
    it into typed events; it must not travel further.
    """

    msg: Any
    """The pymavlink ``MAVLink_message``."""
    sysid: int
    """Sender's system id."""
    compid: int
    """Sender's component id."""


class PlantFrameDecoder:
    """Sans-IO decoder of the plant datagram into :class:`NavState`. Never raises.

    A datagram yields one NavState when it holds all four plant messages with the same
    ``time_usec`` from the plant's system/component id (``None`` accepts any sender);
    otherwise the plant part is dropped and counted (``incomplete``, ``time_mismatch``).
    Corrupt bytes are dropped and counted (see :class:`autopilot.protocol.wire.Deframer`).
    Plant messages from another sender and fast-path messages the autopilot does not consume
    are ``ignored``; every other valid message is decoded by pymavlink into an
    :class:`OtherMessage`.
    """

    def __init__(
        self,
        plant_sysid: int | None = protocol.PLANT_SYSID,
        plant_compid: int | None = protocol.PLANT_COMPID,
    ) -> None:
        self.stats = LinkStats()
        self._deframer = fp.Deframer(self.stats)
        self._sysid = plant_sysid
        self._compid = plant_compid
        self._mav: Any = None  # pymavlink's decoder, made at the first frame it decodes
        self.session_id = 0
        """Plant session id of the last NavState delivered (``protocol.ACT_SESSION_ID``; 0:
        none, or not an integer in range). A datagram delivers at most one NavState."""

    def feed(self, datagram: bytes) -> list[NavState | Rejected | OtherMessage]:
        """Decode one datagram."""
        st = self.stats
        st.datagrams += 1
        out: list[NavState | Rejected | OtherMessage] = []
        try:
            if not isinstance(datagram, bytes):
                datagram = bytes(datagram)
            fast = self._fast(datagram)
            if fast is not None:
                out.append(fast)
                return out
            frames, bad = self._deframer.split(datagram)
            out.extend(bad)
            parts: dict[int, tuple[Any, ...]] = {}
            for msgid, sysid, compid, _seq, values, raw in frames:
                if values is None:
                    out.append(self._other(msgid, sysid, compid, raw))
                elif msgid == _ID_CONTROLS or not self._from_plant(sysid, compid):
                    st.ignored += 1
                else:
                    parts[msgid] = values
            if parts:
                out.append(self._nav(parts))
        except Exception as exc:  # noqa: BLE001 - a decoder on a socket must not die
            st.internal_errors += 1
            out.append(Rejected(RejectReason.INTERNAL_ERROR, repr(exc)))
        return out

    def _fast(self, datagram: bytes) -> NavState | Rejected | None:
        """The compiled path for a well-formed plant datagram; None: take the general path.

        Builds the same wire tuples as the Deframer, so ``_nav`` -- and the result -- is the
        same on both paths."""
        from autopilot.protocol.plantparse import ACT0, AOA0, N_VALUES, ODOMETRY0, parse_plant

        ok, t, active, v = parse_plant(
            np.frombuffer(datagram, dtype=np.uint8),
            -1 if self._sysid is None else self._sysid,
            -1 if self._compid is None else self._compid)
        if not ok:
            return None
        self.stats.frames += 4
        vals = v.tolist()
        return self._nav({
            _ID_SENSOR: (t, *vals[:ODOMETRY0]),
            _ID_ODOMETRY: (t, *vals[ODOMETRY0:AOA0]),
            _ID_AOA: (t, *vals[AOA0:ACT0]),
            _ID_ACT: (t, active, *vals[ACT0:N_VALUES]),
        })

    def _from_plant(self, sysid: int, compid: int) -> bool:
        return (self._sysid is None or sysid == self._sysid) and (
            self._compid is None or compid == self._compid
        )

    def _other(self, msgid: int, sysid: int, compid: int, raw: bytes) -> OtherMessage | Rejected:
        try:
            if self._mav is None:  # decoder only: never sends
                self._mav = fp.dialect().MAVLink(None, 0, 0)
            msg = self._mav.decode(bytearray(raw))
        except Exception as exc:  # noqa: BLE001 - pymavlink raises MAVError and others
            self.stats.decode_errors += 1
            return Rejected(RejectReason.DECODE_ERROR, f"msgid {msgid}: {exc}")
        return OtherMessage(msg, sysid, compid)

    def _nav(self, parts: dict[int, tuple[Any, ...]]) -> NavState | Rejected:
        st = self.stats
        hs = parts.get(_ID_SENSOR)
        od = parts.get(_ID_ODOMETRY)
        aoa = parts.get(_ID_AOA)
        act = parts.get(_ID_ACT)
        if hs is None or od is None or aoa is None or act is None:
            st.incomplete += 1
            missing = [
                lay.name for lay, part in ((fp.HIL_SENSOR, hs), (fp.ODOMETRY, od),
                                           (fp.AOA_SSA, aoa), (fp.ACTUATOR_OUTPUT_STATUS, act))
                if part is None
            ]  # fmt: skip
            return Rejected(RejectReason.INCOMPLETE, "missing " + ", ".join(missing))
        t = hs[0]
        if od[0] != t or aoa[0] != t or act[0] != t:
            st.time_mismatch += 1
            return Rejected(RejectReason.TIME_MISMATCH, f"{hs[0]} {od[0]} {aoa[0]} {act[0]} us")
        # ODOMETRY wire tuple: t, x, y, z, q0..q3, vx, vy, vz, p, q, r, covariances, ...
        q0, q1, q2, q3 = od[4], od[5], od[6], od[7]
        u, v, w = od[8], od[9], od[10]
        phi, theta, psi = quat_to_euler(q0, q1, q2, q3)
        nn = q0 * q0 + q1 * q1 + q2 * q2 + q3 * q3
        s = 2.0 / nn if nn > 0.0 else math.nan
        # down component of C_nb v_b (third row of C_nb)
        v_down = (
            s * (q1 * q3 - q0 * q2) * u
            + s * (q2 * q3 + q0 * q1) * v
            + (1.0 - s * (q1 * q1 + q2 * q2)) * w
        )
        a = act
        if a[_I_AERO_OUT_OF_RANGE] != 0.0:
            st.aero_out_of_range += 1
        nav = NavState(
            time_s=t / 1_000_000,
            alpha_rad=aoa[1] * DEG_TO_RAD,
            beta_rad=aoa[2] * DEG_TO_RAD,
            airspeed_mps=air_data_airspeed_mps(hs[11], hs[10], hs[13], u, v, w),
            phi_rad=phi,
            theta_rad=theta,
            psi_rad=psi,
            p_rps=od[11],
            q_rps=od[12],
            r_rps=od[13],
            north_m=od[1],
            east_m=od[2],
            altitude_m=-od[3],
            climb_rate_mps=-v_down,
            specific_force_b_mps2=(hs[1], hs[2], hs[3]),
            elevator_rad=a[_I_ELEVATOR_RAD],
            aileron_rad=a[_I_AILERON_RAD],
            rudder_rad=a[_I_RUDDER_RAD],
            lef_rad=a[_I_LEF_RAD],
            throttle=a[_I_THROTTLE],
            power_pct=a[_I_POWER_PCT],
            thrust_n=a[_I_THRUST_N],
            mach=a[_I_MACH],
            qbar_pa=a[_I_QBAR_PA],
            static_pressure_pa=hs[10] * fp.PA_PER_HPA,
            velocity_b_mps=(u, v, w),
        )
        check = sum(od[1:14]) + sum(hs[1:7]) + hs[10] + aoa[1] + aoa[2] + sum(a[_A0:_A_END])
        if check - check != 0.0:  # NaN or inf somewhere: delivered, but counted
            st.nonfinite += 1
        sid = a[_I_SESSION_ID]
        self.session_id = int(sid) if 0.0 <= sid <= protocol.SESSION_ID_MAX and \
            sid == int(sid) else 0
        st.delivered += 1
        return nav
