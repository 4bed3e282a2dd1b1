"""The compiled closed loop: control periods k0 .. k1 of ``simulate`` in one numba call.

``fly_segment`` runs, per control period, exactly what ``gcs_tools.flight.simulate``'s
Python loop runs through objects, on plain float arrays:

1. ``plant_outputs`` and the divergence checks of ``simulate._diverged``;
2. the sensor frame: ``sitl.sensors.frame_values`` rounded to float32 field by field as
   ``sitl.sensors._write_datagram`` packs them (an overflow of the float32 range is the
   datagram's ``OverflowError``), then decoded into the ``NavState`` fields as
   ``autopilot.mavlink.codec.PlantFrameDecoder._nav`` computes them from the parsed values
   (``quat_to_euler`` and ``air_data_airspeed_mps`` are that module's own functions, compiled);
3. ``AutopilotCore.step``: ``autopilot.control.law.control_step`` on ``nav_to_array``'s
   layout with the core's ``dt``, from the memory the core hands over
   (``AutopilotCore.compiled_state``; the loop hands its last step back through
   ``adopt_compiled_step``);
4. the command through the wire: ``encode_actuator_controls``' normalisation and float32
   rounding (inf for a channel beyond float32), ``sitl.link.ActuatorDecoder``'s clamping;
5. the record row (the columns ``fill_plant_columns`` / ``fill_autopilot_columns`` write and
   ``WIRE_FIELDS``), and two RK4 steps (``plant_advance``, in place, its first derivative
   from the loads of step 1: the same state).

With an active plant environment (``sitl.environment.PlantEnvironment``: wind, turbulence,
gusts, sensor errors, delay, faults) its buffer ``env`` (:mod:`gcs_tools.flight.kernel_env`)
takes part: step 1 sees the plant under ``PlantEnvironment.inputs``, step 2 the frame through
the sensor channel, step 5 ``PlantEnvironment.advance``.

Anything unusual on a row (divergence, a float32 overflow, a frame the core would not step on,
a NaN command) stops the call with status :data:`PYTHON` *before* the row changes anything:
the caller runs that row through the Python loop, which raises the error it raises today.
Python also runs at command times (the call returns :data:`REACHED` after step 1-2 of the
command row): THE command handler stays the only way targets and modes change.

``gcs_tools.flight.fleet.fly_batch`` runs ``fly_segment`` for N aircraft in a ``prange``.
Python's ``min``/``max`` keep the first argument on ties (``max(0.0, -0.0)`` is ``0.0``);
:func:`_pymax`/:func:`_pymin` keep that, so signed zeros come out as in the Python loop.
"""

from __future__ import annotations

import math
from functools import cache

import numpy as np

from autopilot import protocol
from autopilot.control import law
from autopilot.core import MAX_STEP_PERIODS
from autopilot.mavlink import codec
from autopilot.protocol import jit as nb
from autopilot.protocol import wire as fp
from autopilot.units import DEG_TO_RAD
from gcs_tools.flight import kernel_env as ke
from gcs_tools.flight.kernel_env import fma as _fma
from sitl import sensors as sn
from sitl.eom import dcm_nb
from sitl.plant import (
    N_INPUT,
    Y_AERO_OOR,
    Y_ALPHA,
    Y_ALT,
    Y_BETA,
    Y_CLIMB,
    Y_FX,
    Y_FY,
    Y_FZ,
    Y_MACH,
    Y_PHI,
    Y_PS,
    Y_PSI,
    Y_QBAR,
    Y_TEMP,
    Y_THETA,
    Y_THRUST,
    Y_VT,
    plant_advance_in_place_k1,
    plant_loads,
    plant_outputs_from_loads,
    plant_xdot_from_loads,
)
from sitl.units import RAD_TO_DEG

REACHED = 0
"""The command row ``k1`` is observed (steps 1-2 done, nothing else): apply its commands."""
FINISHED = 1
"""Every row of the record is flown."""
PYTHON = 2
"""Row ``k`` needs the Python loop (it raises the divergence / refusal message)."""
ENV_ERROR = 3
"""The environment's turbulence refused its input after row ``k - 1`` (the ``ValueError`` of
``DrydenTurbulence.step``: ``kernel_env.raise_env_error``)."""

# Decoded NavState fields (``autopilot.nav.NavState`` order; vectors flattened).
(NV_TIME, NV_ALPHA, NV_BETA, NV_AIRSPEED, NV_PHI, NV_THETA, NV_PSI, NV_P, NV_Q, NV_R,
 NV_NORTH, NV_EAST, NV_ALT, NV_CLIMB, NV_FX, NV_FY, NV_FZ, NV_DE, NV_DA, NV_DR, NV_LEF,
 NV_THROTTLE, NV_POWER, NV_THRUST, NV_MACH, NV_QBAR, NV_PS, NV_U, NV_V, NV_W,
 NV_N) = range(31)  # fmt: skip

# Wire values: ``autopilot.protocol.plantparse.parse_plant``'s layout.
_S0, _O0, _A0, _C0, _NW = 0, 13, 26, 28, 39
_G0 = 9.80665  # the n_z column's standard gravity (gcs_tools.flight.simulate._G0)
_F32_MAX = 3.4028234663852886e38
_MIN_AIRSPEED_MPS = 30.0  # simulate.MIN_AIRSPEED_MPS (a test holds them equal)
_PA_PER_HPA = fp.PA_PER_HPA
_ZERO_C = fp.ZERO_CELSIUS_K
_EL_LIM = fp.ELEVATOR_LIMIT_RAD
_AIL_LIM = fp.AILERON_LIMIT_RAD
_RUD_LIM = fp.RUDDER_LIMIT_RAD
_CH_AIL, _CH_ELE, _CH_RUD, _CH_THR = (protocol.CH_AILERON, protocol.CH_ELEVATOR,
                                      protocol.CH_RUDDER, protocol.CH_THROTTLE)
_ACT_EL = _C0 + protocol.ACT_ELEVATOR_RAD
_ACT_AIL = _C0 + protocol.ACT_AILERON_RAD
_ACT_RUD = _C0 + protocol.ACT_RUDDER_RAD
_ACT_LEF = _C0 + protocol.ACT_LEF_RAD
_ACT_THR = _C0 + protocol.ACT_THROTTLE
_ACT_POW = _C0 + protocol.ACT_POWER_PCT
_ACT_THRUST = _C0 + protocol.ACT_THRUST_N
_ACT_MACH = _C0 + protocol.ACT_MACH
_ACT_QBAR = _C0 + protocol.ACT_QBAR_PA

PLANT_COLUMNS: tuple[str, ...] = (
    "t_s", "alpha_deg", "beta_deg", "phi_deg", "theta_deg", "psi_deg", "p_deg_s", "q_deg_s",
    "r_deg_s", "airspeed_mps", "altitude_m", "climb_rate_mps", "nz_g", "elevator_deg",
    "aileron_deg", "rudder_deg", "lef_deg", "throttle", "power_pct", "mach",
    "elevator_cmd_deg", "aileron_cmd_deg", "rudder_cmd_deg", "throttle_cmd")
"""The record columns :func:`fly_segment` writes itself, in the order of its ``cols``
argument (the ``*_ref`` / lyapunov columns come as ``diag_cols``)."""
WIRE_NAV: tuple[int, ...] = (NV_P, NV_Q, NV_R, NV_NORTH, NV_EAST, NV_ALT)
"""The decoded fields of ``simulate.WIRE_FIELDS`` (p, q, r, north, east, altitude)."""

_quat_to_euler = nb.njit(cache=True)(codec.quat_to_euler)
_air_data_airspeed_mps = nb.njit(cache=True)(codec.air_data_airspeed_mps)


@nb.njit(cache=True, inline="always")
def _pymax(a, b):
    """Python's ``max(a, b)`` on floats (the first on ties)."""
    return b if b > a else a


@nb.njit(cache=True, inline="always")
def _pymin(a, b):
    """Python's ``min(a, b)`` on floats (the first on ties)."""
    return b if b < a else a


@nb.njit(cache=True)
def _diverged(x, y):
    """``simulate._diverged`` as a flag (the message is made in Python)."""
    for v in x:
        if not math.isfinite(v):
            return True
    return y[Y_VT] < _MIN_AIRSPEED_MPS or y[Y_ALT] < 0.0


@nb.njit(cache=True)
def frame_values_of(x, u, y):
    """``sitl.sensors.frame_values(x, u, params)`` from ``y = plant_outputs(x, u, params)``
    (the loop has ``y`` already; a test holds the two equal)."""
    v = np.empty(sn.N_VALUES)
    frame_values_into(x, u, y, v)
    return v


@nb.njit(cache=True)
def frame_values_into(x, u, y, v):
    """:func:`frame_values_of` into ``v`` (the loop's own vector: nothing allocated per row)."""
    v[sn.V_N], v[sn.V_E], v[sn.V_D] = x[0], x[1], x[2]
    v[sn.V_U], v[sn.V_V], v[sn.V_W] = x[3], x[4], x[5]
    n = math.sqrt(x[6] * x[6] + x[7] * x[7] + x[8] * x[8] + x[9] * x[9])
    v[sn.V_Q0], v[sn.V_Q1], v[sn.V_Q2], v[sn.V_Q3] = x[6] / n, x[7] / n, x[8] / n, x[9] / n
    v[sn.V_P], v[sn.V_Q], v[sn.V_R] = x[10], x[11], x[12]
    v[sn.V_AX], v[sn.V_AY], v[sn.V_AZ] = y[Y_FX], y[Y_FY], y[Y_FZ]
    v[sn.V_ALPHA], v[sn.V_BETA] = y[Y_ALPHA], y[Y_BETA]
    v[sn.V_PS], v[sn.V_QBAR], v[sn.V_TEMP] = y[Y_PS], y[Y_QBAR], y[Y_TEMP]
    v[sn.V_EL], v[sn.V_AIL], v[sn.V_RUD], v[sn.V_LEF] = x[14], x[15], x[16], x[17]
    v[sn.V_THROTTLE] = min(max(u[0], 0.0), 1.0)
    v[sn.V_POWER], v[sn.V_THRUST], v[sn.V_MACH] = x[13], y[Y_THRUST], y[Y_MACH]
    v[sn.V_OOR] = 1.0 if y[Y_AERO_OOR] > 0.0 else 0.0
    v[sn.V_PALT] = -x[2]  # pressure altitude: the barometer's (sitl.sensors.frame_values)


@nb.njit(cache=True)
def wire_values(x, u, y, w):
    """The float32 numbers of the plant datagram (``parse_plant``'s layout) of state ``x``
    under controls ``u`` with outputs ``y`` into ``w``; False where ``_write_datagram``
    would report a float32 overflow."""
    return wire_of_values(frame_values_of(x, u, y), w)


@nb.njit(cache=True, inline="always")
def _f32(v):
    """``v`` rounded to float32 (as a float32 array element stores it), as a float."""
    return float(np.float32(v))


@nb.njit(cache=True)
def wire_of_values(v, w):
    """:func:`wire_values` of published values ``v`` (``frame_values``' layout, after the
    sensor errors when there are some)."""
    f = w  # the float64 values first, each then replaced by its float32 rounding
    f[_S0 + 0], f[_S0 + 1], f[_S0 + 2] = v[sn.V_AX], v[sn.V_AY], v[sn.V_AZ]
    f[_S0 + 3], f[_S0 + 4], f[_S0 + 5] = v[sn.V_P], v[sn.V_Q], v[sn.V_R]
    f[_S0 + 6], f[_S0 + 7], f[_S0 + 8] = 0.0, 0.0, 0.0
    f[_S0 + 9] = v[sn.V_PS] / _PA_PER_HPA
    f[_S0 + 10] = v[sn.V_QBAR] / _PA_PER_HPA
    f[_S0 + 11] = v[sn.V_PALT]
    f[_S0 + 12] = v[sn.V_TEMP] - _ZERO_C
    f[_O0 + 0], f[_O0 + 1], f[_O0 + 2] = v[sn.V_N], v[sn.V_E], v[sn.V_D]
    f[_O0 + 3], f[_O0 + 4], f[_O0 + 5], f[_O0 + 6] = (v[sn.V_Q0], v[sn.V_Q1], v[sn.V_Q2],
                                                      v[sn.V_Q3])
    f[_O0 + 7], f[_O0 + 8], f[_O0 + 9] = v[sn.V_U], v[sn.V_V], v[sn.V_W]
    f[_O0 + 10], f[_O0 + 11], f[_O0 + 12] = v[sn.V_P], v[sn.V_Q], v[sn.V_R]
    f[_A0 + 0] = v[sn.V_ALPHA] * RAD_TO_DEG
    f[_A0 + 1] = v[sn.V_BETA] * RAD_TO_DEG
    act = (v[sn.V_EL], v[sn.V_AIL], v[sn.V_RUD], v[sn.V_LEF], v[sn.V_THROTTLE], v[sn.V_POWER],
           v[sn.V_THRUST], v[sn.V_MACH], v[sn.V_QBAR], v[sn.V_OOR], 0.0)
    for k in range(11):
        f[_C0 + k] = act[k]
    ok = True
    for k in range(_NW):
        fk = f[k]
        r = _f32(fk)
        w[k] = r
        ok &= not (math.isinf(r) and not math.isinf(fk))
    return ok


@nb.njit(cache=True)
def decode_nav(time_usec, w, nav):
    """The ``NavState`` fields (``NV_*``) ``PlantFrameDecoder`` makes of wire values ``w``."""
    q0, q1, q2, q3 = w[_O0 + 3], w[_O0 + 4], w[_O0 + 5], w[_O0 + 6]
    u, v, ww = w[_O0 + 7], w[_O0 + 8], w[_O0 + 9]
    phi, theta, psi = _quat_to_euler(q0, q1, q2, q3)
    nn = q0 * q0 + q1 * q1 + q2 * q2 + q3 * q3
    s = 2.0 / nn if nn > 0.0 else math.nan
    v_down = (
        s * (q1 * q3 - q0 * q2) * u
        + s * (q2 * q3 + q0 * q1) * v
        + (1.0 - s * (q1 * q1 + q2 * q2)) * ww
    )
    nav[NV_TIME] = time_usec / 1_000_000
    nav[NV_ALPHA] = w[_A0] * DEG_TO_RAD
    nav[NV_BETA] = w[_A0 + 1] * DEG_TO_RAD
    nav[NV_AIRSPEED] = _air_data_airspeed_mps(w[_S0 + 10], w[_S0 + 9], w[_S0 + 12], u, v, ww)
    nav[NV_PHI], nav[NV_THETA], nav[NV_PSI] = phi, theta, psi
    nav[NV_P], nav[NV_Q], nav[NV_R] = w[_O0 + 10], w[_O0 + 11], w[_O0 + 12]
    nav[NV_NORTH], nav[NV_EAST] = w[_O0], w[_O0 + 1]
    nav[NV_ALT] = -w[_O0 + 2]
    nav[NV_CLIMB] = -v_down
    nav[NV_FX], nav[NV_FY], nav[NV_FZ] = w[_S0], w[_S0 + 1], w[_S0 + 2]
    nav[NV_DE], nav[NV_DA], nav[NV_DR] = w[_ACT_EL], w[_ACT_AIL], w[_ACT_RUD]
    nav[NV_LEF], nav[NV_THROTTLE], nav[NV_POWER] = w[_ACT_LEF], w[_ACT_THR], w[_ACT_POW]
    nav[NV_THRUST], nav[NV_MACH], nav[NV_QBAR] = w[_ACT_THRUST], w[_ACT_MACH], w[_ACT_QBAR]
    nav[NV_PS] = w[_S0 + 9] * _PA_PER_HPA
    nav[NV_U], nav[NV_V], nav[NV_W] = u, v, ww


@nb.njit(cache=True)
def law_nav(nav, a):
    """``autopilot.core.nav_to_array`` of the decoded fields ``nav`` into ``a``."""
    a[law.N_ALPHA], a[law.N_BETA], a[law.N_V] = nav[NV_ALPHA], nav[NV_BETA], nav[NV_AIRSPEED]
    a[law.N_PHI], a[law.N_THETA], a[law.N_PSI] = nav[NV_PHI], nav[NV_THETA], nav[NV_PSI]
    a[law.N_P], a[law.N_Q], a[law.N_R] = nav[NV_P], nav[NV_Q], nav[NV_R]
    a[law.N_ALT], a[law.N_HDOT] = nav[NV_ALT], nav[NV_CLIMB]
    a[law.N_FX], a[law.N_FY], a[law.N_FZ] = nav[NV_FX], nav[NV_FY], nav[NV_FZ]
    a[law.N_DE], a[law.N_DA], a[law.N_DR] = nav[NV_DE], nav[NV_DA], nav[NV_DR]
    a[law.N_THR], a[law.N_POWER], a[law.N_TIME] = (nav[NV_THROTTLE], nav[NV_POWER],
                                                   nav[NV_TIME])


@nb.njit(cache=True)
def wire_command(out, u_next):
    """HIL_ACTUATOR_CONTROLS of the law output ``out`` through ``encode_actuator_controls``
    and ``ActuatorDecoder``: the controls the plant applies into ``u_next`` (throttle,
    elevator, aileron, rudder); False for a frame the decoder drops (NaN: ``u_next`` then
    holds scratch values). Nothing is allocated: ``u_next`` holds the channels meanwhile."""
    c = u_next  # the channels first (CH_* order), then the controls in their place
    c[_CH_AIL] = out[law.O_DA] / _AIL_LIM
    c[_CH_ELE] = out[law.O_DE] / _EL_LIM
    c[_CH_RUD] = out[law.O_DR] / _RUD_LIM
    c[_CH_THR] = out[law.O_THR]
    overflow = False
    for j in range(4):
        overflow |= math.isinf(_f32(c[j])) and not math.isinf(c[j])
    for j in range(4):
        if overflow and abs(c[j]) > _F32_MAX:  # pymavlink refuses: the channel goes as inf
            c[j] = math.copysign(math.inf, c[j])
        c[j] = _f32(c[j])
    ail, ele, rud, thr = c[_CH_AIL], c[_CH_ELE], c[_CH_RUD], c[_CH_THR]
    if ail != ail or ele != ele or rud != rud or thr != thr:
        return False
    if not (-1.0 <= ail <= 1.0 and -1.0 <= ele <= 1.0 and -1.0 <= rud <= 1.0
            and 0.0 <= thr <= 1.0):
        ail = _pymin(1.0, _pymax(-1.0, ail))
        ele = _pymin(1.0, _pymax(-1.0, ele))
        rud = _pymin(1.0, _pymax(-1.0, rud))
        thr = _pymin(1.0, _pymax(0.0, thr))
    u_next[0] = thr
    u_next[1] = ele * _EL_LIM
    u_next[2] = ail * _AIL_LIM
    u_next[3] = rud * _RUD_LIM
    return True


@nb.njit(cache=True)
def _record(row, cols, x, u, y, nav, out, diag_cols, diag_idx, diag_scale):
    """The columns ``fill_plant_columns`` and ``fill_autopilot_columns`` write."""
    vals = (nav[NV_TIME], y[Y_ALPHA] * RAD_TO_DEG, y[Y_BETA] * RAD_TO_DEG,
            y[Y_PHI] * RAD_TO_DEG, y[Y_THETA] * RAD_TO_DEG, y[Y_PSI] * RAD_TO_DEG,
            x[10] * RAD_TO_DEG, x[11] * RAD_TO_DEG, x[12] * RAD_TO_DEG, y[Y_VT], y[Y_ALT],
            y[Y_CLIMB], -y[Y_FZ] / _G0, x[14] * RAD_TO_DEG, x[15] * RAD_TO_DEG,
            x[16] * RAD_TO_DEG, x[17] * RAD_TO_DEG, _pymin(_pymax(u[0], 0.0), 1.0), x[13],
            y[Y_MACH], out[law.O_DE] * RAD_TO_DEG, out[law.O_DA] * RAD_TO_DEG,
            out[law.O_DR] * RAD_TO_DEG, out[law.O_THR])
    for j in range(len(vals)):
        row[cols[j]] = vals[j]
    for j in range(diag_cols.size):
        row[diag_cols[j]] = out[diag_idx[j]] * diag_scale[j]


@nb.njit(cache=True)
def _observe(k, period_usec, x, u, params, y, w, nav, v):
    """Steps 1-2 of row ``k``: outputs, divergence, the frame as decoded; ``(ok, loads)``,
    not ok: Python. ``loads`` (``plant_loads`` at ``x``) also start the next RK4 step;
    ``v`` (``sn.N_VALUES``) takes the frame's values."""
    loads = plant_loads(x, u, params)
    plant_outputs_from_loads(x, params, loads, y)
    if _diverged(x, y):
        return False, loads
    frame_values_into(x, u, y, v)
    if not wire_of_values(v, w):
        return False, loads
    decode_nav(k * period_usec, w, nav)
    return True, loads


@nb.njit(cache=True)
def _observe_env(k, period_usec, x, u, params, y, w, nav, env, ext, v, v_out):
    """:func:`_observe` with the plant environment ``env`` (``kernel_env``): the plant
    under ``PlantEnvironment.inputs``, the frame through the sensor channel (pending);
    ``(ok, loads)`` (``plant_loads`` at ``x`` under those inputs: ``kernel_env.env_advance``
    may start from them)."""
    ke.env_inputs(env, u, ext)
    loads = plant_loads(x, ext, params)
    plant_outputs_from_loads(x, params, loads, y)
    if _diverged(x, y):
        return False, loads
    frame_values_into(x, ext, y, v)
    if env[ke.H_SENS] != 0.0:
        ke.env_sensors(env, v, v_out)
        v = v_out
    if not wire_of_values(v, w):
        return False, loads
    decode_nav(k * period_usec, w, nav)
    return True, loads


@nb.njit(cache=True)
def _control(P, coef, ac, eng, mem, tgt, period, clock, nav, a, out):
    """``AutopilotCore.step`` on the decoded frame: ``(ok, memory after)``, the output in
    ``out``; not ok where the core would reset or hold (Python then). ``clock`` = [last step
    time (NaN: none), next control instant, 1 if a command was given]."""
    t = nav[NV_TIME]
    last = clock[0]
    if last == last and t < last:
        return False, mem  # a plant restart: the core resets
    if clock[2] > 0.5 and t < clock[1] - 1e-9 * period:
        return False, mem  # the core would hold the last command
    law_nav(nav, a)
    for v in a:
        if not math.isfinite(v):
            return False, mem
    dt = period if last != last else t - last
    dt = _pymin(_pymax(dt, 0.0), MAX_STEP_PERIODS * period)
    mem_next, o = law.control_step(P, coef, ac, eng, mem, a, tgt, dt)
    out[:] = o
    return True, mem_next


@nb.njit(cache=True)
def fly_segment(k, k_end, n_rows, observed, period_usec, plant_dt, plant_steps, params, x, u,
                P, coef, ac, eng, mem, tgt, clock, y, nav, last_nav, out, data, wire, states,
                cols, diag_cols, diag_idx, diag_scale, env):
    """Fly rows ``k`` .. ``k_end``: :func:`_fly_rows` on copies of the per-aircraft vectors
    it writes every row, written back when it returns. In a batch those vectors are rows of
    arrays shared by the aircraft, and a neighbour's row on another thread shares their
    cache lines (false sharing: each write would take the line from the other core)."""
    xl, ul, meml, clockl = x.copy(), u.copy(), mem.copy(), clock.copy()
    yl, navl, last_navl, outl = y.copy(), nav.copy(), last_nav.copy(), out.copy()
    kk, st = _fly_rows(k, k_end, n_rows, observed, period_usec, plant_dt, plant_steps, params,
                       xl, ul, P, coef, ac, eng, meml, tgt, clockl, yl, navl, last_navl, outl,
                       data, wire, states, cols, diag_cols, diag_idx, diag_scale, env)
    x[:] = xl
    u[:] = ul
    mem[:] = meml
    clock[:] = clockl
    y[:] = yl
    nav[:] = navl
    last_nav[:] = last_navl
    out[:] = outl
    return kk, st


@nb.njit(cache=True)
def _fly_rows(k, k_end, n_rows, observed, period_usec, plant_dt, plant_steps, params, x, u,
              P, coef, ac, eng, mem, tgt, clock, y, nav, last_nav, out, data, wire, states,
              cols, diag_cols, diag_idx, diag_scale, env):
    """Fly rows ``k`` .. ``k_end`` (see the module docstring); returns ``(row, status)``.

    In/out: ``x`` (plant state), ``u`` (controls applied), ``mem`` (controller memory),
    ``clock`` (see :func:`_control`), ``y``/``nav`` (outputs and decoded frame of the row
    observed last: ``observed`` says row ``k`` already is), ``last_nav``/``out`` (decoded
    frame and law output of the last law step), ``data``/``wire`` (record rows), ``states``
    (the true state and the wind held per row when it has rows: the wind columns are filled
    in Python), ``env`` (the plant environment's buffer, ``kernel_env``; empty: none).
    ``tgt`` and ``P`` are the core's and do not change within a call. Without an
    environment ``u`` has the four controls only (still air): the plant's loads at a row's
    state are then those of the first RK4 derivative after the command (``plant_loads``),
    computed once."""
    has_env = env.size > 0
    ext = np.empty(N_INPUT)
    v_frame = np.empty(sn.N_VALUES)
    v_out = np.empty(sn.N_VALUES)
    noise_row = np.empty((1, ke.N_NOISE))
    out6 = np.empty(6)
    w = np.empty(_NW)
    a = np.empty(law.N_N)
    o = np.empty(law.O_N)
    u_next = np.empty(4)
    rk4_work = np.empty((5, x.size))  # the RK4's work vectors: nothing allocated per row
    period = clock[3]
    if has_env:  # row k's loads, when the last call observed it
        ke.env_inputs(env, u, ext)
        loads = plant_loads(x, ext, params)
    else:
        loads = plant_loads(x, u, params)
    while k < n_rows:
        if not observed:
            if has_env:
                ok, loads = _observe_env(k, period_usec, x, u, params, y, w, nav, env, ext,
                                         v_frame, v_out)
            else:
                ok, loads = _observe(k, period_usec, x, u, params, y, w, nav, v_frame)
            if not ok:
                return k, PYTHON
        if k == k_end:
            return k, REACHED
        observed = False
        ok, mem_next = _control(P, coef, ac, eng, mem, tgt, period, clock, nav, a, o)
        if not ok or not wire_command(o, u_next):
            return k, PYTHON
        # the row is good: commit
        mem[:] = mem_next
        out[:] = o
        last_nav[:] = nav
        clock[0] = nav[NV_TIME]
        clock[1] = nav[NV_TIME] + period
        clock[2] = 1.0
        _record(data[k], cols, x, u, y, nav, o, diag_cols, diag_idx, diag_scale)
        for j in range(len(WIRE_NAV)):
            wire[k, j] = nav[WIRE_NAV[j]]
        if states.shape[0] > 0:
            states[k, :x.size] = x
            for j in range(3):
                states[k, x.size + j] = env[ke.S_WIND + j] if has_env else 0.0
        u[:] = u_next
        if has_env:
            ke.env_commit_sample(env)
        if k + 1 < n_rows:
            if not has_env:
                plant_xdot_from_loads(x, u, params, loads, rk4_work[0])
                plant_advance_in_place_k1(x, u, plant_dt, plant_steps, params, rk4_work)
            elif not ke.env_advance(env, x, u, params, plant_steps, ext, noise_row, out6,
                                    rk4_work, loads):
                return k + 1, ENV_ERROR
        k += 1
    return k, FINISHED


@nb.njit(cache=True)
def ground_velocity_ne(states):
    """``(C_nb v_b)[:2]`` per row of true states, as ``simulate.fill_wind_columns`` computes
    it with numpy: q / ``np.linalg.norm(q)`` (OpenBLAS ddot: a plain sum for four
    elements) and the 3x3 ``@`` (OpenBLAS's dgemv kernel on this machine: b y, then a x,
    then c z, fused). The order is the BLAS build's and CPU's, so
    :func:`ground_velocity_matches_numpy` checks it in each process before it is used."""
    out = np.empty((states.shape[0], 2))
    for k in range(states.shape[0]):
        x = states[k]
        n = math.sqrt(x[6] * x[6] + x[7] * x[7] + x[8] * x[8] + x[9] * x[9])
        d = dcm_nb(x[6] / n, x[7] / n, x[8] / n, x[9] / n)
        for i in range(2):
            out[k, i] = _fma(d[3 * i + 2], x[5], _fma(d[3 * i], x[3], d[3 * i + 1] * x[4]))
    return out


@nb.njit(cache=True)
def py_atan2(y, x):
    """CPython's ``math.atan2(y, x)`` (``m_atan2`` in Modules/mathmodule.c): its special
    cases of NaN, infinities and zero ``y`` (C99 Annex F.9.1.4), then the C library's
    ``atan2``, the function numba's ``math.atan2`` calls."""
    if math.isnan(x) or math.isnan(y):
        return math.nan
    if math.isinf(y):
        if math.isinf(x):
            if math.copysign(1.0, x) == 1.0:
                return math.copysign(0.25 * math.pi, y)  # atan2(+-inf, +inf) == +-pi/4
            return math.copysign(0.75 * math.pi, y)  # atan2(+-inf, -inf) == +-pi*3/4
        return math.copysign(0.5 * math.pi, y)  # atan2(+-inf, x) == +-pi/2 for finite x
    if math.isinf(x) or y == 0.0:
        if math.copysign(1.0, x) == 1.0:
            return math.copysign(0.0, y)  # atan2(+-y, +inf) = atan2(+-0, +x) = +-0
        return math.copysign(math.pi, y)  # atan2(+-y, -inf) = atan2(+-0., -x) = +-pi
    return math.atan2(y, x)


@nb.njit(cache=True)
def ground_course_deg(v_ne):
    """``math.atan2(v_e, v_n) * RAD_TO_DEG`` per row of ground velocities ``v_ne``
    (:func:`ground_velocity_ne`): ``fill_wind_columns``' course column."""
    out = np.empty(v_ne.shape[0])
    for k in range(v_ne.shape[0]):
        out[k] = py_atan2(v_ne[k, 1], v_ne[k, 0]) * RAD_TO_DEG
    return out


@cache
def course_matches_python() -> bool:
    """True when :func:`ground_course_deg` is ``math.atan2(b, a) * RAD_TO_DEG`` bit for bit
    here (random velocities over many scales, zeros of both signs, infinities, NaN); else
    the course column is computed in Python."""
    rng = np.random.default_rng(20261217)
    v = rng.normal(size=(4000, 2)) * 10.0 ** rng.uniform(-300, 300, size=(4000, 1))
    specials = [0.0, -0.0, 1.0, -1.0, math.inf, -math.inf, math.nan, 5e-324, -5e-324]
    v = np.concatenate([v, [[a, b] for a in specials for b in specials]])
    got = ground_course_deg(v)
    for k, (a, b) in enumerate(v.tolist()):
        want = math.atan2(b, a) * RAD_TO_DEG
        g = float(got[k])
        if not (g == want and math.copysign(1.0, g) == math.copysign(1.0, want)
                or (math.isnan(g) and math.isnan(want))):
            return False
    return True


@cache
def ground_velocity_matches_numpy() -> bool:
    """True when :func:`ground_velocity_ne` is ``fill_wind_columns``' numpy arithmetic bit
    for bit here (2000 random states, near-unit and unnormalised quaternions); else the
    wind columns are filled row by row in Python."""
    rng = np.random.default_rng(20261217)
    states = rng.normal(size=(2000, 19))
    states[:, 3:6] *= 250.0
    states[1000:, 6:10] *= rng.uniform(0.5, 2.0, size=(1000, 1))
    got = ground_velocity_ne(states)
    for k in range(states.shape[0]):
        x = states[k]
        q = x[6:10] / np.linalg.norm(x[6:10])
        v_n = np.array(dcm_nb(q[0], q[1], q[2], q[3])).reshape(3, 3) @ x[3:6]
        if v_n[0] != got[k, 0] or v_n[1] != got[k, 1]:
            return False
    return True


def fill_still_air_wind_columns(data: np.ndarray, states: np.ndarray,
                                winds: np.ndarray | None = None) -> None:
    """``simulate.fill_wind_columns(data[j], states[j], winds[j])`` for every row (``winds``
    None: still air, zeros), with the ground velocity compiled when it is numpy's bit for
    bit (hypot and atan2 stay Python's ``math``: CPython's hypot is its own algorithm)."""
    from gcs_tools.flight import simulate as sim

    if winds is None:
        winds = np.zeros((states.shape[0], 3))
    if not ground_velocity_matches_numpy():
        for j in range(states.shape[0]):
            sim.fill_wind_columns(data[j], states[j], winds[j])
        return
    col = sim._COL
    v_ne = ground_velocity_ne(states)
    data[:, col["wind_n_mps"]] = winds[:, 0]
    data[:, col["wind_e_mps"]] = winds[:, 1]
    data[:, col["wind_d_mps"]] = winds[:, 2]
    # CPython's hypot (its own correctly rounded algorithm, not the C library's) over lists
    data[:, col["ground_speed_mps"]] = list(map(math.hypot, v_ne[:, 0].tolist(),
                                                v_ne[:, 1].tolist()))
    if course_matches_python():
        data[:, col["course_deg"]] = ground_course_deg(v_ne)
    else:
        data[:, col["course_deg"]] = [math.atan2(b, a) * RAD_TO_DEG for a, b in v_ne.tolist()]
    data[:, col["north_m"]] = states[:, 0]
    data[:, col["east_m"]] = states[:, 1]
