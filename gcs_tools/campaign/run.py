"""``f16-gcs campaign SPEC.yaml --out DIR``: resolve, fly, judge, write.

``DIR/runs/K/scenario.yaml`` (every run, written while the first batches fly),
``DIR/runs/K/record.json`` (each finished run: its metrics or its error),
``DIR/runs.parquet``, ``DIR/summary.json`` and ``DIR/plots/*.png``
(:mod:`gcs_tools.campaign.results`, :mod:`gcs_tools.campaign.plots`).
The table and the summary are rebuilt from the records at the end of every invocation, also
after Ctrl-C (what finished) and with ``--resume`` (the records already there are kept and
their runs not flown again). Without ``--resume`` earlier records in DIR are removed first.

``summary.json``'s ``time``: ``cluster_setup_s`` (start or connect until workers are there),
``flying_s`` (first task sent to last record), ``flight_wall_s`` (the workers' time inside
the flights, summed) and ``overhead_fraction`` = 1 - flight_wall_s / (flying_s x workers):
the share of the workers' time not spent flying (scheduling, transfers, idle tails).

``--only K`` flies run K here (no cluster) and writes its ``timeseries.csv``,
``metrics.json`` and figures into ``DIR/runs/K/`` as ``f16-gcs simulate`` does.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from gcs_tools.campaign.engine import (
    RECORD_NAME,
    ClusterStart,
    EngineConfig,
    Progress,
    document_digest,
    pending,
    read_records,
    run_engine,
    write_record,
)
from gcs_tools.campaign.results import judge, run_targets, summary, table, write_parquet
from gcs_tools.campaign.results import write_summary as _write_summary
from gcs_tools.campaign.sampling import RunSpec, check_resolution, resolve_runs, write_scenario
from gcs_tools.campaign.spec import Campaign


@dataclass(frozen=True)
class CampaignOutcome:
    """What an invocation left in DIR."""

    runs: int
    """Runs in the table (finished, now or before)."""
    passed: int
    flown: int
    """Runs flown by this invocation."""
    interrupted: bool
    lost: list[str]
    """Tasks lost (their runs stay unfinished; ``--resume`` flies them)."""
    summary: dict[str, Any]


def _clear_records(runs_dir: Path, runs: int) -> None:
    for k in range(runs):
        (runs_dir / str(k) / RECORD_NAME).unlink(missing_ok=True)


def run_campaign(campaign: Campaign, out: Path, cfg: EngineConfig, resume: bool = False,
                 figures: bool = True, say: Any = None) -> CampaignOutcome:
    """The whole campaign (module docstring)."""
    t0 = time.perf_counter()
    out.mkdir(parents=True, exist_ok=True)
    # a fresh campaign flies every run: its workers come up while the runs are resolved
    started = None if resume else ClusterStart(cfg)
    try:
        return _run_campaign(campaign, out, cfg, resume, figures, say, t0, started)
    finally:
        if started is not None:
            started.close()  # not handed over (nothing to fly, Ctrl-C): stopped here


def _run_campaign(campaign: Campaign, out: Path, cfg: EngineConfig, resume: bool,
                  figures: bool, say: Any, t0: float, started: ClusterStart | None
                  ) -> CampaignOutcome:
    runs_dir = out / "runs"
    specs = resolve_runs(campaign)
    if not resume:
        _clear_records(runs_dir, campaign.spec.runs)
    digests = [document_digest(r.document) for r in specs]
    records = read_records(runs_dir, digests)
    for r in specs:  # a sample outside the scenario's bounds fails here, without flying
        why = check_resolution(r) if r.run not in records else None
        if why is not None:
            rec = {"run": r.run, "scenario_sha256": digests[r.run], "metrics": None,
                   "error": why, "time_flight_s": 0.0}
            write_record(runs_dir, rec)
            records[r.run] = rec
    todo = pending(((r.run, r.document) for r in specs), set(records))
    resolve_s = time.perf_counter() - t0

    def write_scenarios() -> None:
        for r in specs:
            write_scenario(campaign, r, runs_dir)

    def passed_of(rec: dict[str, Any]) -> bool:
        if rec.get("error") is not None:
            return False
        ts = run_targets(campaign, specs[rec["run"]].experiment, rec.get("metrics"))
        return all(t.passed for t in ts)

    progress = Progress(campaign.spec.runs, len(records),
                        sum(passed_of(r) for r in records.values()), cfg.progress,
                        campaign.spec.name)
    outcome = None
    flight_s = [0.0]

    def on_record(rec: dict[str, Any]) -> None:
        flight_s[0] += float(rec.get("time_flight_s", 0.0))
        progress.update(passed_of(rec))

    try:
        if todo:
            if say is not None:
                say(f"{len(todo)} runs to fly ({len(records)} finished before)")
            outcome = run_engine(todo, runs_dir, cfg, on_record, started, write_scenarios)
        else:
            write_scenarios()
    except KeyboardInterrupt:  # while the cluster started or stopped
        outcome = None
        interrupted = True
    else:
        interrupted = outcome is not None and outcome.interrupted
    finally:
        progress.close()
    timing: dict[str, Any] = {"resolve_s": resolve_s}
    if outcome is not None:
        busy = outcome.wall_s * outcome.workers
        timing.update(cluster_setup_s=outcome.setup_s, flying_s=outcome.wall_s,
                      workers=outcome.workers, flown=outcome.flown, flight_wall_s=flight_s[0],
                      overhead_fraction=1.0 - flight_s[0] / busy if busy > 0 else None)
    doc = write_results(campaign, out, specs, figures, timing, interrupted)
    return CampaignOutcome(doc["runs"], doc["passed"], 0 if outcome is None else outcome.flown,
                           interrupted, [] if outcome is None else outcome.lost, doc)


def write_results(campaign: Campaign, out: Path, specs: list[RunSpec], figures: bool,
                  timing: dict[str, Any], interrupted: bool = False) -> dict[str, Any]:
    """Rebuild ``runs.parquet``, ``summary.json`` and the plots from the records."""
    t0 = time.perf_counter()
    records = read_records(out / "runs", [document_digest(r.document) for r in specs])
    rows, names = judge(campaign, specs, records)
    write_parquet(table(campaign, rows, names), out / "runs.parquet")
    if figures:
        from gcs_tools.campaign.plots import write_plots

        write_plots(campaign, rows, names, out / "plots")
    timing = dict(timing, results_s=time.perf_counter() - t0)
    doc = summary(campaign, rows, names, timing)
    doc["interrupted"] = interrupted
    _write_summary(doc, out / "summary.json")
    return doc


def fly_only(campaign: Campaign, out: Path, run: int, figures: bool = True) -> tuple[Path, Any]:
    """Fly run ``run`` here and write its outputs into ``out/runs/K/``; returns the
    directory and the ``SimulationResult`` (or the ``SimulationError`` of a failed run)."""
    from gcs_tools.campaign.engine import _fly_batch
    from gcs_tools.campaign.sampling import resolve_run
    from gcs_tools.flight.simulate import SimulationError, write_outputs

    spec = resolve_run(campaign, run)
    run_dir = write_scenario(campaign, spec, out / "runs").parent
    res = _fly_batch([spec.scenario()])[0]
    if isinstance(res, SimulationError):
        if res.result is not None and res.result.rows >= 1:
            write_outputs(res.result, run_dir, figures=False)
        return run_dir, res
    write_outputs(res, run_dir, figures=figures)
    return run_dir, res
