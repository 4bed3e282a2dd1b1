"""JSBSim's F-16 as the env-like object the server and the offline loop drive.

``JsbsimEnvironment`` has ``sitl.environment.PlantEnvironment``'s interface (``active``,
``params``, ``initial_state``, ``inputs``, ``advance``, ``datagram``, ``wind_ned_mps``), so
the lockstep server (``sitl.server.PlantServer``'s ``environment``) and the offline loop
(``gcs_tools.flight.simulate``'s Python path) fly it without knowing which plant it is.

The state ``x`` they hold is a mirror: JSBSim keeps its own state, and :meth:`advance`
refuses an ``x`` that is not the one it returned last (a JSBSim plant cannot be set to an
arbitrary state in mid-flight). The inputs are ``sitl.plant.N_INPUT`` long (controls, then
the wind and gust rates held over the step) followed by ``sitl.jsbsim.plant``'s extras, so
that :func:`jsbsim_outputs` and :func:`jsbsim_values` give JSBSim's forces and air data
from a logged (x, inputs) row as well as live.

``disturbances:`` and ``uncertainty:`` (``sitl.environment``) are carried with our plant's
own code where it is not the airframe's: a ``PlantEnvironment`` (:attr:`JsbsimEnvironment.
air`) draws the sky per 5 ms step from the state at its start (steady wind, shear, Dryden
turbulence, 1-cosine gusts), schedules the actuator faults and runs the sensor channel
(errors, GPS rate and latency, delay) on JSBSim's values. JSBSim flies that air: the
velocity as its wind (``atmosphere/wind-*-fps``), the angular gusts subtracted from the
rates its aerodynamics reads (``sitl.jsbsim.model_error``); a run starts in the first
step's air (``JsbsimPlant.start_in_air``). Faults set the derived FCS's inputs (rate limit
0 for a frozen surface, the command for a stuck-at position, rate limit, lag,
effectiveness); the model error is written into the derived aircraft before it is loaded
and trimmed. Everything random comes from the run's seed, so a run is bit-reproducible and
the lockstep server flies it bit for bit as the offline loop. The live ``SIM_*`` parameters
(``sitl.simparams``, ``f16-sitl serve --plant jsbsim --sim-params``) change that sky at a
control-period boundary through :meth:`JsbsimEnvironment.set_air`, as on our plant.
"""

from __future__ import annotations

import math
from dataclasses import replace
from typing import Any

import numpy as np

from sitl import plant as pl
from sitl.environment import Environment, PlantEnvironment, Uncertainty
from sitl.jsbsim.model_error import XCG_REFERENCE, AircraftError
from sitl.jsbsim.plant import (
    E_AX,
    E_AY,
    E_AZ,
    E_MACH,
    E_PS,
    E_QBAR,
    E_RHO,
    E_TEMP,
    E_THRUST,
    N_EXTRAS,
    JsbsimConfig,
    JsbsimError,
    JsbsimPlant,
)
from sitl.jsbsim.trim import trim_jsbsim
from sitl.sensors import (
    V_AX,
    V_AY,
    V_AZ,
    V_MACH,
    V_OOR,
    V_PS,
    V_QBAR,
    V_TEMP,
    V_THRUST,
    frame_values,
)
from sitl.sky.sky import TurbulenceConfig
from sitl.sky.wind import SteadyWind
from sitl.trim import TrimResult, TrimTarget
from sitl.units import DEG_TO_RAD, FT_TO_M

CONTROL_PERIOD_S = 0.01
"""The lockstep control period [s] (``sitl.server.ServerConfig.control_period_us``)."""

N_JSBSIM_INPUT = pl.N_INPUT + N_EXTRAS
"""Length of a JSBSim plant's inputs: controls, still-air wind and gust rates, extras."""


def jsbsim_outputs(x: np.ndarray, u: np.ndarray, params: np.ndarray) -> np.ndarray:
    """``sitl.plant.plant_outputs``'s layout for the JSBSim plant: the kinematic outputs
    (alpha, beta, airspeed, Euler angles, altitude, climb rate) from ``x`` as for our plant,
    forces and air data from the extras in ``u`` (``N_JSBSIM_INPUT`` long); our model's
    coefficients and flap command do not apply (NaN)."""
    if u.shape[0] != N_JSBSIM_INPUT:
        raise ValueError(f"JSBSim plant inputs must have {N_JSBSIM_INPUT} entries, "
                         f"got {u.shape[0]}")
    y = pl.plant_outputs(x, u, params)
    e = u[pl.N_INPUT:]
    y[pl.Y_FX], y[pl.Y_FY], y[pl.Y_FZ] = e[E_AX], e[E_AY], e[E_AZ]
    y[pl.Y_THRUST], y[pl.Y_MACH], y[pl.Y_QBAR] = e[E_THRUST], e[E_MACH], e[E_QBAR]
    y[pl.Y_PS], y[pl.Y_TEMP], y[pl.Y_RHO] = e[E_PS], e[E_TEMP], e[E_RHO]
    y[pl.Y_CX:pl.Y_LEF_CMD + 1] = math.nan
    y[pl.Y_AERO_OOR] = 0.0
    return y


def jsbsim_values(x: np.ndarray, u: np.ndarray, params: np.ndarray) -> np.ndarray:
    """``sitl.sensors.frame_values`` of the JSBSim plant: what our plant publishes, with
    JSBSim's specific force, thrust and air data (the accelerometer and the air-data
    sensors read JSBSim's aircraft and atmosphere)."""
    v = frame_values(x, u, params)
    e = u[pl.N_INPUT:]
    v[V_AX], v[V_AY], v[V_AZ] = e[E_AX], e[E_AY], e[E_AZ]
    v[V_PS], v[V_QBAR], v[V_TEMP] = e[E_PS], e[E_QBAR], e[E_TEMP]
    v[V_THRUST], v[V_MACH], v[V_OOR] = e[E_THRUST], e[E_MACH], 0.0
    return v


class JsbsimEnvironment:
    """JSBSim's F-16 trimmed at a condition, driven through the env-like interface, in the
    sky, sensors, faults and model error of ``environment`` (module docstring)."""

    def __init__(self, target: TrimTarget, params: np.ndarray,
                 config: JsbsimConfig | None = None, environment: Environment | None = None,
                 control_period_s: float = CONTROL_PERIOD_S) -> None:
        env = environment or Environment()
        config = config or JsbsimConfig()
        if env.uncertainty != Uncertainty():
            config = replace(config, error=aircraft_error(env.uncertainty))
        self.params = params
        """Our plant's parameters: the kinematic outputs' arithmetic only."""
        self.plant = JsbsimPlant(config)
        self.trim: TrimResult = trim_jsbsim(target, self.plant, params)
        span_m = float(self.plant.fdm["metrics/bw-ft"]) * FT_TO_M
        self.air = PlantEnvironment(env, params, config.dt_s, control_period_s, span_m)
        """The sky, the sensor channel and the fault schedule: ``sitl.environment``'s own
        code, shared with our plant; JSBSim flies the air it draws."""
        self._faulted = bool(env.disturbances.actuator_faults)
        self._stepwise = self.air.sky is not None or self._faulted
        """Step by step (the air and faults change per step), else a period at a time."""
        self._x = np.array(self.trim.state, dtype=float)
        self._extras = self.plant.extras()
        self._started = False

    @property
    def active(self) -> bool:
        return True

    @property
    def sky(self) -> Any:
        """The sky drawn per step (``sitl.sky.Sky``), None in still air: the live ``SIM_*``
        parameters (``sitl.simparams``) start from its wind and turbulence."""
        return self.air.sky

    def set_air(self, wind: SteadyWind, turbulence: TurbulenceConfig | None) -> None:
        """A live change (``sitl.simparams``, ``PlantServer``'s ``live_params``): from the
        next step on JSBSim flies the steady wind ``wind`` and the turbulence ``turbulence``,
        drawn by our plant's own code (``PlantEnvironment.set_air``: the same names,
        ranges, seed and order as on our plant). Still air again: JSBSim's wind and the
        angular gusts are set to zero (a period is then flown in one call again)."""
        self.air.set_air(wind, turbulence)
        self._stepwise = self.air.sky is not None or self._faulted
        if self.air.sky is None:
            self.plant.set_air(np.zeros(3), np.zeros(3))

    @property
    def wind_ned_mps(self) -> np.ndarray:
        """Air-mass velocity at the aircraft over the last step, NED [m/s] (JSBSim's
        wind)."""
        return self.air.wind_ned_mps

    def initial_state(self, x_trim: np.ndarray) -> np.ndarray:
        """The trim (flown in still air) flown in the first step's air, as
        ``PlantEnvironment.initial_state`` gives it: the same air-relative velocity,
        ground velocity + C_bn w; JSBSim restarts there with its wind (once)."""
        self._check(x_trim)
        if self.air.sky is not None and not self._started:
            x = self.air.initial_state(self._x)
            self.plant.start_in_air(x, self.trim.controls, self.air.wind_ned_mps,
                                    self.air.gust_rates_rps)
            self._x = self.plant.state()
            self._extras = self.plant.extras()
        self._started = True
        return self._x.copy()

    def inputs(self, u: np.ndarray) -> np.ndarray:
        """``u`` (4 controls, a stuck-at command in place), the wind and gust rates held
        now, then the extras of the current step."""
        ext = np.zeros(N_JSBSIM_INPUT)
        ext[:pl.N_INPUT] = self.air.inputs(u)
        ext[pl.N_INPUT:] = self._extras
        return ext

    def outputs(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        return jsbsim_outputs(x, self.inputs(u), self.params)

    def advance(self, x: np.ndarray, u: np.ndarray, n_steps: int) -> np.ndarray:
        """``n_steps`` JSBSim steps under controls ``u``; with a sky or faults, one at a time:
        the faults due, the air drawn from the state at the start of the step (our
        plant's order, ``PlantEnvironment.advance``), then JSBSim's step."""
        self._check(x)
        if not np.all(np.isfinite(u[:4])):
            raise ValueError(f"controls have non-finite entries: {u[:4].tolist()}")
        self._started = True
        if not self._stepwise:
            self._x = self.plant.step(u, n_steps)
        else:
            xk = self._x
            for _ in range(n_steps):
                self._apply_faults(self.air.time_s)
                self.air.next_air(xk, u)
                self.plant.set_air(self.air.wind_ned_mps, self.air.gust_rates_rps)
                self.plant.set_controls(self.air.inputs(u))
                self.plant.run(1)
                self.air.stepped()
                xk = self.plant.state()
            self._x = xk
        self._extras = self.plant.extras()
        return self._x.copy()

    def datagram(self, time_usec: int, x: np.ndarray, u: np.ndarray, seq: int, sysid: int,
                 compid: int, session_id: int = 0) -> bytes:
        """The sample through the sensor path of our plant (``PlantEnvironment.publish``):
        JSBSim's values, then the sensor errors, GPS timing and delay."""
        v = jsbsim_values(x, self.inputs(u), self.params)
        return self.air.publish(time_usec, v, seq, sysid, compid, session_id)

    def _apply_faults(self, t_s: float) -> None:
        """``sitl.environment.ActuatorFault`` on the derived FCS: a frozen surface has rate
        limit 0 (as on our plant), a stuck-at position replaces the command, the others
        set the actuator's rate limit, lag or effectiveness input."""
        for f in self.air.due_faults(t_s):
            if f.kind == "stuck" and f.position_deg is None:
                self.plant.set_surface(f.surface, "rate-rps", 0.0)
            elif f.kind == "stuck":
                assert f.position_deg is not None
                self.air.override_command(f.surface, f.position_deg * DEG_TO_RAD)
            elif f.kind == "effectiveness":
                assert f.scale is not None
                k = self.plant.surface_input(f.surface, "effectiveness")
                self.plant.set_surface(f.surface, "effectiveness", k * f.scale)
            elif f.kind == "rate_limit":
                assert f.rate_deg_s is not None
                self.plant.set_surface(f.surface, "rate-rps", f.rate_deg_s * DEG_TO_RAD)
            else:
                assert f.bandwidth_rps is not None
                self.plant.set_surface(f.surface, "lag-rps", f.bandwidth_rps)

    def _check(self, x: np.ndarray) -> None:
        if not np.array_equal(np.asarray(x, dtype=float), self._x):
            raise JsbsimError("the JSBSim plant holds its own state: it can only be advanced "
                              "from the state it returned last")


def aircraft_error(u: Uncertainty) -> AircraftError:
    """``uncertainty:`` as JSBSim's F-16's model error (``sitl.jsbsim.model_error``)."""
    return AircraftError(
        aero=pl.ModelError(cx=u.CX, cy=u.CY, cz=u.CZ, cl=u.Cl, cm=u.Cm, cn=u.Cn,
                           cm_offset=u.Cm_offset, cn_offset=u.Cn_offset,
                           elevator=u.elevator, aileron=u.aileron, rudder=u.rudder,
                           thrust=u.thrust),
        mass=u.mass, inertia=u.inertia, xcg=XCG_REFERENCE if u.xcg is None else u.xcg)


def jsbsim_environment(altitude_m: float, airspeed_mps: float, params: np.ndarray,
                       environment: Environment | None = None,
                       turn_rate_deg_s: float = 0.0, flight_path_deg: float = 0.0) -> Any:
    """The JSBSim plant trimmed at ``altitude_m``, ``airspeed_mps`` (wings level, or in a
    coordinated turn at ``turn_rate_deg_s``; level, or climbing at ``flight_path_deg``), in
    ``environment`` (None: still air, ideal sensors, no model error)."""
    return JsbsimEnvironment(TrimTarget(altitude_m, airspeed_mps, flight_path_deg,
                                        turn_rate_deg_s), params, environment=environment)


def jsbsim_trim(altitude_m: float, airspeed_mps: float,
                environment: Environment | None = None, turn_rate_deg_s: float = 0.0
                ) -> tuple[np.ndarray, TrimResult]:
    """Our plant's default parameters (the kinematic outputs' arithmetic) and JSBSim's trim
    at the condition, of the aircraft with ``environment``'s model error (the same one
    :func:`jsbsim_environment` then starts from: the trim is deterministic). Raises
    ``JsbsimError`` (a ValueError) when it cannot be trimmed."""
    params = pl.build_params()
    return params, jsbsim_environment(altitude_m, airspeed_mps, params, environment,
                                      turn_rate_deg_s).trim
