"""The offline closed loop: plant and autopilot in one process, at full speed, through the wire.

Every control period (100 Hz, ``time_usec = k * 10_000``):

1. the plant publishes its frame exactly as the UDP plant sends it
   (``sitl.sensors.plant_datagram``, byte-identical to ``sitl.link.encode_plant_frame``),
   decoded by the autopilot's decoder (``PlantFrameDecoder``) into the ``NavState`` the
   laws see: float32 rounding included;
2. the scenario commands due (``at_s <= t``) go through THE command handler
   (``autopilot.commands.handle``), the path MAVLink commands take; a refused command stops
   the run with the handler's reason;
3. ``AutopilotCore.step(nav)``; the command is encoded as HIL_ACTUATOR_CONTROLS and decoded
   by the plant's ``ActuatorDecoder`` into the controls the plant applies;
4. the plant advances two RK4 steps of ``DEFAULT_PLANT_DT_S`` with those controls held.

Only the sockets are missing, so a lockstep UDP run of the same scenario reproduces this run
bit for bit. The record is taken at the control rate from the TRUE plant state (the measured
columns) and from the autopilot's diagnostics (the ``*_ref`` columns: the filtered references
the laws track). Metric definitions: :mod:`gcs_tools.flight.metrics`.
"""

from __future__ import annotations

import json
import math
import sys
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from gcs_tools.flight.commands import entry_commands, f32, setup_commands
from gcs_tools.flight.metrics import StepSpec, experiment_metrics
from gcs_tools.flight.scenario_plain import PlainStep, ScenarioError, resolve_alpha
from sitl.units import RAD_TO_DEG

if TYPE_CHECKING:  # the pydantic models: imported by what reads a scenario, not here
    from gcs_tools.flight.scenario import CommandStep, Scenario

CONTROL_PERIOD_USEC = 10_000
"""Control period [us] (100 Hz)."""
PLANT_STEPS_PER_PERIOD = 2
"""RK4 steps per control period (``DEFAULT_PLANT_DT_S`` = 5 ms)."""
MIN_AIRSPEED_MPS = 30.0
"""Below this the flight has diverged (the aerodynamic model is meaningless) [m/s]."""

_G0 = 9.80665  # standard gravity [m/s^2], the autopilot's n_z convention (autopilot.nav)

COLUMNS: tuple[str, ...] = (
    "t_s", "mode", "alpha_deg", "alpha_ref_deg", "beta_deg", "beta_ref_deg", "phi_deg",
    "phi_ref_deg", "theta_deg", "psi_deg", "p_deg_s", "q_deg_s", "r_deg_s", "airspeed_mps",
    "airspeed_ref_mps", "altitude_m", "altitude_ref_m", "climb_rate_mps", "climb_rate_ref_mps",
    "nz_g", "nz_ref_g", "elevator_deg", "aileron_deg", "rudder_deg", "throttle", "lef_deg",
    "elevator_cmd_deg", "aileron_cmd_deg", "rudder_cmd_deg", "throttle_cmd", "power_pct",
    "mach", "lyapunov_v1", "lyapunov_v2", "alpha_cmd_deg",
)
"""CSV columns (measured from the plant, ``*_ref`` from the autopilot's diagnostics,
``*_cmd`` what the autopilot sent before the plant's decoder clamped it)."""
DISTURBED_COLUMNS: tuple[str, ...] = (
    "wind_n_mps", "wind_e_mps", "wind_d_mps", "ground_speed_mps", "course_deg", "north_m",
    "east_m",
)
"""Appended after :data:`COLUMNS` only when the scenario has a ``disturbances:`` or
``uncertainty:`` section (so an undisturbed record stays byte-identical): the total wind at
the aircraft (NED, steady + turbulence + gusts, held over the step before the sample), the
inertial horizontal speed, its course (clockwise from north, (-180, 180]) and the position
(all true values, not the sensors')."""
_NUMERIC = tuple(c for c in COLUMNS + DISTURBED_COLUMNS if c != "mode")
_COL = {c: i for i, c in enumerate(_NUMERIC)}

_DIAG_COLUMNS: tuple[tuple[int, str, float], ...] = tuple(
    (_COL[col], name, scale) for col, name, scale in (
        ("alpha_ref_deg", "alpha_ref_rad", RAD_TO_DEG),
        ("beta_ref_deg", "beta_ref_rad", RAD_TO_DEG),
        ("phi_ref_deg", "phi_ref_rad", RAD_TO_DEG), ("alpha_cmd_deg", "alpha_cmd_rad", RAD_TO_DEG),
        ("airspeed_ref_mps", "airspeed_ref_mps", 1.0), ("altitude_ref_m", "altitude_ref_m", 1.0),
        ("climb_rate_ref_mps", "climb_rate_ref_mps", 1.0), ("nz_ref_g", "nz_ref_g", 1.0),
        ("lyapunov_v1", "lyapunov_v1", 1.0), ("lyapunov_v2", "lyapunov_v2", 1.0)))
"""CSV column, ``autopilot.core.Diagnostics`` attribute, scale to the column's unit."""

WIRE_FIELDS: tuple[str, ...] = ("p_rps", "q_rps", "r_rps", "north_m", "east_m", "altitude_m")
"""NavState fields recorded as the autopilot received them (float32 on the wire)."""

FIGURE_NAMES = ("attitude.png", "load_factor.png", "altitude.png", "airspeed.png",
                "surfaces.png")


class SimulationError(RuntimeError):
    """The run stopped: a refused command or a diverged flight. ``result`` holds the record
    up to the failure (``None`` if nothing was flown)."""

    def __init__(self, message: str, result: SimulationResult | None = None):
        super().__init__(message)
        self.result = result


@dataclass(frozen=True)
class AppliedCommand:
    """One typed command sent to the handler and its answer."""

    index: int
    """Scenario entry."""
    time_s: float
    """Simulation time it was applied at [s]."""
    command: str
    """``repr`` of the typed command."""
    result: str
    """Handler result name."""
    reason: str
    """Handler reason text of a refusal (empty when accepted: over MAVLink a STATUSTEXT
    reason comes only with a refusal, and both paths record the same)."""


@dataclass(frozen=True)
class SimulationResult:
    """The in-memory record of a run."""

    scenario: Scenario
    """What was flown."""
    trim: dict[str, float]
    """Trim summary (``TrimResult.summary()``)."""
    columns: dict[str, np.ndarray]
    """Numeric columns at the control rate (``COLUMNS`` without ``mode``)."""
    modes: list[str]
    """Mode name per row."""
    wire: dict[str, np.ndarray]
    """``WIRE_FIELDS`` as the autopilot decoded them, per row."""
    applied: list[AppliedCommand]
    """Every command the handler answered."""
    steps: list[StepSpec]
    """Target changes the metrics evaluate."""
    metrics: dict[str, Any] = field(default_factory=dict)
    """:func:`gcs_tools.flight.metrics.experiment_metrics` of the record plus run information."""
    completed: bool = True
    """False for the partial record of a stopped run."""

    @property
    def rows(self) -> int:
        """Number of recorded control steps."""
        return len(self.modes)


def plan_commands(scenario: Scenario, alpha_trim_deg: float
                  ) -> list[tuple[int, CommandStep | PlainStep, float | None, list[Any]]]:
    """``(index, entry, alpha target [deg] as sent, typed commands)`` per scenario entry,
    all resolved before flying (a bad alpha offset is refused up front); the scenario's
    set-up (:func:`gcs_tools.flight.commands.setup_commands`, e.g. the ``controller``) comes
    first as an entry of index -1 at t = 0 when there is one."""
    setup = setup_commands(scenario)
    head = [(-1, PlainStep(at_s=0.0), None, setup)] if setup else []
    return head + [(i, c, f32(resolve_alpha(c, alpha_trim_deg, i)),
                    entry_commands(c, i, alpha_trim_deg))
                   for i, c in enumerate(scenario.commands)]


def step_usec(at_s: float) -> int:
    """The control step time [us] at which an entry at ``at_s`` is applied: the first
    ``k * CONTROL_PERIOD_USEC >= round(at_s * 1e6)``."""
    t = round(at_s * 1e6)
    return -(-t // CONTROL_PERIOD_USEC) * CONTROL_PERIOD_USEC


def fill_plant_columns(row: np.ndarray, x: np.ndarray, u: np.ndarray, y: np.ndarray) -> None:
    """The measured columns of one row from the TRUE plant state ``x``, the controls ``u``
    applied over the period before it and ``y = plant_outputs(x, u, params)``."""
    from sitl.plant import (
        Y_ALPHA,
        Y_ALT,
        Y_BETA,
        Y_CLIMB,
        Y_FZ,
        Y_MACH,
        Y_PHI,
        Y_PSI,
        Y_THETA,
        Y_VT,
    )  # fmt: skip
    from sitl.state import I_AILERON, I_ELEVATOR, I_LEF, I_POWER, I_RUDDER, OMEGA_B, U_THROTTLE

    row[_COL["alpha_deg"]] = y[Y_ALPHA] * RAD_TO_DEG
    row[_COL["beta_deg"]] = y[Y_BETA] * RAD_TO_DEG
    row[_COL["phi_deg"]] = y[Y_PHI] * RAD_TO_DEG
    row[_COL["theta_deg"]] = y[Y_THETA] * RAD_TO_DEG
    row[_COL["psi_deg"]] = y[Y_PSI] * RAD_TO_DEG
    row[_COL["p_deg_s"]] = x[OMEGA_B.start] * RAD_TO_DEG
    row[_COL["q_deg_s"]] = x[OMEGA_B.start + 1] * RAD_TO_DEG
    row[_COL["r_deg_s"]] = x[OMEGA_B.start + 2] * RAD_TO_DEG
    row[_COL["airspeed_mps"]] = y[Y_VT]
    row[_COL["altitude_m"]] = y[Y_ALT]
    row[_COL["climb_rate_mps"]] = y[Y_CLIMB]
    row[_COL["nz_g"]] = -y[Y_FZ] / _G0
    row[_COL["elevator_deg"]] = x[I_ELEVATOR] * RAD_TO_DEG
    row[_COL["aileron_deg"]] = x[I_AILERON] * RAD_TO_DEG
    row[_COL["rudder_deg"]] = x[I_RUDDER] * RAD_TO_DEG
    row[_COL["lef_deg"]] = x[I_LEF] * RAD_TO_DEG
    row[_COL["throttle"]] = min(max(u[U_THROTTLE], 0.0), 1.0)
    row[_COL["power_pct"]] = x[I_POWER]
    row[_COL["mach"]] = y[Y_MACH]


def fill_wind_columns(row: np.ndarray, x: np.ndarray, wind_ned_mps: np.ndarray) -> None:
    """The :data:`DISTURBED_COLUMNS` of one row from the TRUE state ``x`` and the wind."""
    from sitl.eom import dcm_nb

    q = x[6:10] / np.linalg.norm(x[6:10])
    v_n = np.array(dcm_nb(q[0], q[1], q[2], q[3])).reshape(3, 3) @ x[3:6]
    row[_COL["wind_n_mps"]], row[_COL["wind_e_mps"]], row[_COL["wind_d_mps"]] = wind_ned_mps
    row[_COL["ground_speed_mps"]] = math.hypot(v_n[0], v_n[1])
    row[_COL["course_deg"]] = math.atan2(v_n[1], v_n[0]) * RAD_TO_DEG
    row[_COL["north_m"]], row[_COL["east_m"]] = x[0], x[1]


def fill_autopilot_columns(row: np.ndarray, t_s: float, diag: Any, cmd: Any) -> None:
    """The time, ``*_ref``, lyapunov and ``*_cmd`` columns of one row from the autopilot's
    diagnostics and command (anything with their attribute names)."""
    row[_COL["t_s"]] = t_s
    for j, name, scale in _DIAG_COLUMNS:
        row[j] = getattr(diag, name) * scale
    row[_COL["elevator_cmd_deg"]] = cmd.elevator_rad * RAD_TO_DEG
    row[_COL["aileron_cmd_deg"]] = cmd.aileron_rad * RAD_TO_DEG
    row[_COL["rudder_cmd_deg"]] = cmd.rudder_rad * RAD_TO_DEG
    row[_COL["throttle_cmd"]] = cmd.throttle


def new_record(n_rows: int) -> tuple[np.ndarray, np.ndarray]:
    """Empty (NaN) numeric and wire arrays of a record."""
    return (np.full((n_rows, len(_NUMERIC)), math.nan),
            np.full((n_rows, len(WIRE_FIELDS)), math.nan))


def n_rows_of(scenario: Scenario) -> int:
    """Rows of a complete record: t = 0 .. duration_s at the control rate."""
    return int(round(scenario.duration_s * 1e6 / CONTROL_PERIOD_USEC)) + 1


def build_result(scenario: Scenario, trim_summary: dict[str, float], alpha_trim_deg: float,
                 data: np.ndarray, wire: np.ndarray, modes: list[str],
                 applied: list[AppliedCommand], specs: list[StepSpec], rows: int,
                 completed: bool) -> SimulationResult:
    """The :class:`SimulationResult` (with metrics) of the first ``rows`` rows."""
    # One transposing copy each, the columns rows of it: a copy per column would read the
    # whole row-major record once per column (41 passes over ~10 MB for 300 s of flight).
    names = _NUMERIC if scenario.disturbed else _NUMERIC[:len(_NUMERIC) - len(DISTURBED_COLUMNS)]
    by_column = np.ascontiguousarray(data[:rows, :len(names)].T)
    cols = dict(zip(names, by_column, strict=True))
    w = dict(zip(WIRE_FIELDS, np.ascontiguousarray(wire[:rows].T), strict=True))
    r = SimulationResult(scenario, dict(trim_summary), cols, list(modes[:rows]), w,
                         list(applied), list(specs), completed=completed)
    if rows >= 2:
        r.metrics.update(experiment_metrics(cols, specs, scenario.trim.altitude_m))
    r.metrics.update(_run_info(r, alpha_trim_deg))
    return r


def target_changes(step: CommandStep | PlainStep, index: int, t_s: float, alpha: float | None,
                    before: Any, after: Any) -> list[StepSpec]:
    """Target changes (before -> after the handler) of the variables the entry names."""
    specs = []
    named = (("alpha", alpha, "alpha_rad", RAD_TO_DEG),
             ("beta", step.beta_deg, "beta_rad", RAD_TO_DEG),
             ("roll", step.roll_deg, "roll_rad", RAD_TO_DEG), ("nz", step.nz_g, "nz_g", 1.0),
             ("altitude", step.altitude_m, "altitude_m", 1.0),
             ("airspeed", step.airspeed_mps, "airspeed_mps", 1.0))
    for var, value, attr, scale in named:
        if value is None:
            continue
        same_mode = before.mode == after.mode
        previous = getattr(before, attr) * scale if same_mode else math.nan
        if abs(previous - value) <= 1e-9 * max(1.0, abs(value)):
            continue  # re-commanding the held target (up to deg/rad rounding) is not a step
        rate = after.climb_rate_mps if var == "altitude" else math.nan
        specs.append(StepSpec(index, var, t_s, float(value), rate, previous))
    return specs


def trim_scenario(scenario: Scenario) -> tuple[np.ndarray, Any, float]:
    """Plant parameters, the trim (``sitl.trim.TrimResult``) and the trim alpha [deg] of the
    scenario's aircraft and condition; a condition that cannot be trimmed is a
    ``ScenarioError`` naming it. Shared by ``simulate`` and the launcher.

    With an ``uncertainty:`` section the plant (and so its trim) is the erroneous one, as
    ``f16-sitl serve --environment`` builds it; the on-board model stays nominal."""
    from gcs_tools.flight.trim_cache import cached_trim
    from sitl.mass import MassProperties
    from sitl.plant import PlantConfig
    from sitl.trim import TrimError, TrimTarget

    if scenario.aircraft.plant == "jsbsim":
        from sitl.jsbsim.environment import jsbsim_trim

        try:
            params, tr = jsbsim_trim(scenario.trim.altitude_m, scenario.trim.airspeed_mps,
                                     scenario.environment(), scenario.trim.turn_rate_deg_s)
        except ValueError as e:
            raise ScenarioError(f"{scenario.name}: cannot trim at {scenario.trim}: {e}"
                                ) from None
        return params, tr, tr.alpha_rad * RAD_TO_DEG
    config = PlantConfig(aero=scenario.aircraft.aero,
                         mass=MassProperties(x_cg=scenario.aircraft.xcg))
    if scenario.uncertainty is not None:
        config = scenario.uncertainty.plant_config(config)
    params = _plant_params(config).copy()
    try:
        tr = cached_trim(TrimTarget(scenario.trim.altitude_m, scenario.trim.airspeed_mps,
                                    turn_rate_deg_s=scenario.trim.turn_rate_deg_s),
                         config, params)
    except TrimError as e:
        raise ScenarioError(f"{scenario.name}: cannot trim at {scenario.trim}: {e}") from None
    return params, tr, tr.alpha_rad * RAD_TO_DEG


@lru_cache(maxsize=32)
def _plant_params(config: Any) -> np.ndarray:
    """``sitl.plant.build_params(config)``, built once per configuration in a process (it
    reads the tables' JSON: ~50 ms); callers take a copy."""
    from sitl.plant import build_params

    return build_params(config)


def plant_environment(scenario: Scenario, params: np.ndarray) -> Any:
    """The scenario's running ``sitl.environment.PlantEnvironment`` next to the plant of
    ``params`` (built as ``f16-sitl serve --environment`` builds it), or None when it changes
    nothing (no section, or only model error: already in ``params``). The jsbsim plant
    is always one (``sitl.jsbsim.environment``: the Python loop flies it)."""
    if scenario.aircraft.plant == "jsbsim":
        from sitl.jsbsim.environment import jsbsim_environment

        return jsbsim_environment(scenario.trim.altitude_m, scenario.trim.airspeed_mps, params,
                                  scenario.environment(), scenario.trim.turn_rate_deg_s)
    if not scenario.disturbed:
        return None
    from gcs_tools.flight.aot import loader
    from sitl.environment import PlantEnvironment
    from sitl.plant import DEFAULT_PLANT_DT_S, PlantConfig

    loader.compiled("environment")  # the build's stand-ins of the first row's kernels

    env = PlantEnvironment(scenario.environment(), params, DEFAULT_PLANT_DT_S,
                           CONTROL_PERIOD_USEC * 1e-6, PlantConfig().geometry.span_m)
    return env if env.active else None


def plant_outputs_of(scenario: Scenario) -> Any:
    """``outputs(x, u, params)`` in ``sitl.plant.plant_outputs``'s layout for the scenario's
    plant (JSBSim's forces and air data travel in its inputs: ``sitl.jsbsim``)."""
    if scenario.aircraft.plant == "jsbsim":
        from sitl.jsbsim.environment import jsbsim_outputs

        return jsbsim_outputs
    from sitl.plant import plant_outputs

    return plant_outputs


def simulate(scenario: Scenario, progress: bool = False) -> SimulationResult:
    """Fly ``scenario`` from its trim; raises :class:`SimulationError` (refused command,
    divergence) or :class:`ScenarioError` (trim impossible, alpha offset out of range).

    The control periods between command times run in one compiled call
    (:mod:`gcs_tools.flight.kernel`), with the same record as :func:`simulate_python`'s
    loop bit for bit, the plant environment included (wind, turbulence, gusts, sensor
    errors, delay, faults: :mod:`gcs_tools.flight.kernel_env`), from the ahead-of-time
    build when it is current (:mod:`gcs_tools.flight.aot`); the Python loop flies the rows
    the kernel hands back (a divergence or refusal: the messages are that loop's) and the
    flights :meth:`Flight.compiles` refuses (JSBSim's F-16, ``aircraft.plant: jsbsim``)."""
    flight = Flight(scenario)
    with _progress_bar(scenario, flight.n_rows, progress) as bar:
        if flight.compiles:
            flight.fly_compiled(bar)
        else:
            flight.fly_python(bar)
    return flight.result(flight.n_rows, True)


def simulate_python(scenario: Scenario, progress: bool = False) -> SimulationResult:
    """:func:`simulate` with every control period in the Python loop (the reference the
    compiled loop is held to, and the path of the environments it does not compile)."""
    flight = Flight(scenario)
    with _progress_bar(scenario, flight.n_rows, progress) as bar:
        flight.fly_python(bar)
    return flight.result(flight.n_rows, True)


class _NoBar:
    def update(self, n: int) -> None:
        pass

    def __enter__(self) -> _NoBar:
        return self

    def __exit__(self, *exc: object) -> None:
        pass


def _progress_bar(scenario: Scenario, n_rows: int, progress: bool) -> Any:
    if progress and sys.stderr.isatty():
        from tqdm import tqdm

        return tqdm(total=n_rows, desc=scenario.name, unit="step", unit_scale=True, leave=False)
    return _NoBar()


class Flight:
    """One run of a scenario in the making: the plant state, the autopilot core, the record.

    :meth:`python_row` is the offline loop's control period (module docstring, steps 1-4);
    :meth:`fly_compiled` hands the periods between command times to the compiled kernel
    and applies the commands due through THE command handler in between."""

    def __init__(self, scenario: Scenario) -> None:
        from autopilot.control.params import ControlParams
        from autopilot.core import AutopilotCore
        from autopilot.mavlink.codec import PlantFrameDecoder
        from sitl.link import ActuatorDecoder

        self.scenario = scenario
        self.params, self.trim, self.alpha_trim_deg = trim_scenario(scenario)
        # resolve every entry before flying: a bad alpha offset is refused up front
        self.plans = plan_commands(scenario, self.alpha_trim_deg)
        self.x = np.array(self.trim.state, dtype=float)
        self.u = np.array(self.trim.controls, dtype=float)
        self.env = plant_environment(scenario, self.params)
        if self.env is not None:
            self.x = self.env.initial_state(self.x)
        self.env_outputs = plant_outputs_of(scenario)  # with env: its plant's outputs
        self.n_rows = n_rows_of(scenario)
        self._data: np.ndarray | None = None  # the record: made on first use (see data)
        self._wire: np.ndarray | None = None
        self.modes: list[str] = []
        self.applied: list[AppliedCommand] = []
        self.specs: list[StepSpec] = []
        self.nav_decoder = PlantFrameDecoder()
        self.act_decoder = ActuatorDecoder()
        self.core = AutopilotCore(ControlParams(), kernels=law_kernels())
        self.plant_seq = 0
        self.ap_seq = 0
        self.next_plan = 0

    @property
    def data(self) -> np.ndarray:
        """The record's numeric rows (``new_record``), made empty on first use: a fleet of
        several flights gives each a view of its one array instead (``CompiledFleet``), so
        no flight's own record is allocated and filled only to be replaced."""
        if self._data is None:
            self._make_record()
        assert self._data is not None
        return self._data

    @data.setter
    def data(self, rows: np.ndarray) -> None:
        self._data = rows

    @property
    def wire(self) -> np.ndarray:
        """The record's wire columns (``WIRE_FIELDS``), made with :attr:`data`."""
        if self._wire is None:
            self._make_record()
        assert self._wire is not None
        return self._wire

    @wire.setter
    def wire(self, rows: np.ndarray) -> None:
        self._wire = rows

    def _make_record(self) -> None:
        data, wire = new_record(self.n_rows)
        self._data = data if self._data is None else self._data
        self._wire = wire if self._wire is None else self._wire

    @property
    def compiles(self) -> bool:
        """True when the compiled kernel can fly this flight: the house plant, and its
        environment (if active) one ``kernel_env`` compiles in this process."""
        if self.env is None:
            return True
        from gcs_tools.flight.kernel_env import compilable

        return compilable(self.env)

    def result(self, rows: int, completed: bool) -> SimulationResult:
        """The record of the first ``rows`` rows."""
        return build_result(self.scenario, dict(self.trim.summary()), self.alpha_trim_deg,
                            self.data, self.wire, self.modes, self.applied, self.specs, rows,
                            completed)

    def _error(self, k: int, message: str) -> SimulationError:
        return SimulationError(f"{self.scenario.name}: {message}", self.result(k, False))

    def next_command_row(self) -> int:
        """The row of the next scenario entry not yet applied (``n_rows`` if none)."""
        if self.next_plan >= len(self.plans):
            return self.n_rows
        return min(step_usec(self.plans[self.next_plan][1].at_s) // CONTROL_PERIOD_USEC,
                   self.n_rows)

    def apply_due(self, k: int) -> None:
        """Step 2 of row ``k``: the scenario entries due through THE command handler."""
        from autopilot import commands as ac

        time_usec = k * CONTROL_PERIOD_USEC
        t_s = time_usec / 1e6
        while (self.next_plan < len(self.plans)
               and step_usec(self.plans[self.next_plan][1].at_s) <= time_usec):
            i, step, alpha, cmds = self.plans[self.next_plan]
            before = self.core.targets
            for cmd in cmds:
                res = ac.handle(self.core, cmd)
                # the reason a ground station gets: a STATUSTEXT comes with refusals only
                self.applied.append(AppliedCommand(i, t_s, repr(cmd), res.result.name,
                                                   "" if res.accepted else res.reason))
                if not res.accepted:
                    raise self._error(k, f"commands[{i}] at t = {t_s:.2f} s: {cmd!r} "
                                         f"refused ({res.result.name}): {res.reason}")
            self.specs.extend(target_changes(step, i, t_s, alpha, before, self.core.targets))
            self.next_plan += 1

    def fly_python(self, bar: Any) -> None:
        """Every row through :meth:`python_row`."""
        for k in range(self.n_rows):
            self.python_row(k)
            bar.update(1)

    def python_row(self, k: int) -> None:
        """Control period ``k`` in Python (module docstring, steps 1-4)."""
        from autopilot.mavlink.codec import encode_actuator_controls
        from autopilot.nav import NavState
        from autopilot.protocol import PLANT_COMPID, PLANT_SYSID
        from sitl.link import MESSAGES_PER_FRAME, ActuatorFrame
        from sitl.plant import DEFAULT_PLANT_DT_S, Y_ALT, Y_VT, plant_advance, plant_outputs
        from sitl.sensors import plant_datagram

        env, x, u, params, core = self.env, self.x, self.u, self.params, self.core
        time_usec = k * CONTROL_PERIOD_USEC
        t_s = time_usec / 1e6
        y = (plant_outputs(x, u, params) if env is None
             else self.env_outputs(x, env.inputs(u), env.params))
        why = _diverged(x, y[Y_VT], y[Y_ALT])
        if why is not None:
            raise self._error(k, f"flight diverged at t = {t_s:.2f} s: {why}")
        try:
            datagram = (plant_datagram(time_usec, x, u, params, self.plant_seq) if env is None
                        else env.datagram(time_usec, x, u, self.plant_seq, PLANT_SYSID,
                                          PLANT_COMPID))
        except OverflowError as e:
            raise self._error(k, f"flight diverged at t = {t_s:.2f} s: {e}") from None
        self.plant_seq = (self.plant_seq + MESSAGES_PER_FRAME) & 0xFF
        navs = [e for e in self.nav_decoder.feed(datagram) if isinstance(e, NavState)]
        if len(navs) != 1:
            raise self._error(k, f"plant frame at t = {t_s:.2f} s did not decode: "
                                 f"{self.nav_decoder.stats}")
        nav = navs[0]
        if k == 0:
            core.reset(nav)
        self.apply_due(k)
        cmd_out, diag = core.step(nav)
        if diag.time_s != nav.time_s:  # a held command would break the 100 Hz loop
            raise self._error(k, f"the autopilot did not run its law at t = {t_s:.2f} s "
                                 f"(held the {diag.time_s:.2f} s command)")
        actuator = encode_actuator_controls(nav_time_usec_of(nav), cmd_out.elevator_rad,
                                            cmd_out.aileron_rad, cmd_out.rudder_rad,
                                            cmd_out.throttle, self.ap_seq)
        self.ap_seq = (self.ap_seq + 1) & 0xFF
        frames = [e for e in self.act_decoder.feed(actuator) if isinstance(e, ActuatorFrame)]
        if len(frames) != 1 or frames[0].time_usec != time_usec:
            raise self._error(k, f"actuator frame at t = {t_s:.2f} s was dropped: "
                                 f"{self.act_decoder.stats}")
        af = frames[0]
        row = self.data[k]
        fill_plant_columns(row, x, u, y)
        fill_autopilot_columns(row, t_s, diag, cmd_out)
        if self.scenario.disturbed:
            fill_wind_columns(row, x, np.zeros(3) if env is None else env.wind_ned_mps)
        for j, f in enumerate(WIRE_FIELDS):
            self.wire[k, j] = getattr(nav, f)
        self.modes.append(diag.mode.name)
        self.u = np.array([af.throttle, af.elevator_rad, af.aileron_rad, af.rudder_rad])
        if k + 1 < self.n_rows:
            self.x = (plant_advance(x, self.u, DEFAULT_PLANT_DT_S, PLANT_STEPS_PER_PERIOD,
                                    params)
                      if env is None else env.advance(x, self.u, PLANT_STEPS_PER_PERIOD))

    def fly_compiled(self, bar: Any) -> None:
        """The compiled kernel from command time to command time, row 0 included (the core
        resets on its frame as :meth:`python_row` does; :attr:`compiles` must be True)."""
        from gcs_tools.flight.fleet import CompiledFleet

        (error,) = CompiledFleet([self]).fly(bar)
        if error is not None:
            raise error


def runs_numba(scenario: Scenario) -> bool:
    """False when :func:`simulate` of ``scenario`` will call no numba function (the house
    plant and a current ahead-of-time build, with the stand-ins of a plant environment's
    first-row kernels when there is a ``disturbances:`` section; a trim that is not cached
    yet runs the solver, which imports SciPy whole anyway)."""
    from gcs_tools.flight.aot import loader

    return (scenario.aircraft.plant == "jsbsim" or loader.status() != "current"
            or (scenario.disturbances is not None and not loader.has_stand_ins()))


def law_kernels() -> Any:
    """The core's compiled law functions (``autopilot.core.LawKernels``): the ahead-of-time
    build's when it is current (:mod:`gcs_tools.flight.aot`: the same functions, so a
    process that flies only the kernel sets no numba target up), else numba's."""
    from autopilot.core import NUMBA_KERNELS, LawKernels
    from gcs_tools.flight.aot import loader

    built = loader.compiled("law")
    if built is None:
        return NUMBA_KERNELS
    return LawKernels(built.reset_memory, built.enter_mode, built.control_step,
                      built.finite_nav)


def nav_time_usec_of(nav: Any) -> int:
    """The plant's ``time_usec`` the NavState came from (the actuator frame answers it)."""
    from autopilot.mavlink.codec import nav_time_usec

    return nav_time_usec(nav)


def _diverged(x: np.ndarray, airspeed_mps: float, altitude_m: float) -> str | None:
    if not np.all(np.isfinite(x)):
        return "non-finite plant state"
    if airspeed_mps < MIN_AIRSPEED_MPS:
        return f"airspeed {airspeed_mps:.1f} m/s below {MIN_AIRSPEED_MPS:g} m/s"
    if altitude_m < 0.0:
        return f"altitude {altitude_m:.1f} m below sea level"
    return None


def _run_info(r: SimulationResult, alpha_trim_deg: float) -> dict[str, Any]:
    s = r.scenario
    env = {"environment": s.environment().model_dump(mode="json")} if s.disturbed else {}
    return {
        **env,
        "scenario": s.name,
        "aircraft": s.aircraft.model_dump(),
        **({} if s.controller == "backstepping" else {"controller": s.controller}),
        "trim_condition": s.trim.model_dump(),
        "trim": {k: _json_float(v) for k, v in r.trim.items()},
        "alpha_trim_deg": alpha_trim_deg,
        "duration_s": s.duration_s,
        "rows": r.rows,
        "completed": r.completed,
        "commands": [{"index": a.index, "time_s": a.time_s, "command": a.command,
                      "result": a.result, "reason": a.reason} for a in r.applied],
    }


def _json_float(v: Any) -> Any:
    if isinstance(v, (float, np.floating)):
        return float(v) if math.isfinite(v) else None
    if isinstance(v, (bool, np.bool_)):
        return bool(v)
    if isinstance(v, (int, np.integer)):
        return int(v)
    return v


def _json_clean(o: Any) -> Any:
    if isinstance(o, dict):
        return {k: _json_clean(v) for k, v in o.items()}
    if isinstance(o, (list, tuple)):
        return [_json_clean(v) for v in o]
    return _json_float(o)


def write_csv(result: SimulationResult, path: Path) -> None:
    """``timeseries.csv``: one row per control step, floats in shortest round-trip form
    (:data:`DISTURBED_COLUMNS` appended when the scenario is disturbed).

    The bytes of ``csv.writer`` (comma, ``\\n``; no field needs quoting: floats and mode
    names) with ``repr`` of each float, written by the compiled formatter
    :func:`gcs_tools.flight.float_text.write_csv_rows` (byte for byte ``repr``; ~0.06 s of
    CPU for the 30,001 rows of a 300 s flight, ~1.3 s with ``csv.writer`` and ``repr``)."""
    from gcs_tools.flight.float_text import write_csv_rows

    header = COLUMNS + (DISTURBED_COLUMNS if result.scenario.disturbed else ())
    rows = result.rows
    columns = [result.columns[c][:rows] for c in header if c != "mode"]
    with path.open("wb") as f:
        f.write((",".join(header) + "\n").encode("utf-8"))
        write_csv_rows(f, columns, header.index("mode"), result.modes[:rows])


def write_outputs(result: SimulationResult, out_dir: str | Path, figures: bool = True) -> Path:
    """Write ``timeseries.csv``, ``metrics.json`` and (unless ``figures`` is False) the PNG
    figures into ``out_dir``."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    write_csv(result, out / "timeseries.csv")
    text = json.dumps(_json_clean(result.metrics), indent=2, allow_nan=False)
    (out / "metrics.json").write_text(text + "\n", encoding="utf-8")
    if figures and result.rows >= 2:
        from gcs_tools.flight.figures import write_figures

        write_figures(result, out)
    return out
