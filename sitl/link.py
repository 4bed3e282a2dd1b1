"""Plant side of the MAVLink link, sans-IO: plant frame -> one datagram; datagram -> actuators.

Every control step the plant sends ONE datagram holding four MAVLink 2 messages, all stamped
with the same simulation time ``time_usec`` (only float fields carry state: an F-16 exceeds the
int16 cm/s range of HIL_STATE_QUATERNION / HIL_GPS):

============================  ===========================================================
HIL_SENSOR (107)              accelerometer = specific force, body [m/s^2]; gyro = p, q, r
                              [rad/s]; abs_pressure = static, diff_pressure = qbar [hPa];
                              pressure_alt [m]; temperature [degC]; no magnetometer
ODOMETRY (331)                LOCAL_NED -> BODY_FRD: x, y, z = north, east, down [m];
                              q = quat_nb (w, x, y, z); vx, vy, vz = body velocity [m/s]
                              (inertial, as the message defines it: with wind it
                              is not the air-relative velocity); rates [rad/s];
                              covariances unknown (NaN first); estimator MOCAP, quality 100
AOA_SSA (11020)               AOA = alpha, SSA = beta [deg]
ACTUATOR_OUTPUT_STATUS (375)  actuator[] per ``autopilot.protocol.ACT_*`` (SI), active bits;
                              actuator[ACT_SESSION_ID] = the plant session id
============================  ===========================================================

and receives HIL_ACTUATOR_CONTROLS (93) echoing that ``time_usec``, decoded by
:class:`ActuatorDecoder`, which also hands over every COMMAND_LONG (the plant's own commands,
``autopilot.protocol.MAV_CMD_HOLD``) as a :class:`CommandLong`. The offline simulator calls
exactly these functions, so a lockstep UDP run and an offline run see the same float32-rounded
values.

Imports: pymavlink (through the wire-format module ``autopilot.protocol.wire``), numpy,
``autopilot.protocol``; nothing else of ``autopilot``.
"""

from __future__ import annotations

import struct
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt

from autopilot import protocol
from autopilot.protocol import wire as fp
from autopilot.protocol.wire import LinkStats, Rejected, RejectReason
from sitl.simparams import ParamRequest, param_request
from sitl.units import RAD_TO_DEG

__all__ = [
    "MESSAGES_PER_FRAME",
    "ActuatorDecoder",
    "ActuatorFrame",
    "CommandLong",
    "LinkStats",
    "ParamRequest",
    "PlantFrame",
    "RejectReason",
    "Rejected",
    "encode_plant_frame",
]

Vector = Sequence[float] | npt.NDArray[np.float64]

MESSAGES_PER_FRAME = 4
"""Messages in one plant datagram: the sequence number advances by this much per frame."""

# Payload packers (prefixes of the ``autopilot.protocol.wire`` layouts; tests check the whole
# datagram against pymavlink's send()).
_SENSOR = fp.HIL_SENSOR.struct
_ODOMETRY_HEAD = struct.Struct("<Q3f4f3f3f")  # time_usec, x y z, q[4], vx vy vz, rates
# The constant tail of every ODOMETRY payload (also packed by ``sitl.sensors``).
ODOMETRY_TAIL = struct.pack(
    "<21f21fBBBBb",
    float("nan"), *(0.0,) * 20,  # pose_covariance: NaN first = unknown (MAVLink)
    float("nan"), *(0.0,) * 20,  # velocity_covariance: unknown
    fp.MAV_FRAME_LOCAL_NED, fp.MAV_FRAME_BODY_FRD,  # frame_id, child_frame_id
    0,  # reset_counter
    fp.MAV_ESTIMATOR_TYPE_MOCAP,  # estimator_type: external ground truth (the simulator)
    100,  # quality [%]
)  # fmt: skip
_AOA = fp.AOA_SSA.struct
_STATUS_HEAD = struct.Struct(f"<QI{protocol.ACT_COUNT + 1}f")  # time_usec, active, actuator[:11]
_ACTIVE_MASK = (1 << protocol.ACT_COUNT) - 1


@dataclass(frozen=True)
class PlantFrame:
    """What the plant publishes at one sample, SI units. Frames: ``_n`` NED, ``_b`` body."""

    time_usec: int
    """Simulation time of the sample [us] (never the wall clock)."""
    pos_n_m: Vector
    """Position north, east, down [m]."""
    vel_b_mps: Vector
    """Velocity relative to the air, body axes u, v, w [m/s]."""
    quat_nb: Vector
    """Attitude quaternion, body -> NED, scalar first [-]."""
    omega_b_rps: Vector
    """Body rates p, q, r [rad/s]."""
    specific_force_b_mps2: Vector
    """Accelerometer reading at the CG, body axes [m/s^2]."""
    alpha_rad: float
    """Angle of attack [rad]."""
    beta_rad: float
    """Sideslip angle [rad]."""
    airspeed_mps: float
    """True airspeed [m/s]. Not on the wire: the autopilot recomputes |vel_b_mps| (equal while
    the plant has no wind)."""
    static_pressure_pa: float
    """Static pressure [Pa]."""
    diff_pressure_pa: float
    """Differential (pitot - static) pressure = qbar [Pa]."""
    temperature_K: float
    """Static air temperature [K]."""
    pressure_alt_m: float
    """Pressure altitude [m]."""
    elevator_rad: float
    """Elevator position [rad]."""
    aileron_rad: float
    """Aileron position [rad]."""
    rudder_rad: float
    """Rudder position [rad]."""
    lef_rad: float
    """Leading-edge flap position [rad]."""
    throttle: float
    """Throttle lever applied [0..1]."""
    power_pct: float
    """Engine power level [percent]."""
    thrust_n: float
    """Engine thrust [N]."""
    mach: float
    """Mach number [-]."""
    qbar_pa: float
    """Dynamic pressure [Pa]."""
    aero_out_of_range: bool
    """True when an aerodynamic table input was clamped or extrapolated."""
    session_id: int = 0
    """The plant process's session id (``protocol.ACT_SESSION_ID``); 0: none."""


def encode_plant_frame(
    frame: PlantFrame,
    seq: int,
    sysid: int = protocol.PLANT_SYSID,
    compid: int = protocol.PLANT_COMPID,
) -> bytes:
    """The plant datagram: HIL_SENSOR, ODOMETRY, AOA_SSA, ACTUATOR_OUTPUT_STATUS (MAVLink 2).

    The messages carry sequence numbers ``seq`` .. ``seq + 3`` (mod 256); pass
    ``seq + MESSAGES_PER_FRAME`` next time. Byte-identical to four pymavlink ``send()`` calls.
    Raises ``OverflowError`` for a finite value beyond the float32 range (as pymavlink does):
    such a plant has diverged.
    """
    t = int(frame.time_usec)
    ax, ay, az = frame.specific_force_b_mps2
    p, q, r = frame.omega_b_rps
    n, e, d = frame.pos_n_m
    q0, q1, q2, q3 = frame.quat_nb
    u, v, w = frame.vel_b_mps
    sensor = _SENSOR.pack(
        t, ax, ay, az, p, q, r, 0.0, 0.0, 0.0,
        frame.static_pressure_pa / fp.PA_PER_HPA,
        frame.diff_pressure_pa / fp.PA_PER_HPA,
        frame.pressure_alt_m,
        frame.temperature_K - fp.ZERO_CELSIUS_K,
        fp.HIL_SENSOR_UPDATED_ACCEL_GYRO_BARO, 0,
    )  # fmt: skip
    odometry = _ODOMETRY_HEAD.pack(t, n, e, d, q0, q1, q2, q3, u, v, w, p, q, r) + ODOMETRY_TAIL
    aoa = _AOA.pack(t, frame.alpha_rad * RAD_TO_DEG, frame.beta_rad * RAD_TO_DEG)
    act = [0.0] * protocol.ACT_COUNT
    act[protocol.ACT_ELEVATOR_RAD] = frame.elevator_rad
    act[protocol.ACT_AILERON_RAD] = frame.aileron_rad
    act[protocol.ACT_RUDDER_RAD] = frame.rudder_rad
    act[protocol.ACT_LEF_RAD] = frame.lef_rad
    act[protocol.ACT_THROTTLE] = frame.throttle
    act[protocol.ACT_POWER_PCT] = frame.power_pct
    act[protocol.ACT_THRUST_N] = frame.thrust_n
    act[protocol.ACT_MACH] = frame.mach
    act[protocol.ACT_QBAR_PA] = frame.qbar_pa
    act[protocol.ACT_AERO_OUT_OF_RANGE] = 1.0 if frame.aero_out_of_range else 0.0
    # actuator[ACT_SESSION_ID] = the session id (0: truncated away with the zeros after it)
    # actuator[ACT_SESSION_ID + 1..31] are zero: left to the MAVLink 2 payload truncation
    status = _STATUS_HEAD.pack(t, _ACTIVE_MASK, *act, float(frame.session_id))
    return (
        fp.frame(fp.HIL_SENSOR.msgid, sensor, seq, sysid, compid)
        + fp.frame(fp.ODOMETRY.msgid, odometry, seq + 1, sysid, compid)
        + fp.frame(fp.AOA_SSA.msgid, aoa, seq + 2, sysid, compid)
        + fp.frame(fp.ACTUATOR_OUTPUT_STATUS.msgid, status, seq + 3, sysid, compid)
    )


@dataclass(frozen=True)
class ActuatorFrame:
    """Decoded HIL_ACTUATOR_CONTROLS, SI units, clamped to the surface limits."""

    time_usec: int
    """The plant sample this answers [us] (echoed by the autopilot)."""
    elevator_rad: float
    """Elevator command [rad], within +-25 deg."""
    aileron_rad: float
    """Aileron command [rad], within +-21.5 deg."""
    rudder_rad: float
    """Rudder command [rad], within +-30 deg."""
    throttle: float
    """Throttle lever [0..1]."""
    sysid: int
    """MAVLink system id of the sender."""
    compid: int
    """MAVLink component id of the sender."""


@dataclass(frozen=True)
class CommandLong:
    """A COMMAND_LONG received on the plant link (decoded by pymavlink)."""

    command: int
    """MAV_CMD id."""
    param1: float
    """First parameter (the only one the plant's commands use)."""
    target_system: int
    """Addressed system id."""
    target_component: int
    """Addressed component id."""
    sysid: int
    """MAVLink system id of the sender."""
    compid: int
    """MAVLink component id of the sender."""


_ID_CONTROLS = fp.HIL_ACTUATOR_CONTROLS.msgid
# MAVLink message ids (common.xml; held to pymavlink's dialect by tests/test_startup.py:
# the dialect itself is imported at the first frame pymavlink decodes)
_ID_COMMAND_LONG = 76  # MAVLINK_MSG_ID_COMMAND_LONG
_ID_PARAMS = frozenset((21, 20, 23))  # PARAM_REQUEST_LIST, PARAM_REQUEST_READ, PARAM_SET
_CH_TIME = 0  # wire-order indices into the HIL_ACTUATOR_CONTROLS payload tuple
_CH0 = 2  # controls[0] follows time_usec and flags


class ActuatorDecoder:
    """Sans-IO decoder of the autopilot's HIL_ACTUATOR_CONTROLS. Never raises.

    Surfaces are denormalised by the ``autopilot.protocol`` limits after clamping to -1..1,
    throttle is clamped to 0..1 (each clamped frame counted in ``stats.clamped``); a frame
    with NaN in a used channel is dropped (``stats.nan_dropped``). Every COMMAND_LONG of the
    datagram, wherever it stands, becomes a :class:`CommandLong`, every parameter request a
    :class:`ParamRequest` (``sitl.simparams``). Bad CRC, truncated and
    garbage bytes are dropped and counted; other messages are counted in ``stats.ignored``.
    """

    def __init__(self) -> None:
        self.stats = LinkStats()
        self._deframer = fp.Deframer(self.stats)
        self._mav: Any = None  # pymavlink decoder, made at the first COMMAND_LONG

    def feed(self, datagram: bytes
             ) -> list[ActuatorFrame | CommandLong | ParamRequest | Rejected]:
        """Decode one datagram into actuator frames, commands and rejection events, in
        datagram order (rejections of the deframer first)."""
        st = self.stats
        st.datagrams += 1
        out: list[ActuatorFrame | CommandLong | ParamRequest | Rejected] = []
        try:
            if not isinstance(datagram, bytes):
                datagram = bytes(datagram)
            frames, bad = self._deframer.split(datagram)
            out.extend(bad)
            for msgid, sysid, compid, _seq, values, raw in frames:
                if msgid == _ID_CONTROLS and values is not None:
                    out.append(self._actuators(values, sysid, compid))
                elif msgid == _ID_COMMAND_LONG:
                    out.append(self._command(raw, sysid, compid))
                elif msgid in _ID_PARAMS:
                    out.append(self._param(raw))
                else:
                    st.ignored += 1
        except Exception as exc:  # noqa: BLE001 - a decoder on a socket must not die
            st.internal_errors += 1
            out.append(Rejected(RejectReason.INTERNAL_ERROR, repr(exc)))
        return out

    def _decode(self, raw: bytes, what: str) -> Any:
        """pymavlink's decode of one frame (a ``Rejected`` naming ``what`` if it fails)."""
        if self._mav is None:
            self._mav = fp.dialect().MAVLink(None)
        try:
            m = self._mav.decode(bytearray(raw))
        except Exception as exc:  # noqa: BLE001 - pymavlink raises several types
            self.stats.decode_errors += 1
            return Rejected(RejectReason.DECODE_ERROR, f"{what}: {exc}")
        self.stats.delivered += 1
        return m

    def _command(self, raw: bytes, sysid: int, compid: int) -> CommandLong | Rejected:
        m = self._decode(raw, "COMMAND_LONG")
        if isinstance(m, Rejected):
            return m
        return CommandLong(command=int(m.command), param1=float(m.param1),
                           target_system=int(m.target_system),
                           target_component=int(m.target_component), sysid=sysid, compid=compid)

    def _param(self, raw: bytes) -> ParamRequest | Rejected:
        m = self._decode(raw, "parameter request")
        return m if isinstance(m, Rejected) else param_request(m)

    def _actuators(self, c: tuple[Any, ...], sysid: int, compid: int) -> ActuatorFrame | Rejected:
        st = self.stats
        ail = c[_CH0 + protocol.CH_AILERON]
        ele = c[_CH0 + protocol.CH_ELEVATOR]
        rud = c[_CH0 + protocol.CH_RUDDER]
        thr = c[_CH0 + protocol.CH_THROTTLE]
        if ail != ail or ele != ele or rud != rud or thr != thr:
            st.nan_dropped += 1
            return Rejected(RejectReason.NAN_CONTROL, f"time_usec {c[_CH_TIME]}")
        if not (-1.0 <= ail <= 1.0 and -1.0 <= ele <= 1.0 and -1.0 <= rud <= 1.0
                and 0.0 <= thr <= 1.0):  # fmt: skip
            st.clamped += 1
            ail = min(1.0, max(-1.0, ail))
            ele = min(1.0, max(-1.0, ele))
            rud = min(1.0, max(-1.0, rud))
            thr = min(1.0, max(0.0, thr))
        st.delivered += 1
        return ActuatorFrame(
            time_usec=int(c[_CH_TIME]),
            elevator_rad=ele * fp.ELEVATOR_LIMIT_RAD,
            aileron_rad=ail * fp.AILERON_LIMIT_RAD,
            rudder_rad=rud * fp.RUDDER_LIMIT_RAD,
            throttle=thr,
            sysid=sysid,
            compid=compid,
        )
