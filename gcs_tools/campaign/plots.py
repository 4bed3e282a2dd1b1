"""A campaign's figures (matplotlib, Agg, PNG) in ``DIR/plots/``:

- ``pass_rate.png``: pass rate against each varied parameter, one panel each (per value for a
  ``choice``/``grid`` key or a non-numeric one, per tenth of the range of a sampled numeric
  one), with the number of runs per bar;
- ``scatter_<target>.png``: the metric of a target against each numeric parameter, met and
  missed marked, the limit drawn (the targets with the lowest pass rates first, at most
  :data:`SCATTER_TARGETS_MAX`);
- ``envelope.png``: when ``trim.altitude_m`` and ``trim.airspeed_mps`` both vary, every run
  at its trim condition: met, missed, or failed (no trim, diverged...).
"""

from __future__ import annotations

import math
import re
from pathlib import Path
from typing import Any

from gcs_tools.campaign.results import Row
from gcs_tools.campaign.spec import Campaign, is_number

SCATTER_TARGETS_MAX = 4
"""Targets given a scatter figure (rendering is the slow part of the results: a few)."""
PANEL_COLUMNS = 3
"""Panels per row of a figure (fixed margins: a tight layout costs as much as drawing)."""
BINS = 10
"""Bins of a sampled numeric parameter."""
ALTITUDE_KEY, AIRSPEED_KEY = "trim.altitude_m", "trim.airspeed_mps"


def _slug(text: str) -> str:
    return re.sub(r"[^A-Za-z0-9_.-]+", "_", text).strip("_")[:80] or "target"


def _pyplot() -> Any:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _numeric(rows: list[Row], key: str) -> bool:
    return all(is_number(r.spec.params[key]) for r in rows)


def _pass_rate_bins(campaign: Campaign, rows: list[Row], key: str
                    ) -> tuple[list[str], list[float], list[int]]:
    dist = campaign.spec.vary.get(key)
    xs = [r.spec.params[key] for r in rows]
    if dist is None or not dist.sampled or dist.choice is not None or not _numeric(rows, key):
        labels = list(dict.fromkeys(str(x) for x in xs))
        groups: dict[str, list[bool]] = {lab: [] for lab in labels}
        for x, r in zip(xs, rows, strict=True):
            groups[str(x)].append(r.passed)
    else:
        nums = [float(x) for x in xs]
        lo, hi = (dist.uniform[0], dist.uniform[1]) if dist.uniform is not None else (
            min(nums), max(nums))
        width = (hi - lo) / BINS or 1.0
        edges = [lo + i * width for i in range(BINS + 1)]
        labels = [f"{0.5 * (edges[i] + edges[i + 1]):.4g}" for i in range(BINS)]
        groups = {lab: [] for lab in labels}
        for x, r in zip(nums, rows, strict=True):
            groups[labels[min(int((x - lo) / width), BINS - 1)]].append(r.passed)
    rates = [sum(g) / len(g) if g else math.nan for g in groups.values()]
    return labels, rates, [len(g) for g in groups.values()]


def _panels(plt: Any, n: int, width: float, height: float) -> tuple[Any, list[Any]]:
    cols = min(n, PANEL_COLUMNS)
    n_rows = -(-n // cols)
    fig, axes = plt.subplots(n_rows, cols, figsize=(width * cols, height * n_rows),
                             squeeze=False)
    flat = list(axes.flat)
    for ax in flat[n:]:
        ax.set_visible(False)
    return fig, flat[:n]


def pass_rate_figure(campaign: Campaign, rows: list[Row], keys: list[str], path: Path) -> None:
    plt = _pyplot()
    fig, axes = _panels(plt, len(keys), 4.4, 3.2)
    for ax, key in zip(axes, keys, strict=True):
        labels, rates, counts = _pass_rate_bins(campaign, rows, key)
        ax.bar(range(len(labels)), [100.0 * r for r in rates], color="tab:blue")
        for i, n in enumerate(counts):
            ax.annotate(str(n), (i, 1.0), ha="center", fontsize=6, color="white")
        ax.set_xticks(range(len(labels)), labels, rotation=45, ha="right", fontsize=6)
        ax.set_ylim(0, 105)
        ax.set_xlabel(key, fontsize=8)
        ax.tick_params(axis="y", labelsize=7)
    axes[0].set_ylabel("runs meeting every target [%]", fontsize=8)
    fig.suptitle(f"{campaign.spec.name}: pass rate against each parameter (runs per bar "
                 f"inside)", fontsize=9)
    fig.subplots_adjust(left=0.07, right=0.98, bottom=0.12, top=0.92, hspace=0.75, wspace=0.25)
    fig.savefig(path, dpi=72)
    plt.close(fig)


def scatter_figure(campaign: Campaign, rows: list[Row], target: str, keys: list[str],
                   path: Path) -> None:
    plt = _pyplot()
    judged = [r for r in rows if target in r.targets and r.targets[target].value is not None]
    fig, axes = _panels(plt, len(keys), 4.2, 3.0)
    limit = next((r.targets[target].limit for r in judged), math.nan)
    for ax, key in zip(axes, keys, strict=True):
        for ok, colour, label in ((True, "tab:green", "met"), (False, "tab:red", "missed")):
            pts = [(r.spec.params[key], r.targets[target].value) for r in judged
                   if r.targets[target].passed == ok]
            if pts:
                ax.scatter(*zip(*pts, strict=True), s=8, color=colour, label=label)
        if math.isfinite(limit):
            ax.axhline(limit, color="k", lw=0.8, ls="--", label="limit")
        ax.set_xlabel(key, fontsize=8)
        ax.tick_params(labelsize=7)
    axes[0].legend(fontsize=7)
    fig.suptitle(target, fontsize=9)
    fig.subplots_adjust(left=0.07, right=0.98, bottom=0.1, top=0.92, hspace=0.45, wspace=0.25)
    fig.savefig(path, dpi=72)
    plt.close(fig)


def envelope_figure(campaign: Campaign, rows: list[Row], path: Path) -> None:
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(7, 5))
    kinds = (("met every target", "tab:green", "o", lambda r: r.passed),
             ("missed a target", "tab:orange", "o", lambda r: not r.passed and r.error is None),
             ("failed (no trim, diverged, refused)", "tab:red", "x",
              lambda r: r.error is not None))
    for label, colour, marker, pick in kinds:
        pts = [(r.spec.params[AIRSPEED_KEY], r.spec.params[ALTITUDE_KEY]) for r in rows
               if pick(r)]
        if pts:
            ax.scatter(*zip(*pts, strict=True), s=30, color=colour, marker=marker, label=label)
    ax.set_xlabel("trim airspeed [m/s]")
    ax.set_ylabel("trim altitude [m]")
    ax.set_title(f"{campaign.spec.name}: flight envelope")
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    fig.savefig(path, dpi=72)
    plt.close(fig)


def write_plots(campaign: Campaign, rows: list[Row], names: dict[str, list[str]],
                out_dir: Path) -> list[Path]:
    """Every figure of the module docstring; returns the files written."""
    if not rows:
        return []
    out_dir.mkdir(parents=True, exist_ok=True)
    written = []
    if campaign.param_keys:
        p = out_dir / "pass_rate.png"
        pass_rate_figure(campaign, rows, campaign.param_keys, p)
        written.append(p)
    numeric = [k for k in campaign.param_keys if _numeric(rows, k)]
    if numeric:
        targets = list(dict.fromkeys(n for e in campaign.experiments for n in names[e.name]))

        def rate(name: str) -> float:
            judged = [r.targets[name].passed for r in rows if name in r.targets]
            return sum(judged) / len(judged) if judged else 1.0

        for name in sorted(targets, key=lambda n: (rate(n), targets.index(n)))[
                :SCATTER_TARGETS_MAX]:
            p = out_dir / f"scatter_{_slug(name)}.png"
            scatter_figure(campaign, rows, name, numeric, p)
            written.append(p)
    if {ALTITUDE_KEY, AIRSPEED_KEY} <= set(campaign.spec.vary) and _numeric(
            rows, ALTITUDE_KEY) and _numeric(rows, AIRSPEED_KEY):
        p = out_dir / "envelope.png"
        envelope_figure(campaign, rows, p)
        written.append(p)
    return written
