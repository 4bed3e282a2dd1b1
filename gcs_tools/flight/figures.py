"""PNG figures of an offline run, in the layout of the paper's Figs. 5-14.

One figure per tracked group (response solid, filtered reference dashed, commanded target
dotted where it applies) and one of the surfaces and throttle. Matplotlib's object API on
an Agg canvas: no pyplot, so no global figure state and no display needed.

Made for speed on long records (a 300 s flight is 30,001 samples per line): the layout is
fixed in inches (``subplots_adjust``; matplotlib's constrained layout measured every tick
label of every axes once more before drawing, half of the time), and each line is drawn
through :func:`envelope`, the samples that are the minimum and the maximum of each of
:data:`ENVELOPE_BUCKETS` equal runs of samples: at most two points per pixel column of the
plot, so the drawn line, its peaks included, looks the same as the full one.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from gcs_tools.flight.simulate import SimulationResult

_DPI = 110
_WIDTH_IN = 7.5
_MARGINS_IN = {"left": 0.85, "right": 0.12, "bottom": 0.5, "top": 0.35, "gap": 0.15}
"""Fixed margins [in]: room for the y labels and tick labels, the x label, the title and the
gap between stacked axes (their tick labels are shared with the bottom one)."""
ENVELOPE_BUCKETS = 1500
"""Runs of samples per line whose minimum and maximum are drawn (:func:`envelope`): over
twice the plot's ~700 pixel columns at ``_DPI``."""


def envelope(t: np.ndarray, y: np.ndarray, buckets: int = ENVELOPE_BUCKETS
             ) -> tuple[np.ndarray, np.ndarray]:
    """The samples of ``(t, y)`` that are the smallest and the largest finite ``y`` of each
    of ``buckets`` consecutive equal runs, in time order (a run without a finite value keeps
    its first sample, a NaN: the line's gaps stay gaps); records of up to ``4 * buckets``
    samples, and the few samples after the last whole run, are kept whole."""
    n = y.size
    if n <= 4 * buckets:
        return t, y
    k = -(-n // buckets)
    whole = n // k * k
    runs = y[:whole].reshape(-1, k)
    finite = np.isfinite(runs)
    lo = np.where(finite, runs, np.inf).argmin(axis=1)
    hi = np.where(finite, runs, -np.inf).argmax(axis=1)
    idx = (np.stack([lo, hi], axis=1) + (np.arange(runs.shape[0]) * k)[:, None]).ravel()
    idx = np.unique(np.concatenate([idx, np.arange(whole, n)]))
    return t[idx], y[idx]


def _figure(rows: int, title: str):  # noqa: ANN202 - matplotlib types are not needed here
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    height_in = 2.2 * rows + 0.6
    m = _MARGINS_IN
    fig = Figure(figsize=(_WIDTH_IN, height_in), dpi=_DPI)
    FigureCanvasAgg(fig)
    axes_in = (height_in - m["bottom"] - m["top"] - (rows - 1) * m["gap"]) / rows
    fig.subplots_adjust(left=m["left"] / _WIDTH_IN, right=1.0 - m["right"] / _WIDTH_IN,
                        bottom=m["bottom"] / height_in, top=1.0 - m["top"] / height_in,
                        hspace=m["gap"] / axes_in)
    axes = fig.subplots(rows, 1, sharex=True, squeeze=False)[:, 0]
    fig.suptitle(title, fontsize=10, y=1.0 - 0.08 / height_in)
    for ax in axes:
        ax.grid(True, lw=0.4, alpha=0.6)
        ax.tick_params(labelsize=8)
    axes[-1].set_xlabel("t [s]", fontsize=9)
    return fig, axes


def _commanded(result: SimulationResult, variable: str) -> np.ndarray | None:
    """The commanded target of ``variable`` as a step signal (NaN before its first command)."""
    t = result.columns["t_s"]
    specs = [s for s in result.steps if s.variable == variable]
    if not specs:
        return None
    out = np.full(t.shape, np.nan)
    for s in specs:
        out[t >= s.at_s - 1e-9] = s.target
    return out


def _commanded_climb_rate(result: SimulationResult) -> np.ndarray | None:
    """The ideal ramp of each altitude command (``s |climb rate|`` until the ramp ends)."""
    c = result.columns
    t = c["t_s"]
    specs = [s for s in result.steps if s.variable == "altitude"]
    if not specs:
        return None
    out = np.full(t.shape, np.nan)
    for s in specs:
        k0 = int(np.searchsorted(t, s.at_s - 1e-9))
        if k0 >= t.size:
            continue
        h0 = s.previous if np.isfinite(s.previous) else c["altitude_m"][k0]
        d = s.target - h0
        end = s.at_s + abs(d) / abs(s.climb_rate_mps)
        after = t >= t[k0]
        out[after] = 0.0
        out[after & (t <= end)] = np.copysign(abs(s.climb_rate_mps), d)
    return out


def _panel(ax, t: np.ndarray, y: np.ndarray, ref: np.ndarray | None, label: str,
           ylabel: str, cmd: np.ndarray | None = None) -> None:
    ax.plot(*envelope(t, y), lw=1.2, color="C0", label=label)
    if ref is not None and np.any(np.isfinite(ref)):
        ax.plot(*envelope(t, ref), lw=1.0, ls="--", color="C3", label=f"{label} ref")
    if cmd is not None:
        ax.plot(*envelope(t, cmd), lw=0.9, ls=":", color="k", label=f"{label} cmd")
    ax.set_ylabel(ylabel, fontsize=9)
    ax.legend(fontsize=7, loc="best")


def write_figures(result: SimulationResult, out_dir: Path) -> list[Path]:
    """Write the five figures (six for a disturbed run: :data:`WIND_FIGURE`); returns their
    paths."""
    c = result.columns
    t = c["t_s"]
    name = result.scenario.name
    written = []

    def save(fig, fname: str) -> None:
        p = out_dir / fname
        fig.savefig(p)
        written.append(p)

    fig, ax = _figure(3, f"{name}: attitude")
    _panel(ax[0], t, c["alpha_deg"], c["alpha_ref_deg"], "alpha", "alpha [deg]",
           _commanded(result, "alpha"))
    _panel(ax[1], t, c["beta_deg"], c["beta_ref_deg"], "beta", "beta [deg]",
           _commanded(result, "beta"))
    _panel(ax[2], t, c["phi_deg"], c["phi_ref_deg"], "phi", "roll [deg]",
           _commanded(result, "roll"))
    save(fig, "attitude.png")

    fig, ax = _figure(2, f"{name}: load factor")
    _panel(ax[0], t, c["nz_g"], c["nz_ref_g"], "n_z", "n_z [g]", _commanded(result, "nz"))
    _panel(ax[1], t, c["alpha_deg"], c["alpha_ref_deg"], "alpha", "alpha [deg]")
    save(fig, "load_factor.png")

    fig, ax = _figure(2, f"{name}: altitude")
    _panel(ax[0], t, c["altitude_m"], c["altitude_ref_m"], "H", "altitude [m]",
           _commanded(result, "altitude"))
    _panel(ax[1], t, c["climb_rate_mps"], c["climb_rate_ref_mps"], "H_dot", "climb rate [m/s]",
           _commanded_climb_rate(result))
    save(fig, "altitude.png")

    fig, ax = _figure(2, f"{name}: airspeed")
    _panel(ax[0], t, c["airspeed_mps"], c["airspeed_ref_mps"], "V", "airspeed [m/s]",
           _commanded(result, "airspeed"))
    _panel(ax[1], t, c["altitude_m"], None, "H", "altitude [m]")
    save(fig, "airspeed.png")

    fig, ax = _figure(4, f"{name}: surfaces and throttle")
    _panel(ax[0], t, c["elevator_deg"], None, "elevator", "elevator [deg]")
    _panel(ax[1], t, c["aileron_deg"], None, "aileron", "aileron [deg]")
    _panel(ax[2], t, c["rudder_deg"], None, "rudder", "rudder [deg]")
    _panel(ax[3], t, c["throttle"], None, "throttle", "throttle [-]")
    save(fig, "surfaces.png")

    if "wind_n_mps" in c:  # a disturbed run: the sky it flew in (the paper has no wind)
        fig, ax = _figure(4, f"{name}: wind at the aircraft and the tracked states")
        ax[0].plot(*envelope(t, c["wind_n_mps"]), lw=0.9, label="wind N")
        ax[0].plot(*envelope(t, c["wind_e_mps"]), lw=0.9, label="wind E")
        ax[0].plot(*envelope(t, c["wind_d_mps"]), lw=0.9, label="wind D")
        ax[0].set_ylabel("wind, NED [m/s]", fontsize=9)
        ax[0].legend(fontsize=7, loc="best")
        _panel(ax[1], t, c["altitude_m"], c["altitude_ref_m"], "H", "altitude [m]",
               _commanded(result, "altitude"))
        _panel(ax[2], t, c["airspeed_mps"], c["airspeed_ref_mps"], "V", "airspeed [m/s]",
               _commanded(result, "airspeed"))
        ax[2].plot(*envelope(t, c["ground_speed_mps"]), lw=0.8, color="C2",
                   label="ground speed")
        ax[2].legend(fontsize=7, loc="best")
        _panel(ax[3], t, c["beta_deg"], c["beta_ref_deg"], "beta", "beta [deg]",
               _commanded(result, "beta"))
        save(fig, WIND_FIGURE)
    return written


WIND_FIGURE = "wind.png"
"""The extra figure of a run with a ``disturbances:`` or ``uncertainty:`` section."""
