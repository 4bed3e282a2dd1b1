"""N flights through the compiled closed loop of :mod:`gcs_tools.flight.kernel`:
:func:`fly_batch` (``fly_segment`` for N aircraft in a ``prange``) and :class:`CompiledFleet`,
which stages the flights' arrays, calls the kernel from command time to command time and runs
THE command handler of each flight in between (``gcs_tools.flight.simulate`` flies one flight
as a fleet of one, ``gcs_tools.flight.batch.fly_many`` many)."""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

import numpy as np

from autopilot.control import law
from autopilot.nav import NavState
from autopilot.protocol import jit as nb
from gcs_tools.flight import kernel_env as ke
from gcs_tools.flight.aot.loader import aot_or
from gcs_tools.flight.kernel import (
    ENV_ERROR,
    NV_AIRSPEED,
    NV_ALPHA,
    NV_ALT,
    NV_BETA,
    NV_CLIMB,
    NV_DA,
    NV_DE,
    NV_DR,
    NV_EAST,
    NV_FX,
    NV_FY,
    NV_FZ,
    NV_LEF,
    NV_MACH,
    NV_N,
    NV_NORTH,
    NV_P,
    NV_PHI,
    NV_POWER,
    NV_PS,
    NV_PSI,
    NV_Q,
    NV_QBAR,
    NV_R,
    NV_THETA,
    NV_THROTTLE,
    NV_THRUST,
    NV_TIME,
    NV_U,
    NV_V,
    NV_W,
    PLANT_COLUMNS,
    PYTHON,
    REACHED,
    fill_still_air_wind_columns,
    fly_segment,
)

if TYPE_CHECKING:
    from gcs_tools.flight.simulate import Flight, SimulationError


def nav_state(nav: np.ndarray) -> NavState:
    """The ``NavState`` of decoded fields ``nav`` (``NV_*``), as the decoder builds it."""
    v = nav.tolist()
    return NavState(
        time_s=v[NV_TIME], alpha_rad=v[NV_ALPHA], beta_rad=v[NV_BETA],
        airspeed_mps=v[NV_AIRSPEED], phi_rad=v[NV_PHI], theta_rad=v[NV_THETA],
        psi_rad=v[NV_PSI], p_rps=v[NV_P], q_rps=v[NV_Q], r_rps=v[NV_R], north_m=v[NV_NORTH],
        east_m=v[NV_EAST], altitude_m=v[NV_ALT], climb_rate_mps=v[NV_CLIMB],
        specific_force_b_mps2=(v[NV_FX], v[NV_FY], v[NV_FZ]), elevator_rad=v[NV_DE],
        aileron_rad=v[NV_DA], rudder_rad=v[NV_DR], lef_rad=v[NV_LEF],
        throttle=v[NV_THROTTLE], power_pct=v[NV_POWER], thrust_n=v[NV_THRUST],
        mach=v[NV_MACH], qbar_pa=v[NV_QBAR], static_pressure_pa=v[NV_PS],
        velocity_b_mps=(v[NV_U], v[NV_V], v[NV_W]))


def record_maps() -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """``(cols, diag_cols, diag_idx, diag_scale)`` of :func:`fly_segment` for the record of
    ``gcs_tools.flight.simulate`` (its numeric column order)."""
    from autopilot.core import diagnostic_output_index
    from gcs_tools.flight import simulate as sim

    col = sim._COL
    cols = np.array([col[c] for c in PLANT_COLUMNS], dtype=np.int64)
    diag_cols = np.array([j for j, _, _ in sim._DIAG_COLUMNS], dtype=np.int64)
    diag_idx = np.array([diagnostic_output_index(n) for _, n, _ in sim._DIAG_COLUMNS],
                        dtype=np.int64)
    diag_scale = np.array([s for _, _, s in sim._DIAG_COLUMNS], dtype=float)
    return cols, diag_cols, diag_idx, diag_scale


@nb.njit(cache=True, parallel=True)
def fly_batch(which, ks, k_ends, n_rows, observed, row0, srow0, period_usec, plant_dt,
              plant_steps, params, xs, us, P, coef, ac, eng, mems, tgts, clocks, ys, navs,
              last_navs, outs, data, wire, states, cols, diag_cols, diag_idx, diag_scale,
              envs, env0, k_stop, status):
    """:func:`fly_segment` for the aircraft ``which`` in parallel (one row of every 2-D
    argument per aircraft; aircraft i's record rows are ``data[row0[i]:row0[i] +
    n_rows[i]]``, its state rows ``states[srow0[i]:srow0[i + 1]]``, its environment buffer
    ``envs[env0[i]:env0[i + 1]]``). Results in ``k_stop`` and ``status``."""
    for j in nb.prange(which.size):
        i = which[j]
        r0 = row0[i]
        n = n_rows[i]
        kk, st = fly_segment(
            ks[i], k_ends[i], n, observed[i] != 0, period_usec, plant_dt, plant_steps,
            params[i], xs[i], us[i], P[i], coef[i], ac[i], eng[i], mems[i], tgts[i], clocks[i],
            ys[i], navs[i], last_navs[i], outs[i], data[r0:r0 + n], wire[r0:r0 + n],
            states[srow0[i]:srow0[i + 1]], cols, diag_cols, diag_idx, diag_scale,
            envs[env0[i]:env0[i + 1]])
        k_stop[i] = kk
        status[i] = st


class CompiledFleet:
    """N ``gcs_tools.flight.simulate.Flight`` s (the house plant, with or without an active
    environment that ``kernel_env.compilable`` accepts) flown together: one :func:`fly_batch`
    call per command time of any of them, THE command handler of each in between
    (``Flight.apply_due``), and ``Flight.python_row`` for row 0 and any row the kernel hands
    back (the environment's state goes to its Python objects and back: ``kernel_env.store``
    and ``load``). Each flight's record becomes a view of one flat array; the results are
    those of ``simulate`` of each, bit for bit."""

    def __init__(self, flights: Sequence[Flight]) -> None:
        from gcs_tools.flight.simulate import (
            CONTROL_PERIOD_USEC,
            PLANT_STEPS_PER_PERIOD,
            new_record,
        )
        from sitl.plant import DEFAULT_PLANT_DT_S, N_OUTPUTS
        from sitl.state import N_STATE

        self.flights = list(flights)
        if any(f.env is not None and not ke.compilable(f.env) for f in self.flights):
            raise ValueError("CompiledFleet flies the house plant and the environments "
                             "kernel_env compiles only")
        n = len(self.flights)
        self.n_rows = np.array([f.n_rows for f in self.flights], dtype=np.int64)
        self.row0 = np.concatenate([[0], np.cumsum(self.n_rows)]).astype(np.int64)
        srows = np.array([f.n_rows if f.scenario.disturbed else 0 for f in self.flights])
        self.srow0 = np.concatenate([[0], np.cumsum(srows)]).astype(np.int64)
        if n == 1:  # one flight (simulate): its own record, allocated empty already
            self.data, self.wire = self.flights[0].data, self.flights[0].wire
        else:  # empty: every row a flight flies is written whole (the kernel's columns,
            # tests/test_compiled_loop.py, or python_row's), and a result reads those rows
            # only (the wind columns only when disturbed, when they are written too); no
            # NaN pass over the whole batch's record (441 MB for 200 x 60 s) before flying
            shape0 = new_record(0)
            rows = int(self.row0[-1])
            self.data = np.empty((rows, shape0[0].shape[1]))
            self.wire = np.empty((rows, shape0[1].shape[1]))
        # + the wind; empty: the kernel writes each row it flies, only those rows are read
        self.states = np.empty((int(self.srow0[-1]), N_STATE + 3))
        for i, f in enumerate(self.flights):
            r0, r1 = self.row0[i], self.row0[i + 1]
            f.data, f.wire = self.data[r0:r1], self.wire[r0:r1]
        width = max((f.params.size for f in self.flights), default=1)
        self.params = np.zeros((n, width))  # zero padding: the plant indexes by offsets
        for i, f in enumerate(self.flights):
            self.params[i, :f.params.size] = f.params
        self.period_usec = CONTROL_PERIOD_USEC
        self.plant_dt_s = DEFAULT_PLANT_DT_S
        self.plant_steps = PLANT_STEPS_PER_PERIOD
        self.xs = np.zeros((n, N_STATE))
        self.us = np.zeros((n, 4))
        self.ys = np.zeros((n, N_OUTPUTS))
        self.navs = np.zeros((n, NV_N))
        self.last_navs = np.zeros((n, NV_N))
        self.outs = np.zeros((n, law.O_N))
        self.clocks = np.zeros((n, 4))
        self.ks = np.zeros(n, dtype=np.int64)
        self.observed = np.zeros(n, dtype=np.int64)
        self.maps = record_maps()
        self.errors: list[SimulationError | None] = [None] * n
        self.done = np.zeros(n, dtype=bool)
        self.envs = np.zeros(0)  # the environment buffers, built after row 0 (_build_envs)
        self.env0 = np.zeros(n + 1, dtype=np.int64)
        self.env_stale = np.zeros(n, dtype=bool)  # Python flew a row since the last load

    def fly(self, bar: Any = None) -> list[SimulationError | None]:
        """Fly every flight to its end or its error (``None`` where it completed);
        ``bar.update(rows)`` as rows are flown."""
        from gcs_tools.flight.simulate import SimulationError

        for i, f in enumerate(self.flights):
            if f.env is None:
                continue  # row 0 in the kernel (_first_row)
            try:  # an environment's first step flies in Python (kernel_env.load)
                f.python_row(0)
                self.ks[i] = 1
            except SimulationError as e:
                self._stop(i, e)
            if bar is not None:
                bar.update(1)
            if self.ks[i] >= f.n_rows:
                self.done[i] = True
        self._build_envs()
        self._first_row(bar)
        while not self.done.all():
            which = [int(i) for i in np.flatnonzero(~self.done)]
            k_ends = np.zeros_like(self.ks)
            # the next command row of any aircraft: all fly there together
            t_next = min(max(self.flights[i].next_command_row(), int(self.ks[i]))
                         for i in which)
            for i in which:
                k_ends[i] = max(t_next, int(self.ks[i]))
            k_stop, status = self._call(np.array(which, dtype=np.int64), k_ends)
            for i in which:
                self._continue(i, int(k_stop[i]), int(status[i]), bar)
        return self.errors

    def _first_row(self, bar: Any) -> None:
        """Row 0 (no environment) as ``Flight.python_row(0)``: the kernel observes it, the
        core resets on the decoded frame, the commands due at 0 s are applied; a row handed
        back goes to ``python_row(0)``."""
        which = np.array([i for i, f in enumerate(self.flights)
                          if f.env is None and not self.done[i]], dtype=np.int64)
        if which.size == 0:
            return
        k_stop, status = self._call(which, np.zeros_like(self.ks))
        for i in which.tolist():
            f = self.flights[i]
            if status[i] == REACHED:
                f.core.reset(nav_state(self.navs[i]))
            self._continue(i, int(k_stop[i]), int(status[i]), bar)

    def _build_envs(self) -> None:
        """The environment buffers of the flights still flying, one flat array."""
        bufs = [ke.buffer(f.env, f.n_rows) if f.env is not None and not self.done[i]
                else np.zeros(0) for i, f in enumerate(self.flights)]
        self.env0 = np.concatenate([[0], np.cumsum([b.size for b in bufs])]).astype(np.int64)
        self.envs = np.concatenate(bufs) if bufs else np.zeros(0)
        for i, f in enumerate(self.flights):
            if bufs[i].size:
                self.params[i, :f.env.params.size] = f.env.params

    def _env(self, i: int) -> np.ndarray:
        return self.envs[self.env0[i]:self.env0[i + 1]]

    def _stop(self, i: int, error: SimulationError) -> None:
        self.errors[i] = error
        self.done[i] = True

    def stage_law(self) -> None:
        """Each flight's state, clock and ``core.compiled_state()`` into the kernel's arrays."""
        P, coef, ac, eng, mems, tgts = [], [], [], [], [], []
        for i, f in enumerate(self.flights):
            if self.done[i]:
                st = None
            else:  # before row 0 the core is not reset: no law inputs (not read then)
                st = f.core.compiled_state() if f.core.is_reset else None
                if self.env_stale[i]:
                    ke.load(f.env, self._env(i))
                    self.params[i, :f.env.params.size] = f.env.params
                    self.env_stale[i] = False
                self.xs[i] = f.x
                self.us[i] = f.u
                if st is not None:
                    self.clocks[i] = (st.last_time_s, st.next_time_s,
                                      1.0 if st.has_command else 0.0, st.period_s)
            P.append(None if st is None else st.law_params)
            coef.append(None if st is None else st.coefficients)
            ac.append(None if st is None else st.constants)
            eng.append(None if st is None else st.engine)
            mems.append(None if st is None else st.memory)
            tgts.append(None if st is None else st.targets)
        self._law = tuple(_stack(a, ndim) for a, ndim in zip((P, coef, ac, eng, mems, tgts),
                                                             _LAW_NDIM, strict=True))

    def _call(self, which: np.ndarray, k_ends: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        n = len(self.flights)
        self.stage_law()
        P2, coef2, ac2, eng2, mems2, tgts2 = self._law
        k_stop = np.zeros(n, dtype=np.int64)
        status = np.zeros(n, dtype=np.int64)
        cols, diag_cols, diag_idx, diag_scale = self.maps
        if which.size == 1:  # one aircraft: no parallel region (its idle thread would spin)
            i = int(which[0])
            fly = aot_or("fly_segment", fly_segment)  # the ahead-of-time build when current
            k_stop[i], status[i] = fly(*self.segment_args(i, int(k_ends[i])))
            return k_stop, status
        # numba's default schedule (one block of aircraft per thread): measured faster here
        # than handing them out one at a time (set_parallel_chunksize(1))
        fly_batch(which.astype(np.int64), self.ks, k_ends, self.n_rows, self.observed,
                  self.row0, self.srow0, self.period_usec, self.plant_dt_s, self.plant_steps,
                  self.params, self.xs, self.us, P2, coef2, ac2, eng2, mems2, tgts2,
                  self.clocks, self.ys, self.navs, self.last_navs, self.outs, self.data,
                  self.wire, self.states, cols, diag_cols, diag_idx, diag_scale, self.envs,
                  self.env0, k_stop, status)
        return k_stop, status

    def segment_args(self, i: int, k_end: int) -> tuple[Any, ...]:
        """:func:`fly_segment`'s arguments for aircraft ``i`` to row ``k_end`` (after
        :meth:`stage_law`; their types are the ahead-of-time build's signature)."""
        P2, coef2, ac2, eng2, mems2, tgts2 = self._law
        cols, diag_cols, diag_idx, diag_scale = self.maps
        r0, r1, s0, s1 = (int(v) for v in (self.row0[i], self.row0[i + 1],
                                           self.srow0[i], self.srow0[i + 1]))
        return (int(self.ks[i]), k_end, int(self.n_rows[i]), bool(self.observed[i] != 0),
                int(self.period_usec), float(self.plant_dt_s), int(self.plant_steps),
                self.params[i], self.xs[i], self.us[i], P2[i], coef2[i], ac2[i], eng2[i],
                mems2[i], tgts2[i], self.clocks[i], self.ys[i], self.navs[i],
                self.last_navs[i], self.outs[i], self.data[r0:r1], self.wire[r0:r1],
                self.states[s0:s1], cols, diag_cols, diag_idx, diag_scale,
                self.envs[self.env0[i]:self.env0[i + 1]])

    def _continue(self, i: int, k_stop: int, status: int, bar: Any) -> None:
        """Hand aircraft ``i``'s rows back to its Flight, then Python's part of the row."""
        from gcs_tools.flight.simulate import SimulationError
        from sitl.link import MESSAGES_PER_FRAME

        f = self.flights[i]
        k = int(self.ks[i])
        f.x = self.xs[i].copy()
        f.u = self.us[i].copy()
        if k_stop > k:  # rows k .. k_stop - 1 flown by the kernel
            n = k_stop - k
            f.core.adopt_compiled_step(self._law[4][i], nav_state(self.last_navs[i]),
                                       self.outs[i])
            f.modes.extend([f.core.targets.mode.name] * n)
            if f.scenario.disturbed:
                from sitl.state import N_STATE

                rows = self.states[self.srow0[i] + k:self.srow0[i] + k_stop]
                fill_still_air_wind_columns(f.data[k:k_stop], rows[:, :N_STATE],
                                            rows[:, N_STATE:])
            f.plant_seq = (f.plant_seq + MESSAGES_PER_FRAME * n) & 0xFF
            f.ap_seq = (f.ap_seq + n) & 0xFF
            if bar is not None:
                bar.update(n)
        try:
            if status == REACHED:
                f.apply_due(k_stop)
                self.ks[i], self.observed[i] = k_stop, 1
            elif status == ENV_ERROR:
                ke.raise_env_error(self._env(i))
            elif status == PYTHON:
                self.observed[i] = 0
                if f.env is not None:
                    ke.store(f.env, self._env(i), self.params[i, :f.env.params.size])
                    self.env_stale[i] = True
                f.python_row(k_stop)  # raises the Python loop's error (or flies the row)
                self.ks[i] = k_stop + 1
                if bar is not None:
                    bar.update(1)
            else:
                self.ks[i] = f.n_rows
        except SimulationError as e:
            self._stop(i, e)
            return
        if self.ks[i] >= f.n_rows:
            self.done[i] = True


_LAW_NDIM = (1, 1, 1, 3, 1, 1)  # CompiledState's law arrays' dimensions (row 0 placeholders)


def _stack(arrays: list[np.ndarray | None], ndim: int) -> np.ndarray:
    """Rows of one array per aircraft (zeros for the finished ones; ``ndim`` zeros of
    length 1 when none has one)."""
    shape = next((a.shape for a in arrays if a is not None), (1,) * ndim)
    out = np.zeros((len(arrays), *shape))
    for i, a in enumerate(arrays):
        if a is not None:
            out[i] = a
    return out
