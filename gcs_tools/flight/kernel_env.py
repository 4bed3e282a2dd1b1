"""The plant environment compiled: ``sitl.environment.PlantEnvironment``'s per-step work on one
flat float array, for the compiled closed loop (``gcs_tools.flight.kernel.fly_segment``).

What ``PlantEnvironment`` does through objects, these functions do on a buffer (the layout:
the ``H_*`` / ``S_*`` / ``O_*`` slots below), bit for bit:

- :func:`env_inputs`: ``PlantEnvironment.inputs`` (the controls, the stuck-surface commands,
  the wind held over the step);
- :func:`env_advance`: ``PlantEnvironment.advance``: per RK4 step the actuator faults due,
  ``Sky.step`` (steady wind and shear of ``sitl.sky.wind``, the Dryden step of
  ``sitl.sky.turbulence.turbulence_step``, the 1-cosine gusts of ``sitl.sky.gust``) and
  ``plant_advance``;
- :func:`env_sensors`: ``SensorChannel.apply`` (noise, bias, bias walk, the attitude
  rotation, the GPS fix hold and latency, the transport delay), with its state changes held
  as *pending* until :func:`env_commit_sample` (a row the kernel hands back to Python must
  not have changed anything).

Random numbers: both the Python objects and the buffer read the SAME pre-drawn sequences
(:func:`pre_draw`): the turbulence's block buffer (``DrydenTurbulence._noise``) is extended
by the blocks its generator would draw, in its order, and the sensor channel's generator is
replaced by a reader of the normals it would draw (one flat draw of numpy's Generator gives
the same numbers as the same draws made one call at a time). The Python loop and the
kernel therefore hand a flight to each other at any row: :func:`load` (objects -> buffer) and
:func:`store` (buffer -> objects).

numpy's ``@`` of a 3x3 and ``np.linalg.norm`` go through BLAS (OpenBLAS ``dgemv`` and
``ddot``), whose operation order is the build's and the CPU's: :func:`blas_order_matches`
checks this module's order against numpy in each process, and a flight whose environment
needs it stays on the Python loop when it does not match.
"""

from __future__ import annotations

import math
from functools import cache
from typing import Any

import numpy as np

from autopilot.protocol import jit as nb
from sitl import plant as pl
from sitl import sensors as sn
from sitl.eom import dcm_nb
from sitl.sky.turbulence import N_NOISE, NOISE_BLOCK, turbulence_step

# --- buffer layout: configuration (H_), state (S_), pending sensor state (P_), offsets (O_)
(H_SKY, H_TURB, H_NGUST, H_SENS, H_ERRS, H_GPS, H_DELAY, H_FIX_EVERY, H_FIX_LAT, H_FIX_CAP,
 H_NFAULT, H_DT, H_SPAN, H_W_SPEED, H_W_SHEAR, H_W_REF, H_W_EXP, H_W_Z0, H_W_MINH, H_W_COS,
 H_W_SIN, H_W_VERT, H_T_LEVEL, H_T_W20, H_T_1797, H_T_FIXED) = range(26)  # fmt: skip
H_T_NPOE = H_T_FIXED + 6
(S_STEPS, S_NEXT_FAULT, S_SKY_TIME, S_TURB_ROW, S_SAMPLE, S_SNOISE_ROW, S_FIX_FRONT,
 S_FIX_LAST, S_ERROR, S_ERROR_VALUE) = range(H_T_NPOE + 1, H_T_NPOE + 11)  # fmt: skip
S_WIND = S_ERROR_VALUE + 1  # wind NED [m/s] and gust rates [rad/s] held over the step (6)
S_OVR_ON = S_WIND + 6  # 1.0 where a stuck surface overrides the command (controls 1..3)
S_OVR = S_OVR_ON + 3  # the forced commands [rad]
S_TURB_X = S_OVR + 3  # the Dryden filter states (8)
P_SNOISE_ROW = S_TURB_X + 8
P_FIX_FRONT = P_SNOISE_ROW + 1
P_FIX_LAST = P_FIX_FRONT + 1
(O_POE, O_GUST, O_GDIST, O_FAULT, O_SENS, O_WALK, O_PWALK, O_FIFO, O_FIX, O_TNOISE,
 N_TNOISE, O_SNOISE, N_SNOISE) = range(P_FIX_LAST + 1, P_FIX_LAST + 14)  # fmt: skip
N_HEADER = N_SNOISE + 1

SHEAR_CODES = {"none": 0, "power": 1, "log": 2}
ERROR_AIRSPEED, ERROR_ALTITUDE = 1, 2
"""``S_ERROR``: the turbulence refused a non-finite airspeed / altitude (``ValueError``)."""
SENSOR_NAMES = (*sn.SENSOR_VALUES, "attitude")
"""``SensorChannel.apply``'s order of the sensors (the attitude rotation last)."""
SENSOR_WIDTH = 9  # none, noise, bias, bias_walk * sqrt(period), count, indices (3), walks
FIX_WIDTH = 6  # position (3) and velocity NED (3) of a GPS fix
OP_SET, OP_SCALE, OP_FORCE = 0, 1, 2
"""Fault operations: a parameter set, a parameter scaled (effectiveness), a forced command."""


# --- compiled per-step functions -------------------------------------------------------------


@nb.intrinsic
def fma(typingctx, a, b, c):  # noqa: ARG001 - numba's intrinsic signature
    """``a * b + c`` rounded once (LLVM ``llvm.fma.f64``)."""
    from llvmlite import ir  # typing time only (numba is imported then)
    from numba.core import cgutils, types

    sig = types.float64(types.float64, types.float64, types.float64)

    def codegen(context, builder, signature, args):  # noqa: ARG001
        d = ir.DoubleType()
        f = cgutils.get_or_insert_function(builder.module, ir.FunctionType(d, [d, d, d]),
                                           "llvm.fma.f64")
        return builder.call(f, args)

    return sig, codegen


@nb.njit(cache=True, inline="always")
def _pymax(a, b):
    return b if b > a else a


@nb.njit(cache=True, inline="always")
def _off(env, slot):
    return int(env[slot])


@nb.njit(cache=True)
def env_inputs(env, u, ext):
    """``PlantEnvironment.inputs(u)`` into ``ext`` (``sitl.plant.N_INPUT``)."""
    for i in range(4):
        ext[i] = u[i]
    for i in range(3):
        if env[S_OVR_ON + i] != 0.0:
            ext[1 + i] = env[S_OVR + i]
    for i in range(6):
        ext[4 + i] = env[S_WIND + i]


@nb.njit(cache=True)
def _matvec_n(d, v0, v1, v2, i):
    """Row ``i`` of numpy's ``C @ v`` (3x3 C-contiguous, OpenBLAS dgemv_n: b y, a x, c z
    fused; the order ``gcs_tools.flight.kernel.ground_velocity_ne`` uses)."""
    return fma(d[3 * i + 2], v2, fma(d[3 * i], v0, d[3 * i + 1] * v1))


@nb.njit(cache=True)
def _matvec_t(d, v0, v1, v2, j):
    """Entry ``j`` of numpy's ``C.T @ v`` (OpenBLAS dgemv_t: a plain sum in order)."""
    return d[j] * v0 + d[3 + j] * v1 + d[6 + j] * v2


@nb.njit(cache=True)
def _unit_dcm(q0, q1, q2, q3):
    """``dcm_nb(*(q / np.linalg.norm(q)))`` (ddot of four: a plain sum in order)."""
    n = math.sqrt(q0 * q0 + q1 * q1 + q2 * q2 + q3 * q3)
    return dcm_nb(q0 / n, q1 / n, q2 / n, q3 / n)


@nb.njit(cache=True)
def _one_minus_cosine(distance_m, amplitude_mps, length_m):
    """``sitl.sky.gust.one_minus_cosine_mps``."""
    if distance_m <= 0.0:
        return 0.0
    if distance_m >= length_m:
        return amplitude_mps
    return 0.5 * amplitude_mps * (1.0 - math.cos(math.pi * distance_m / length_m))


@nb.njit(cache=True)
def _shear_factor(env, height_m):
    """``sitl.sky.wind.shear_factor``."""
    shear = env[H_W_SHEAR]
    if shear == 0.0:
        return 1.0
    h = _pymax(height_m, env[H_W_MINH])
    if shear == 1.0:
        return (h / env[H_W_REF]) ** env[H_W_EXP]
    z0 = env[H_W_Z0]
    return _pymax(math.log(h / z0), 0.0) / math.log(env[H_W_REF] / z0)


@nb.njit(cache=True)
def sky_step(env, altitude_m, airspeed_mps, x, noise_row, out6):
    """``Sky.step(altitude_m, airspeed_mps, x[6:10])`` into ``S_WIND``; False where the
    turbulence raises (``S_ERROR`` says which input, ``S_ERROR_VALUE`` its value)."""
    speed = env[H_W_SPEED] * _shear_factor(env, altitude_m)
    w0 = -speed * env[H_W_COS]
    w1 = -speed * env[H_W_SIN]
    w2 = -env[H_W_VERT]
    g0, g1, g2 = 0.0, 0.0, 0.0
    r0, r1, r2 = 0.0, 0.0, 0.0
    turb = env[H_TURB] != 0.0
    if turb:
        if not (math.isfinite(airspeed_mps) and airspeed_mps >= 0.0):
            env[S_ERROR], env[S_ERROR_VALUE] = ERROR_AIRSPEED, airspeed_mps
            return False
        if not math.isfinite(altitude_m):
            env[S_ERROR], env[S_ERROR_VALUE] = ERROR_ALTITUDE, altitude_m
            return False
        row = _off(env, S_TURB_ROW)
        base = _off(env, O_TNOISE) + N_NOISE * row
        for j in range(N_NOISE):
            noise_row[0, j] = env[base + j]
        o = _off(env, O_POE)
        turbulence_step(env[S_TURB_X:S_TURB_X + 8], noise_row, 0,
                        airspeed_mps * env[H_DT], altitude_m, env[H_T_LEVEL] != 0.0,
                        env[o:o + _off(env, H_T_NPOE)], env[H_T_W20], env[H_T_1797] != 0.0,
                        env[H_T_FIXED:H_T_FIXED + 6], env[H_SPAN], False, out6)
        env[S_TURB_ROW] = row + 1
        g0, g1, g2 = 0.0 + out6[0], 0.0 + out6[1], 0.0 + out6[2]
        r0, r1, r2 = out6[3], out6[4], out6[5]
    n_gust = _off(env, H_NGUST)
    og, od = _off(env, O_GUST), _off(env, O_GDIST)
    for i in range(n_gust):
        axis, amp, length, start = env[og + 4 * i], env[og + 4 * i + 1], \
            env[og + 4 * i + 2], env[og + 4 * i + 3]
        if env[S_SKY_TIME] >= start:
            v = _one_minus_cosine(env[od + i], amp, length)
            if axis == 0.0:
                g0 += v
            elif axis == 1.0:
                g1 += v
            else:
                g2 += v
            env[od + i] += airspeed_mps * env[H_DT]
    if turb or n_gust > 0:
        d = _unit_dcm(x[6], x[7], x[8], x[9])
        w0 = w0 + _matvec_n(d, g0, g1, g2, 0)
        w1 = w1 + _matvec_n(d, g0, g1, g2, 1)
        w2 = w2 + _matvec_n(d, g0, g1, g2, 2)
    env[S_SKY_TIME] += env[H_DT]
    env[S_WIND], env[S_WIND + 1], env[S_WIND + 2] = w0, w1, w2
    env[S_WIND + 3], env[S_WIND + 4], env[S_WIND + 5] = r0, r1, r2
    return True


@nb.njit(cache=True)
def true_airspeed(x, ext):
    """``plant_outputs(x, ext, params)[Y_VT]`` without the rest of the outputs: the first
    lines of ``sitl.plant._loads`` (the velocity relative to the air mass, S&L 2.6), in its
    order of operations (a test holds the two equal)."""
    inv_n = 1.0 / math.sqrt(x[6] * x[6] + x[7] * x[7] + x[8] * x[8] + x[9] * x[9])
    d = dcm_nb(x[6] * inv_n, x[7] * inv_n, x[8] * inv_n, x[9] * inv_n)
    wn, we, wd = ext[pl.U_WIND_N], ext[pl.U_WIND_E], ext[pl.U_WIND_D]
    uu = x[3] - (d[0] * wn + d[3] * we + d[6] * wd)
    vv = x[4] - (d[1] * wn + d[4] * we + d[7] * wd)
    ww = x[5] - (d[2] * wn + d[5] * we + d[8] * wd)
    return math.sqrt(uu * uu + vv * vv + ww * ww)


@nb.njit(cache=True)
def _apply_faults(env, params, t_s):
    """``PlantEnvironment._apply_faults(t_s)``."""
    o = _off(env, O_FAULT)
    nf = _off(env, H_NFAULT)
    k = _off(env, S_NEXT_FAULT)
    while k < nf and env[o + 5 * k] <= t_s + 1e-9:
        op, idx, value = env[o + 5 * k + 1], int(env[o + 5 * k + 2]), env[o + 5 * k + 3]
        if op == OP_SET:
            params[idx] = value
        elif op == OP_SCALE:
            params[idx] *= value
            params[pl.C_MODEL_ERROR] = 1.0
        else:
            env[S_OVR_ON + idx] = 1.0
            env[S_OVR + idx] = value
        k += 1
    env[S_NEXT_FAULT] = k


@nb.njit(cache=True)
def env_advance(env, x, u, params, n_steps, ext, noise_row, out6, work, loads):
    """``PlantEnvironment.advance(x, u, n_steps)`` in place on ``x`` (the sky's airspeed:
    :func:`true_airspeed`); False where the turbulence raises (``x`` is then part-way: the
    flight ends with that error). ``work``: the in-place RK4's five work rows; ``loads``:
    ``plant_loads(x, ext', params)`` of the caller's observation of ``x`` (``ext'`` its
    inputs). ``plant_advance(x, ext, dt, 1, params)``'s first derivative starts from those
    loads when nothing they depend on changed since: no sky (the wind in ``ext`` is the
    one observed) and no fault applied before the step (``params`` the same); the controls
    do not enter the loads (``sitl.plant.plant_loads``). The same state comes out bit for
    bit (``sitl.integrate.make_rk4_in_place``: the same RK4, one derivative fewer)."""
    dt = env[H_DT]
    for i in range(n_steps):
        faults_before = env[S_NEXT_FAULT]
        _apply_faults(env, params, env[S_STEPS] * dt)
        if env[H_SKY] != 0.0:
            env_inputs(env, u, ext)
            if not sky_step(env, -x[2], true_airspeed(x, ext), x, noise_row, out6):
                return False
        env_inputs(env, u, ext)
        if i == 0 and env[H_SKY] == 0.0 and env[S_NEXT_FAULT] == faults_before:
            pl.plant_xdot_from_loads(x, ext, params, loads, work[0])
            pl.plant_advance_in_place_k1(x, ext, dt, 1, params, work)
        else:
            pl.plant_advance_in_place(x, ext, dt, 1, params, work)
        env[S_STEPS] += 1.0
    return True


@nb.njit(cache=True)
def _rotate_attitude(v, a0, a1, a2):
    """``SensorChannel._rotate_attitude`` (q <- q (x) [1, angle/2], renormalised)."""
    q0, q1, q2, q3 = v[sn.V_Q0], v[sn.V_Q1], v[sn.V_Q2], v[sn.V_Q3]
    a, b, c = 0.5 * a0, 0.5 * a1, 0.5 * a2
    r0 = q0 - q1 * a - q2 * b - q3 * c
    r1 = q1 + q0 * a + q2 * c - q3 * b
    r2 = q2 + q0 * b - q1 * c + q3 * a
    r3 = q3 + q0 * c + q1 * b - q2 * a
    n = math.sqrt(r0 * r0 + r1 * r1 + r2 * r2 + r3 * r3)
    v[sn.V_Q0], v[sn.V_Q1], v[sn.V_Q2], v[sn.V_Q3] = r0 / n, r1 / n, r2 / n, r3 / n


@nb.njit(cache=True)
def _sensor_errors(env, out):
    """The noise, bias and walk of every sensor on ``out`` (``SensorChannel._error``), the
    walks after this sample into the pending ``O_PWALK``."""
    os_, ow, opw = _off(env, O_SENS), _off(env, O_WALK), _off(env, O_PWALK)
    sn0 = _off(env, O_SNOISE)
    row = _off(env, S_SNOISE_ROW)
    err = np.empty(3)
    for s in range(len(SENSOR_NAMES)):
        b = os_ + SENSOR_WIDTH * s
        count = int(env[b + 4])
        for j in range(count):
            env[opw + 3 * s + j] = env[ow + 3 * s + j]
        if env[b] != 0.0:
            continue
        noise, bias, walk_step = env[b + 1], env[b + 2], env[b + 3]
        for j in range(count):
            err[j] = bias + env[ow + 3 * s + j]
        if noise > 0.0:
            for j in range(count):
                err[j] = err[j] + noise * env[sn0 + row + j]
            row += count
        if env[b + 8] != 0.0:  # bias_walk > 0 (even where the step underflows)
            for j in range(count):
                env[opw + 3 * s + j] = env[ow + 3 * s + j] + walk_step * env[sn0 + row + j]
            row += count
        if s == len(SENSOR_NAMES) - 1:
            _rotate_attitude(out, err[0], err[1], err[2])
        else:
            for j in range(count):
                k = int(env[b + 5 + j])
                out[k] = out[k] + err[j]
    env[P_SNOISE_ROW] = row


@nb.njit(cache=True)
def _hold_gps(env, out, n):
    """``SensorChannel._hold_gps`` at sample ``n`` (the fix front and last: pending)."""
    fe, lat, cap = _off(env, H_FIX_EVERY), _off(env, H_FIX_LAT), _off(env, H_FIX_CAP)
    of = _off(env, O_FIX)
    front, last = _off(env, S_FIX_FRONT), _off(env, S_FIX_LAST)
    d = dcm_nb(out[sn.V_Q0], out[sn.V_Q1], out[sn.V_Q2], out[sn.V_Q3])
    if n % fe == 0:
        last = n // fe
        b = of + FIX_WIDTH * (last % cap)
        env[b], env[b + 1], env[b + 2] = out[sn.V_N], out[sn.V_E], out[sn.V_D]
        u, v, w = out[sn.V_U], out[sn.V_V], out[sn.V_W]
        for i in range(3):
            env[b + 3 + i] = _matvec_n(d, u, v, w, i)
    while front < last and (front + 1) * fe + lat <= n:
        front += 1
    b = of + FIX_WIDTH * (front % cap)
    out[sn.V_N], out[sn.V_E], out[sn.V_D] = env[b], env[b + 1], env[b + 2]
    vn, ve, vd = env[b + 3], env[b + 4], env[b + 5]
    for j in range(3):
        out[sn.V_U + j] = _matvec_t(d, vn, ve, vd, j)
    env[P_FIX_FRONT], env[P_FIX_LAST] = front, last


@nb.njit(cache=True)
def env_sensors(env, v, out):
    """``SensorChannel.apply(v)`` into ``out``; the channel's state changes are pending
    until :func:`env_commit_sample` (the delay line's slot of this sample is written: the
    ring keeps one slot more than the delay needs, so nothing committed is lost)."""
    out[:] = v
    n = _off(env, S_SAMPLE)
    if env[H_ERRS] != 0.0:
        _sensor_errors(env, out)
    if env[H_GPS] != 0.0:
        _hold_gps(env, out, n)
    delay = _off(env, H_DELAY)
    if delay == 0:
        return
    o = _off(env, O_FIFO)
    ring = delay + 2
    b = o + sn.N_VALUES * (n % ring)
    for j in range(sn.N_VALUES):
        env[b + j] = out[j]
    b = o + sn.N_VALUES * (max(0, n - delay) % ring)
    for j in range(sn.N_VALUES):
        out[j] = env[b + j]


@nb.njit(cache=True)
def env_commit_sample(env):
    """The sample of :func:`env_sensors` is published: its pending state becomes the
    channel's."""
    if env[H_SENS] == 0.0:
        return
    env[S_SAMPLE] += 1.0
    if env[H_ERRS] != 0.0:
        env[S_SNOISE_ROW] = env[P_SNOISE_ROW]
        ow, opw = _off(env, O_WALK), _off(env, O_PWALK)
        for j in range(3 * len(SENSOR_NAMES)):
            env[ow + j] = env[opw + j]
    if env[H_GPS] != 0.0:
        env[S_FIX_FRONT], env[S_FIX_LAST] = env[P_FIX_FRONT], env[P_FIX_LAST]


# --- Python side: the buffer of a PlantEnvironment ------------------------------------------


class PreDrawnNormals:
    """Stands in for ``SensorChannel``'s generator: ``standard_normal(n)`` reads the next
    ``n`` of the normals the generator drew ahead (the same numbers, in the same order)."""

    def __init__(self, values: np.ndarray) -> None:
        self.values = values
        self.position = 0

    def standard_normal(self, n: int) -> np.ndarray:
        if self.position + n > self.values.size:
            raise RuntimeError("the pre-drawn sensor noise is exhausted")
        out = self.values[self.position:self.position + n]
        self.position += n
        return out


def sensor_normals_per_sample(env: Any) -> int:
    """Normals ``SensorChannel.apply`` draws per sample (a function of the errors only)."""
    errors = env.sensors.errors
    if errors.none:
        return 0
    n = 0
    for name in SENSOR_NAMES:
        e = getattr(errors, name)
        width = 3 if name == "attitude" else len(sn.SENSOR_VALUES[name])
        if not e.none:
            n += width * ((e.noise > 0.0) + (e.bias_walk > 0.0))
    return n


def pre_draw(env: Any, samples: int, sky_steps: int) -> None:
    """Draw ahead the random numbers of ``samples`` more sensor samples and ``sky_steps``
    more sky steps from the environment's own generators, installed where the Python objects
    read them (see the module docstring)."""
    sky = env.sky
    if sky is not None and sky._turbulence is not None:
        t = sky._turbulence
        blocks = -(-(sky_steps + 2) // NOISE_BLOCK)
        t._noise = np.concatenate((t._noise[t._next:],
                                   t._rng.standard_normal((blocks * NOISE_BLOCK, N_NOISE))))
        t._next = 0
    if env.sensors is not None and not isinstance(env.sensors._rng, PreDrawnNormals):
        per = sensor_normals_per_sample(env)
        env.sensors._rng = PreDrawnNormals(env.sensors._rng.standard_normal(per * samples))


def compilable(env: Any) -> bool:
    """True when :func:`buffer` can fly ``env`` bit for bit (the house plant's
    ``PlantEnvironment`` with this process's BLAS order)."""
    from sitl.environment import PlantEnvironment

    return type(env) is PlantEnvironment and blas_order_matches()


def buffer(env: Any, n_rows: int) -> np.ndarray:
    """The buffer of ``env`` after its first row (pre-drawing what ``n_rows`` rows need),
    its state :func:`load` ed."""
    from gcs_tools.flight.simulate import PLANT_STEPS_PER_PERIOD

    pre_draw(env, n_rows, PLANT_STEPS_PER_PERIOD * n_rows)
    sky, ch = env.sky, env.sensors
    sizes: dict[int, int] = {}
    gusts = sky._gusts if sky is not None else []
    turb = sky._turbulence if sky is not None else None
    sizes[O_POE] = 0 if turb is None else turb._poe_row_fps.size
    sizes[O_GUST] = 4 * len(gusts)
    sizes[O_GDIST] = len(gusts)
    sizes[O_FAULT] = 5 * len(env._faults)
    sizes[O_SENS] = SENSOR_WIDTH * len(SENSOR_NAMES)
    sizes[O_WALK] = sizes[O_PWALK] = 3 * len(SENSOR_NAMES)
    delay = 0 if ch is None else ch.delay_periods
    sizes[O_FIFO] = 0 if delay == 0 else (delay + 2) * sn.N_VALUES
    fix_every = 1 if ch is None else ch._fix_every
    fix_lat = 0 if ch is None else ch._fix_latency
    fix_cap = fix_lat // fix_every + 4
    sizes[O_FIX] = fix_cap * FIX_WIDTH
    sizes[O_TNOISE] = 0 if turb is None else turb._noise.size
    sizes[O_SNOISE] = 0 if ch is None else ch._rng.values.size
    total = N_HEADER + sum(sizes.values())
    e = np.zeros(total)
    at = N_HEADER
    for slot, size in sizes.items():
        e[slot] = at
        at += size
    e[N_TNOISE] = sizes[O_TNOISE] // N_NOISE
    e[N_SNOISE] = sizes[O_SNOISE]
    e[H_DT], e[H_SPAN] = env._dt, env._span_m
    _configure_sky(e, env)
    _configure_faults(e, env)
    if ch is not None:
        _configure_sensors(e, ch, fix_cap)
    load(env, e)
    return e


def _configure_sky(e: np.ndarray, env: Any) -> None:
    sky = env.sky
    if sky is None:
        return
    e[H_SKY] = 1.0
    w = sky.config.wind
    e[H_W_SPEED], e[H_W_SHEAR] = w.speed_mps, SHEAR_CODES[w.shear]
    e[H_W_REF], e[H_W_EXP], e[H_W_Z0] = w.reference_height_m, w.exponent, w.roughness_m
    e[H_W_MINH], e[H_W_VERT] = w.min_height_m, w.vertical_mps
    to = math.radians(w.from_deg)  # sitl.sky.wind.wind_ned's angle, its cos and sin
    e[H_W_COS], e[H_W_SIN] = math.cos(to), math.sin(to)
    t = sky._turbulence
    if t is not None:
        if t.dt_s != env._dt or sky.dt_s != env._dt or t.span_m != env._span_m:
            raise ValueError("the sky's step and span must be the environment's")
        e[H_TURB], e[H_T_LEVEL], e[H_T_W20] = 1.0, float(t._use_level), t._w20_fps
        e[H_T_1797] = float(t._hdbk1797)
        e[H_T_FIXED:H_T_FIXED + 6] = t._fixed
        e[H_T_NPOE] = t._poe_row_fps.size
        o = int(e[O_POE])
        e[o:o + t._poe_row_fps.size] = t._poe_row_fps
        e[int(e[O_TNOISE]):int(e[O_TNOISE]) + t._noise.size] = t._noise.ravel()
    e[H_NGUST] = len(sky._gusts)
    o = int(e[O_GUST])
    for i, g in enumerate(sky._gusts):
        e[o + 4 * i:o + 4 * i + 4] = (g.axis_index, g.amplitude_mps, g.length_m, g.start_s)


def _configure_faults(e: np.ndarray, env: Any) -> None:
    from sitl.environment import _SURFACE_C, SURFACES
    from sitl.units import DEG_TO_RAD

    e[H_NFAULT] = len(env._faults)
    o = int(e[O_FAULT])
    for k, f in enumerate(env._faults):
        rate, gain, eff = _SURFACE_C[f.surface]
        if f.kind == "stuck" and f.position_deg is None:
            row = (OP_SET, rate, 0.0)
        elif f.kind == "stuck":
            row = (OP_FORCE, SURFACES.index(f.surface), f.position_deg * DEG_TO_RAD)
        elif f.kind == "effectiveness":
            row = (OP_SCALE, eff, f.scale)
        elif f.kind == "rate_limit":
            row = (OP_SET, rate, f.rate_deg_s * DEG_TO_RAD)
        else:
            row = (OP_SET, gain, f.bandwidth_rps)
        e[o + 5 * k:o + 5 * k + 5] = (f.start_s, *row, 0.0)


def _configure_sensors(e: np.ndarray, ch: Any, fix_cap: int) -> None:
    e[H_SENS] = 1.0
    e[H_ERRS] = 0.0 if ch.errors.none else 1.0
    e[H_GPS] = 0.0 if ch.errors.gps.none else 1.0
    e[H_DELAY] = ch.delay_periods
    e[H_FIX_EVERY], e[H_FIX_LAT], e[H_FIX_CAP] = ch._fix_every, ch._fix_latency, fix_cap
    o = int(e[O_SENS])
    root_period = math.sqrt(ch._period_s)
    for s, name in enumerate(SENSOR_NAMES):
        err = getattr(ch.errors, name)
        idx = (0, 0, 0) if name == "attitude" else sn.SENSOR_VALUES[name]
        b = o + SENSOR_WIDTH * s
        count = 3 if name == "attitude" else len(idx)
        e[b:b + 5] = (1.0 if err.none else 0.0, err.noise, err.bias,
                      err.bias_walk * root_period, count)
        e[b + 5:b + 5 + len(idx)] = idx
        e[b + 8] = 1.0 if err.bias_walk > 0.0 else 0.0
    v = ch._rng.values
    e[int(e[O_SNOISE]):int(e[O_SNOISE]) + v.size] = v


def load(env: Any, e: np.ndarray) -> None:
    """The environment's state (its Python objects) into buffer ``e``."""
    if env._first_air_taken:
        raise ValueError("the environment's first step is still to fly in Python")
    e[S_STEPS], e[S_NEXT_FAULT], e[S_ERROR] = env._steps, env._next_fault, 0.0
    e[S_WIND:S_WIND + 6] = env._wind
    e[S_OVR_ON:S_OVR_ON + 3] = 0.0
    for i, cmd in env._override.items():
        e[S_OVR_ON + i - 1], e[S_OVR + i - 1] = 1.0, cmd
    sky = env.sky
    if sky is not None:
        e[S_SKY_TIME] = sky.time_s
        o = int(e[O_GDIST])
        e[o:o + len(sky._gust_distance_m)] = sky._gust_distance_m
        t = sky._turbulence
        if t is not None:
            if not t._started:
                raise ValueError("the turbulence has not started")
            e[S_TURB_ROW] = t._next
            e[S_TURB_X:S_TURB_X + 8] = t._x
    ch = env.sensors
    if ch is None:
        return
    n = ch._sample
    e[S_SAMPLE], e[S_SNOISE_ROW] = n, ch._rng.position
    ow = int(e[O_WALK])
    for s, name in enumerate(SENSOR_NAMES):
        walk = ch._walk.get(name)
        if walk is not None:
            e[ow + 3 * s:ow + 3 * s + walk.size] = walk
    delay = ch.delay_periods
    o = int(e[O_FIFO])
    for j, values in enumerate(ch._fifo):  # samples n - len .. n - 1
        s = n - len(ch._fifo) + j
        b = o + sn.N_VALUES * (s % (delay + 2))
        e[b:b + sn.N_VALUES] = values
    if ch._fixes:
        fe, cap, of = ch._fix_every, int(e[H_FIX_CAP]), int(e[O_FIX])
        for sample, pos, vel in ch._fixes:
            b = of + FIX_WIDTH * ((sample // fe) % cap)
            e[b:b + 3], e[b + 3:b + 6] = pos, vel
        e[S_FIX_FRONT], e[S_FIX_LAST] = ch._fixes[0][0] // fe, ch._fixes[-1][0] // fe


def store(env: Any, e: np.ndarray, params: np.ndarray) -> None:
    """Buffer ``e`` (and the plant parameters the faults changed) into the environment's
    Python objects: the Python loop goes on from where the kernel stopped."""
    env.params = params.copy()
    env._steps, env._next_fault = int(e[S_STEPS]), int(e[S_NEXT_FAULT])
    env._wind = e[S_WIND:S_WIND + 6].copy()
    env._override = {1 + i: float(e[S_OVR + i]) for i in range(3) if e[S_OVR_ON + i] != 0.0}
    sky = env.sky
    if sky is not None:
        sky.time_s = float(e[S_SKY_TIME])
        o = int(e[O_GDIST])
        sky._gust_distance_m = [float(d) for d in e[o:o + len(sky._gusts)]]
        sky.wind_ned_mps, sky.gust_rates_rps = env._wind[:3].copy(), env._wind[3:].copy()
        t = sky._turbulence
        if t is not None:
            t._next = int(e[S_TURB_ROW])
            t._x = e[S_TURB_X:S_TURB_X + 8].copy()
    ch = env.sensors
    if ch is None:
        return
    n = int(e[S_SAMPLE])
    ch._sample = n
    ch._rng.position = int(e[S_SNOISE_ROW])
    ow = int(e[O_WALK])
    for s, name in enumerate(SENSOR_NAMES):
        if name in ch._walk:
            w = ch._walk[name]
            w[:] = e[ow + 3 * s:ow + 3 * s + w.size]
    delay = ch.delay_periods
    if delay > 0:
        o = int(e[O_FIFO])
        ch._fifo = [e[o + sn.N_VALUES * (s % (delay + 2)):
                      o + sn.N_VALUES * (s % (delay + 2) + 1)].copy()
                    for s in range(max(0, n - delay - 1), n)]
    if not ch.errors.gps.none:
        fe, cap, of = ch._fix_every, int(e[H_FIX_CAP]), int(e[O_FIX])
        ch._fixes = [(f * fe, e[of + FIX_WIDTH * (f % cap):of + FIX_WIDTH * (f % cap) + 3]
                      .copy(), e[of + FIX_WIDTH * (f % cap) + 3:
                                 of + FIX_WIDTH * (f % cap) + 6].copy())
                     for f in range(int(e[S_FIX_FRONT]), int(e[S_FIX_LAST]) + 1)]


def raise_env_error(e: np.ndarray) -> None:
    """The ``ValueError`` ``DrydenTurbulence.step`` raises for the buffer's recorded input."""
    v = np.float64(e[S_ERROR_VALUE])
    if e[S_ERROR] == ERROR_AIRSPEED:
        raise ValueError(f"turbulence airspeed_mps must be finite and >= 0, got {v!r}")
    raise ValueError(f"turbulence altitude_m must be finite, got {v!r}")


@nb.njit(cache=True)
def _blas_probe(cs, vs, qs, out_n, out_t, out_norm):
    for k in range(cs.shape[0]):
        d = cs[k]
        for i in range(3):
            out_n[k, i] = _matvec_n(d, vs[k, 0], vs[k, 1], vs[k, 2], i)
            out_t[k, i] = _matvec_t(d, vs[k, 0], vs[k, 1], vs[k, 2], i)
        q = qs[k]
        out_norm[k] = math.sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3])


@cache
def blas_order_matches() -> bool:
    """True when this module's 3x3 products and 4-norm are numpy's here, bit for bit (2000
    random cases; see the module docstring)."""
    rng = np.random.default_rng(20261218)
    n = 2000
    cs = rng.normal(size=(n, 9))
    vs = rng.normal(size=(n, 3)) * 100.0
    qs = rng.normal(size=(n, 4))
    got_n, got_t, got_norm = np.empty((n, 3)), np.empty((n, 3)), np.empty(n)
    _blas_probe(cs, vs, qs, got_n, got_t, got_norm)
    for k in range(n):
        c = cs[k].reshape(3, 3)
        if not (np.array_equal(c @ vs[k], got_n[k]) and np.array_equal(c.T @ vs[k], got_t[k])
                and np.linalg.norm(qs[k]) == got_norm[k]):
            return False
    return True
