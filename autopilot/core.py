"""Sans-IO autopilot core: NavState in, actuator command and diagnostics out.

The core runs on the plant's simulation time (``nav.time_s``), never the wall clock: a step
is taken when a frame at or after the next control instant arrives (frames in between get
the held command), and the elapsed simulation time is what the prefilters and integrators
advance by. Ground-station input changes its state only through
:func:`autopilot.commands.handle`.

Typical use::

    core = AutopilotCore(ControlParams())
    core.reset(nav)                      # references from the state, trim speed held
    cmd, diag = core.step(nav)           # every frame
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, replace
from types import MappingProxyType

import numpy as np

from autopilot.control import law
from autopilot.control.params import ControlParams
from autopilot.modes import Targets, entry_targets
from autopilot.nav import NavState
from autopilot.onboard_model import AircraftConstants, load_engine, load_morelli
from autopilot.protocol import CustomMode
from autopilot.protocol.jit import njit

MAX_STEP_PERIODS = 10.0
"""A gap in the frames longer than this many control periods is integrated as this many
(a stalled link must not make the prefilters jump)."""


@dataclass(frozen=True, slots=True)
class ActuatorCommand:
    """Commands for the plant's actuators (SI, the plant's sign conventions)."""

    elevator_rad: float
    """Elevator command [rad], + trailing edge down."""
    aileron_rad: float
    """Aileron command [rad], + right aileron down."""
    rudder_rad: float
    """Rudder command [rad], + decreases r."""
    throttle: float
    """Throttle lever [0..1]."""


_DIAG_SCALARS: Mapping[str, tuple[int, str]] = MappingProxyType({
    "alpha_ref_rad": (law.O_ALPHA_REF, "Prefiltered alpha reference x1d[0] [rad]."),
    "beta_ref_rad": (law.O_BETA_REF, "Prefiltered beta reference [rad]."),
    "phi_ref_rad": (law.O_PHI_REF, "Prefiltered roll reference [rad]."),
    "nz_ref_g": (law.O_NZ_REF, "Load-factor reference [g] (NaN in ATTITUDE mode)."),
    "altitude_ref_m": (law.O_ALT_REF, "Altitude reference H_d [m] (NaN outside AUTOPILOT)."),
    "airspeed_ref_mps": (law.O_V_REF, "Prefiltered airspeed reference V_d [m/s]."),
    "climb_rate_ref_mps": (law.O_HDOT_REF,
                           "Climb-rate reference H_d_dot [m/s] (NaN outside AUTOPILOT)."),
    "heading_ref_rad": (law.O_HDG_REF,
                        "Heading target [rad] (NaN unless AUTOPILOT heading hold)."),
    "alpha_cmd_rad": (law.O_ALPHA_CMD, "Alpha command entering the prefilter (the target, or "
                      "the C_Z inversion's output) [rad]."),
    "lyapunov_v1": (law.O_V1, "V1 = |z1|^2/2 + sum ki chi^2/2."),
    "lyapunov_v2": (law.O_V2, "V2 = V1 + |z2|^2/2."),
    "lyapunov_v1_dot": (law.O_V1DOT, "Designed dV1/dt = -z1'K1z1 + z1'G1z2."),
    "lyapunov_v2_dot": (law.O_V2DOT, "Designed dV2/dt = -z1'K1z1 - z2'K2z2."),
    "lyapunov_v1_dot_model": (law.O_V1DOT_MODEL,
                              "dV1/dt along the on-board model at the measured surfaces."),
    "lyapunov_v2_dot_model": (law.O_V2DOT_MODEL, "dV2/dt along the on-board model plus the "
                              "moment bias estimate d2, at the measured surfaces (differs "
                              "from the design by actuator lag)."),
    "airspeed_error_mps": (law.O_ZV, "z_V = V - V_d [m/s]."),
    "thrust_gain_n": (law.O_CT, "On-board engine gain C_T = dT/dthrottle [N per unit lever]."),
    "thrust_model_n": (law.O_THRUST, "On-board thrust at the measured power [N]."),
})
_DIAG_VECTORS: Mapping[str, tuple[int, str]] = MappingProxyType({
    "z1": (law.O_Z1, "Tracking errors x1 - x1d (alpha, beta, phi) [rad]."),
    "z2": (law.O_Z2, "Rate errors x2 - x2d (p, q, r) [rad/s]."),
    "x2d": (law.O_X2D, "Virtual control x2d (p, q, r) [rad/s]."),
    "hedge": (law.O_HEDGE, "Pseudo-control hedge on the alpha/beta/phi prefilters [rad/s^2]."),
    "integrators": (law.O_CHI, "Integrator states chi [rad s]."),
    "coefficient_bias": (law.O_BIAS,
                         "Estimated CX, CY, CZ biases (accelerometer minus model) [-]."),
    "moment_bias_rps2": (law.O_D2, "Estimated angular-acceleration bias d2 (p, q, r): "
                         "measured body-rate derivative minus the on-board model's at the "
                         "measured surfaces, low-passed [rad/s^2]."),
    "surface_demand_rad": (law.O_UDES,
                           "Unclipped law output (elevator, aileron, rudder) [rad]."),
})


class Diagnostics:
    """What the laws track and how well at one control step (SI, radians); read-only.

    Scalars: ``alpha_ref_rad``, ``beta_ref_rad``, ``phi_ref_rad``, ``nz_ref_g``,
    ``altitude_ref_m``, ``airspeed_ref_mps``, ``climb_rate_ref_mps``, ``heading_ref_rad``,
    ``alpha_cmd_rad``, ``lyapunov_v1``, ``lyapunov_v2``, ``lyapunov_v1_dot``,
    ``lyapunov_v2_dot`` (designed rates), ``lyapunov_v1_dot_model``,
    ``lyapunov_v2_dot_model`` (along the model at the measured surfaces),
    ``airspeed_error_mps``, ``thrust_gain_n``, ``thrust_model_n``; 3-tuples: ``z1``, ``z2``,
    ``x2d``, ``hedge``, ``integrators``, ``coefficient_bias``, ``moment_bias_rps2``,
    ``surface_demand_rad``.
    References a mode does not track are NaN. Built lazily from the kernel's output vector
    (a dataclass of 30 fields would cost more than the control law itself).
    """

    __slots__ = ("time_s", "mode", "_out")
    time_s: float
    mode: CustomMode

    def __init__(self, time_s: float, mode: CustomMode, out: np.ndarray):
        object.__setattr__(self, "time_s", float(time_s))
        object.__setattr__(self, "mode", mode)
        object.__setattr__(self, "_out", out)

    def __setattr__(self, name: str, value: object) -> None:
        raise AttributeError("Diagnostics is read-only")

    def as_dict(self) -> dict[str, object]:
        """All quantities by name (for telemetry and logs)."""
        d: dict[str, object] = {"time_s": self.time_s, "mode": self.mode}
        for name in _DIAG_SCALARS:
            d[name] = getattr(self, name)
        for name in _DIAG_VECTORS:
            d[name] = getattr(self, name)
        return d

    def __repr__(self) -> str:
        return f"Diagnostics(time_s={self.time_s!r}, mode={self.mode!r}, ...)"


def _scalar_property(index: int, doc: str) -> property:
    return property(lambda self: float(self._out[index]), doc=doc)


def _vector_property(index: int, doc: str) -> property:
    return property(lambda self: (float(self._out[index]), float(self._out[index + 1]),
                                  float(self._out[index + 2])), doc=doc)


for _name, (_i, _doc) in _DIAG_SCALARS.items():
    setattr(Diagnostics, _name, _scalar_property(_i, _doc))
for _name, (_i, _doc) in _DIAG_VECTORS.items():
    setattr(Diagnostics, _name, _vector_property(_i, _doc))
del _name, _i, _doc


def nav_to_array(nav: NavState, out: np.ndarray | None = None) -> np.ndarray:
    """The nav vector of the control kernel (layout ``law.N_*``)."""
    a = np.empty(law.N_N) if out is None else out
    f = nav.specific_force_b_mps2
    a[:] = (nav.alpha_rad, nav.beta_rad, nav.airspeed_mps, nav.phi_rad, nav.theta_rad,
            nav.psi_rad, nav.p_rps, nav.q_rps, nav.r_rps, nav.altitude_m, nav.climb_rate_mps,
            f[0], f[1], f[2], nav.elevator_rad, nav.aileron_rad, nav.rudder_rad, nav.throttle,
            nav.power_pct, nav.time_s)
    return a


@njit(cache=True)
def _finite_nav(a):
    for v in a:
        if not math.isfinite(v):
            return False
    return True


@dataclass(frozen=True)
class LawKernels:
    """The compiled functions the core calls: numba's dispatchers by default
    (:data:`NUMBA_KERNELS`); an ahead-of-time build of the same functions may stand in
    (``gcs_tools.flight.aot``: no numba set-up in a process that only flies)."""

    reset_memory: Callable[..., np.ndarray]
    """``law.reset_memory``."""
    enter_mode: Callable[..., np.ndarray]
    """``law.enter_mode``."""
    control_step: Callable[..., tuple[np.ndarray, np.ndarray]]
    """``law.control_step``."""
    finite_nav: Callable[[np.ndarray], bool]
    """True when every entry of a nav vector is finite."""


NUMBA_KERNELS = LawKernels(law.reset_memory, law.enter_mode, law.control_step, _finite_nav)
"""The default :class:`LawKernels`."""


@dataclass(frozen=True)
class CompiledState:
    """A core's law inputs and step clock for a compiled loop
    (:meth:`AutopilotCore.compiled_state`)."""

    law_params: np.ndarray
    """Packed control parameters (``ControlParams.to_array``, layout ``P_*``), read-only."""
    coefficients: np.ndarray
    """On-board aerodynamic model (``load_morelli``), read-only."""
    constants: np.ndarray
    """On-board aircraft constants (``AircraftConstants.to_array``)."""
    engine: np.ndarray
    """On-board engine tables (``load_engine``), read-only."""
    memory: np.ndarray
    """Copy of the controller memory (layout ``law.M_*``)."""
    targets: np.ndarray
    """Copy of the targets vector (``Targets.to_array``): the mode and references."""
    period_s: float
    """Control period [s]."""
    last_time_s: float
    """Time of the last law step [s]; NaN before the first."""
    next_time_s: float
    """Next control instant [s] (-inf before the first step)."""
    has_command: bool
    """True once a law step gave a command (frames before ``next_time_s`` would get it
    held)."""


def diagnostic_output_index(name: str) -> int:
    """Index in the law's output vector (``law.O_*``) of the scalar diagnostic ``name``
    (a :class:`Diagnostics` attribute, e.g. ``alpha_ref_rad``)."""
    return _DIAG_SCALARS[name][0]


class AutopilotCore:
    """The autopilot's state machine around the compiled control step (sans-IO)."""

    def __init__(self, params: ControlParams, constants: AircraftConstants | None = None,
                 kernels: LawKernels = NUMBA_KERNELS):
        self._k = kernels
        self._params = params.validate()
        self._constants = constants if constants is not None else AircraftConstants()
        self._p = self._params.to_array()
        self._ac = self._constants.to_array()
        self._coef = load_morelli()
        self._eng = load_engine()
        self._nav_buf = np.empty(law.N_N)
        self._mem: np.ndarray | None = None
        self._targets = Targets()
        self._tgt = self._targets.to_array()
        self._last_nav: NavState | None = None
        self._last_time: float | None = None
        self._next_time = -math.inf
        self._last: tuple[ActuatorCommand, Diagnostics] | None = None

    # --- read-only views -------------------------------------------------------------
    @property
    def params(self) -> ControlParams:
        """Active parameters."""
        return self._params

    @property
    def constants(self) -> AircraftConstants:
        """On-board nominal constants."""
        return self._constants

    @property
    def targets(self) -> Targets:
        """What the autopilot holds now."""
        return self._targets

    @property
    def mode(self) -> CustomMode:
        """Active mode."""
        return self._targets.mode

    @property
    def is_reset(self) -> bool:
        """True once :meth:`reset` has taken references from a state."""
        return self._mem is not None

    @property
    def last_diagnostics(self) -> Diagnostics | None:
        """The diagnostics of the last control step (None before the first step after a
        reset)."""
        return None if self._last is None else self._last[1]

    @property
    def last_nav(self) -> NavState | None:
        """The last state seen by :meth:`reset` or :meth:`step`."""
        return self._last_nav

    # --- lifecycle -------------------------------------------------------------------
    def warm_up(self) -> None:
        """Compile (or load from numba's cache) the control kernels now, on a synthetic
        level-flight frame, leaving the core untouched: ``autopilot.app.serve`` calls it
        before it opens its sockets, so a cold cache (a compile takes tens of seconds) cannot
        stall the first frames while the sockets' buffers fill. (A signed DO_SET_MODE once
        went unanswered in tests/test_signing_process.py after this was added: the test's
        station had not read its socket for 3 s, its receive buffer was full and the kernel
        dropped the ACK there -- a test artefact, not the warm-up; the test now drains it.)"""
        a = np.zeros(law.N_N)
        a[law.N_ALPHA], a[law.N_V], a[law.N_THETA] = 0.05, 200.0, 0.05
        a[law.N_ALT], a[law.N_FZ], a[law.N_THR], a[law.N_POWER] = 3000.0, -9.8, 0.3, 30.0
        mem = self._k.reset_memory(self._p, self._coef, self._ac, self._eng, a)
        self._k.enter_mode(self._p, self._coef, self._ac, self._eng, mem, a)
        self._k.control_step(self._p, self._coef, self._ac, self._eng, mem, a, self._tgt,
                         self._params.dt_s)

    def reset(self, nav: NavState, mode: CustomMode = CustomMode.ATTITUDE) -> None:
        """Start afresh at the state ``nav`` in ``mode``: every reference from the state
        (the present airspeed is the speed target until one is commanded)."""
        a = nav_to_array(nav, self._nav_buf)
        if not self._k.finite_nav(a) or not math.isfinite(nav.time_s):
            raise ValueError("reset: the navigation state has non-finite fields")
        self._mem = self._k.reset_memory(self._p, self._coef, self._ac, self._eng, a)
        speed = min(max(nav.airspeed_mps, self._params.airspeed_min_mps),
                    self._params.airspeed_max_mps)
        base = replace(Targets(), airspeed_mps=speed)
        self.set_targets(entry_targets(CustomMode(mode), nav, base, self._params))
        self._last_nav = nav
        self._last_time = None
        self._next_time = -math.inf
        self._last = None

    def step(self, nav: NavState) -> tuple[ActuatorCommand, Diagnostics]:
        """Run the laws on the frame ``nav`` (at the control rate, on ``nav.time_s``).

        The first call resets the core if :meth:`reset` was not called; a frame earlier than
        the last step (the plant was restarted) resets it in the current mode; a frame before
        the next control instant returns the held command; a frame with non-finite fields
        holds the last command (or the measured surfaces).
        """
        if self._mem is None:
            if (not self._k.finite_nav(nav_to_array(nav, self._nav_buf))
                    or not math.isfinite(nav.time_s)):
                return self._hold(nav)
            self.reset(nav)
        t = nav.time_s
        if self._last_time is not None and t < self._last_time:
            self.reset(nav, self._targets.mode)
        period = self._params.dt_s
        if self._last is not None and t < self._next_time - 1e-9 * period:
            return self._last
        a = nav_to_array(nav, self._nav_buf)
        if not self._k.finite_nav(a) or not math.isfinite(t):
            return self._hold(nav)
        dt = period if self._last_time is None else t - self._last_time
        dt = min(max(dt, 0.0), MAX_STEP_PERIODS * period)
        assert self._mem is not None
        mem, out = self._k.control_step(self._p, self._coef, self._ac, self._eng, self._mem, a,
                                    self._tgt, dt)
        return self._commit(mem, nav, out)

    def _commit(self, mem: np.ndarray, nav: NavState,
                out: np.ndarray) -> tuple[ActuatorCommand, Diagnostics]:
        """The law ran on ``nav`` with memory result ``mem`` and output ``out``."""
        t = nav.time_s
        self._mem = mem
        self._last_time = t
        # next control instant on the period grid through the last step
        self._next_time = t + self._params.dt_s
        self._last_nav = nav
        cmd = ActuatorCommand(float(out[law.O_DE]), float(out[law.O_DA]), float(out[law.O_DR]),
                              float(out[law.O_THR]))
        diag = self._diagnostics(t, out)
        self._last = (cmd, diag)
        return self._last

    # --- the compiled closed loop (gcs_tools.flight.kernel) --------------------------
    def compiled_state(self) -> CompiledState:
        """What a compiled loop needs to run :meth:`step`'s law where this core stands: the
        law's constant inputs, a copy of the controller memory and the step clock. The loop
        must reproduce :meth:`step` exactly (``law.control_step`` on ``nav_to_array`` of the
        decoded frame, ``dt`` as :meth:`step` computes it) and hand its last step back
        through :meth:`adopt_compiled_step`; targets and modes change only between such
        runs, through :func:`autopilot.commands.handle`."""
        if self._mem is None:
            raise RuntimeError("compiled_state before reset")
        return CompiledState(
            law_params=self._p, coefficients=self._coef, constants=self._ac,
            engine=self._eng, memory=self._mem.copy(), targets=self._tgt.copy(),
            period_s=self._params.dt_s,
            last_time_s=math.nan if self._last_time is None else self._last_time,
            next_time_s=self._next_time, has_command=self._last is not None)

    def adopt_compiled_step(self, memory: np.ndarray, nav: NavState,
                            out: np.ndarray) -> tuple[ActuatorCommand, Diagnostics]:
        """Continue after a compiled loop whose last law step ran on ``nav`` and left the
        controller memory ``memory`` and the output vector ``out`` (``law.O_*``): the core
        is then exactly as if :meth:`step` had taken every step itself (the returned
        command and diagnostics are that last step's)."""
        if self._mem is None:
            raise RuntimeError("adopt_compiled_step before reset")
        if memory.shape != (law.M_N,) or out.shape != (law.O_N,):
            raise ValueError(f"memory must have shape ({law.M_N},) and out ({law.O_N},)")
        return self._commit(np.array(memory, dtype=float), nav,
                            np.array(out, dtype=float))

    def _hold(self, nav: NavState) -> tuple[ActuatorCommand, Diagnostics]:
        if self._last is not None:
            return self._last
        cmd = ActuatorCommand(_finite_or(nav.elevator_rad), _finite_or(nav.aileron_rad),
                              _finite_or(nav.rudder_rad), _finite_or(nav.throttle, 0.5))
        out = np.full(law.O_N, math.nan)
        return cmd, self._diagnostics(nav.time_s, out)

    def _diagnostics(self, t: float, out: np.ndarray) -> Diagnostics:
        return Diagnostics(t, self._targets.mode, out)

    # --- state changes: autopilot.commands.handle validates, then calls these -------------
    def set_targets(self, targets: Targets) -> None:
        """Hold ``targets`` from the next step on (validated by :mod:`autopilot.commands`)."""
        self._targets = targets
        self._tgt = targets.to_array()

    def enter_mode(self, mode: CustomMode) -> None:
        """Switch to ``mode`` bumplessly at the last state seen (caller checked guards)."""
        nav = self._last_nav
        if nav is None or self._mem is None:
            raise RuntimeError("enter_mode before reset")
        a = nav_to_array(nav, self._nav_buf)
        self._mem = self._k.enter_mode(self._p, self._coef, self._ac, self._eng, self._mem, a)
        self.set_targets(entry_targets(mode, nav, self._targets, self._params))

    def set_params(self, params: ControlParams) -> None:
        """Adopt new (validated) parameters; the controller memory is kept."""
        self._params = params.validate()
        self._p = self._params.to_array()


def _finite_or(x: float, default: float = 0.0) -> float:
    return float(x) if math.isfinite(x) else default
