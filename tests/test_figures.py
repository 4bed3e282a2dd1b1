"""The figures (``gcs_tools.flight.figures``): the M4 line decimation keeps each pixel
column's first, last, smallest and largest samples (gaps kept, short records untouched);
the files show every panel, trace and legend of the run; the one reused figure draws each
file as a fresh one would."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from PIL import Image

from gcs_tools.flight import figures
from gcs_tools.flight.figures import envelope, figure_specs, pixel_columns, render_figures
from gcs_tools.flight.metrics import StepSpec
from gcs_tools.flight.scenario import load_scenario
from gcs_tools.flight.simulate import COLUMNS, DISTURBED_COLUMNS, SimulationResult

REPO = Path(__file__).resolve().parents[1]
N_300S = 30_001
"""Samples of a 300 s flight at 100 Hz."""


def _columns_of(t: np.ndarray) -> np.ndarray:
    """The pixel columns of a panel of the figures (825 px wide, ~718 px of axes)."""
    span = t[-1] - t[0]
    t_lim = (t[0] - figures.X_MARGIN * span, t[-1] + figures.X_MARGIN * span)
    return pixel_columns(t, t_lim, 93.5, 718.3)


def test_envelope_keeps_each_pixel_columns_first_last_min_max() -> None:
    rng = np.random.default_rng(7)
    t = np.arange(N_300S) * 0.01
    y = np.cumsum(rng.normal(size=t.size))
    y[12_345] = 1e3  # a one-sample spike must survive
    y[20_000:20_400] = np.nan  # a gap (a target before its first command) must stay one
    column = _columns_of(t)
    te, ye = envelope(t, y, column)
    kept = np.searchsorted(t, te)
    assert np.array_equal(t[kept], te) and np.all(np.diff(te) > 0)
    assert np.array_equal(y[kept], ye, equal_nan=True)
    columns = np.unique(column)
    assert 600 < columns.size < 720 and ye.size <= 4 * columns.size < y.size
    for c in columns:  # every pixel column: the same extremes, first and last sample
        data, drawn = y[column == c], ye[column[kept] == c]
        assert np.array_equal(drawn[[0, -1]], data[[0, -1]], equal_nan=True)
        if np.isfinite(data).any():
            assert np.nanmin(drawn) == np.nanmin(data) and np.nanmax(drawn) == np.nanmax(data)
        else:
            assert np.isnan(drawn).all()
    assert np.nanmax(ye) == 1e3 and np.isnan(ye[(te > 200.05) & (te < 203.95)]).all()


def test_envelope_keeps_gaps_and_short_records() -> None:
    t = np.arange(N_300S) * 0.01
    y = np.where(t < 50.0, np.nan, 2.0)  # a command target: NaN before its first command
    te, ye = envelope(t, y, _columns_of(t))
    assert np.isnan(ye[te < 49.9]).all() and (ye[te >= 50.0] == 2.0).all()
    assert np.isnan(ye).any() and ye.size < y.size // 10
    short_t, short_y = np.arange(2000) * 0.01, np.arange(2000.0) ** 2  # <= 4 per column
    same_t, same_y = envelope(short_t, short_y, _columns_of(short_t))
    assert same_t is short_t and same_y is short_y


def _result(disturbed: bool) -> SimulationResult:
    """A 300 s record of random walks, with the altitude command of paper-altitude."""
    rng = np.random.default_rng(3)
    names = [c for c in COLUMNS if c != "mode"] + (list(DISTURBED_COLUMNS) if disturbed else [])
    columns = {c: np.cumsum(rng.normal(size=N_300S)) for c in names}
    columns["t_s"] = np.arange(N_300S) * 0.01
    steps = [StepSpec(1, "altitude", 5.0, 4000.0, climb_rate_mps=20.0, previous=4500.0),
             StepSpec(2, "roll", 100.0, 30.0)]
    return SimulationResult(scenario=load_scenario(REPO / "scenarios/paper-altitude.yaml"),
                            trim={}, columns=columns, modes=["AUTOPILOT"] * N_300S, wire={},
                            applied=[], steps=steps)


def test_figures_show_every_panel_and_legend() -> None:
    specs = {s.file: s for s in figure_specs(_result(disturbed=False))}
    assert list(specs) == ["attitude.png", "load_factor.png", "altitude.png", "airspeed.png",
                           "surfaces.png"]
    panels = {f: [(p.ylabel, [tr.label for tr in p.traces]) for p in s.panels]
              for f, s in specs.items()}
    assert panels["attitude.png"] == [("alpha [deg]", ["alpha", "alpha ref"]),
                                      ("beta [deg]", ["beta", "beta ref"]),
                                      ("roll [deg]", ["phi", "phi ref", "phi cmd"])]
    assert panels["altitude.png"] == [("altitude [m]", ["H", "H ref", "H cmd"]),
                                      ("climb rate [m/s]", ["H_dot", "H_dot ref", "H_dot cmd"])]
    assert [p[0] for p in panels["surfaces.png"]] == [
        "elevator [deg]", "aileron [deg]", "rudder [deg]", "throttle [-]"]
    assert specs["altitude.png"].title == "paper-altitude: altitude"
    ramp = specs["altitude.png"].panels[1].traces[2].y  # -20 m/s from 5 s to 30 s, then 0
    t = specs["altitude.png"].t
    assert np.isnan(ramp[t < 4.99]).all() and (ramp[(t > 5.0) & (t < 29.99)] == -20.0).all()
    assert (ramp[t > 30.01] == 0.0).all()
    wind = figure_specs(_result(disturbed=True))[-1]
    assert wind.file == figures.WIND_FIGURE
    assert [[tr.label for tr in p.traces] for p in wind.panels] == [
        ["wind N", "wind E", "wind D"], ["H", "H ref", "H cmd"],
        ["V", "V ref", "ground speed"], ["beta", "beta ref"]]


def test_reused_figure_draws_each_file_as_a_fresh_one(tmp_path: Path) -> None:
    specs = figure_specs(_result(disturbed=True))
    written = render_figures(specs, tmp_path)
    assert [p.name for p in written] == [s.file for s in specs] and len(written) == 6
    for path, spec in zip(written, specs, strict=True):
        with Image.open(path) as im:
            rows = len(spec.panels)
            assert im.format == "PNG" and im.size == (
                825, round((figures.ROW_HEIGHT_IN * rows + 0.6) * figures.DPI))
    alone = tmp_path / "alone"
    alone.mkdir()
    render_figures([specs[1]], alone)  # load_factor, drawn after attitude in the set
    with Image.open(written[1]) as a, Image.open(alone / specs[1].file) as b:
        assert np.array_equal(np.asarray(a), np.asarray(b))


def _offset_spec() -> figures.FigureSpec:
    """Panels whose labels need matplotlib's offset texts: a time axis far from zero
    ("+1e5"), a small swing on a large value ("+4.5e3"), a tiny one ("1e-6"), negatives."""
    t = 1e5 + np.arange(3001) * 0.01
    wave = np.sin(t / 3.0)
    return figures.FigureSpec("offsets.png", "offsets", t, (
        figures.Panel("altitude [m]", (figures.Trace("H", 4500.0 + 1e-3 * wave, "C0", 1.2),)),
        figures.Panel("tiny [-]", (figures.Trace("e", 1e-6 * wave, "C3", 1.0, "--"),)),
        figures.Panel("beta [deg]", (figures.Trace("beta", -0.25 + 0.1 * wave, "k", 0.9, ":"),))))


def test_ticks_draw_what_matplotlibs_axis_draws(tmp_path: Path) -> None:
    specs = [*figure_specs(_result(disturbed=False))[:2], _offset_spec()]
    light, reference = figures._Sheet(), figures._Sheet()
    for ax, ticks in zip(reference.axes, reference.ticks, strict=True):
        ticks.set_visible(False)  # matplotlib's own Axis, as the figures had it before
        ax.xaxis.set_visible(True)
        ax.yaxis.set_visible(True)
        ax.grid(True, lw=0.4, alpha=0.6)
    for spec in specs:
        rows = len(spec.panels)
        for i, ax in enumerate(reference.axes):
            ax.xaxis.set_tick_params(labelbottom=i == rows - 1)
        light.draw(spec, tmp_path / f"light-{spec.file}")
        reference.draw(spec, tmp_path / f"ref-{spec.file}")
        assert np.asarray(reference.axes[rows - 1].xaxis.get_majorticklocs()).size >= 3
        with Image.open(tmp_path / f"light-{spec.file}") as a, \
                Image.open(tmp_path / f"ref-{spec.file}") as b:
            assert np.array_equal(np.asarray(a), np.asarray(b)), spec.file
    offsets = [ax.yaxis.major.formatter.get_offset() for ax in light.axes[:3]]
    assert offsets[0] and offsets[1] and not offsets[2]
    assert light.axes[2].xaxis.major.formatter.get_offset()
