"""Mass, inertia and geometry of the F-16 (nlplant / Stevens & Lewis values, in SI).

Source: ``sitl/data/f16_constants_actuators.json`` (nlplant.c constants: m = 636.94 slug,
Jx 9496, Jy 55814, Jz 63100, Jxz 982 slug ft^2, S 300 ft^2, b 30 ft, c_bar 11.32 ft; S&L
he = 160 slug ft^2/s), converted here with the exact foot and slug.
"""

from __future__ import annotations

from dataclasses import dataclass

from sitl.units import FT_TO_M, SLUG_FT2_TO_KG_M2, SLUG_TO_KG


@dataclass(frozen=True)
class MassProperties:
    """Rigid-body properties; moments about the CG, body axes."""

    mass_kg: float = 636.94 * SLUG_TO_KG
    """Aircraft mass [kg]."""
    jx_kg_m2: float = 9496.0 * SLUG_FT2_TO_KG_M2
    """Roll moment of inertia [kg m^2]."""
    jy_kg_m2: float = 55814.0 * SLUG_FT2_TO_KG_M2
    """Pitch moment of inertia [kg m^2]."""
    jz_kg_m2: float = 63100.0 * SLUG_FT2_TO_KG_M2
    """Yaw moment of inertia [kg m^2]."""
    jxz_kg_m2: float = 982.0 * SLUG_FT2_TO_KG_M2
    """Product of inertia (S&L sign: J = [[Jx,0,-Jxz],[0,Jy,0],[-Jxz,0,Jz]]) [kg m^2]."""
    x_cg: float = 0.35
    """Centre of gravity position, fraction of c_bar (the paper's 0.35) [-]."""
    engine_momentum_kg_m2_s: float = 160.0 * SLUG_FT2_TO_KG_M2
    """Engine rotor angular momentum along body x (S&L he = 160 slug ft^2/s) [kg m^2/s]."""


@dataclass(frozen=True)
class Geometry:
    """Reference geometry of the aerodynamic coefficients."""

    wing_area_m2: float = 300.0 * FT_TO_M**2
    """Reference wing area S [m^2]."""
    span_m: float = 30.0 * FT_TO_M
    """Wing span b [m]."""
    chord_m: float = 11.32 * FT_TO_M
    """Mean aerodynamic chord c_bar [m]."""
    x_cg_ref: float = 0.35
    """CG position the tables refer to, fraction of c_bar [-]."""
