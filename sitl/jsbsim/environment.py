"""JSBSim's F-16 as the env-like object the server and the offline loop drive.

``JsbsimEnvironment`` has ``sitl.environment.PlantEnvironment``'s interface (``active``,
``params``, ``initial_state``, ``inputs``, ``advance``, ``datagram``, ``wind_ned_mps``), so
the lockstep server (``sitl.server.PlantServer``'s ``environment``) and the offline loop
(``gcs_tools.flight.simulate``'s Python path) fly it without knowing which plant it is.

The state ``x`` they hold is a mirror: JSBSim keeps its own state, and :meth:`advance`
refuses an ``x`` that is not the one it returned last (a JSBSim plant cannot be set to an
arbitrary state in mid-flight). The inputs are ``sitl.plant.N_INPUT`` long (controls, then
a still air mass) followed by ``sitl.jsbsim.plant``'s extras, so that
:func:`jsbsim_outputs` and :func:`jsbsim_values` give JSBSim's forces and air data from a
logged (x, inputs) row as well as live.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from sitl import plant as pl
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
    datagram_from_values,
    frame_values,
)
from sitl.trim import TrimResult, TrimTarget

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
    """JSBSim's F-16 trimmed at a condition, driven through the env-like interface."""

    def __init__(self, target: TrimTarget, params: np.ndarray,
                 config: JsbsimConfig | None = None) -> None:
        self.params = params
        """Our plant's parameters: the kinematic outputs' arithmetic only."""
        self.plant = JsbsimPlant(config)
        self.trim: TrimResult = trim_jsbsim(target, self.plant, params)
        self._x = np.array(self.trim.state, dtype=float)
        self._extras = self.plant.extras()

    @property
    def active(self) -> bool:
        return True

    @property
    def wind_ned_mps(self) -> np.ndarray:
        """Still air (JSBSim's winds are not driven yet) [m/s]."""
        return np.zeros(3)

    def initial_state(self, x_trim: np.ndarray) -> np.ndarray:
        self._check(x_trim)
        return self._x.copy()

    def inputs(self, u: np.ndarray) -> np.ndarray:
        """``u`` (4 controls), still air, then the extras of the current step."""
        ext = np.zeros(N_JSBSIM_INPUT)
        ext[:4] = u[:4]
        ext[pl.N_INPUT:] = self._extras
        return ext

    def outputs(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        return jsbsim_outputs(x, self.inputs(u), self.params)

    def advance(self, x: np.ndarray, u: np.ndarray, n_steps: int) -> np.ndarray:
        self._check(x)
        if not np.all(np.isfinite(u[:4])):
            raise ValueError(f"controls have non-finite entries: {u[:4].tolist()}")
        self._x = self.plant.step(u, n_steps)
        self._extras = self.plant.extras()
        return self._x.copy()

    def datagram(self, time_usec: int, x: np.ndarray, u: np.ndarray, seq: int, sysid: int,
                 compid: int, session_id: int = 0) -> bytes:
        v = jsbsim_values(x, self.inputs(u), self.params)
        return datagram_from_values(time_usec, v, seq, sysid, compid, session_id)

    def _check(self, x: np.ndarray) -> None:
        if not np.array_equal(np.asarray(x, dtype=float), self._x):
            raise JsbsimError("the JSBSim plant holds its own state: it can only be advanced "
                              "from the state it returned last")


def jsbsim_environment(altitude_m: float, airspeed_mps: float, params: np.ndarray) -> Any:
    """The JSBSim plant trimmed wings level at ``altitude_m``, ``airspeed_mps``."""
    return JsbsimEnvironment(TrimTarget(altitude_m, airspeed_mps), params)


def jsbsim_trim(altitude_m: float, airspeed_mps: float) -> tuple[np.ndarray, TrimResult]:
    """Our plant's default parameters (the kinematic outputs' arithmetic) and JSBSim's trim
    at the condition (the same one :func:`jsbsim_environment` then starts from: the trim is
    deterministic). Raises ``JsbsimError`` (a ValueError) when it cannot be trimmed."""
    params = pl.build_params()
    return params, jsbsim_environment(altitude_m, airspeed_mps, params).trim
