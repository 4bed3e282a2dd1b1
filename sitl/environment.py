"""The plant's environment: the ``disturbances:`` and ``uncertainty:`` sections, and their run.

Two frozen, validated pydantic models (errors name the field path, e.g.
``disturbances.wind.speed_mps: Input should be greater than or equal to 0``), embeddable
in a scenario file as they are in ``f16-sitl serve --environment FILE.yaml``:

``disturbances:``
    ``seed`` (one per run: ``SeedSequence(seed).spawn`` gives the turbulence and the
    sensors their own streams), ``wind: {speed_mps, from_deg, vertical_mps, shear}``,
    ``turbulence: {level | sigma_mps, length_m, model}``, ``gusts: [{axis, amplitude_mps,
    length_m, start_s}]``, ``sensors: none | realistic | {gyro: {noise, bias, bias_walk},
    ..., gps: {rate_hz, latency_s}}`` (``realistic``: 5 Hz fixes 0.11 s old, position and
    ground velocity held between them), ``delay_s`` (a whole number of control periods),
    ``actuator_faults: [{surface, kind, start_s, ...}]``.
``uncertainty:``
    plant-only factors ``CX CY CZ Cl Cm Cn`` (on the coefficient totals), ``elevator
    aileron rudder`` (surface effectiveness: the deflection the tables see), ``thrust``,
    ``mass``, ``inertia`` (all four moments), offsets ``Cm_offset Cn_offset``, and ``xcg``
    (the plant's true CG, fraction of c_bar, when it differs from the aircraft's).

Everything is off by default: ``Environment()`` leaves the plant, the wire and every
trajectory as they are (``PlantEnvironment.active`` is False and nothing is computed).

``PlantEnvironment`` runs it next to a plant: per RK4 step it advances the ``Sky`` and the
actuator faults and holds the wind over the step (``sitl.plant.N_INPUT`` inputs); per
published sample it corrupts and delays the sensors (``sitl.sensors.SensorChannel``).
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path
from typing import Any, Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, ValidationError, model_validator

from sitl import plant as pl
from sitl.eom import dcm_nb
from sitl.sensors import (
    REALISTIC_SENSORS,
    GpsTiming,
    SensorChannel,
    SensorError,
    SensorErrors,
    datagram_from_values,
    frame_values,
    whole_periods,
)
from sitl.sky.sky import GustConfig, Sky, SkyConfig, TurbulenceConfig
from sitl.sky.wind import SteadyWind
from sitl.units import DEG_TO_RAD

__all__ = ["ActuatorFault", "Disturbances", "Environment", "EnvironmentConfigError",
           "PlantEnvironment", "Uncertainty", "load_environment", "parse_environment"]

_STRICT = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)


class EnvironmentConfigError(ValueError):
    """An environment that cannot be flown; the message names the field path."""


class WindSpec(BaseModel):
    model_config = _STRICT
    speed_mps: float = Field(default=0.0, ge=0.0, le=100.0)
    """Horizontal wind speed (at the reference height when sheared) [m/s]."""
    from_deg: float = Field(default=0.0, ge=-360.0, le=360.0)
    """Direction the wind blows from, clockwise from north [deg]."""
    vertical_mps: float = Field(default=0.0, ge=-30.0, le=30.0)
    """Vertical air velocity, positive up [m/s]."""
    shear: Literal["none", "power", "log"] = "none"
    """Altitude profile of the horizontal speed (``sitl.sky.wind``)."""
    reference_height_m: float = Field(default=6.096, gt=0.0, le=1000.0)
    """Height of ``speed_mps`` with a shear [m] (20 ft)."""
    exponent: float = Field(default=1.0 / 7.0, gt=0.0, le=1.0)
    """Power-law exponent [-]."""
    roughness_m: float = Field(default=0.6096, gt=0.0, le=10.0)
    """Log-profile roughness length z0 [m] (2 ft)."""


class TurbulenceSpec(BaseModel):
    model_config = _STRICT
    level: Literal["light", "moderate", "severe"] | None = None
    """MIL-F-8785C intensity by probability of exceedance 1e-2 / 1e-3 / 1e-5."""
    sigma_mps: float | None = Field(default=None, ge=0.0, le=30.0)
    """RMS gust velocity, all axes, instead of ``level`` [m/s]."""
    length_m: float = Field(default=533.4, ge=1.0, le=10_000.0)
    """Scale length with ``sigma_mps`` [m] (1750 ft)."""
    model: Literal["8785c", "1797"] = "8785c"
    """Spectral form: MIL-F-8785C or MIL-HDBK-1797."""

    @model_validator(mode="after")
    def _one(self) -> TurbulenceSpec:
        if (self.level is None) == (self.sigma_mps is None):
            raise ValueError("give level or sigma_mps, exactly one")
        return self


class GustSpec(BaseModel):
    model_config = _STRICT
    axis: Literal["u", "v", "w"]
    """Body axis of the 1-cosine gust."""
    amplitude_mps: float = Field(ge=-50.0, le=50.0)
    """Peak gust velocity [m/s]."""
    length_m: float = Field(gt=0.0, le=10_000.0)
    """Gust length [m]."""
    start_s: float = Field(ge=0.0)
    """Simulation time the aircraft enters the gust [s]."""


class SensorErrorSpec(BaseModel):
    model_config = _STRICT
    noise: float = Field(default=0.0, ge=0.0)
    """White noise, 1 sigma per sample [the sensor's SI unit]."""
    bias: float = 0.0
    """Constant bias [unit]."""
    bias_walk: float = Field(default=0.0, ge=0.0)
    """Bias random walk [unit/sqrt(s)]."""


class GpsSpec(BaseModel):
    model_config = _STRICT
    rate_hz: float = Field(default=0.0, ge=0.0, le=100.0)
    """Fix rate of the satellite-navigation position and ground velocity [Hz]; 0: every
    sample. Its period is a whole number of control periods."""
    latency_s: float = Field(default=0.0, ge=0.0, le=2.0)
    """Age of a fix when it is published [s], a whole number of control periods."""


class SensorsSpec(BaseModel):
    """Errors per sensor (SI: rad/s, m/s^2, Pa, Pa, K, rad, rad, m, m/s, rad) and the GPS
    timing of position and ground velocity (``gps: {rate_hz, latency_s}``)."""

    model_config = _STRICT
    gyro: SensorErrorSpec = SensorErrorSpec()
    accel: SensorErrorSpec = SensorErrorSpec()
    static_pressure: SensorErrorSpec = SensorErrorSpec()
    diff_pressure: SensorErrorSpec = SensorErrorSpec()
    temperature: SensorErrorSpec = SensorErrorSpec()
    alpha: SensorErrorSpec = SensorErrorSpec()
    beta: SensorErrorSpec = SensorErrorSpec()
    position: SensorErrorSpec = SensorErrorSpec()
    velocity: SensorErrorSpec = SensorErrorSpec()
    attitude: SensorErrorSpec = SensorErrorSpec()
    gps: GpsSpec = GpsSpec()

    def errors(self) -> SensorErrors:
        return SensorErrors(gps=GpsTiming(**self.gps.model_dump()),
                            **{name: SensorError(**getattr(self, name).model_dump())
                               for name in type(self).model_fields if name != "gps"})


SURFACES = ("elevator", "aileron", "rudder")
_SURFACE_C = {"elevator": (pl.C_EL_RATE, pl.C_EL_K, pl.C_EL_EFF),
              "aileron": (pl.C_AIL_RATE, pl.C_AIL_K, pl.C_AIL_EFF),
              "rudder": (pl.C_RUD_RATE, pl.C_RUD_K, pl.C_RUD_EFF)}
"""Rate limit, lag gain and effectiveness constants of each surface in the plant params."""


class ActuatorFault(BaseModel):
    """A surface fault from ``start_s`` on (one kind per entry).

    ``stuck``: without ``position_deg`` the surface freezes where it is (rate limit 0); with
    it, the command is replaced by that position (a runaway/hard-over: the surface travels
    there with its own dynamics and stays). ``effectiveness``: ``scale`` on the deflection
    the tables see (loss of effectiveness). ``rate_limit``: a new rate limit
    ``rate_deg_s``. ``bandwidth``: a new first-order lag gain ``bandwidth_rps``.
    """

    model_config = _STRICT
    surface: Literal["elevator", "aileron", "rudder"]
    kind: Literal["stuck", "effectiveness", "rate_limit", "bandwidth"]
    start_s: float = Field(default=0.0, ge=0.0)
    """Simulation time the fault appears [s]."""
    position_deg: float | None = Field(default=None, ge=-30.0, le=30.0)
    scale: float | None = Field(default=None, ge=0.0, le=1.0)
    rate_deg_s: float | None = Field(default=None, ge=0.0, le=1000.0)
    bandwidth_rps: float | None = Field(default=None, gt=0.0, le=1000.0)

    @model_validator(mode="after")
    def _fields_of_kind(self) -> ActuatorFault:
        needs = {"stuck": None, "effectiveness": "scale", "rate_limit": "rate_deg_s",
                 "bandwidth": "bandwidth_rps"}[self.kind]
        for name in ("position_deg", "scale", "rate_deg_s", "bandwidth_rps"):
            given = getattr(self, name) is not None
            allowed = name == needs or (self.kind == "stuck" and name == "position_deg")
            if given and not allowed:
                raise ValueError(f"{name} does not apply to a {self.kind} fault")
        if needs is not None and getattr(self, needs) is None:
            raise ValueError(f"a {self.kind} fault needs {needs}")
        return self


class Disturbances(BaseModel):
    """Weather, sensors and faults (see the module docstring); the default is none."""

    model_config = _STRICT
    seed: int = Field(default=0, ge=0, le=2**63 - 1)
    wind: WindSpec = WindSpec()
    turbulence: TurbulenceSpec | None = None
    gusts: tuple[GustSpec, ...] = ()
    sensors: Literal["none", "realistic"] | SensorsSpec = "none"
    delay_s: float = Field(default=0.0, ge=0.0, le=1.0)
    """Transport delay of the whole sensor frame [s], a whole number of control periods."""
    actuator_faults: tuple[ActuatorFault, ...] = ()

    def sky_config(self) -> SkyConfig:
        w = self.wind
        t = self.turbulence
        return SkyConfig(
            wind=SteadyWind(w.speed_mps, w.from_deg, w.vertical_mps, w.shear,
                            w.reference_height_m, w.exponent, w.roughness_m),
            turbulence=None if t is None else TurbulenceConfig(t.level, t.sigma_mps,
                                                               t.length_m, t.model),
            gusts=tuple(GustConfig(g.axis, g.amplitude_mps, g.length_m, g.start_s)
                        for g in self.gusts))

    def sensor_errors(self) -> SensorErrors:
        if self.sensors == "none":
            return SensorErrors()
        if self.sensors == "realistic":
            return REALISTIC_SENSORS
        assert isinstance(self.sensors, SensorsSpec)
        return self.sensors.errors()


_FACTOR = Field(default=1.0, ge=0.2, le=5.0)
_SURFACE = Field(default=1.0, gt=0.0, le=2.0)


class Uncertainty(BaseModel):
    """Plant-only model error; the on-board model stays nominal. Default: none."""

    model_config = _STRICT
    CX: float = _FACTOR
    CY: float = _FACTOR
    CZ: float = _FACTOR
    Cl: float = _FACTOR
    Cm: float = _FACTOR
    Cn: float = _FACTOR
    elevator: float = _SURFACE
    aileron: float = _SURFACE
    rudder: float = _SURFACE
    thrust: float = Field(default=1.0, ge=0.2, le=2.0)
    mass: float = Field(default=1.0, ge=0.5, le=2.0)
    inertia: float = Field(default=1.0, ge=0.5, le=2.0)
    xcg: float | None = Field(default=None, ge=0.2, le=0.5)
    """The plant's true CG [fraction of c_bar]; None: the aircraft's."""
    Cm_offset: float = Field(default=0.0, ge=-0.1, le=0.1)
    Cn_offset: float = Field(default=0.0, ge=-0.05, le=0.05)

    def plant_config(self, base: pl.PlantConfig) -> pl.PlantConfig:
        """``base`` with this model error (``base`` itself when there is none)."""
        if self == Uncertainty():
            return base
        m = base.mass
        k = self.inertia
        mass = replace(m, mass_kg=m.mass_kg * self.mass, jx_kg_m2=m.jx_kg_m2 * k,
                       jy_kg_m2=m.jy_kg_m2 * k, jz_kg_m2=m.jz_kg_m2 * k,
                       jxz_kg_m2=m.jxz_kg_m2 * k,
                       x_cg=m.x_cg if self.xcg is None else self.xcg)
        err = pl.ModelError(cx=self.CX, cy=self.CY, cz=self.CZ, cl=self.Cl, cm=self.Cm,
                            cn=self.Cn, cm_offset=self.Cm_offset, cn_offset=self.Cn_offset,
                            elevator=self.elevator, aileron=self.aileron,
                            rudder=self.rudder, thrust=self.thrust)
        return replace(base, mass=mass, model_error=err)


class Environment(BaseModel):
    """The two sections of an environment file (or of a scenario)."""

    model_config = _STRICT
    disturbances: Disturbances = Disturbances()
    uncertainty: Uncertainty = Uncertainty()


def _loc(loc: tuple[int | str, ...]) -> str:
    out = ""
    for part in loc:
        out += f"[{part}]" if isinstance(part, int) else (f".{part}" if out else str(part))
    return out


def parse_environment(data: Any, source: str = "environment") -> Environment:
    """Validate a parsed document; :class:`EnvironmentConfigError` naming each bad field."""
    if data is None:
        data = {}
    if not isinstance(data, dict):
        raise EnvironmentConfigError(f"{source}: the document must be a mapping, got "
                               f"{type(data).__name__}")
    try:
        return Environment.model_validate(data)
    except ValidationError as e:
        lines = []
        for err in e.errors(include_url=False):
            where = _loc(tuple(err["loc"]))
            msg = err["msg"].removeprefix("Value error, ")
            lines.append(f"{source}: {where}: {msg}" if where else f"{source}: {msg}")
        raise EnvironmentConfigError("\n".join(lines)) from None


def load_environment(path: str | Path) -> Environment:
    """Read and validate a YAML environment file (other top-level keys are ignored, so a
    scenario file can be given too)."""
    import yaml

    p = Path(path)
    try:
        data = yaml.safe_load(p.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, yaml.YAMLError) as e:
        raise EnvironmentConfigError(f"{p}: cannot read: {e}") from None
    if isinstance(data, dict):
        data = {k: v for k, v in data.items() if k in ("disturbances", "uncertainty")}
    return parse_environment(data, str(p))


class PlantEnvironment:
    """An ``Environment`` running next to one plant (see the module docstring).

    ``params`` is the plant's ``build_params`` (with the uncertainty already in it, see
    ``Uncertainty.plant_config``); faults modify a private copy, :attr:`params`.

    This class is the reference: the offline compiled loop flies the same steps on a flat
    buffer (``gcs_tools.flight.kernel_env``, reading and writing this object's private state
    when a row goes back to the Python loop); tests/test_compiled_environment.py holds the
    two equal bit for bit, so a change here needs its twin there.
    """

    def __init__(self, env: Environment, params: np.ndarray, plant_dt_s: float,
                 control_period_s: float, span_m: float) -> None:
        d = env.disturbances
        self.params = params
        self._caller_params = params
        self._dt = plant_dt_s
        self._steps = 0
        turbulence_seq, sensor_seq = np.random.SeedSequence(d.seed).spawn(2)
        sky_config = d.sky_config()
        self.sky: Sky | None = None
        self._span_m = span_m
        self._turbulence_seed = int(turbulence_seq.generate_state(1)[0])
        if not sky_config.still:
            self.sky = Sky(sky_config, plant_dt_s, span_m, self._turbulence_seed)
        periods = d.delay_s / control_period_s
        if abs(periods - round(periods)) > 1e-9:
            raise EnvironmentConfigError(f"disturbances.delay_s: {d.delay_s} s is not a whole "
                                   f"number of {control_period_s} s control periods")
        errors = d.sensor_errors()
        g = errors.gps
        try:
            if g.rate_hz > 0.0:
                whole_periods(1.0 / g.rate_hz, control_period_s, "disturbances.sensors.gps."
                              f"rate_hz: the fix period of {g.rate_hz:g} Hz")
            whole_periods(g.latency_s, control_period_s, "disturbances.sensors.gps.latency_s")
        except ValueError as e:
            raise EnvironmentConfigError(str(e)) from None
        self.sensors: SensorChannel | None = None
        if not errors.none or round(periods) > 0:
            self.sensors = SensorChannel(errors, round(periods), control_period_s,
                                         np.random.default_rng(sensor_seq))
        self._faults = sorted(d.actuator_faults, key=lambda f: f.start_s)
        self._next_fault = 0
        self._override: dict[int, float] = {}  # control index -> forced command [rad]
        self._wind = np.zeros(6)  # wind NED and gust rates held over the current step
        self._first_air_taken = False  # initial_state drew the first step's air

    @property
    def active(self) -> bool:
        """False when the environment changes nothing (the plain plant path is used)."""
        return self.sky is not None or self.sensors is not None or bool(self._faults)

    @property
    def wind_ned_mps(self) -> np.ndarray:
        """Air-mass velocity at the aircraft over the last step, NED [m/s]."""
        return self._wind[:3].copy()

    def initial_state(self, x_trim: np.ndarray) -> np.ndarray:
        """A still-air trim state flown in the air of the first step (steady wind, and the
        turbulence's first sample, drawn from its stationary distribution): the same
        air-relative velocity (so the same alpha, beta, airspeed and forces), inertial
        velocity + C_bn w_n. The aircraft has been flying in that air, not hit by it at t = 0
        (a step in beta and alpha of the gust's own size otherwise); the first step of
        :meth:`advance` holds this air instead of drawing again."""
        x = np.array(x_trim, dtype=float)
        if self.sky is None:
            return x
        q = x[6:10] / np.linalg.norm(x[6:10])
        c_nb = np.array(dcm_nb(q[0], q[1], q[2], q[3])).reshape(3, 3)
        if self._steps == 0 and not self._first_air_taken:
            wind, rates = self.sky.step(-x[2], float(np.linalg.norm(x[3:6])), q)
            self._wind[:3], self._wind[3:] = wind, rates
            self._first_air_taken = True
        x[3:6] = x[3:6] + c_nb.T @ self._wind[:3]
        return x

    def inputs(self, u: np.ndarray) -> np.ndarray:
        """``u`` (4 controls) extended with the wind held now (``sitl.plant.N_INPUT``)."""
        ext = np.empty(pl.N_INPUT)
        ext[:4] = u[:4]
        for i, cmd in self._override.items():
            ext[i] = cmd
        ext[4:] = self._wind
        return ext

    def advance(self, x: np.ndarray, u: np.ndarray, n_steps: int) -> np.ndarray:
        """``n_steps`` RK4 steps from ``x`` under controls ``u``, the sky and the faults
        advanced (and held) per step."""
        for _ in range(n_steps):
            self._apply_faults(self._steps * self._dt)
            self.next_air(x, u)
            x = pl.plant_advance(x, self.inputs(u), self._dt, 1, self.params)
            self._steps += 1
        return x

    @property
    def time_s(self) -> float:
        """Simulation time of the next plant step [s] (``steps x dt``)."""
        return self._steps * self._dt

    def next_air(self, x: np.ndarray, u: np.ndarray) -> None:
        """Draw the air held over the next plant step from the state ``x`` at its start
        (the first step flies :meth:`initial_state`'s air instead). Shared with the JSBSim
        plant (``sitl.jsbsim.environment``), which steps itself and calls :meth:`stepped`."""
        if self._first_air_taken:
            self._first_air_taken = False  # the first step flies initial_state's air
        elif self.sky is not None:
            q = x[6:10]
            y = pl.plant_outputs(x, self.inputs(u), self.params)
            wind, rates = self.sky.step(-x[2], y[pl.Y_VT], q)
            self._wind[:3], self._wind[3:] = wind, rates

    def stepped(self) -> None:
        """One plant step flown outside :meth:`advance` (the JSBSim plant)."""
        self._steps += 1

    @property
    def gust_rates_rps(self) -> np.ndarray:
        """Angular velocity of the air mass p_g, q_g, r_g over the last step, body [rad/s]."""
        return self._wind[3:].copy()

    def due_faults(self, t_s: float) -> list[ActuatorFault]:
        """The actuator faults that start at or before ``t_s`` [s] and were not yet due."""
        due = []
        while (self._next_fault < len(self._faults)
               and self._faults[self._next_fault].start_s <= t_s + 1e-9):
            due.append(self._faults[self._next_fault])
            self._next_fault += 1
        return due

    def override_command(self, surface: str, position_rad: float) -> None:
        """From now on the ``surface``'s command is ``position_rad`` (a stuck-at fault)."""
        self._override[1 + SURFACES.index(surface)] = position_rad

    def set_air(self, wind: SteadyWind, turbulence: TurbulenceConfig | None) -> None:
        """A live change (``sitl.simparams``): from the next step on, the steady wind is
        ``wind`` and the turbulence ``turbulence``; gusts keep their progress. The running
        Dryden process goes on when its configuration is unchanged; a new one starts from
        the run's turbulence seed (reproducible). Still air again: no sky at all."""
        old = self.sky
        base = old.config if old is not None else SkyConfig()
        config = replace(base, wind=wind, turbulence=turbulence)
        if config.still:
            self.sky = None
            self._wind[:] = 0.0
        elif old is not None and old.config.turbulence == turbulence:
            old.config = config  # Sky.step reads the steady wind from its config
        else:
            sky = Sky(config, self._dt, self._span_m, self._turbulence_seed)
            if old is not None:
                sky.time_s = old.time_s
                sky._gust_distance_m = old._gust_distance_m  # the gusts flown so far
            self.sky = sky
        self._first_air_taken = False

    def datagram(self, time_usec: int, x: np.ndarray, u: np.ndarray, seq: int, sysid: int,
                 compid: int, session_id: int = 0) -> bytes:
        """The published sample: true values at (x, u, wind), then the sensor errors."""
        return self.publish(time_usec, frame_values(x, self.inputs(u), self.params), seq,
                            sysid, compid, session_id)

    def publish(self, time_usec: int, v: np.ndarray, seq: int, sysid: int, compid: int,
                session_id: int = 0) -> bytes:
        """The frame of the true values ``v`` (``sitl.sensors`` layout) as the sensors give
        it: errors, GPS timing and delay (the one sensor path of both plants)."""
        if self.sensors is not None:
            v = self.sensors.apply(v)
        return datagram_from_values(time_usec, v, seq, sysid, compid, session_id)

    def apply_faults_until(self, t_s: float) -> None:
        """Apply now every fault that begins by ``t_s`` [s], as :meth:`advance` does before
        a step at ``t_s`` (never undone; a fault is applied once). The launcher replays the
        schedule with it to rebuild a UDP run's outputs with the parameters the plant flew."""
        self._apply_faults(t_s)

    def _apply_faults(self, t_s: float) -> None:
        for f in self.due_faults(t_s):
            if self.params is self._caller_params:
                self.params = self.params.copy()  # never touch the caller's parameters
            rate, gain, eff = _SURFACE_C[f.surface]
            if f.kind == "stuck" and f.position_deg is None:
                self.params[rate] = 0.0
            elif f.kind == "stuck":
                assert f.position_deg is not None
                self.override_command(f.surface, f.position_deg * DEG_TO_RAD)
            elif f.kind == "effectiveness":
                assert f.scale is not None
                self.params[eff] *= f.scale
                self.params[pl.C_MODEL_ERROR] = 1.0
            elif f.kind == "rate_limit":
                assert f.rate_deg_s is not None
                self.params[rate] = f.rate_deg_s * DEG_TO_RAD
            else:
                assert f.bandwidth_rps is not None
                self.params[gain] = f.bandwidth_rps
