"""The sky at the aircraft: steady wind + shear + Dryden turbulence + discrete gusts.

``Sky`` is composed from a frozen ``SkyConfig``, seeded, and advanced once per plant step
(``Sky.step``) with the state at the start of the step; what it returns is held over that
RK4 step (zero-order hold, ``sitl.plant.U_WIND_N``...). Turbulence and gusts are defined in
body axes (MIL-F-8785C Sect. 3.7) and rotated into NED with the attitude at the start of the
step, so the plant sees one total air-mass velocity, NED, gusts included. Turbulence
disabled: the Dryden filters are not even constructed (no random numbers are drawn).

The Dryden and 1-cosine models themselves are ``sitl.sky.turbulence`` and
``sitl.sky.gust``, imported only when a run asks for them.
"""

from __future__ import annotations

import importlib
import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from sitl.eom import dcm_nb
from sitl.sky.wind import SteadyWind, wind_ned

TURBULENCE_LEVELS = ("light", "moderate", "severe")
TURBULENCE_MODELS = ("8785c", "1797")


@dataclass(frozen=True)
class TurbulenceConfig:
    """Dryden turbulence: a MIL-spec ``level`` or an explicit ``sigma_mps`` / ``length_m``."""

    level: str | None = None
    """``light`` | ``moderate`` | ``severe`` (MIL-F-8785C Fig. 7 exceedance 1e-2/1e-3/1e-5)."""
    sigma_mps: float | None = None
    """RMS gust velocity of all three axes [m/s] (instead of ``level``)."""
    length_m: float = 533.4
    """Scale length of all three axes with ``sigma_mps`` (1750 ft, the spec's high-altitude
    value) [m]."""
    model: str = "8785c"
    """Form of the spectra: ``8785c`` (MIL-F-8785C) or ``1797`` (MIL-HDBK-1797)."""

    def __post_init__(self) -> None:
        if (self.level is None) == (self.sigma_mps is None):
            raise ValueError("turbulence: give level or sigma_mps, exactly one")
        if self.level is not None and self.level not in TURBULENCE_LEVELS:
            raise ValueError(f"turbulence level must be one of {TURBULENCE_LEVELS}, "
                             f"got {self.level!r}")
        if self.sigma_mps is not None and not (math.isfinite(self.sigma_mps)
                                               and 0.0 <= self.sigma_mps <= 30.0):
            raise ValueError(f"turbulence sigma_mps must be in [0, 30], got {self.sigma_mps}")
        if not (math.isfinite(self.length_m) and 1.0 <= self.length_m <= 10_000.0):
            raise ValueError(f"turbulence length_m must be in [1, 10000], got {self.length_m}")
        if self.model not in TURBULENCE_MODELS:
            raise ValueError(f"turbulence model must be one of {TURBULENCE_MODELS}, "
                             f"got {self.model!r}")


@dataclass(frozen=True)
class GustConfig:
    """One MIL-F-8785C 1-cosine gust (``sitl.sky.gust.DiscreteGust``)."""

    axis: str
    """Body axis of the gust velocity: ``u``, ``v`` or ``w``."""
    amplitude_mps: float
    """Peak gust velocity [m/s]."""
    length_m: float
    """Gust length (distance flown from start to end) [m]."""
    start_s: float
    """Simulation time the aircraft enters the gust [s]."""


@dataclass(frozen=True)
class SkyConfig:
    """Everything that defines the air the plant flies in; the default is still air."""

    wind: SteadyWind = field(default_factory=SteadyWind)
    turbulence: TurbulenceConfig | None = None
    gusts: tuple[GustConfig, ...] = ()

    @property
    def still(self) -> bool:
        """True when the air is at rest everywhere and always (nothing to compute)."""
        return self.wind.calm and self.turbulence is None and not self.gusts


def _sky_module(name: str) -> Any:
    return importlib.import_module(f"sitl.sky.{name}")


class Sky:
    """The air-mass velocity at the aircraft, advanced once per plant step.

    ``seed`` seeds the turbulence (an integer, e.g. from ``SeedSequence.spawn``). Compiled
    twin for the offline loop: ``gcs_tools.flight.kernel_env.sky_step``."""

    def __init__(self, config: SkyConfig, dt_s: float, span_m: float, seed: int) -> None:
        self.config = config
        self.dt_s = dt_s
        self.time_s = 0.0
        """Simulation time of the next step [s]."""
        self._turbulence: Any = None
        t = config.turbulence
        if t is not None:
            mod = _sky_module("turbulence")
            intensity = None
            if t.sigma_mps is not None:
                s, L = t.sigma_mps, t.length_m
                intensity = mod.TurbulenceIntensity(s, s, s, L, L, L)
            self._turbulence = mod.DrydenTurbulence(dt_s, span_m, seed, intensity=intensity,
                                                    level=t.level, model=t.model)
        self._gusts: list[Any] = []
        if config.gusts:
            gust_mod = _sky_module("gust")
            self._gusts = [gust_mod.DiscreteGust(g.axis, g.amplitude_mps, g.length_m,
                                                 g.start_s) for g in config.gusts]
        self._gust_distance_m = [0.0] * len(self._gusts)
        self.wind_ned_mps = np.zeros(3)
        """Total air-mass velocity at the aircraft of the last step, NED [m/s]."""
        self.gust_rates_rps = np.zeros(3)
        """Angular gust rates p_g, q_g, r_g of the last step, body [rad/s]."""

    def step(self, altitude_m: float, airspeed_mps: float, quat_nb: np.ndarray
             ) -> tuple[np.ndarray, np.ndarray]:
        """Advance one plant step from the aircraft's altitude [m], true airspeed [m/s] and
        attitude (body -> NED); the (wind NED [m/s], gust rates body [rad/s]) to hold over
        it."""
        wind = wind_ned(self.config.wind, altitude_m)
        gust_b = np.zeros(3)
        rates = np.zeros(3)
        if self._turbulence is not None:
            uvw, pqr = self._turbulence.step(airspeed_mps, altitude_m)
            gust_b = gust_b + np.asarray(uvw, dtype=float)
            rates = np.asarray(pqr, dtype=float).copy()
        for i, g in enumerate(self._gusts):
            if self.time_s >= g.start_s:
                gust_b["uvw".index(g.axis)] += g.velocity_mps(self._gust_distance_m[i])
                self._gust_distance_m[i] += airspeed_mps * self.dt_s
        if self._turbulence is not None or self._gusts:
            q = np.asarray(quat_nb, dtype=float)
            c = np.array(dcm_nb(*(q / np.linalg.norm(q)))).reshape(3, 3)
            wind = wind + c @ gust_b
        self.time_s += self.dt_s
        self.wind_ned_mps, self.gust_rates_rps = wind, rates
        return wind, rates
