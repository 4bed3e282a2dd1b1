"""JSBSim's F-16 behind our state layout, trim and sensor frame.

``JsbsimPlant`` owns one ``jsbsim.FGFDMExec`` flying the derived aircraft of
``sitl.jsbsim.aircraft`` (its FCS bypassed) at the step of our plant (5 ms, two steps per
100 Hz control period). It is driven like our plant, one control period at a time with the
controls held, and read back into the ``sitl.state`` layout:

========================  ==============================================================
ours (SI, flat earth)      JSBSim (English units, WGS84 rotating round earth)
========================  ==============================================================
``pos_n_m``                geodetic latitude/longitude from the start point projected on
                           the local tangent plane (meridian and prime-vertical radii of
                           the start point, ``+ h``); down = ``-position/h-sl-meters``
``vel_b_mps``              ``velocities/u,v,w-fps`` (body, relative to the ground)
``quat_nb``                ``attitude/phi,theta,psi-rad`` (local NED -> body Euler angles)
``omega_b_rps``            ``velocities/p,q,r-rad_sec`` (body, relative to the earth)
``power_pct``              F100 spool: ``50 (N2 - idle)/(max - idle)``, plus ``50 x`` the
                           afterburner command above military (``augmethod`` 2)
surfaces, LEF, LEF lag     ``fcs/elevator-pos-rad``, ``-fcs/aileron-pos-rad`` (sign, see
                           ``sitl.jsbsim.aircraft``), ``fcs/rudder-pos-rad``,
                           ``fcs/lef-pos-rad``, ``fcs/sitl-lef-alpha-lag-rad``
========================  ==============================================================

What the state cannot give (JSBSim's forces) travels next to it: :meth:`JsbsimPlant.extras`
(specific force, thrust, air data of JSBSim's atmosphere), appended to the inputs so that
:func:`jsbsim_outputs` gives ``sitl.plant.plant_outputs``'s layout from a logged row alone
(the launcher's record is rebuilt from the plant's log, as for our plant).

Trim: ``scipy.optimize.least_squares`` on JSBSim's own body accelerations (``accelerations/
[uvw]dot``, ``[pqr]dot``), the unknowns and pitch-angle constraint of ``sitl.trim`` (alpha,
beta, throttle, the three surfaces), each evaluation an ``run_ic`` in JSBSim's trim mode
(actuators and the LEF filter pass their input through, as at a steady state) after the
engine is settled (``FGPropulsion::GetSteadyState``). JSBSim's own ``do_simple_trim`` is
not used: it reported the pitch axis untrimmable with the bypassed FCS.
"""

from __future__ import annotations

import math
import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from sitl.actuators import ActuatorLimits
from sitl.eom import euler_from_quat, quat_from_euler
from sitl.jsbsim.aircraft import (
    AIRCRAFT_NAME,
    LEF_LAG_PROPERTY,
    actuator_property,
    jsbsim_root,
    source_aircraft,
    surface_property,
    write_derived_aircraft,
)
from sitl.jsbsim.model_error import (
    GUST_RATE_PROPERTY,
    INERTIA_PROPERTIES,
    AircraftError,
    empty_inertia_for,
    xml_inertia,
)
from sitl.state import N_STATE
from sitl.units import DEG_TO_RAD, FT_TO_M, LBF_FT2_TO_PA, LBF_TO_N, M_TO_FT, SLUG_FT3_TO_KG_M3

PLANT_NAMES = ("tp1538", "jsbsim")
"""The plants behind the wire: ours (NASA TP-1538 data) and JSBSim's F-16."""

WGS84_A_M = 6378137.0
"""WGS84 semi-major axis [m]."""
WGS84_E2 = 6.69437999014e-3
"""WGS84 first eccentricity squared [-]."""
TRIM_TOL_MPS2 = 1e-5
"""A JSBSim trim is accepted below this on every body acceleration [m/s^2, rad/s^2]. Looser
than ``sitl.trim``'s 1e-6: JSBSim's round rotating earth leaves Coriolis and transport-rate
terms of ~1e-6 that no surface setting cancels exactly in straight flight."""

ENGINE_FILE = "F100-PW-229"
"""The F-16's engine file in the installed JSBSim data."""

# Extras appended to the inputs (after sitl.plant.N_INPUT), see JsbsimPlant.extras.
(E_AX, E_AY, E_AZ, E_THRUST, E_MACH, E_QBAR, E_PS, E_TEMP, E_RHO, N_EXTRAS) = range(10)


class JsbsimError(ValueError):
    """JSBSim is missing, or the condition cannot be trimmed or flown on it."""


@dataclass(frozen=True)
class JsbsimConfig:
    """What defines a JSBSim plant instance."""

    dt_s: float = 0.005
    """JSBSim step [s] (our ``DEFAULT_PLANT_DT_S``)."""
    actuators: ActuatorLimits = ActuatorLimits()
    """Surface and flap limits, lags and rates (ours)."""
    latitude_deg: float = 0.0
    """Geodetic latitude of the start point [deg]."""
    longitude_deg: float = 0.0
    """Longitude of the start point [deg]."""
    error: AircraftError = AircraftError()
    """Plant-only model error written into the derived aircraft (``sitl.jsbsim.
    model_error``); the default is none."""


def _radii(lat_rad: float) -> tuple[float, float]:
    """WGS84 meridian and prime-vertical radii of curvature at ``lat_rad`` [m]."""
    s2 = math.sin(lat_rad) ** 2
    w = math.sqrt(1.0 - WGS84_E2 * s2)
    return WGS84_A_M * (1.0 - WGS84_E2) / w**3, WGS84_A_M / w


def engine_n2_range(root: Path) -> tuple[float, float]:
    """Idle and maximum N2 [%] of the F-16's F100 (``engine/F100-PW-229.xml``)."""
    import xml.etree.ElementTree as ET

    e = ET.parse(root / "engine" / f"{ENGINE_FILE}.xml").getroot()
    return float(e.findtext("idlen2", "nan")), float(e.findtext("maxn2", "nan"))


def _load_fdm(lim: ActuatorLimits, error: AircraftError,
              empty_inertia: tuple[float, ...] | None, dt_s: float) -> Any:
    """A ``jsbsim.FGFDMExec`` stepping ``dt_s`` with the derived aircraft loaded. The step
    is set BEFORE the model is loaded: JSBSim's FCS components (actuator lags and rate
    limits, filters) take their time step when they are built (``FGFCSComponent``'s
    ``dt``), so a step set afterwards leaves them at JSBSim's default 1/120 s."""
    import jsbsim

    root = jsbsim_root()
    fdm = jsbsim.FGFDMExec(str(root), None)
    fdm.set_debug_level(0)
    fdm.set_dt(dt_s)
    with tempfile.TemporaryDirectory(prefix="f16sitl-jsbsim-") as tmp:
        aircraft_path = write_derived_aircraft(Path(tmp), lim, error, empty_inertia)
        fdm.set_aircraft_path(str(aircraft_path))
        fdm.set_engine_path(str(root / "engine"))
        fdm.set_systems_path(str(root / "systems"))
        if not fdm.load_model(AIRCRAFT_NAME):
            raise JsbsimError(f"JSBSim could not load the derived aircraft {AIRCRAFT_NAME}")
    return fdm


def _total_inertia(lim: ActuatorLimits, error: AircraftError) -> tuple[float, ...]:
    """JSBSim's total ixx, iyy, izz, ixz at load [slug ft^2] of the aircraft with ``error``."""
    fdm = _load_fdm(lim, error, None, 1.0 / 120.0)
    fdm.run_ic()
    return tuple(float(fdm[p]) for p in INERTIA_PROPERTIES)


class JsbsimPlant:
    """One JSBSim F-16 (see the module docstring). Not thread-safe; one per run."""

    def __init__(self, config: JsbsimConfig | None = None) -> None:
        try:
            import jsbsim
        except ImportError as e:  # pragma: no cover - dev extras install it
            raise JsbsimError(f"the jsbsim plant needs the jsbsim package: {e}") from None
        self.config = config or JsbsimConfig()
        root = jsbsim_root()
        jsbsim.FGJSBBase().debug_lvl = 0  # no start-up banner on stdout
        error = self.config.error
        empty_inertia = None
        if error.inertia != 1.0:  # the total's point-mass and fuel parts, measured
            nominal = _total_inertia(self.config.actuators, AircraftError())
            scaled = _total_inertia(self.config.actuators, AircraftError(
                mass=error.mass, xcg=error.xcg))
            import xml.etree.ElementTree as ET

            empty_inertia = empty_inertia_for(
                error.inertia, xml_inertia(ET.parse(source_aircraft()).getroot()),
                nominal, scaled)
        fdm = _load_fdm(self.config.actuators, error, empty_inertia, self.config.dt_s)
        self.fdm: Any = fdm
        lim = self.config.actuators
        self._max_rad = (lim.elevator_max_deg * DEG_TO_RAD, lim.aileron_max_deg * DEG_TO_RAD,
                         lim.rudder_max_deg * DEG_TO_RAD)
        self._lat0 = self.config.latitude_deg * DEG_TO_RAD
        self._lon0 = self.config.longitude_deg * DEG_TO_RAD
        self._rm, self._rn = _radii(self._lat0)
        self._idle_n2, self._max_n2 = engine_n2_range(root)

    # -- controls and state ----------------------------------------------------------------

    def set_controls(self, u: np.ndarray) -> None:
        """Our controls [throttle lever, elevator, aileron, rudder (rad)] on JSBSim's inputs."""
        f = self.fdm
        f["fcs/throttle-cmd-norm"] = min(max(float(u[0]), 0.0), 1.0)
        f["fcs/elevator-cmd-norm"] = float(u[1]) / self._max_rad[0]
        f["fcs/aileron-cmd-norm"] = float(u[2]) / self._max_rad[1]
        f["fcs/rudder-cmd-norm"] = float(u[3]) / self._max_rad[2]

    def state(self) -> np.ndarray:
        """The current JSBSim state in the ``sitl.state`` layout (SI)."""
        f = self.fdm
        x = np.empty(N_STATE)
        h = float(f["position/h-sl-meters"])
        x[0] = (float(f["position/lat-geod-rad"]) - self._lat0) * (self._rm + h)
        x[1] = ((float(f["position/long-gc-rad"]) - self._lon0) * (self._rn + h)
                * math.cos(self._lat0))
        x[2] = -h
        x[3] = float(f["velocities/u-fps"]) * FT_TO_M
        x[4] = float(f["velocities/v-fps"]) * FT_TO_M
        x[5] = float(f["velocities/w-fps"]) * FT_TO_M
        x[6:10] = quat_from_euler(float(f["attitude/phi-rad"]), float(f["attitude/theta-rad"]),
                                  float(f["attitude/psi-rad"]))
        x[10] = float(f["velocities/p-rad_sec"])
        x[11] = float(f["velocities/q-rad_sec"])
        x[12] = float(f["velocities/r-rad_sec"])
        n2_norm = (float(f["propulsion/engine/n2"]) - self._idle_n2) / (self._max_n2
                                                                        - self._idle_n2)
        augment = max(float(f["fcs/throttle-pos-norm"]) - 1.0, 0.0)
        x[13] = 50.0 * n2_norm + 50.0 * augment
        x[14] = float(f[actuator_property("elevator")])
        x[15] = -float(f[actuator_property("aileron")])
        x[16] = float(f[actuator_property("rudder")])
        x[17] = float(f["fcs/lef-pos-rad"])
        x[18] = float(f[LEF_LAG_PROPERTY])
        return x

    def extras(self) -> np.ndarray:
        """What the state does not hold, at the current step (``E_*``, SI): the specific
        force (aerodynamic + thrust over mass, body) [m/s^2], thrust [N], Mach, qbar [Pa],
        static pressure [Pa], temperature [K], density [kg/m^3] of JSBSim's atmosphere."""
        f = self.fdm
        m_slug = float(f["inertia/mass-slugs"])
        e = np.empty(N_EXTRAS)
        for i, axis in enumerate("xyz"):  # FGAircraft's total: every force but gravity
            e[E_AX + i] = float(f[f"forces/fb{axis}-total-lbs"]) / m_slug * FT_TO_M
        e[E_THRUST] = (float(f["propulsion/engine/thrust-lbs"]) * LBF_TO_N
                       * self.config.error.aero.thrust)  # with model_error's reaction
        e[E_MACH] = float(f["velocities/mach"])
        e[E_QBAR] = float(f["aero/qbar-psf"]) * LBF_FT2_TO_PA
        e[E_PS] = float(f["atmosphere/P-psf"]) * LBF_FT2_TO_PA
        e[E_TEMP] = float(f["atmosphere/T-R"]) * (5.0 / 9.0)
        e[E_RHO] = float(f["atmosphere/rho-slugs_ft3"]) * SLUG_FT3_TO_KG_M3
        return e

    def set_air(self, wind_ned_mps: np.ndarray, gust_rates_rps: np.ndarray) -> None:
        """The air mass at the aircraft for the next steps: its velocity, NED [m/s], as
        JSBSim's wind (``atmosphere/wind-*-fps``, the air mass's velocity, NED: FGWinds),
        and its angular velocity p_g, q_g, r_g, body [rad/s] (``sitl.jsbsim.model_error``)."""
        f = self.fdm
        f["atmosphere/wind-north-fps"] = float(wind_ned_mps[0]) * M_TO_FT
        f["atmosphere/wind-east-fps"] = float(wind_ned_mps[1]) * M_TO_FT
        f["atmosphere/wind-down-fps"] = float(wind_ned_mps[2]) * M_TO_FT
        for i, axis in enumerate("pqr"):
            f[GUST_RATE_PROPERTY[axis]] = float(gust_rates_rps[i])

    def set_surface(self, surface: str, what: str, value: float) -> None:
        """A surface channel's ``lag-rps`` [1/s], ``rate-rps`` [rad/s] or
        ``effectiveness`` [-] from now on (actuator faults)."""
        if what not in ("lag-rps", "rate-rps", "effectiveness"):
            raise ValueError(f"no surface input {what!r}")
        self.fdm[surface_property(surface, what)] = float(value)

    def surface_input(self, surface: str, what: str) -> float:
        """The current value of :meth:`set_surface`'s input."""
        return float(self.fdm[surface_property(surface, what)])

    def run(self, n_steps: int) -> None:
        """``n_steps`` JSBSim steps with the inputs as they are."""
        for _ in range(n_steps):
            if not self.fdm.run():
                raise JsbsimError("JSBSim stopped (simulation/terminate)")

    def step(self, u: np.ndarray, n_steps: int) -> np.ndarray:
        """``n_steps`` JSBSim steps with ``u`` held; the new state."""
        self.set_controls(u)
        for _ in range(n_steps):
            if not self.fdm.run():
                raise JsbsimError("JSBSim stopped (simulation/terminate)")
        return self.state()

    # -- initial condition and trim ---------------------------------------------------------

    def set_initial(self, x: np.ndarray, u: np.ndarray) -> None:
        """Start JSBSim at our state ``x`` (attitude, body velocity relative to the ground
        and rates, altitude; position at the start point) with controls ``u``, actuators and
        engine settled, in still air."""
        f = self.fdm
        phi, theta, psi = euler_from_quat(x[6], x[7], x[8], x[9])
        f["ic/lat-geod-rad"] = self._lat0
        f["ic/long-gc-rad"] = self._lon0
        f["ic/h-sl-ft"] = -float(x[2]) * M_TO_FT
        f["ic/phi-rad"], f["ic/theta-rad"], f["ic/psi-true-rad"] = phi, theta, psi
        f["ic/u-fps"] = float(x[3]) * M_TO_FT
        f["ic/v-fps"] = float(x[4]) * M_TO_FT
        f["ic/w-fps"] = float(x[5]) * M_TO_FT
        f["ic/p-rad_sec"], f["ic/q-rad_sec"], f["ic/r-rad_sec"] = (
            float(x[10]), float(x[11]), float(x[12]))
        self.set_controls(u)
        f.set_trim_status(True)
        try:
            f["propulsion/set-running"] = -1
            f.run_ic()
            f.get_propulsion().get_steady_state()
            f.run_ic()  # forces again with the settled engine
        finally:
            f.set_trim_status(False)

    def start_in_air(self, x: np.ndarray, u: np.ndarray, wind_ned_mps: np.ndarray,
                     gust_rates_rps: np.ndarray) -> None:
        """:meth:`set_initial` at ``x`` (its ground velocity already the air's + the wind),
        then the air mass set and every model run once without integrating, in trim mode
        (actuators and the LEF filter settle on the air-relative alpha). JSBSim's initial
        condition cannot carry a vertical wind from Python (``ic/vw-*-fps`` are read-only)
        and ``run_ic`` resets FGWinds' wind to it, so the air comes after; the zero-length
        step gives the integrators' derivative history the forces in that air."""
        self.set_initial(x, u)
        f = self.fdm
        self.set_air(wind_ned_mps, gust_rates_rps)
        f.set_trim_status(True)
        f.suspend_integration()
        try:
            f.run()
        finally:
            f.resume_integration()
            f.set_trim_status(False)

    def accelerations(self) -> np.ndarray:
        """Body accelerations [m/s^2] and angular accelerations [rad/s^2] now."""
        f = self.fdm
        return np.array([float(f["accelerations/udot-ft_sec2"]) * FT_TO_M,
                         float(f["accelerations/vdot-ft_sec2"]) * FT_TO_M,
                         float(f["accelerations/wdot-ft_sec2"]) * FT_TO_M,
                         float(f["accelerations/pdot-rad_sec2"]),
                         float(f["accelerations/qdot-rad_sec2"]),
                         float(f["accelerations/rdot-rad_sec2"])])
