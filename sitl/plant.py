"""The F-16 plant: the only module that composes the subsystems into ``f(t, x, u, params)``.

State and control layouts are in ``sitl.state``. ``params`` is a ``PlantParams`` tuple (a
float vector of constants plus the packed aerodynamic and engine tables) built once by
``build_params`` from a frozen ``PlantConfig``; the compiled functions take it explicitly.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from autopilot.protocol import jit as nb
from sitl.actuators import LEF_LAG_POLE_RPS, ActuatorLimits, lef_command_deg, surface_rate
from sitl.aero.hifi import hifi_coefficients, load_hifi_tables
from sitl.aero.lofi import load_lofi_tables, lofi_coefficients
from sitl.atmosphere import air_data
from sitl.engine import load_engine_tables, power_rate, tgear, thrust_lbf
from sitl.eom import dcm_nb, euler_from_quat, rigid_body_derivatives
from sitl.integrate import make_rk4_in_place, make_rk4_into
from sitl.mass import Geometry, MassProperties
from sitl.state import N_STATE
from sitl.units import DEG_TO_RAD, FT_TO_M, G0_MPS2, LBF_TO_N, M_TO_FT, RAD_TO_DEG

AERO_MODELS = ("hifi", "lofi")
AERO_HIFI = 0
AERO_LOFI = 1

# Indices into PlantParams.constants.
(C_AERO, C_MASS, C_JX, C_JY, C_JZ, C_JXZ, C_HENG, C_G, C_S, C_B, C_CBAR, C_XCG, C_XCG_REF,
 C_EL_MAX, C_EL_RATE, C_AIL_MAX, C_AIL_RATE, C_RUD_MAX, C_RUD_RATE, C_EL_K, C_AIL_K, C_RUD_K,
 C_LEF_MAX, C_LEF_RATE, C_LEF_K, C_MODEL_ERROR, C_CX_K, C_CY_K, C_CZ_K, C_CL_K, C_CM_K, C_CN_K,
 C_CM_OFFSET, C_CN_OFFSET, C_EL_EFF, C_AIL_EFF, C_RUD_EFF, C_THRUST_K,
 C_AERO_BASE, C_ENGINE_BASE, N_CONSTANTS) = range(41)  # fmt: skip
"""``C_MODEL_ERROR`` is 1.0 when any of the factors ``C_CX_K .. C_THRUST_K`` is not nominal
(``ModelError``); at 0.0 the plant skips them, so a nominal plant is today's arithmetic."""

# Exogenous inputs after the four controls (``u`` of length ``N_INPUT``, held over each RK4
# step like the controls): the air-mass velocity at the aircraft, NED [m/s], and the angular
# gust rates, body [rad/s]. A 4-long ``u`` is still air at rest.
U_WIND_N, U_WIND_E, U_WIND_D, U_GUST_P, U_GUST_Q, U_GUST_R, N_INPUT = range(4, 11)

# Indices of plant_outputs().
(Y_ALPHA, Y_BETA, Y_VT, Y_MACH, Y_QBAR, Y_PS, Y_RHO, Y_TEMP, Y_THRUST, Y_FX, Y_FY, Y_FZ,
 Y_PHI, Y_THETA, Y_PSI, Y_ALT, Y_CLIMB, Y_CX, Y_CY, Y_CZ, Y_CL, Y_CM, Y_CN, Y_LEF_CMD,
 Y_AERO_OOR, Y_ALT_OOR, N_OUTPUTS) = range(27)  # fmt: skip

DEFAULT_PLANT_DT_S = 0.005
"""Default RK4 step [s]: two steps per 100 Hz control period. The fastest dynamics are the
20.2 1/s actuators (K dt = 0.1) and the roll mode; 0.01 s also runs but 0.005 s keeps the
rate-limited actuator trajectories within 1e-4 deg of a 1 ms reference."""


@dataclass(frozen=True)
class ModelError:
    """Plant-only model error: factors on the coefficient build-up, surfaces and thrust.

    Coefficient factors scale the totals after the CG transfer (so ``Cm`` x k scales the
    whole pitching moment, trim and damping terms alike); offsets are added after them.
    A surface factor scales the deflection the tables see (``delta_seen = k delta``), the
    one form that works with the hi-fi tables, which are non-linear in the deflection
    (``Cx(alpha, beta, delta_e)``): it is the effectiveness of the surface, not its moment
    alone. Mass, inertia and x_cg errors are in ``PlantConfig.mass`` (see
    ``sitl.environment.Uncertainty.plant_config``).
    """

    cx: float = 1.0
    """Factor on the axial-force coefficient total [-]."""
    cy: float = 1.0
    """Factor on the side-force coefficient total [-]."""
    cz: float = 1.0
    """Factor on the normal-force coefficient total [-]."""
    cl: float = 1.0
    """Factor on the rolling-moment coefficient total [-]."""
    cm: float = 1.0
    """Factor on the pitching-moment coefficient total [-]."""
    cn: float = 1.0
    """Factor on the yawing-moment coefficient total [-]."""
    cm_offset: float = 0.0
    """Added to the pitching-moment coefficient after its factor [-]."""
    cn_offset: float = 0.0
    """Added to the yawing-moment coefficient after its factor [-]."""
    elevator: float = 1.0
    """Elevator effectiveness: factor on the deflection the tables see [-]."""
    aileron: float = 1.0
    """Aileron effectiveness [-]."""
    rudder: float = 1.0
    """Rudder effectiveness [-]."""
    thrust: float = 1.0
    """Factor on the engine thrust [-]."""

    def __post_init__(self) -> None:
        for name in ("cx", "cy", "cz", "cl", "cm", "cn", "elevator", "aileron", "rudder",
                     "thrust"):
            k = getattr(self, name)
            if not (math.isfinite(k) and 0.0 <= k <= 5.0):
                raise ValueError(f"model error {name}: factor must be in [0, 5], got {k}")
        for name in ("cm_offset", "cn_offset"):
            k = getattr(self, name)
            if not (math.isfinite(k) and abs(k) <= 0.5):
                raise ValueError(f"model error {name}: offset must be in [-0.5, 0.5], got {k}")

    @property
    def nominal(self) -> bool:
        """True when every factor is 1 and every offset 0 (the plant skips them)."""
        return self == ModelError()


@dataclass(frozen=True)
class PlantConfig:
    """Everything that defines a plant instance."""

    aero: str = "hifi"
    """Aerodynamic model: "hifi" (NASA TP-1538, nlplant build-up) or "lofi" (Stevens & Lewis)."""
    mass: MassProperties = field(default_factory=MassProperties)
    """Mass, inertia, CG and engine angular momentum."""
    geometry: Geometry = field(default_factory=Geometry)
    """Reference geometry of the coefficients."""
    actuators: ActuatorLimits = field(default_factory=ActuatorLimits)
    """Surface and flap limits."""
    gravity_mps2: float = G0_MPS2
    """Gravitational acceleration (the references' 32.17 ft/s^2) [m/s^2]."""
    model_error: ModelError = field(default_factory=ModelError)
    """Multiplicative factors and offsets on the plant's coefficients (nominal: none)."""

    def __post_init__(self) -> None:
        if self.aero not in AERO_MODELS:
            raise ValueError(f"unknown aero model {self.aero!r}; choose one of {AERO_MODELS}")
        if not 0.0 < self.mass.x_cg < 1.0 or not math.isfinite(self.mass.x_cg):
            raise ValueError(f"x_cg must be a fraction of c_bar in (0, 1), got {self.mass.x_cg}")
        if not self.mass.mass_kg > 0.0:
            raise ValueError(f"mass must be positive, got {self.mass.mass_kg}")


def set_model_error(params: np.ndarray, error: ModelError) -> None:
    """Write ``error`` into the constants of ``params`` (in place)."""
    e = error
    params[C_CX_K], params[C_CY_K], params[C_CZ_K] = e.cx, e.cy, e.cz
    params[C_CL_K], params[C_CM_K], params[C_CN_K] = e.cl, e.cm, e.cn
    params[C_CM_OFFSET], params[C_CN_OFFSET] = e.cm_offset, e.cn_offset
    params[C_EL_EFF], params[C_AIL_EFF], params[C_RUD_EFF] = e.elevator, e.aileron, e.rudder
    params[C_THRUST_K] = e.thrust
    params[C_MODEL_ERROR] = 0.0 if e.nominal else 1.0


def build_params(config: PlantConfig | None = None) -> np.ndarray:
    """The plant's parameter vector: constants (``C_*``), then the aerodynamic and engine
    table blobs (``sitl.aero.tables``) at the offsets stored in ``C_AERO_BASE`` and
    ``C_ENGINE_BASE``. One flat float64 array keeps the compiled calls cheap and cacheable."""
    config = config or PlantConfig()
    m, g, a = config.mass, config.geometry, config.actuators
    c = np.zeros(N_CONSTANTS)
    c[C_AERO] = AERO_MODELS.index(config.aero)
    c[C_MASS], c[C_JX], c[C_JY], c[C_JZ], c[C_JXZ] = (
        m.mass_kg, m.jx_kg_m2, m.jy_kg_m2, m.jz_kg_m2, m.jxz_kg_m2)
    c[C_HENG], c[C_G] = m.engine_momentum_kg_m2_s, config.gravity_mps2
    c[C_S], c[C_B], c[C_CBAR] = g.wing_area_m2, g.span_m, g.chord_m
    c[C_XCG], c[C_XCG_REF] = m.x_cg, g.x_cg_ref
    c[C_EL_MAX], c[C_EL_RATE] = a.elevator_max_deg * DEG_TO_RAD, a.elevator_rate_deg_s * DEG_TO_RAD
    c[C_AIL_MAX], c[C_AIL_RATE] = a.aileron_max_deg * DEG_TO_RAD, a.aileron_rate_deg_s * DEG_TO_RAD
    c[C_RUD_MAX], c[C_RUD_RATE] = a.rudder_max_deg * DEG_TO_RAD, a.rudder_rate_deg_s * DEG_TO_RAD
    c[C_EL_K] = c[C_AIL_K] = c[C_RUD_K] = a.surface_bandwidth_rps
    c[C_LEF_MAX], c[C_LEF_RATE] = a.lef_max_deg * DEG_TO_RAD, a.lef_rate_deg_s * DEG_TO_RAD
    c[C_LEF_K] = a.lef_bandwidth_rps
    aero = load_hifi_tables() if config.aero == "hifi" else load_lofi_tables()
    engine = load_engine_tables()
    c[C_AERO_BASE] = N_CONSTANTS
    c[C_ENGINE_BASE] = N_CONSTANTS + aero.size
    set_model_error(c, config.model_error)
    return np.concatenate([c, aero, engine])


@nb.njit(cache=True)
def _loads(x, u, params):
    """Air data, coefficients, thrust and body forces/moments at (x, u): one shared path."""
    c = params
    ab = int(c[C_AERO_BASE])
    uu, vv, ww = x[3], x[4], x[5]
    p_air, q_air, r_air = x[10], x[11], x[12]
    if u.shape[0] > U_WIND_N:
        # Velocity relative to the air mass, v_b - C_bn w_n (S&L 2.6), and the rotary gusts
        # subtracted from the body rates (Etkin, Dynamics of Atmospheric Flight, 1972,
        # Sect. 13.3: the aerodynamic rates are p - p_g, q - q_g, r - r_g; JSBSim
        # FGAuxiliary: vAeroPQR = vPQR - TurbPQR). Zero wind leaves every bit unchanged.
        inv_n = 1.0 / math.sqrt(x[6] * x[6] + x[7] * x[7] + x[8] * x[8] + x[9] * x[9])
        d = dcm_nb(x[6] * inv_n, x[7] * inv_n, x[8] * inv_n, x[9] * inv_n)
        wn, we, wd = u[U_WIND_N], u[U_WIND_E], u[U_WIND_D]
        uu = uu - (d[0] * wn + d[3] * we + d[6] * wd)
        vv = vv - (d[1] * wn + d[4] * we + d[7] * wd)
        ww = ww - (d[2] * wn + d[5] * we + d[8] * wd)
        p_air, q_air, r_air = p_air - u[U_GUST_P], q_air - u[U_GUST_Q], r_air - u[U_GUST_R]
    vt = math.sqrt(uu * uu + vv * vv + ww * ww)
    alpha = math.atan2(ww, uu)
    beta = math.asin(vv / vt) if vt > 0.0 else 0.0
    altitude = -x[2]
    mach, qbar, ps, rho, temp, alt_oor = air_data(altitude, vt)
    inv_2v = 0.5 / max(vt, 0.01 * FT_TO_M)  # nlplant's floor on VT
    p_hat = p_air * c[C_B] * inv_2v
    q_hat = q_air * c[C_CBAR] * inv_2v
    r_hat = r_air * c[C_B] * inv_2v
    a_deg, b_deg = alpha * RAD_TO_DEG, beta * RAD_TO_DEG
    el_deg, ail_deg, rud_deg = x[14] * RAD_TO_DEG, x[15] * RAD_TO_DEG, x[16] * RAD_TO_DEG
    model_error = c[C_MODEL_ERROR] != 0.0
    if model_error:  # surface effectiveness: the deflection the tables see (ModelError)
        el_deg, ail_deg, rud_deg = (el_deg * c[C_EL_EFF], ail_deg * c[C_AIL_EFF],
                                    rud_deg * c[C_RUD_EFF])
    if c[C_AERO] == AERO_HIFI:
        cx, cy, cz, cl, cm, cn, oor = hifi_coefficients(
            c, ab, a_deg, b_deg, el_deg, ail_deg, rud_deg, x[17] * RAD_TO_DEG,
            p_hat, q_hat, r_hat)
    else:
        cx, cy, cz, cl, cm, cn, oor = lofi_coefficients(
            c, ab, a_deg, b_deg, el_deg, ail_deg, rud_deg, p_hat, q_hat, r_hat)
    # CG transfer from the tables' reference CG (S&L 2.3; nlplant Cm_tot, Cn_tot).
    dx = c[C_XCG_REF] - c[C_XCG]
    cm = cm + cz * dx
    cn = cn - cy * dx * c[C_CBAR] / c[C_B]
    alt_ft = min(max(altitude * M_TO_FT, -2000.0), 100000.0)
    thrust = thrust_lbf(c, int(c[C_ENGINE_BASE]), x[13], alt_ft, mach) * LBF_TO_N
    if model_error:
        cx, cy, cz = cx * c[C_CX_K], cy * c[C_CY_K], cz * c[C_CZ_K]
        cl = cl * c[C_CL_K]
        cm = cm * c[C_CM_K] + c[C_CM_OFFSET]
        cn = cn * c[C_CN_K] + c[C_CN_OFFSET]
        thrust = thrust * c[C_THRUST_K]
    qs = qbar * c[C_S]
    return (alpha, beta, vt, mach, qbar, ps, rho, temp, thrust,
            qs * cx + thrust, qs * cy, qs * cz,
            qs * c[C_B] * cl, qs * c[C_CBAR] * cm, qs * c[C_B] * cn,
            cx, cy, cz, cl, cm, cn, oor, alt_oor)


@nb.njit(cache=True)
def plant_xdot(t, x, u, params):
    """d/dt of the plant state ``x`` (``sitl.state`` layout) under controls ``u`` [SI]."""
    out = np.empty(N_STATE)
    plant_xdot_into(t, x, u, params, out)
    return out


@nb.njit(cache=True)
def plant_xdot_into(t, x, u, params, out):
    """``plant_xdot`` writing into ``out`` (allocation-free, for the integrators)."""
    plant_xdot_from_loads(x, u, params, _loads(x, u, params), out)


@nb.njit(cache=True)
def plant_loads(x, u, params):
    """The air data, coefficients, thrust and body forces and moments at (x, u) that
    :func:`plant_xdot_into` and :func:`plant_outputs` start from (a tuple). With a 4-long
    ``u`` (still air) they do not depend on ``u``: the controls act through the actuator
    states and the power level in ``x``."""
    return _loads(x, u, params)


@nb.njit(cache=True)
def plant_xdot_from_loads(x, u, params, loads, out):
    """:func:`plant_xdot_into` given ``loads = plant_loads(x, u', params)`` (``u'`` any
    controls with ``u``'s wind, see :func:`plant_loads`): the same derivative into ``out``."""
    c = params
    (alpha, beta, vt, mach, qbar, ps, rho, temp, thrust, fx, fy, fz, ml, mm, mn,
     cx, cy, cz, cl, cm, cn, oor, alt_oor) = loads
    rigid_body_derivatives(x, fx, fy, fz, ml, mm, mn, c[C_MASS], c[C_JX], c[C_JY], c[C_JZ],
                           c[C_JXZ], c[C_HENG], c[C_G], out)
    throttle = min(max(u[0], 0.0), 1.0)
    out[13] = power_rate(x[13], tgear(throttle))
    out[14] = surface_rate(u[1], x[14], -c[C_EL_MAX], c[C_EL_MAX], c[C_EL_RATE], c[C_EL_K])
    out[15] = surface_rate(u[2], x[15], -c[C_AIL_MAX], c[C_AIL_MAX], c[C_AIL_RATE], c[C_AIL_K])
    out[16] = surface_rate(u[3], x[16], -c[C_RUD_MAX], c[C_RUD_MAX], c[C_RUD_RATE], c[C_RUD_K])
    lef_cmd = lef_command_deg(alpha, x[18], qbar / ps) * DEG_TO_RAD
    out[17] = surface_rate(lef_cmd, x[17], 0.0, c[C_LEF_MAX], c[C_LEF_RATE], c[C_LEF_K])
    out[18] = LEF_LAG_POLE_RPS * (alpha - x[18])


@nb.njit(cache=True)
def plant_outputs(x, u, params):
    """Derived quantities at (x, u): see the ``Y_*`` indices. Specific force in body axes."""
    y = np.empty(N_OUTPUTS)
    plant_outputs_from_loads(x, params, _loads(x, u, params), y)
    return y


@nb.njit(cache=True)
def plant_outputs_from_loads(x, params, loads, y):
    """:func:`plant_outputs` given ``loads = plant_loads(x, u, params)``, into ``y``."""
    c = params
    (alpha, beta, vt, mach, qbar, ps, rho, temp, thrust, fx, fy, fz, ml, mm, mn,
     cx, cy, cz, cl, cm, cn, oor, alt_oor) = loads
    phi, theta, psi = euler_from_quat(x[6], x[7], x[8], x[9])
    y[Y_ALPHA], y[Y_BETA], y[Y_VT] = alpha, beta, vt
    y[Y_MACH], y[Y_QBAR], y[Y_PS], y[Y_RHO], y[Y_TEMP] = mach, qbar, ps, rho, temp
    y[Y_THRUST] = thrust
    y[Y_FX], y[Y_FY], y[Y_FZ] = fx / c[C_MASS], fy / c[C_MASS], fz / c[C_MASS]
    y[Y_PHI], y[Y_THETA], y[Y_PSI] = phi, theta, psi
    y[Y_ALT] = -x[2]
    n2 = x[6] * x[6] + x[7] * x[7] + x[8] * x[8] + x[9] * x[9]
    q0, q1, q2, q3 = x[6], x[7], x[8], x[9]
    # Down velocity = third row of C_nb times v_b.
    vd = (2.0 * (q1 * q3 - q0 * q2) * x[3] + 2.0 * (q2 * q3 + q0 * q1) * x[4]
          + (q0 * q0 - q1 * q1 - q2 * q2 + q3 * q3) * x[5]) / n2
    y[Y_CLIMB] = -vd
    y[Y_CX], y[Y_CY], y[Y_CZ], y[Y_CL], y[Y_CM], y[Y_CN] = cx, cy, cz, cl, cm, cn
    y[Y_LEF_CMD] = lef_command_deg(alpha, x[18], qbar / ps) * DEG_TO_RAD
    y[Y_AERO_OOR], y[Y_ALT_OOR] = oor, alt_oor


def check_inputs(x: np.ndarray, u: np.ndarray) -> None:
    """Raise ValueError on a state or control the plant cannot take (NaN, zero airspeed...)."""
    x = np.asarray(x, dtype=float)
    u = np.asarray(u, dtype=float)
    if x.shape != (N_STATE,):
        raise ValueError(f"state must have shape ({N_STATE},), got {x.shape}")
    if u.shape not in ((4,), (N_INPUT,)):
        raise ValueError(f"controls must have shape (4,) or ({N_INPUT},) (controls, wind "
                         f"NED, gust rates), got {u.shape}")
    bad = [i for i in range(N_STATE) if not math.isfinite(x[i])]
    if bad:
        raise ValueError(f"state has non-finite entries at indices {bad}")
    if not np.all(np.isfinite(u)):
        raise ValueError(f"controls have non-finite entries: {u.tolist()}")
    if float(np.linalg.norm(x[3:6])) < 1.0:
        raise ValueError("airspeed below 1 m/s: the aerodynamic model needs forward flight")
    if float(np.linalg.norm(x[6:10])) < 0.5:
        raise ValueError("attitude quaternion is degenerate (|q| < 0.5)")


plant_rk4_steps_in_place = make_rk4_in_place(plant_xdot_into)
plant_rk4_steps = make_rk4_into(plant_xdot_into, plant_rk4_steps_in_place)
plant_rk4_steps_in_place_k1 = make_rk4_in_place(plant_xdot_into, k1_given=True)


@nb.njit(cache=True)
def plant_advance(x, u, dt, n_steps, params):
    """``n_steps`` RK4 steps of the plant with ``u`` held (zero-order hold); new state."""
    return plant_rk4_steps(0.0, x, u, dt, n_steps, params)


@nb.njit(cache=True)
def plant_advance_in_place(x, u, dt, n_steps, params, work):
    """:func:`plant_advance` of ``x`` in place, with work vectors ``work`` (5 rows of
    ``N_STATE``): the same new state, bit for bit, without allocating."""
    plant_rk4_steps_in_place(0.0, x, u, dt, n_steps, params, work)


@nb.njit(cache=True)
def plant_advance_in_place_k1(x, u, dt, n_steps, params, work):
    """:func:`plant_advance_in_place` with ``work[0]`` holding the derivative at ``x`` under
    ``u`` already (``plant_xdot_from_loads``): the same new state, one derivative fewer."""
    plant_rk4_steps_in_place_k1(0.0, x, u, dt, n_steps, params, work)


@nb.njit(cache=True, parallel=True)
def plant_advance_batch(xs, us, dt, n_steps, params):
    """Advance N aircraft (rows of ``xs`` with controls ``us``) ``n_steps`` RK4 steps each.

    All aircraft share ``params``; the rows run in parallel on the available cores.
    """
    out = np.empty_like(xs)
    for i in nb.prange(xs.shape[0]):
        out[i] = plant_rk4_steps(0.0, xs[i], us[i], dt, n_steps, params)
    return out
