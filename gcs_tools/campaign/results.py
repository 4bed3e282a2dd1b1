"""A campaign's results: per-run targets, ``runs.parquet`` and ``summary.json``.

``runs.parquet`` (pyarrow), one row per finished run in run order: ``run``, ``seed``,
``param.<key>`` per varied key (``param.scenario``, the experiment, when there are several)
and ``param.params.<NAME>`` per autopilot parameter of the spec's ``params``,
``metric.<path>`` per leaf of the run's ``metrics.json`` (keys and list indices joined by
``.``; the union over the runs, in order of first appearance, null where a run has none),
``pass.<target>`` per target (null where the target is not one of the run's experiment),
``passed`` (every target of the run met and no error), ``error`` (the reason a run failed,
null otherwise) and ``time.flight_s`` (wall time of the flight, the only wall-clock value:
everything else is the same whatever the engine).

Targets (:mod:`gcs_tools.campaign.spec`): the spec's, or the table ``make demo`` prints
(``gcs_tools.flight.demo.checks_for`` on the run's experiment name and metrics, the same
lines, values and limits; a line is met when ``value <= limit``). A target of an experiment
is every line any of its runs produced: a run without that line (a failed run, a step that
never came) does not meet it.

``summary.json``: ``runs``, ``passed``, ``pass_rate``, ``errors``, per target its runs,
passes, pass rate and the five worst runs (failed runs first, then by how far the value is
past the limit), the sensitivity of ``passed`` to each numeric parameter (Spearman's rank
correlation over the runs, and the pass rate in the lower and upper half of the parameter's
range) and the campaign's wall time (``time``).
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from gcs_tools.campaign.sampling import RunSpec
from gcs_tools.campaign.spec import Campaign, is_number

WORST_PER_TARGET = 5
"""Worst runs listed per target in the summary."""


@dataclass(frozen=True)
class TargetResult:
    """One target of one run."""

    name: str
    value: float | None
    limit: float
    passed: bool


def flatten(obj: Any, prefix: str = "") -> dict[str, Any]:
    """Leaves of a JSON document by dotted path (list indices as numbers)."""
    out: dict[str, Any] = {}
    if isinstance(obj, dict):
        for k, v in obj.items():
            out.update(flatten(v, f"{prefix}{k}."))
    elif isinstance(obj, list | tuple):
        for i, v in enumerate(obj):
            out.update(flatten(v, f"{prefix}{i}."))
    else:
        out[prefix[:-1]] = obj
    return out


def run_targets(campaign: Campaign, experiment: str, metrics: dict[str, Any] | None
                ) -> list[TargetResult]:
    """The targets a run's metrics produce (none without metrics)."""
    if metrics is None:
        return []
    many = len(campaign.experiments) > 1
    if campaign.spec.targets is not None:
        leaves = flatten(metrics)
        out = []
        for name, t in campaign.spec.targets.items():
            v = leaves.get(t.metric)
            value = float(v) if is_number(v) else None
            x = None if value is None else (abs(value) if t.abs else value)
            ok = (x is not None and (t.max is None or x <= t.max)
                  and (t.min is None or x >= t.min))
            out.append(TargetResult(name, value, t.limit, ok))
        return out
    from gcs_tools.flight.demo import checks_for

    try:
        checks = checks_for(experiment, metrics)
    except (KeyError, TypeError, ValueError):  # a partial record lacks some metrics
        return []
    return [TargetResult(f"{experiment}: {c.label}" if many else c.label,
                         c.value, c.limit, c.passed) for c in checks]


@dataclass
class Row:
    """A finished run, judged."""

    spec: RunSpec
    record: dict[str, Any]
    targets: dict[str, TargetResult]

    @property
    def error(self) -> str | None:
        return self.record.get("error")

    @property
    def passed(self) -> bool:
        return self.error is None and all(t.passed for t in self.targets.values())


def judge(campaign: Campaign, specs: list[RunSpec], records: dict[int, dict[str, Any]]
          ) -> tuple[list[Row], dict[str, list[str]]]:
    """Rows of the finished runs (run order) and each experiment's target names."""
    names: dict[str, list[str]] = {e.name: [] for e in campaign.experiments}
    found: dict[int, list[TargetResult]] = {}
    for k in sorted(records):
        rec = records[k]
        exp = specs[k].experiment
        ts = run_targets(campaign, exp, rec.get("metrics") if rec.get("error") is None else None)
        found[k] = ts
        names[exp].extend(t.name for t in ts if t.name not in names[exp])
    if campaign.spec.targets is not None:
        names = {e: list(campaign.spec.targets) for e in names}
    rows = []
    for k in sorted(records):
        exp = specs[k].experiment
        have = {t.name: t for t in found[k]}
        limits = {t.name: t.limit for r in found.values() for t in r}
        targets = {n: have.get(n, TargetResult(n, None, limits.get(n, math.nan), False))
                   for n in names[exp]}
        rows.append(Row(specs[k], records[k], targets))
    return rows, names


def _column(values: list[Any]) -> Any:
    import pyarrow as pa

    try:
        return pa.array(values)
    except (pa.ArrowInvalid, pa.ArrowTypeError):  # mixed kinds: keep them readable
        return pa.array([None if v is None else str(v) for v in values], type=pa.string())


def table(campaign: Campaign, rows: list[Row], names: dict[str, list[str]]) -> Any:
    """The ``runs.parquet`` table (module docstring)."""
    import pyarrow as pa

    cols: dict[str, list[Any]] = {"run": [r.spec.run for r in rows],
                                  "seed": [r.spec.seed for r in rows]}
    for key in campaign.column_keys:
        cols[f"param.{key}"] = [r.spec.params[key] for r in rows]
    leaves = [flatten(r.record.get("metrics") or {}) for r in rows]
    metric_names: dict[str, None] = {}
    for leaf in leaves:
        metric_names.update(dict.fromkeys(leaf))
    for m in metric_names:
        cols[f"metric.{m}"] = [leaf.get(m) for leaf in leaves]
    all_targets: dict[str, None] = {}
    for exp in campaign.experiments:
        all_targets.update(dict.fromkeys(names[exp.name]))
    for t in all_targets:
        cols[f"pass.{t}"] = [r.targets[t].passed if t in r.targets else None for r in rows]
    cols["passed"] = [r.passed for r in rows]
    cols["error"] = [r.error for r in rows]
    cols["time.flight_s"] = [float(r.record.get("time_flight_s", math.nan)) for r in rows]
    schema_types = {"run": pa.int64(), "seed": pa.int64(), "passed": pa.bool_(),
                    "error": pa.string(), "time.flight_s": pa.float64()}
    arrays = {k: (pa.array(v, type=schema_types[k]) if k in schema_types else _column(v))
              for k, v in cols.items()}
    return pa.table(arrays)


def write_parquet(tab: Any, path: Path) -> None:
    import pyarrow.parquet as pq

    tmp = path.with_suffix(".parquet.tmp")
    pq.write_table(tab, tmp)
    tmp.replace(path)


def _excess(t: TargetResult) -> float:
    if t.value is None or not math.isfinite(t.value):
        return math.inf
    return t.value - t.limit


def _worst(rows: list[Row], name: str) -> list[dict[str, Any]]:
    judged = [r for r in rows if name in r.targets]
    judged.sort(key=lambda r: (r.error is None, -_excess(r.targets[name]), r.spec.run))
    return [{"run": r.spec.run, "value": r.targets[name].value, "limit": r.targets[name].limit,
             "passed": r.targets[name].passed, "error": r.error,
             "params": r.spec.params} for r in judged[:WORST_PER_TARGET]]


def sensitivity(campaign: Campaign, rows: list[Row]) -> dict[str, Any]:
    """Per numeric parameter: Spearman's rho of ``passed`` against it, and the pass rate in
    the lower and upper half of its sampled range (None where undefined)."""
    out: dict[str, Any] = {}
    passed = [float(r.passed) for r in rows]
    for key in campaign.param_keys:
        raw = [r.spec.params[key] for r in rows]
        if len(rows) < 3 or not all(is_number(x) for x in raw):
            continue
        xs = [float(x) for x in raw]
        lo, hi = min(xs), max(xs)
        mid = 0.5 * (lo + hi)
        lower = [p for x, p in zip(xs, passed, strict=True) if x <= mid]
        upper = [p for x, p in zip(xs, passed, strict=True) if x > mid]
        rho = None
        if len(set(passed)) > 1 and hi > lo:
            from scipy.stats import spearmanr

            rho = float(spearmanr(xs, passed).statistic)
        out[key] = {"spearman_rho_passed": rho,
                    "pass_rate_lower_half": sum(lower) / len(lower) if lower else None,
                    "pass_rate_upper_half": sum(upper) / len(upper) if upper else None,
                    "range": [lo, hi]}
    return out


def summary(campaign: Campaign, rows: list[Row], names: dict[str, list[str]],
            timing: dict[str, Any]) -> dict[str, Any]:
    """The ``summary.json`` document (module docstring)."""
    n = len(rows)
    passed = sum(r.passed for r in rows)
    targets: dict[str, Any] = {}
    for exp in campaign.experiments:
        for name in names[exp.name]:
            judged = [r for r in rows if name in r.targets]
            ok = sum(r.targets[name].passed for r in judged)
            if name in targets:
                continue
            targets[name] = {"runs": len(judged), "passed": ok,
                             "pass_rate": ok / len(judged) if judged else None,
                             "worst": _worst(rows, name)}
    errors = [r for r in rows if r.error is not None]
    return {
        "name": campaign.spec.name,
        "planned_runs": campaign.spec.runs,
        "runs": n,
        "passed": passed,
        "pass_rate": passed / n if n else None,
        "errors": len(errors),
        "error_runs": [{"run": r.spec.run, "error": r.error, "params": r.spec.params}
                       for r in errors[:50]],
        "targets": targets,
        "sensitivity": sensitivity(campaign, rows),
        "time": timing,
    }


def write_summary(doc: dict[str, Any], path: Path) -> None:
    from gcs_tools.flight.simulate import _json_clean

    path.write_text(json.dumps(_json_clean(doc), indent=2, allow_nan=False) + "\n",
                    encoding="utf-8")
