"""What the plant publishes each sample: its values, as a ``PlantFrame`` or as the datagram.

By default the sensors are ideal (no noise, bias or lag): the point of the SITL is the
control law against the true plant. ``SensorErrors`` (off unless asked for, see
``sitl.environment``) adds per-sensor white noise, a constant bias and a bias random walk to
the published values, and ``SensorChannel`` a transport delay of whole control periods.
The accelerometer reads the specific force (aerodynamic + thrust over mass, body axes);
pressure altitude is the geometric altitude (the plant's atmosphere is the standard one).
With wind, alpha, beta, qbar, Mach and airspeed are relative to the air mass; ODOMETRY's
position and body velocity stay inertial (ground-referenced), as that message defines them.

Two paths give the same bytes: ``plant_frame`` (a ``PlantFrame`` for ``sitl.link.
encode_plant_frame``, readable, general) and ``plant_datagram`` (the same four MAVLink 2
messages written by one compiled function, ~10x cheaper: the hot path of the lockstep server
and the offline loop). Both take their numbers from ``frame_values``, and a test holds the
datagrams equal byte for byte (and ``encode_plant_frame`` is held to pymavlink's bytes).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields

import numpy as np

from autopilot import protocol
from autopilot.protocol import jit as nb
from autopilot.protocol import wire as fp
from sitl.eom import dcm_nb
from sitl.link import ODOMETRY_TAIL, PlantFrame
from sitl.plant import (
    Y_AERO_OOR,
    Y_ALPHA,
    Y_BETA,
    Y_FX,
    Y_FY,
    Y_FZ,
    Y_MACH,
    Y_PS,
    Y_QBAR,
    Y_TEMP,
    Y_THRUST,
    Y_VT,
    plant_outputs,
)
from sitl.units import RAD_TO_DEG

# frame_values() layout.
(V_N, V_E, V_D, V_U, V_V, V_W, V_Q0, V_Q1, V_Q2, V_Q3, V_P, V_Q, V_R, V_AX, V_AY, V_AZ,
 V_ALPHA, V_BETA, V_PS, V_QBAR, V_TEMP, V_EL, V_AIL, V_RUD, V_LEF, V_THROTTLE, V_POWER,
 V_THRUST, V_MACH, V_OOR, V_PALT, N_VALUES) = range(32)  # fmt: skip

_FLT_MAX = float(np.finfo(np.float32).max)


@nb.njit(cache=True)
def frame_values(x, u, params):
    """The published numbers of state ``x`` under applied controls ``u`` (``V_*`` layout)."""
    y = plant_outputs(x, u, params)
    v = np.empty(N_VALUES)
    v[V_N], v[V_E], v[V_D] = x[0], x[1], x[2]
    v[V_U], v[V_V], v[V_W] = x[3], x[4], x[5]
    n = math.sqrt(x[6] * x[6] + x[7] * x[7] + x[8] * x[8] + x[9] * x[9])
    v[V_Q0], v[V_Q1], v[V_Q2], v[V_Q3] = x[6] / n, x[7] / n, x[8] / n, x[9] / n
    v[V_P], v[V_Q], v[V_R] = x[10], x[11], x[12]
    v[V_AX], v[V_AY], v[V_AZ] = y[Y_FX], y[Y_FY], y[Y_FZ]
    v[V_ALPHA], v[V_BETA] = y[Y_ALPHA], y[Y_BETA]
    v[V_PS], v[V_QBAR], v[V_TEMP] = y[Y_PS], y[Y_QBAR], y[Y_TEMP]
    v[V_EL], v[V_AIL], v[V_RUD], v[V_LEF] = x[14], x[15], x[16], x[17]
    v[V_THROTTLE] = min(max(u[0], 0.0), 1.0)
    v[V_POWER], v[V_THRUST], v[V_MACH] = x[13], y[Y_THRUST], y[Y_MACH]
    v[V_OOR] = 1.0 if y[Y_AERO_OOR] > 0.0 else 0.0
    v[V_PALT] = -x[2]  # pressure altitude: the barometer's, never the satellite fix's
    return v


@dataclass(frozen=True)
class SensorError:
    """Errors of one sensor (every axis alike), in the sensor's SI unit."""

    noise: float = 0.0
    """Standard deviation of the white noise of one sample [unit]."""
    bias: float = 0.0
    """Constant bias [unit]."""
    bias_walk: float = 0.0
    """Bias random walk: standard deviation of the bias drift after 1 s [unit/sqrt(s)]."""

    def __post_init__(self) -> None:
        for f in fields(self):
            v = getattr(self, f.name)
            if not math.isfinite(v) or (f.name != "bias" and v < 0.0):
                raise ValueError(f"sensor error {f.name} must be finite"
                                 f"{'' if f.name == 'bias' else ' and >= 0'}, got {v}")

    @property
    def none(self) -> bool:
        return self.noise == 0.0 and self.bias == 0.0 and self.bias_walk == 0.0


@dataclass(frozen=True)
class GpsTiming:
    """When the satellite-navigation values (ODOMETRY position and ground velocity) are
    measured and when they arrive: a fix every ``1 / rate_hz`` seconds, published
    ``latency_s`` later and held until the next one arrives (sample-and-hold). Both whole
    numbers of control periods (``PlantEnvironment`` checks). Default: every sample, at once."""

    rate_hz: float = 0.0
    """Fix rate [Hz]; 0: a fix every published sample."""
    latency_s: float = 0.0
    """Age of a fix when it is published [s]."""

    def __post_init__(self) -> None:
        if not (math.isfinite(self.rate_hz) and 0.0 <= self.rate_hz <= 100.0):
            raise ValueError(f"gps rate_hz must be in [0, 100] (0: every sample), got "
                             f"{self.rate_hz}")
        if not (math.isfinite(self.latency_s) and 0.0 <= self.latency_s <= 2.0):
            raise ValueError(f"gps latency_s must be in [0, 2], got {self.latency_s}")

    @property
    def none(self) -> bool:
        return self.rate_hz == 0.0 and self.latency_s == 0.0


SENSOR_VALUES: dict[str, tuple[int, ...]] = {
    "gyro": (V_P, V_Q, V_R),
    "accel": (V_AX, V_AY, V_AZ),
    "static_pressure": (V_PS,),
    "diff_pressure": (V_QBAR,),
    "temperature": (V_TEMP,),
    "alpha": (V_ALPHA,),
    "beta": (V_BETA,),
    "position": (V_N, V_E, V_D),
    "velocity": (V_U, V_V, V_W),
}
"""The ``frame_values`` entries each sensor corrupts [rad/s, m/s^2, Pa, Pa, K, rad, rad, m,
m/s]. ``attitude`` [rad] is a small rotation of the published quaternion."""


@dataclass(frozen=True)
class SensorErrors:
    """Errors of every published sensor; the default is ideal sensors."""

    gyro: SensorError = field(default_factory=SensorError)
    accel: SensorError = field(default_factory=SensorError)
    static_pressure: SensorError = field(default_factory=SensorError)
    diff_pressure: SensorError = field(default_factory=SensorError)
    temperature: SensorError = field(default_factory=SensorError)
    alpha: SensorError = field(default_factory=SensorError)
    beta: SensorError = field(default_factory=SensorError)
    position: SensorError = field(default_factory=SensorError)
    velocity: SensorError = field(default_factory=SensorError)
    attitude: SensorError = field(default_factory=SensorError)
    gps: GpsTiming = field(default_factory=GpsTiming)
    """Rate and latency of the satellite-navigation position and ground velocity."""

    @property
    def none(self) -> bool:
        return all(getattr(self, f.name).none for f in fields(self))


_DEG = math.pi / 180.0
REALISTIC_SENSORS = SensorErrors(
    # Honeywell HG1700 tactical-grade IMU, 1 sigma (brochure N61-1619-000-001, as quoted by
    # IS4S NavToolkit ``hg1700_model``): gyro bias 1 deg/h, angle random walk 0.125
    # deg/sqrt(h) (white rate noise ARW/sqrt(dt) = 3.6e-4 rad/s at 100 Hz); accelerometer
    # bias 1 mg, velocity random walk 0.065 ft/s/sqrt(h) (3.3e-3 m/s^2 at 100 Hz). The bias
    # walks (a tenth of the bias per sqrt(s)) are an assumption: the sheet gives none.
    gyro=SensorError(noise=0.125 * _DEG / 60.0 * 10.0, bias=_DEG / 3600.0,
                     bias_walk=0.1 * _DEG / 3600.0),
    accel=SensorError(noise=0.065 * 0.3048 / 60.0 * 10.0, bias=1e-3 * 9.80665,
                      bias_walk=1e-4 * 9.80665),
    # Air data: 0.1 % of sea-level pressure class transducers (RVSM-era air-data computers
    # hold ~ 0.05 %): static 20 Pa bias, 5 Pa noise; pitot 10 Pa bias, 5 Pa noise; total air
    # temperature probe 0.5 K bias, 0.2 K noise (engineering values, not one data sheet).
    static_pressure=SensorError(noise=5.0, bias=20.0),
    diff_pressure=SensorError(noise=5.0, bias=10.0),
    temperature=SensorError(noise=0.2, bias=0.5),
    # Alpha / beta vanes: 0.25 deg accuracy is the usual flight-test vane figure; noise
    # 0.1 deg (vane flutter and quantisation).
    alpha=SensorError(noise=0.1 * _DEG, bias=0.25 * _DEG),
    beta=SensorError(noise=0.1 * _DEG, bias=0.25 * _DEG),
    # GNSS-aided navigation solution: 1.5 m position (SPS GPS ~ 2-3 m 95 %), 0.05 m/s
    # velocity; INS attitude 0.05 deg noise, 0.1 deg bias (tactical-grade aided INS).
    position=SensorError(noise=1.5, bias=0.5),
    velocity=SensorError(noise=0.05, bias=0.02),
    attitude=SensorError(noise=0.05 * _DEG, bias=0.1 * _DEG),
    # GNSS receiver timing: 5 Hz fixes (ArduPilot's GPS_RATE_MS default, 200 ms; u-blox M8
    # receivers give 5-10 Hz), 110 ms old when they arrive (PX4's EKF2_GPS_DELAY default):
    # position and ground velocity are held between fixes (the noise above is then per fix).
    gps=GpsTiming(rate_hz=5.0, latency_s=0.11),
)
"""The ``realistic`` preset. Noise is per 100 Hz sample; see the comments for the sources."""


def whole_periods(value_s: float, period_s: float, what: str) -> int:
    """``value_s`` as a whole number of ``period_s`` periods; ``ValueError`` naming ``what``
    when it is not one."""
    n = value_s / period_s
    if abs(n - round(n)) > 1e-9:
        raise ValueError(f"{what}: {value_s:g} s is not a whole number of {period_s:g} s "
                         f"control periods")
    return round(n)


def _c_nb(v: np.ndarray) -> np.ndarray:
    """Body -> NED rotation of the (published) quaternion in ``v``."""
    return np.array(dcm_nb(v[V_Q0], v[V_Q1], v[V_Q2], v[V_Q3])).reshape(3, 3)


class SensorChannel:
    """What the autopilot receives: ``frame_values`` with ``errors`` drawn from ``rng``, the
    satellite-navigation values held at the GPS rate and latency (``errors.gps``), and the
    whole frame delayed by ``delay_periods`` samples (the time stamp stays the sample's own,
    as a late sensor stamped on arrival). One call of :meth:`apply` per published sample
    (``period_s`` apart) keeps the draws a function of the step count only (the compiled
    twin, ``gcs_tools.flight.kernel_env.env_sensors``, pre-draws them in this order)."""

    def __init__(self, errors: SensorErrors, delay_periods: int, period_s: float,
                 rng: np.random.Generator) -> None:
        if delay_periods < 0:
            raise ValueError(f"delay must be >= 0 control periods, got {delay_periods}")
        self.errors = errors
        self.delay_periods = delay_periods
        self._period_s = period_s
        self._rng = rng
        self._walk: dict[str, np.ndarray] = {}
        self._fifo: list[np.ndarray] = []
        self._attitude_walk = np.zeros(3)
        g = errors.gps
        self._fix_every = (1 if g.rate_hz == 0.0
                           else whole_periods(1.0 / g.rate_hz, period_s, "gps rate_hz period"))
        self._fix_latency = whole_periods(g.latency_s, period_s, "gps latency_s")
        self._sample = 0  # samples published so far
        self._fixes: list[tuple[int, np.ndarray, np.ndarray]] = []  # (sample, pos, v NED)

    def apply(self, v: np.ndarray) -> np.ndarray:
        """The values of one sample as the autopilot sees them (a new array)."""
        out = v.copy()
        if not self.errors.none:
            for name, idx in SENSOR_VALUES.items():
                e: SensorError = getattr(self.errors, name)
                if not e.none:
                    out[list(idx)] += self._error(name, e, len(idx))
            if not self.errors.attitude.none:
                self._rotate_attitude(out, self._error("attitude", self.errors.attitude, 3))
        if not self.errors.gps.none:
            self._hold_gps(out)
        self._sample += 1
        if self.delay_periods == 0:
            return out
        self._fifo.append(out)
        if len(self._fifo) > self.delay_periods + 1:
            del self._fifo[0]
        return self._fifo[0]  # the sample delay_periods ago (the oldest one at the start)

    def _hold_gps(self, out: np.ndarray) -> None:
        """Position and ground velocity of the newest fix that has arrived (in place): a fix
        is taken every ``_fix_every`` samples (position, and the velocity turned to NED with
        that sample's attitude) and arrives ``_fix_latency`` samples later; until the first
        one arrives the first is used (the receiver had it before the run). The held NED
        velocity is published in the body axes of the present attitude, as ODOMETRY defines
        it, so the receiver's climb rate and track are what the autopilot decodes."""
        n = self._sample
        if n % self._fix_every == 0:
            self._fixes.append((n, out[V_N:V_D + 1].copy(), _c_nb(out) @ out[V_U:V_W + 1]))
        while len(self._fixes) > 1 and self._fixes[1][0] + self._fix_latency <= n:
            del self._fixes[0]
        _, pos, vel_ned = self._fixes[0]
        out[V_N:V_D + 1] = pos
        out[V_U:V_W + 1] = _c_nb(out).T @ vel_ned

    def _error(self, name: str, e: SensorError, n: int) -> np.ndarray:
        walk = self._walk.setdefault(name, np.zeros(n))
        err = e.bias + walk
        if e.noise > 0.0:
            err = err + e.noise * self._rng.standard_normal(n)
        if e.bias_walk > 0.0:
            walk += e.bias_walk * math.sqrt(self._period_s) * self._rng.standard_normal(n)
        return np.asarray(err, dtype=float)

    @staticmethod
    def _rotate_attitude(v: np.ndarray, angle_rad: np.ndarray) -> None:
        """q <- q (x) [1, angle/2] (a small body-axis rotation), renormalised."""
        q0, q1, q2, q3 = v[V_Q0], v[V_Q1], v[V_Q2], v[V_Q3]
        a, b, c = 0.5 * angle_rad
        r = np.array([q0 - q1 * a - q2 * b - q3 * c, q1 + q0 * a + q2 * c - q3 * b,
                      q2 + q0 * b - q1 * c + q3 * a, q3 + q0 * c + q1 * b - q2 * a])
        v[V_Q0:V_Q3 + 1] = r / np.linalg.norm(r)


def datagram_from_values(time_usec: int, v: np.ndarray, seq: int,
                         sysid: int = protocol.PLANT_SYSID,
                         compid: int = protocol.PLANT_COMPID, session_id: int = 0) -> bytes:
    """The plant datagram of already computed (possibly corrupted) ``frame_values``
    (``session_id`` as in :func:`plant_datagram`)."""
    out = np.empty(600, dtype=np.uint8)
    n = _write_datagram(int(time_usec), np.ascontiguousarray(v, dtype=np.float64), seq,
                        sysid, compid, int(session_id), _TAIL, _CONSTS, out)
    if n < 0:
        raise OverflowError("a plant value is beyond the float32 range of the wire")
    return out[:n].tobytes()


def plant_frame(time_usec: int, x: np.ndarray, u: np.ndarray, params: np.ndarray,
                session_id: int = 0) -> PlantFrame:
    """The sample at simulation time ``time_usec`` of state ``x`` under applied controls ``u``
    (``session_id``: the plant process's, ``protocol.ACT_SESSION_ID``)."""
    v = frame_values(x, u, params)
    return PlantFrame(
        time_usec=int(time_usec),
        pos_n_m=v[V_N:V_D + 1].copy(),
        vel_b_mps=v[V_U:V_W + 1].copy(),
        quat_nb=v[V_Q0:V_Q3 + 1].copy(),
        omega_b_rps=v[V_P:V_R + 1].copy(),
        specific_force_b_mps2=v[V_AX:V_AZ + 1].copy(),
        alpha_rad=float(v[V_ALPHA]),
        beta_rad=float(v[V_BETA]),
        airspeed_mps=(float(math.sqrt(x[3] * x[3] + x[4] * x[4] + x[5] * x[5]))
                      if u.shape[0] == 4 else float(plant_outputs(x, u, params)[Y_VT])),
        static_pressure_pa=float(v[V_PS]),
        diff_pressure_pa=float(v[V_QBAR]),
        temperature_K=float(v[V_TEMP]),
        pressure_alt_m=float(v[V_PALT]),
        elevator_rad=float(v[V_EL]),
        aileron_rad=float(v[V_AIL]),
        rudder_rad=float(v[V_RUD]),
        lef_rad=float(v[V_LEF]),
        throttle=float(v[V_THROTTLE]),
        power_pct=float(v[V_POWER]),
        thrust_n=float(v[V_THRUST]),
        mach=float(v[V_MACH]),
        qbar_pa=float(v[V_QBAR]),
        aero_out_of_range=bool(v[V_OOR] > 0.0),
        session_id=int(session_id),
    )


# --- the compiled datagram writer ----------------------------------------------------------


@nb.njit(cache=True, inline="always")
def _crc_bytes(buf, start, end, crc):
    """X.25 / MCRF4XX CRC accumulation (MAVLink's checksum) over ``buf[start:end]``."""
    for i in range(start, end):
        tmp = (buf[i] ^ (crc & 0xFF)) & 0xFF
        tmp = (tmp ^ (tmp << 4)) & 0xFF
        crc = ((crc >> 8) ^ (tmp << 8) ^ (tmp << 3) ^ (tmp >> 4)) & 0xFFFF
    return crc


@nb.njit(cache=True, inline="always")
def _put_f32(pay, off, value, f32, f32b):
    """float32 little-endian at ``pay[off]``; False where struct.pack('<f') would overflow."""
    f32[0] = value
    for k in range(4):
        pay[off + k] = f32b[k]
    return not (np.isinf(f32[0]) and not np.isinf(value))


@nb.njit(cache=True, inline="always")
def _put_uint(pay, off, value, nbytes):
    for k in range(nbytes):
        pay[off + k] = (value >> (8 * k)) & 0xFF


@nb.njit(cache=True)
def _emit(out, pos, pay, plen, msgid, crc_extra, seq, sysid, compid):
    """Frame ``pay[:plen]`` as MAVLink 2 (trailing zeros truncated) at ``out[pos]``."""
    n = plen
    while n > 1 and pay[n - 1] == 0:
        n -= 1
    out[pos] = 0xFD
    out[pos + 1] = n
    out[pos + 2] = 0
    out[pos + 3] = 0
    out[pos + 4] = seq & 0xFF
    out[pos + 5] = sysid
    out[pos + 6] = compid
    out[pos + 7] = msgid & 0xFF
    out[pos + 8] = (msgid >> 8) & 0xFF
    out[pos + 9] = (msgid >> 16) & 0xFF
    for k in range(n):
        out[pos + 10 + k] = pay[k]
    crc = _crc_bytes(out, pos + 1, pos + 10 + n, 0xFFFF)
    tmp = (crc_extra ^ (crc & 0xFF)) & 0xFF
    tmp = (tmp ^ (tmp << 4)) & 0xFF
    crc = ((crc >> 8) ^ (tmp << 8) ^ (tmp << 3) ^ (tmp >> 4)) & 0xFFFF
    out[pos + 10 + n] = crc & 0xFF
    out[pos + 11 + n] = crc >> 8
    return pos + 12 + n


@nb.njit(cache=True)
def _write_datagram(time_usec, v, seq, sysid, compid, session_id, odometry_tail, consts, out):
    """The four plant messages of ``encode_plant_frame`` into ``out``; returns the length, or
    -1 when a finite value is beyond float32 (pymavlink raises there)."""
    pay = np.zeros(240, dtype=np.uint8)
    f32 = np.empty(1, dtype=np.float32)
    f32b = f32.view(np.uint8)
    ok = True
    pa_per_hpa, zero_c, rad_to_deg = consts[0], consts[1], consts[2]
    fields_updated, active_mask = int(consts[3]), int(consts[4])

    # HIL_SENSOR <Q 13f I B
    _put_uint(pay, 0, time_usec, 8)
    sensor = (v[V_AX], v[V_AY], v[V_AZ], v[V_P], v[V_Q], v[V_R], 0.0, 0.0, 0.0,
              v[V_PS] / pa_per_hpa, v[V_QBAR] / pa_per_hpa, v[V_PALT], v[V_TEMP] - zero_c)
    for k in range(13):
        ok &= _put_f32(pay, 8 + 4 * k, sensor[k], f32, f32b)
    _put_uint(pay, 60, fields_updated, 4)
    pay[64] = 0
    pos = _emit(out, 0, pay, 65, 107, 108, seq, sysid, compid)

    # ODOMETRY <Q 3f 4f 3f 3f + constant tail (covariances unknown, frames, estimator)
    _put_uint(pay, 0, time_usec, 8)
    odo = (v[V_N], v[V_E], v[V_D], v[V_Q0], v[V_Q1], v[V_Q2], v[V_Q3], v[V_U], v[V_V],
           v[V_W], v[V_P], v[V_Q], v[V_R])
    for k in range(13):
        ok &= _put_f32(pay, 8 + 4 * k, odo[k], f32, f32b)
    for k in range(odometry_tail.size):
        pay[60 + k] = odometry_tail[k]
    pos = _emit(out, pos, pay, 60 + odometry_tail.size, 331, 91, seq + 1, sysid, compid)

    # AOA_SSA <Q f f
    _put_uint(pay, 0, time_usec, 8)
    ok &= _put_f32(pay, 8, v[V_ALPHA] * rad_to_deg, f32, f32b)
    ok &= _put_f32(pay, 12, v[V_BETA] * rad_to_deg, f32, f32b)
    pos = _emit(out, pos, pay, 16, 11020, 205, seq + 2, sysid, compid)

    # ACTUATOR_OUTPUT_STATUS <Q I 32f (actuator[10] = session id, [11..31] zero: truncated)
    _put_uint(pay, 0, time_usec, 8)
    _put_uint(pay, 8, active_mask, 4)
    act = (v[V_EL], v[V_AIL], v[V_RUD], v[V_LEF], v[V_THROTTLE], v[V_POWER], v[V_THRUST],
           v[V_MACH], v[V_QBAR], v[V_OOR], float(session_id))
    for k in range(11):
        ok &= _put_f32(pay, 12 + 4 * k, act[k], f32, f32b)
    for k in range(56, 140):
        pay[k] = 0
    pos = _emit(out, pos, pay, 140, 375, 251, seq + 3, sysid, compid)
    return pos if ok else -1


@nb.njit(cache=True)
def _datagram(time_usec, x, u, params, seq, sysid, compid, session_id, odometry_tail, consts):
    out = np.empty(600, dtype=np.uint8)
    n = _write_datagram(time_usec, frame_values(x, u, params), seq, sysid, compid, session_id,
                        odometry_tail, consts, out)
    return out, n


def plant_datagram(time_usec: int, x: np.ndarray, u: np.ndarray, params: np.ndarray, seq: int,
                   sysid: int = protocol.PLANT_SYSID, compid: int = protocol.PLANT_COMPID,
                   session_id: int = 0) -> bytes:
    """``encode_plant_frame(plant_frame(time_usec, x, u, params, session_id), seq, sysid,
    compid)``, byte for byte, from one compiled call. Raises ``OverflowError`` where that
    would."""
    if not 0 <= session_id <= protocol.SESSION_ID_MAX:
        raise ValueError(f"session_id must be 0 .. {protocol.SESSION_ID_MAX}, got {session_id}")
    out, n = _datagram(int(time_usec), x, u, params, seq, sysid, compid, int(session_id),
                       _TAIL, _CONSTS)
    if n < 0:
        raise OverflowError("a plant value is beyond the float32 range of the wire")
    return out[:n].tobytes()


# Layout facts checked against the wire module, so the compiled writer cannot drift from it.
_TAIL = np.frombuffer(ODOMETRY_TAIL, dtype=np.uint8).copy()
_CONSTS = np.array([fp.PA_PER_HPA, fp.ZERO_CELSIUS_K, RAD_TO_DEG,
                    fp.HIL_SENSOR_UPDATED_ACCEL_GYRO_BARO, (1 << protocol.ACT_COUNT) - 1])
assert fp.HIL_SENSOR.crc_extra == 108 and fp.ODOMETRY.crc_extra == 91
assert fp.AOA_SSA.crc_extra == 205 and fp.ACTUATOR_OUTPUT_STATUS.crc_extra == 251
assert protocol.ACT_COUNT == 10 and protocol.ACT_SESSION_ID == 10
assert fp.HIL_SENSOR.struct.size == 65
