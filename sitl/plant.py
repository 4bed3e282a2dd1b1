"""The F-16 plant: the only module that composes the subsystems into ``f(t, x, u, params)``.

State and control layouts are in ``sitl.state``. ``params`` is a ``PlantParams`` tuple (a
float vector of constants plus the packed aerodynamic and engine tables) built once by
``build_params`` from a frozen ``PlantConfig``; the compiled functions take it explicitly.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numba as nb
import numpy as np

from sitl.actuators import LEF_LAG_POLE_RPS, ActuatorLimits, lef_command_deg, surface_rate
from sitl.aero.hifi import hifi_coefficients, load_hifi_tables
from sitl.aero.lofi import load_lofi_tables, lofi_coefficients
from sitl.atmosphere import air_data
from sitl.engine import load_engine_tables, power_rate, tgear, thrust_lbf
from sitl.eom import euler_from_quat, rigid_body_derivatives
from sitl.integrate import make_rk4_into
from sitl.mass import Geometry, MassProperties
from sitl.state import N_STATE
from sitl.units import DEG_TO_RAD, FT_TO_M, G0_MPS2, LBF_TO_N, M_TO_FT, RAD_TO_DEG

AERO_MODELS = ("hifi", "lofi")
AERO_HIFI = 0
AERO_LOFI = 1

# Indices into PlantParams.constants.
(C_AERO, C_MASS, C_JX, C_JY, C_JZ, C_JXZ, C_HENG, C_G, C_S, C_B, C_CBAR, C_XCG, C_XCG_REF,
 C_EL_MAX, C_EL_RATE, C_AIL_MAX, C_AIL_RATE, C_RUD_MAX, C_RUD_RATE, C_SURF_K,
 C_LEF_MAX, C_LEF_RATE, C_LEF_K, C_AERO_BASE, C_ENGINE_BASE, N_CONSTANTS) = range(26)  # fmt: skip

# Indices of plant_outputs().
(Y_ALPHA, Y_BETA, Y_VT, Y_MACH, Y_QBAR, Y_PS, Y_RHO, Y_TEMP, Y_THRUST, Y_FX, Y_FY, Y_FZ,
 Y_PHI, Y_THETA, Y_PSI, Y_ALT, Y_CLIMB, Y_CX, Y_CY, Y_CZ, Y_CL, Y_CM, Y_CN, Y_LEF_CMD,
 Y_AERO_OOR, Y_ALT_OOR, N_OUTPUTS) = range(27)  # fmt: skip

DEFAULT_PLANT_DT_S = 0.005
"""Default RK4 step [s]: two steps per 100 Hz control period. The fastest dynamics are the
20.2 1/s actuators (K dt = 0.1) and the roll mode; 0.01 s also runs but 0.005 s keeps the
rate-limited actuator trajectories within 1e-4 deg of a 1 ms reference."""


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

    def __post_init__(self) -> None:
        if self.aero not in AERO_MODELS:
            raise ValueError(f"unknown aero model {self.aero!r}; choose one of {AERO_MODELS}")
        if not 0.0 < self.mass.x_cg < 1.0 or not math.isfinite(self.mass.x_cg):
            raise ValueError(f"x_cg must be a fraction of c_bar in (0, 1), got {self.mass.x_cg}")
        if not self.mass.mass_kg > 0.0:
            raise ValueError(f"mass must be positive, got {self.mass.mass_kg}")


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
    c[C_SURF_K] = a.surface_bandwidth_rps
    c[C_LEF_MAX], c[C_LEF_RATE] = a.lef_max_deg * DEG_TO_RAD, a.lef_rate_deg_s * DEG_TO_RAD
    c[C_LEF_K] = a.lef_bandwidth_rps
    aero = load_hifi_tables() if config.aero == "hifi" else load_lofi_tables()
    engine = load_engine_tables()
    c[C_AERO_BASE] = N_CONSTANTS
    c[C_ENGINE_BASE] = N_CONSTANTS + aero.size
    return np.concatenate([c, aero, engine])


@nb.njit(cache=True)
def _loads(x, u, params):
    """Air data, coefficients, thrust and body forces/moments at (x, u): one shared path."""
    c = params
    ab = int(c[C_AERO_BASE])
    uu, vv, ww = x[3], x[4], x[5]
    vt = math.sqrt(uu * uu + vv * vv + ww * ww)
    alpha = math.atan2(ww, uu)
    beta = math.asin(vv / vt) if vt > 0.0 else 0.0
    altitude = -x[2]
    mach, qbar, ps, rho, temp, alt_oor = air_data(altitude, vt)
    inv_2v = 0.5 / max(vt, 0.01 * FT_TO_M)  # nlplant's floor on VT
    p_hat = x[10] * c[C_B] * inv_2v
    q_hat = x[11] * c[C_CBAR] * inv_2v
    r_hat = x[12] * c[C_B] * inv_2v
    a_deg, b_deg = alpha * RAD_TO_DEG, beta * RAD_TO_DEG
    el_deg, ail_deg, rud_deg = x[14] * RAD_TO_DEG, x[15] * RAD_TO_DEG, x[16] * RAD_TO_DEG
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
    c = params
    (alpha, beta, vt, mach, qbar, ps, rho, temp, thrust, fx, fy, fz, ml, mm, mn,
     cx, cy, cz, cl, cm, cn, oor, alt_oor) = _loads(x, u, params)
    rigid_body_derivatives(x, fx, fy, fz, ml, mm, mn, c[C_MASS], c[C_JX], c[C_JY], c[C_JZ],
                           c[C_JXZ], c[C_HENG], c[C_G], out)
    throttle = min(max(u[0], 0.0), 1.0)
    out[13] = power_rate(x[13], tgear(throttle))
    k = c[C_SURF_K]
    out[14] = surface_rate(u[1], x[14], -c[C_EL_MAX], c[C_EL_MAX], c[C_EL_RATE], k)
    out[15] = surface_rate(u[2], x[15], -c[C_AIL_MAX], c[C_AIL_MAX], c[C_AIL_RATE], k)
    out[16] = surface_rate(u[3], x[16], -c[C_RUD_MAX], c[C_RUD_MAX], c[C_RUD_RATE], k)
    lef_cmd = lef_command_deg(alpha, x[18], qbar / ps) * DEG_TO_RAD
    out[17] = surface_rate(lef_cmd, x[17], 0.0, c[C_LEF_MAX], c[C_LEF_RATE], c[C_LEF_K])
    out[18] = LEF_LAG_POLE_RPS * (alpha - x[18])


@nb.njit(cache=True)
def plant_outputs(x, u, params):
    """Derived quantities at (x, u): see the ``Y_*`` indices. Specific force in body axes."""
    c = params
    (alpha, beta, vt, mach, qbar, ps, rho, temp, thrust, fx, fy, fz, ml, mm, mn,
     cx, cy, cz, cl, cm, cn, oor, alt_oor) = _loads(x, u, params)
    y = np.empty(N_OUTPUTS)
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
    return y


def check_inputs(x: np.ndarray, u: np.ndarray) -> None:
    """Raise ValueError on a state or control the plant cannot take (NaN, zero airspeed...)."""
    x = np.asarray(x, dtype=float)
    u = np.asarray(u, dtype=float)
    if x.shape != (N_STATE,):
        raise ValueError(f"state must have shape ({N_STATE},), got {x.shape}")
    if u.shape != (4,):
        raise ValueError(f"controls must have shape (4,), got {u.shape}")
    bad = [i for i in range(N_STATE) if not math.isfinite(x[i])]
    if bad:
        raise ValueError(f"state has non-finite entries at indices {bad}")
    if not np.all(np.isfinite(u)):
        raise ValueError(f"controls have non-finite entries: {u.tolist()}")
    if float(np.linalg.norm(x[3:6])) < 1.0:
        raise ValueError("airspeed below 1 m/s: the aerodynamic model needs forward flight")
    if float(np.linalg.norm(x[6:10])) < 0.5:
        raise ValueError("attitude quaternion is degenerate (|q| < 0.5)")


plant_rk4_steps = make_rk4_into(plant_xdot_into)


@nb.njit(cache=True)
def plant_advance(x, u, dt, n_steps, params):
    """``n_steps`` RK4 steps of the plant with ``u`` held (zero-order hold); new state."""
    return plant_rk4_steps(0.0, x, u, dt, n_steps, params)


@nb.njit(cache=True, parallel=True)
def plant_advance_batch(xs, us, dt, n_steps, params):
    """Advance N aircraft (rows of ``xs`` with controls ``us``) ``n_steps`` RK4 steps each.

    All aircraft share ``params``; the rows run in parallel on the available cores.
    """
    out = np.empty_like(xs)
    for i in nb.prange(xs.shape[0]):
        out[i] = plant_rk4_steps(0.0, xs[i], us[i], dt, n_steps, params)
    return out
