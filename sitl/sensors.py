"""What the plant publishes each sample: ``PlantFrame`` from the state (ideal sensors).

The sensors are ideal (no noise, bias or lag): the point of the SITL is the control law
against the true plant. The accelerometer reads the specific force (aerodynamic + thrust
over mass, body axes); pressure altitude is the geometric altitude (the plant's atmosphere is
the standard one).
"""

from __future__ import annotations

import numpy as np

from sitl.link import PlantFrame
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


def plant_frame(time_usec: int, x: np.ndarray, u: np.ndarray, params: np.ndarray) -> PlantFrame:
    """The sample at simulation time ``time_usec`` of state ``x`` under applied controls ``u``."""
    y = plant_outputs(x, u, params)
    return PlantFrame(
        time_usec=int(time_usec),
        pos_n_m=x[0:3].copy(),
        vel_b_mps=x[3:6].copy(),
        quat_nb=x[6:10] / np.linalg.norm(x[6:10]),
        omega_b_rps=x[10:13].copy(),
        specific_force_b_mps2=np.array([y[Y_FX], y[Y_FY], y[Y_FZ]]),
        alpha_rad=float(y[Y_ALPHA]),
        beta_rad=float(y[Y_BETA]),
        airspeed_mps=float(y[Y_VT]),
        static_pressure_pa=float(y[Y_PS]),
        diff_pressure_pa=float(y[Y_QBAR]),
        temperature_K=float(y[Y_TEMP]),
        pressure_alt_m=float(-x[2]),
        elevator_rad=float(x[14]),
        aileron_rad=float(x[15]),
        rudder_rad=float(x[16]),
        lef_rad=float(x[17]),
        throttle=float(min(max(u[0], 0.0), 1.0)),
        power_pct=float(x[13]),
        thrust_n=float(y[Y_THRUST]),
        mach=float(y[Y_MACH]),
        qbar_pa=float(y[Y_QBAR]),
        aero_out_of_range=bool(y[Y_AERO_OOR] > 0.0),
    )
