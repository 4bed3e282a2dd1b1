"""Surface actuators and the leading-edge flap law, as integrated states.

Surfaces (Russell 2003, F16Manual Sect. 2.4; F16_Actuator_Library.mdl): first-order lag
K = 20.2 1/s, ``rate = clip(K (clip(cmd, min, max) - pos), -rate_max, rate_max)``.
Leading-edge flap (F16Block.mdl): ``1.38 (2s + 7.25)/(s + 7.25) alpha_deg - 9.05 qbar/ps
+ 1.45`` [deg], then its own actuator (0..25 deg, 25 deg/s, tau 0.136 s). The lead-lag is
``2 alpha - x`` with ``x_dot = 7.25 (alpha - x)``, since (2s+7.25)/(s+7.25) = 2 - 7.25/(s+7.25).
"""

from __future__ import annotations

from dataclasses import dataclass

from autopilot.protocol import jit as nb
from sitl.units import DEG_TO_RAD, RAD_TO_DEG

LEF_LAG_POLE_RPS = 7.25


@dataclass(frozen=True)
class ActuatorLimits:
    """Position and rate limits and bandwidths of the control surfaces."""

    elevator_max_deg: float = 25.0
    """Elevator position limit, symmetric [deg]."""
    elevator_rate_deg_s: float = 60.0
    """Elevator rate limit [deg/s]."""
    aileron_max_deg: float = 21.5
    """Aileron position limit, symmetric [deg]."""
    aileron_rate_deg_s: float = 80.0
    """Aileron rate limit [deg/s]."""
    rudder_max_deg: float = 30.0
    """Rudder position limit, symmetric [deg]."""
    rudder_rate_deg_s: float = 120.0
    """Rudder rate limit [deg/s]."""
    surface_bandwidth_rps: float = 20.2
    """First-order lag gain K of the three surfaces [1/s]."""
    lef_max_deg: float = 25.0
    """Leading-edge flap upper limit (lower is 0) [deg]."""
    lef_rate_deg_s: float = 25.0
    """Leading-edge flap rate limit [deg/s]."""
    lef_bandwidth_rps: float = 1.0 / 0.136
    """Leading-edge flap actuator lag gain [1/s]."""


@nb.njit(cache=True, inline="always")
def surface_rate(command, position, lo, hi, rate_max, gain):
    """Actuator rate [unit/s]: first-order lag to the position-limited command, rate-limited."""
    c = min(max(command, lo), hi)
    rate = gain * (c - position)
    return min(max(rate, -rate_max), rate_max)


@nb.njit(cache=True, inline="always")
def lef_command_deg(alpha_rad, lag_rad, qbar_over_ps):
    """Leading-edge flap command [deg] from alpha, the lead-lag state and qbar/ps."""
    lead_deg = (2.0 * alpha_rad - lag_rad) * RAD_TO_DEG
    return 1.38 * lead_deg - 9.05 * qbar_over_ps + 1.45


def lef_steady_state_rad(alpha_rad: float, qbar_over_ps: float, lef_max_deg: float = 25.0) -> float:
    """The flap position the law settles to at constant alpha and qbar/ps [rad]."""
    deg = 1.38 * alpha_rad * RAD_TO_DEG - 9.05 * qbar_over_ps + 1.45
    return min(max(deg, 0.0), lef_max_deg) * DEG_TO_RAD
