"""The ticks, grid and axis labels of one matplotlib axes, drawn as a few artists.

Matplotlib's :class:`~matplotlib.axis.Axis` draws each tick as five artists (grid line, two
tick marks, two labels) that it creates on first use and lays out by measuring every label
(``Axis._get_ticklabel_bboxes``) before drawing it: for the figures of a 300 s flight that
was ~60 % of the drawing (profiled: 82 ticks made, ~600 ``Line2D`` drawn), about half of it
the labels' text, which stays. :class:`AxesTicks` draws the same thing from the same
pieces, matplotlib's own locator and formatter, text transforms and tick markers, but all
grid lines of an axis as one NaN-separated line, all its tick marks as one marker line, one
pooled text per label, and nothing measured (the axis labels sit at fixed offsets). Only
the default look of a linear 2-D axes is reproduced: ticks out on the left and bottom,
major ticks only, labels left and below (``tests/test_figures.py`` holds its pixels to
matplotlib's axis drawing).

Imports matplotlib: import this module only where figures are drawn.
"""

from __future__ import annotations

from typing import Any, NamedTuple

import matplotlib as mpl
import numpy as np
from matplotlib.artist import Artist
from matplotlib.lines import Line2D
from matplotlib.markers import TICKDOWN, TICKLEFT
from matplotlib.text import Text

_REL_TOLERANCE = 1e-10
"""A tick within the view limits widened by this fraction of them is drawn
(matplotlib's ``transforms._interval_contains_close``, which ``Axis._update_ticks`` uses)."""
OFFSET_TEXT_PAD_PT = 3.0
"""Gap between the offset text ("1e3", "+4.5e3") and the axes or the tick labels [pt]
(matplotlib's ``Axis.OFFSETTEXTPAD``)."""


class _AxisParts(NamedTuple):
    """What draws one axis: matplotlib's axis (locator, formatter, label, offset text), its
    grid lines and tick marks as one line each, the pooled tick label texts and their
    (transform, vertical, horizontal alignment)."""

    axis: Any
    grid: Line2D
    marks: Line2D
    labels: list[Text]
    text_transform: Any


class AxesTicks(Artist):
    """The x and y ticks (marks, grid lines, labels), the axis labels and offset texts of
    ``ax``, whose own axes (``ax.xaxis``, ``ax.yaxis``) are hidden; drawn at matplotlib's
    axis z-order (below the lines: ``axes.axisbelow`` ``line``)."""

    zorder = 1.5

    def __init__(self, ax: Any, label_pt: float, grid_width_pt: float, grid_alpha: float
                 ) -> None:
        super().__init__()
        self.ax = ax
        self.x_labels = True
        """Draw the x tick labels and the x offset text (``labelbottom``)."""
        self._label_pt = label_pt
        self._parts: dict[str, _AxisParts] = {}
        rc: Any = mpl.rcParams  # keys built per axis ("xtick." / "ytick.")
        for name in ("x", "y"):
            x = name == "x"
            axis = ax.xaxis if x else ax.yaxis
            get_transform = ax.get_xaxis_transform if x else ax.get_yaxis_transform
            grid = Line2D([], [], color=rc["grid.color"], alpha=grid_alpha,
                          linestyle=rc["grid.linestyle"], linewidth=grid_width_pt,
                          marker="", transform=get_transform("grid"))
            grid.set_clip_path(ax.patch)
            size_pt = rc[f"{name}tick.major.size"]
            color = rc[f"{name}tick.color"]
            mark: Any = TICKDOWN if x else TICKLEFT  # ticks "out" (xtick.direction)
            marks = Line2D([], [], color=color, linestyle="none", marker=mark,
                           markeredgecolor=color, markersize=size_pt,
                           markeredgewidth=rc[f"{name}tick.major.width"],
                           transform=get_transform("tick1"))
            pad_pt = rc[f"{name}tick.major.pad"] + size_pt  # the labels beyond the ticks
            text = (ax.get_xaxis_text1_transform if x else ax.get_yaxis_text1_transform)(pad_pt)
            for a in (grid, marks):
                a.set_figure(ax.figure)
            self._parts[name] = _AxisParts(axis, grid, marks, [], text)
        self._label_color = {  # "inherit": the tick colour, as ``Tick`` takes it
            name: rc[f"{name}tick.color"] if rc[f"{name}tick.labelcolor"] == "inherit"
            else rc[f"{name}tick.labelcolor"] for name in ("x", "y")}
        ax.tick_params(labelsize=label_pt)  # the locators' tick spacing reads it
        ax.xaxis.set_visible(False)
        ax.yaxis.set_visible(False)
        ax.add_artist(self)

    def _tick_label(self, name: str, k: int) -> Text:
        """The ``k``-th pooled tick label text of axis ``name``."""
        pool = self._parts[name].labels
        trans, va, ha = self._parts[name].text_transform
        while len(pool) <= k:
            label = Text(0.0, 0.0, fontsize=self._label_pt, color=self._label_color[name],
                         verticalalignment=va, horizontalalignment=ha, transform=trans)
            label.set_figure(self.ax.figure)
            pool.append(label)
        return pool[k]

    def _draw_axis(self, renderer: Any, name: str) -> None:
        axis, grid, marks = self._parts[name][:3]
        locs = np.asarray(axis.get_majorticklocs(), dtype=float)
        texts = axis.major.formatter.format_ticks(locs)  # all of them: the offset depends
        lo, hi = sorted(axis.get_view_interval())
        slack = (hi - lo) * _REL_TOLERANCE
        shown = (locs >= lo - slack) & (locs <= hi + slack)
        locs = locs[shown]
        texts = [s for s, keep in zip(texts, shown, strict=True) if keep]
        nan = np.full(locs.size, np.nan)
        along = np.column_stack([locs, locs, nan]).ravel()
        across = np.tile([0.0, 1.0, np.nan], locs.size)
        if name == "x":
            grid.set_data(along, across)
            marks.set_data(locs, np.zeros(locs.size))
        else:
            grid.set_data(across, along)
            marks.set_data(np.zeros(locs.size), locs)
        grid.draw(renderer)
        marks.draw(renderer)
        labels = name == "y" or self.x_labels
        if labels:
            for k, (loc, s) in enumerate(zip(locs, texts, strict=True)):
                label = self._tick_label(name, k)
                label.set_text(s)
                label.set_position((loc, 0.0) if name == "x" else (0.0, loc))
                label.draw(renderer)
        axis.label.draw(renderer)
        offset = axis.major.formatter.get_offset()
        if labels and offset:
            self._draw_offset(renderer, name, offset, len(texts))

    def _draw_offset(self, renderer: Any, name: str, offset: str, n_labels: int) -> None:
        """The formatter's offset text where ``Axis._update_offset_text_position`` puts it:
        above the y axis, below the x tick labels."""
        axis = self._parts[name].axis
        pad_px = OFFSET_TEXT_PAD_PT * self.ax.figure.dpi / 72.0
        x, _ = axis.offsetText.get_position()
        if name == "y":
            y = self.ax.bbox.ymax + pad_px
        else:
            pool = self._parts["x"].labels[:n_labels]
            bottom = min((t.get_window_extent(renderer).y0 for t in pool),
                         default=self.ax.bbox.ymin)
            y = bottom - pad_px
        axis.offsetText.set_position((x, y))
        axis.offsetText.set_text(offset)
        axis.offsetText.draw(renderer)

    def draw(self, renderer: Any) -> None:
        if not self.get_visible():
            return
        for name in ("x", "y"):
            self._draw_axis(renderer, name)
        self.stale = False
