"""Named plant state and controls, and the one flat packing used at the integrator boundary.

The integrator and the compiled model see a flat ``float64`` vector; everything else uses the
dataclasses below. Frames: ``_n`` north-east-down (flat earth), ``_b`` body (x nose, y right
wing, z down). ``quat_nb`` = [q0, q1, q2, q3] (scalar first) rotates body vectors into NED.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

# Flat state layout (indices into the float64 state vector).
POS_N = slice(0, 3)  # north, east, down [m]
VEL_B = slice(3, 6)  # u, v, w [m/s], body
QUAT_NB = slice(6, 10)  # q0..q3 [-], body -> NED
OMEGA_B = slice(10, 13)  # p, q, r [rad/s], body
I_POWER = 13  # engine power level [percent, 0..100]
I_ELEVATOR = 14  # elevator position [rad], + trailing edge down
I_AILERON = 15  # aileron position [rad], + right aileron down
I_RUDDER = 16  # rudder position [rad], + decreases r
I_LEF = 17  # leading-edge flap position [rad], 0..25 deg
I_LEF_LAG = 18  # state of the LEF law's lead-lag filter on alpha [rad]
N_STATE = 19

# Flat control layout.
U_THROTTLE = 0  # throttle lever [0..1]
U_ELEVATOR = 1  # elevator command [rad]
U_AILERON = 2  # aileron command [rad]
U_RUDDER = 3  # rudder command [rad]
N_CONTROL = 4


@dataclass(frozen=True)
class PlantState:
    """Full plant state, SI units."""

    pos_n_m: np.ndarray = field(default_factory=lambda: np.zeros(3))
    """Position north, east, down [m] relative to the origin on the ground (0 m MSL)."""
    vel_b_mps: np.ndarray = field(default_factory=lambda: np.array([150.0, 0.0, 0.0]))
    """Velocity of the CG relative to the air (no wind), body axes [m/s]."""
    quat_nb: np.ndarray = field(default_factory=lambda: np.array([1.0, 0.0, 0.0, 0.0]))
    """Attitude quaternion, body -> NED, scalar first [-]."""
    omega_b_rps: np.ndarray = field(default_factory=lambda: np.zeros(3))
    """Body angular rates p, q, r [rad/s]."""
    power_pct: float = 50.0
    """Engine power level [percent]: 0..50 idle to military, 50..100 military to maximum."""
    elevator_rad: float = 0.0
    """Elevator position [rad]."""
    aileron_rad: float = 0.0
    """Aileron position [rad]."""
    rudder_rad: float = 0.0
    """Rudder position [rad]."""
    lef_rad: float = 0.0
    """Leading-edge flap position [rad]."""
    lef_lag_rad: float = 0.0
    """Lead-lag filter state of the LEF law (7.25/(s+7.25) applied to alpha) [rad]."""

    def pack(self) -> np.ndarray:
        x = np.empty(N_STATE)
        x[POS_N] = self.pos_n_m
        x[VEL_B] = self.vel_b_mps
        x[QUAT_NB] = self.quat_nb
        x[OMEGA_B] = self.omega_b_rps
        x[I_POWER] = self.power_pct
        x[I_ELEVATOR] = self.elevator_rad
        x[I_AILERON] = self.aileron_rad
        x[I_RUDDER] = self.rudder_rad
        x[I_LEF] = self.lef_rad
        x[I_LEF_LAG] = self.lef_lag_rad
        return x

    @staticmethod
    def unpack(x: np.ndarray) -> PlantState:
        x = np.asarray(x, dtype=float)
        if x.shape != (N_STATE,):
            raise ValueError(f"plant state must have shape ({N_STATE},), got {x.shape}")
        return PlantState(
            pos_n_m=x[POS_N].copy(),
            vel_b_mps=x[VEL_B].copy(),
            quat_nb=x[QUAT_NB].copy(),
            omega_b_rps=x[OMEGA_B].copy(),
            power_pct=float(x[I_POWER]),
            elevator_rad=float(x[I_ELEVATOR]),
            aileron_rad=float(x[I_AILERON]),
            rudder_rad=float(x[I_RUDDER]),
            lef_rad=float(x[I_LEF]),
            lef_lag_rad=float(x[I_LEF_LAG]),
        )


@dataclass(frozen=True)
class Controls:
    """Pilot/autopilot inputs to the plant (actuator commands), SI units."""

    throttle: float = 0.5
    """Throttle lever [0..1]."""
    elevator_rad: float = 0.0
    """Elevator command [rad]."""
    aileron_rad: float = 0.0
    """Aileron command [rad]."""
    rudder_rad: float = 0.0
    """Rudder command [rad]."""

    def pack(self) -> np.ndarray:
        return np.array([self.throttle, self.elevator_rad, self.aileron_rad, self.rudder_rad])

    @staticmethod
    def unpack(u: np.ndarray) -> Controls:
        u = np.asarray(u, dtype=float)
        if u.shape != (N_CONTROL,):
            raise ValueError(f"controls must have shape ({N_CONTROL},), got {u.shape}")
        return Controls(float(u[0]), float(u[1]), float(u[2]), float(u[3]))
