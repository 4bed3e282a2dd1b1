"""PNG figures of an offline run, in the layout of the paper's Figs. 5-14.

One figure per tracked group (response solid, filtered reference dashed, commanded target
dotted where it applies) and one of the surfaces and throttle. What each figure shows is a
plain description, :func:`figure_specs` (files, titles, panels, traces and their legends);
:func:`render_figures` draws the descriptions with matplotlib's object API on an Agg canvas
(no pyplot, so no global figure state and no display needed).

Made for speed on long records (a 300 s flight is 30,001 samples per line):

- one :class:`matplotlib.figure.Figure` with :data:`MAX_ROWS` stacked axes is laid out
  again for each file (the unused axes hidden) instead of a new figure per file: making the
  axes and their tick artists was about half of matplotlib's work (profiled), and this makes
  them once per axes (4) rather than once per panel (13);
- the layout is fixed in inches (matplotlib's constrained layout measures every tick label
  of every axes once more before drawing), and so are the axis labels' offsets (its
  automatic label placement measures every tick label a second time at each draw);
- each line is drawn through :func:`envelope`, the M4 aggregation of Jugel et al., "M4: A
  Visualization-Oriented Time Series Data Aggregation", PVLDB 7(10), 2014: per pixel column
  of the plot, the first, last, smallest and largest samples, at most four points per column
  for a line that rasterizes like the full one (its peaks and gaps included);
- the ticks, grid lines and tick labels of each axes are drawn by
  :class:`gcs_tools.flight.figure_ticks.AxesTicks` (matplotlib's own locator, formatter,
  transforms and tick markers; one grid line and one marker line per axis, pooled label
  texts, nothing measured; the same pixels as matplotlib's axis drawing, tested) instead of
  matplotlib's five artists per tick, made on first use, each label measured before it is
  drawn;
- the PNGs are taken from the canvas as RGB (the figure is opaque: the same pixels as
  ``savefig``'s RGBA) and written with zlib level 1 (:data:`PNG_COMPRESS_LEVEL`) in a writer
  thread while the next file is drawn (PIL's encoder releases the GIL).

What is left is mostly matplotlib's text (~1 ms per label, ~170 labels for five files: font
lookup, layout and hinted glyph rendering in ``ft2font``) and its import. The figure step of
a 300 s flight (``benchmarks/bench_figures.py``) is matplotlib's import (~1.9 G instructions,
fixed) plus :func:`write_figures` (2.5 G now; 3.1 G before these ticks and the RGB writer,
4.3 G for the first figure-per-file code; counted with ``valgrind --tool=cachegrind``, where
PIL's PNG filter, ~0.8 G, weighs more than its ~15 ms per file).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:
    from gcs_tools.flight.simulate import SimulationResult

DPI = 110
"""Pixels per inch of the PNGs."""
WIDTH_IN = 7.5
"""Figure width [in] (825 px)."""
ROW_HEIGHT_IN = 2.2
"""Figure height per panel [in]; plus :data:`_EXTRA_HEIGHT_IN`."""
_EXTRA_HEIGHT_IN = 0.6
_MARGINS_IN = {"left": 0.85, "right": 0.12, "bottom": 0.5, "top": 0.35, "gap": 0.15}
"""Fixed margins [in]: room for the y labels and tick labels, the x label, the title and the
gap between stacked axes (their tick labels are shared with the bottom one)."""
_YLABEL_IN = 0.55
"""Right edge of the (vertical) y labels left of the axes [in]: clear of 8 pt tick labels up
to ~8 characters wide (the widest of the paper scenarios' figures, "-0.25", is 5)."""
_XLABEL_IN = 0.264
"""Top of the x label below the axes [in]: under the tick labels, where matplotlib put it."""
MAX_ROWS = 4
"""Most panels in one figure."""
X_MARGIN = 0.05
"""Room left and right of the time range, as a fraction of it (matplotlib's default
``axes.xmargin``, set explicitly so the pixel columns of :func:`envelope` are known)."""
PNG_COMPRESS_LEVEL = 1
"""zlib level of the PNGs: ~0.7x the encoding time of the default level (6) for files ~17 %
larger (~80 kB)."""
WIND_FIGURE = "wind.png"
"""The extra figure of a run with a ``disturbances:`` or ``uncertainty:`` section."""


@dataclass(frozen=True)
class Trace:
    """One line of a panel."""

    label: str
    """Legend text."""
    y: np.ndarray
    """Values at the record's times (NaN: no line there)."""
    color: str
    """Matplotlib colour."""
    width_pt: float
    """Line width [pt]."""
    style: str = "-"
    """Matplotlib line style: ``-`` response, ``--`` reference, ``:`` commanded target."""


@dataclass(frozen=True)
class Panel:
    """One stacked axes: its y label and its lines (a legend of their labels)."""

    ylabel: str
    traces: tuple[Trace, ...]


@dataclass(frozen=True)
class FigureSpec:
    """One PNG file: its name, title and panels, top to bottom, over the time ``t``."""

    file: str
    title: str
    t: np.ndarray
    panels: tuple[Panel, ...]


def pixel_columns(t: np.ndarray, t_lim: tuple[float, float], x0_px: float, width_px: float
                  ) -> np.ndarray:
    """The pixel column (index of the display pixel, ``floor`` of its x [px]) in which each
    time of ``t`` is drawn on an axes spanning ``t_lim`` over ``width_px`` from ``x0_px``."""
    scale = width_px / (t_lim[1] - t_lim[0])
    return np.floor(x0_px + (t - t_lim[0]) * scale).astype(np.int64)


def envelope(t: np.ndarray, y: np.ndarray, column: np.ndarray
             ) -> tuple[np.ndarray, np.ndarray]:
    """M4 aggregation (Jugel et al. 2014) of ``(t, y)`` drawn in pixel columns ``column``
    (non-decreasing, :func:`pixel_columns`): of each run of samples in one column, the
    first and the last sample and the first smallest and first largest finite ``y``, in time
    order. A column's first or last sample that is NaN is kept (the line's gaps stay gaps; a
    column without a finite value keeps only NaNs). Records of at most four samples per
    column are returned whole (the same objects)."""
    n = y.size
    starts = np.flatnonzero(np.r_[True, column[1:] != column[:-1]])
    if n <= 4 * starts.size:
        return t, y
    ends = np.r_[starts[1:], n] - 1
    run_of = np.repeat(np.arange(starts.size), np.diff(np.r_[starts, n]))
    finite = np.isfinite(y)
    picks = [starts, ends]
    for fill, reduce in ((np.inf, np.minimum), (-np.inf, np.maximum)):
        v = np.where(finite, y, fill)
        at = np.flatnonzero(v == reduce.reduceat(v, starts)[run_of])
        picks.append(at[np.r_[True, run_of[at[1:]] != run_of[at[:-1]]]])  # first per run
    idx = np.unique(np.concatenate(picks))
    return t[idx], y[idx]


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


def _tracked(y: np.ndarray, ref: np.ndarray | None, label: str, ylabel: str,
             cmd: np.ndarray | None = None) -> Panel:
    """A tracked variable: response, filtered reference (when it has values), target."""
    traces = [Trace(label, y, "C0", 1.2)]
    if ref is not None and np.any(np.isfinite(ref)):
        traces.append(Trace(f"{label} ref", ref, "C3", 1.0, "--"))
    if cmd is not None:
        traces.append(Trace(f"{label} cmd", cmd, "k", 0.9, ":"))
    return Panel(ylabel, tuple(traces))


def figure_specs(result: SimulationResult) -> list[FigureSpec]:
    """What the figures of ``result`` show: five files (six for a disturbed run:
    :data:`WIND_FIGURE`)."""
    c = result.columns
    t = c["t_s"][:result.rows]
    name = result.scenario.name

    def cmd(variable: str) -> np.ndarray | None:
        return _commanded(result, variable)

    specs = [
        FigureSpec("attitude.png", f"{name}: attitude", t, (
            _tracked(c["alpha_deg"], c["alpha_ref_deg"], "alpha", "alpha [deg]", cmd("alpha")),
            _tracked(c["beta_deg"], c["beta_ref_deg"], "beta", "beta [deg]", cmd("beta")),
            _tracked(c["phi_deg"], c["phi_ref_deg"], "phi", "roll [deg]", cmd("roll")))),
        FigureSpec("load_factor.png", f"{name}: load factor", t, (
            _tracked(c["nz_g"], c["nz_ref_g"], "n_z", "n_z [g]", cmd("nz")),
            _tracked(c["alpha_deg"], c["alpha_ref_deg"], "alpha", "alpha [deg]"))),
        FigureSpec("altitude.png", f"{name}: altitude", t, (
            _tracked(c["altitude_m"], c["altitude_ref_m"], "H", "altitude [m]",
                     cmd("altitude")),
            _tracked(c["climb_rate_mps"], c["climb_rate_ref_mps"], "H_dot", "climb rate [m/s]",
                     _commanded_climb_rate(result)))),
        FigureSpec("airspeed.png", f"{name}: airspeed", t, (
            _tracked(c["airspeed_mps"], c["airspeed_ref_mps"], "V", "airspeed [m/s]",
                     cmd("airspeed")),
            _tracked(c["altitude_m"], None, "H", "altitude [m]"))),
        FigureSpec("surfaces.png", f"{name}: surfaces and throttle", t, (
            _tracked(c["elevator_deg"], None, "elevator", "elevator [deg]"),
            _tracked(c["aileron_deg"], None, "aileron", "aileron [deg]"),
            _tracked(c["rudder_deg"], None, "rudder", "rudder [deg]"),
            _tracked(c["throttle"], None, "throttle", "throttle [-]"))),
    ]
    if "wind_n_mps" in c:  # a disturbed run: the sky it flew in (the paper has no wind)
        wind = Panel("wind, NED [m/s]", tuple(
            Trace(f"wind {axis}", c[f"wind_{axis.lower()}_mps"], color, 0.9)
            for axis, color in (("N", "C0"), ("E", "C1"), ("D", "C2"))))
        airspeed = _tracked(c["airspeed_mps"], c["airspeed_ref_mps"], "V", "airspeed [m/s]",
                            cmd("airspeed"))
        airspeed = Panel(airspeed.ylabel, airspeed.traces + (
            Trace("ground speed", c["ground_speed_mps"], "C2", 0.8),))
        specs.append(FigureSpec(WIND_FIGURE, f"{name}: wind at the aircraft and the tracked "
                                "states", t, (
            wind,
            _tracked(c["altitude_m"], c["altitude_ref_m"], "H", "altitude [m]",
                     cmd("altitude")),
            airspeed,
            _tracked(c["beta_deg"], c["beta_ref_deg"], "beta", "beta [deg]", cmd("beta")))))
    return specs


class _Sheet:
    """One figure of :data:`MAX_ROWS` stacked axes sharing the time axis, laid out again for
    each :class:`FigureSpec` (the axes below its panels hidden)."""

    def __init__(self) -> None:
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure
        from matplotlib.transforms import ScaledTranslation

        from gcs_tools.flight.figure_ticks import AxesTicks

        self.fig = Figure(figsize=(WIDTH_IN, ROW_HEIGHT_IN * MAX_ROWS + _EXTRA_HEIGHT_IN),
                          dpi=DPI)
        self.canvas = FigureCanvasAgg(self.fig)
        self.axes: list[Any] = []
        self.ticks: list[AxesTicks] = []
        for _ in range(MAX_ROWS):
            ax = self.fig.add_axes((0.0, 0.0, 1.0, 1.0),
                                   sharex=self.axes[0] if self.axes else None)
            self.ticks.append(AxesTicks(ax, label_pt=8.0, grid_width_pt=0.4, grid_alpha=0.6))
            # Labels at fixed offsets from the axes (matplotlib's automatic placement
            # measures every tick label a second time at each draw).
            ax.yaxis.set_label_coords(0.0, 0.5, transform=ax.transAxes + ScaledTranslation(
                -_YLABEL_IN, 0.0, self.fig.dpi_scale_trans))
            ax.xaxis.set_label_coords(0.5, 0.0, transform=ax.transAxes + ScaledTranslation(
                0.0, -_XLABEL_IN, self.fig.dpi_scale_trans))
            self.axes.append(ax)

    def _layout(self, rows: int, title: str) -> list[Any]:
        """Size the figure for ``rows`` panels and empty and place their axes."""
        m = _MARGINS_IN
        height_in = ROW_HEIGHT_IN * rows + _EXTRA_HEIGHT_IN
        self.fig.set_size_inches(WIDTH_IN, height_in)
        axes_in = (height_in - m["bottom"] - m["top"] - (rows - 1) * m["gap"]) / rows
        self.fig.suptitle(title, fontsize=10, y=1.0 - 0.08 / height_in)
        for i, ax in enumerate(self.axes):
            ax.set_visible(i < rows)
            if i >= rows:
                continue
            for line in list(ax.lines):
                line.remove()
            if ax.get_legend() is not None:
                ax.get_legend().remove()
            ax.relim()
            bottom_in = height_in - m["top"] - (i + 1) * axes_in - i * m["gap"]
            ax.set_position((m["left"] / WIDTH_IN, bottom_in / height_in,
                             1.0 - (m["left"] + m["right"]) / WIDTH_IN, axes_in / height_in))
            last = i == rows - 1
            self.ticks[i].x_labels = last
            ax.set_xlabel("t [s]" if last else "", fontsize=9)
        return self.axes[:rows]

    def draw(self, spec: FigureSpec, path: Path) -> None:
        """Draw ``spec`` and write it as the PNG ``path``."""
        write_png(self.render(spec), path)

    def render(self, spec: FigureSpec) -> Any:
        """Draw ``spec``; returns its pixels as a PIL RGB image (a copy: the canvas is
        drawn again for the next file)."""
        axes = self._layout(len(spec.panels), spec.title)
        t = spec.t
        span = float(t[-1] - t[0]) or 1.0
        t_lim = (float(t[0]) - X_MARGIN * span, float(t[-1]) + X_MARGIN * span)
        axes[0].set_xlim(t_lim)
        box = axes[0].bbox  # display pixels; every panel has the same x extent
        column = pixel_columns(t, t_lim, box.x0, box.width)
        for ax, panel in zip(axes, spec.panels, strict=True):
            for tr in panel.traces:
                ax.plot(*envelope(t, tr.y[:t.size], column), lw=tr.width_pt, ls=tr.style,
                        color=tr.color, label=tr.label)
            ax.set_ylabel(panel.ylabel, fontsize=9)
            ax.legend(fontsize=7, loc="best")
        canvas = self.canvas
        canvas.draw()
        from PIL import Image

        # The figure is opaque (white face, like savefig's): RGB is the same picture as
        # matplotlib's RGBA PNG with a quarter less to filter and compress.
        pixels = canvas.buffer_rgba()  # rows top down
        height_px, width_px = pixels.shape[:2]
        return Image.frombuffer("RGBA", (width_px, height_px), pixels, "raw", "RGBA", 0,
                                1).convert("RGB")


def write_png(image: Any, path: Path) -> None:
    """Write the PIL ``image`` as the PNG ``path`` at :data:`PNG_COMPRESS_LEVEL`, with the
    resolution and ``Software`` text that matplotlib's ``savefig`` writes."""
    import matplotlib
    from PIL.PngImagePlugin import PngInfo

    info = PngInfo()
    info.add_text("Software", f"Matplotlib version{matplotlib.__version__}, "
                  "https://matplotlib.org/")
    image.save(path, format="png", compress_level=PNG_COMPRESS_LEVEL, dpi=(DPI, DPI),
               pnginfo=info)


def render_figures(specs: list[FigureSpec], out_dir: Path) -> list[Path]:
    """Write ``specs`` as PNGs into ``out_dir`` (one figure, laid out again for each);
    returns their paths."""
    from concurrent.futures import ThreadPoolExecutor

    for spec in specs:
        if not 1 <= len(spec.panels) <= MAX_ROWS:
            raise ValueError(f"{spec.file}: {len(spec.panels)} panels (1 to {MAX_ROWS})")
    sheet = _Sheet()
    written = [out_dir / spec.file for spec in specs]
    # PIL's PNG encoder releases the GIL: each file is filtered, compressed and written in
    # this thread while the next one is drawn (the wall time, not the CPU time, drops).
    with ThreadPoolExecutor(max_workers=1) as writer:
        pending = [writer.submit(write_png, sheet.render(spec), path)
                   for spec, path in zip(specs, written, strict=True)]
        for job in pending:
            job.result()  # a failed write raises here
    return written


def write_figures(result: SimulationResult, out_dir: Path) -> list[Path]:
    """Write the five figures (six for a disturbed run: :data:`WIND_FIGURE`) of ``result``
    into ``out_dir``; returns their paths."""
    return render_figures(figure_specs(result), out_dir)
