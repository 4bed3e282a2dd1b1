"""The campaign engine: batches of runs flown on a Dask cluster, each finished run kept on disk.

- The cluster: by default a ``distributed.LocalCluster`` of worker *processes* (one thread
  each: the flight loop holds the GIL) over this machine's cores, or ``--workers N``;
  ``--scheduler tcp://HOST:PORT`` sends the same tasks to a running cluster (``dask
  scheduler`` and ``dask worker`` processes anywhere that can import this package).
- A task is a batch of runs (:func:`fly_batch_task`: resolved scenario documents in, one
  record per run out), so the scheduler's per-task cost is shared by many flights.
- Every run is a pure function of its resolved scenario: the records, and so the table, are
  the same whatever the engine, the number of workers or the order tasks finish in (only the
  ``time.*`` wall-clock values differ).
- Each finished run is written at once to ``runs/K/record.json`` by this process: Ctrl-C
  (``KeyboardInterrupt``) cancels what is left and keeps what finished; ``--resume`` skips
  the runs that have a record.

A failed run (trim impossible, divergence, refused command, a sample outside the scenario's
bounds, anything a flight raises) is a record with its ``error``; it never stops the others.
"""

from __future__ import annotations

import json
import os
import sys
import time
import uuid
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from gcs_tools.flight.scenario import Scenario

RECORD_NAME = "record.json"
"""Per-run record file in ``runs/K/``."""
TASKS_PER_WORKER = 4
"""Batches per worker when the spec does not fix ``batch_runs`` (a few, so the last ones
balance across workers)."""
BATCH_RUNS_MAX = 32
"""Largest automatic batch (progress and Ctrl-C granularity)."""


def _fly_batch(scenarios: list[Scenario]) -> list[Any]:
    """Fly ``scenarios``; one ``SimulationResult`` or ``SimulationError`` each, in order.

    THE one place a batch is flown: the compiled batch
    (:func:`gcs_tools.flight.batch.fly_many`, N aircraft in one numba call; a trim that
    does not exist comes back as that run's ``SimulationError``). Should the batch itself
    fail (any other exception), its runs are flown one by one so the failure is the row of
    the run that caused it, not the campaign's."""
    from gcs_tools.flight.batch import fly_many

    try:
        return list(fly_many(scenarios))
    except Exception:  # noqa: BLE001 - isolate the run that broke the batch
        return [_fly_one(s) for s in scenarios]


def _fly_one(s: Scenario) -> Any:
    from gcs_tools.flight.batch import fly_many
    from gcs_tools.flight.simulate import SimulationError

    try:
        return fly_many([s])[0]
    except Exception as e:  # noqa: BLE001 - a run's failure is its row, not the campaign's
        return SimulationError(f"{s.name}: {type(e).__name__}: {e}")


def document_digest(doc: dict[str, Any]) -> str:
    """SHA-256 of a resolved scenario document (a record is only reused for the same one)."""
    import hashlib

    return hashlib.sha256(json.dumps(doc, sort_keys=True).encode()).hexdigest()


def fly_batch_task(items: list[tuple[int, dict[str, Any]]]) -> list[dict[str, Any]]:
    """A worker's task: ``(run, resolved scenario document)`` pairs -> one record each
    (``run``, ``scenario_sha256`` of the document, ``metrics`` as written to metrics.json or
    None, ``error`` or None, ``time_flight_s`` the batch's wall time per run)."""
    from gcs_tools.flight.scenario import ScenarioError, parse_scenario
    from gcs_tools.flight.simulate import SimulationError, _json_clean

    records: dict[int, dict[str, Any]] = {}
    scenarios: list[Scenario] = []
    runs: list[int] = []
    for run, doc in items:
        try:
            scenarios.append(parse_scenario(doc, f"run {run}"))
            runs.append(run)
        except ScenarioError as e:
            records[run] = {"run": run, "metrics": None, "error": str(e), "time_flight_s": 0.0}
    t0 = time.perf_counter()
    results = _fly_batch(scenarios) if scenarios else []
    per_run_s = (time.perf_counter() - t0) / max(len(scenarios), 1)
    for run, res in zip(runs, results, strict=True):
        if isinstance(res, SimulationError):
            partial = res.result
            metrics = partial.metrics if partial is not None and partial.metrics else None
            records[run] = {"run": run, "metrics": _json_clean(metrics) if metrics else None,
                            "error": str(res), "time_flight_s": per_run_s}
        else:
            records[run] = {"run": run, "metrics": _json_clean(res.metrics), "error": None,
                            "time_flight_s": per_run_s}
    return [dict(records[run], scenario_sha256=document_digest(doc)) for run, doc in items]


def write_record(runs_dir: Path, record: dict[str, Any]) -> None:
    """``runs_dir/K/record.json``, atomically (a Ctrl-C never leaves half a record)."""
    d = runs_dir / str(record["run"])
    d.mkdir(parents=True, exist_ok=True)
    tmp = d / (RECORD_NAME + ".tmp")
    tmp.write_text(json.dumps(record, indent=1, allow_nan=False) + "\n", encoding="utf-8")
    os.replace(tmp, d / RECORD_NAME)


def read_records(runs_dir: Path, digests: list[str]) -> dict[int, dict[str, Any]]:
    """The finished runs' records; unreadable ones, and those of another scenario than
    ``digests[K]`` (the spec changed since), are treated as not finished."""
    out: dict[int, dict[str, Any]] = {}
    for k, digest in enumerate(digests):
        p = runs_dir / str(k) / RECORD_NAME
        try:
            rec = json.loads(p.read_text(encoding="utf-8"))
        except (OSError, ValueError):
            continue
        if isinstance(rec, dict) and rec.get("run") == k and rec.get(
                "scenario_sha256") == digest:
            out[k] = rec
    return out


@dataclass(frozen=True)
class EngineConfig:
    """Where and how the runs are flown."""

    scheduler: str | None = None
    """Address of a running Dask scheduler (``tcp://HOST:PORT``); None: a LocalCluster."""
    workers: int | None = None
    """LocalCluster worker processes (None: this machine's cores)."""
    batch_runs: int | None = None
    """Runs per task (None: automatic)."""
    progress: bool = True
    """A tqdm bar on a TTY."""


@dataclass(frozen=True)
class EngineOutcome:
    """What the engine did."""

    flown: int
    """Runs finished in this invocation."""
    lost: list[str]
    """Tasks that failed as tasks (a worker died, ...): their runs are left unfinished."""
    interrupted: bool
    """Ctrl-C stopped it."""
    setup_s: float
    """Wall time to have a cluster with workers [s]."""
    wall_s: float
    """Wall time from the first task sent to the last record [s]."""
    workers: int
    """Workers the work was spread over."""


def batches(items: list[Any], workers: int, batch_runs: int | None) -> list[list[Any]]:
    """Consecutive batches of ``items``."""
    if not items:
        return []
    size = batch_runs or max(1, min(BATCH_RUNS_MAX,
                                    -(-len(items) // (max(workers, 1) * TASKS_PER_WORKER))))
    return [items[i:i + size] for i in range(0, len(items), size)]


def numba_threads_per_worker(workers: int) -> int:
    """Threads of the batch kernel's parallel loop in each of ``workers`` local worker
    processes: this machine's cores shared out (numba's default, all the cores in every
    worker, would run workers x cores threads on the cores; each worker also runs its
    command handlers and metrics in Python between the parallel calls, so one process per
    core keeps both cores busy)."""
    return max(1, (os.cpu_count() or 1) // max(workers, 1))


def _client(cfg: EngineConfig) -> tuple[Any, Any]:
    """A connected ``distributed.Client`` and the LocalCluster it owns (or None)."""
    import logging

    from distributed import Client, LocalCluster

    if cfg.scheduler is not None:
        client = Client(cfg.scheduler, timeout=30)
        client.wait_for_workers(1, timeout=60)
        return client, None
    n = cfg.workers or os.cpu_count() or 1
    cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True,
                           host="127.0.0.1", dashboard_address="127.0.0.1:0",
                           silence_logs=logging.CRITICAL,
                           env={"NUMBA_NUM_THREADS": str(numba_threads_per_worker(n))})
    return Client(cluster), cluster


class ClusterStart:
    """The cluster started (or connected to) in a thread, so that the workers come up while
    this process resolves the runs (one core would otherwise wait for the other);
    :meth:`get` waits for it, :meth:`close` stops what was not handed over."""

    def __init__(self, cfg: EngineConfig) -> None:
        from concurrent.futures import ThreadPoolExecutor

        self._t0 = time.perf_counter()
        self._pool = ThreadPoolExecutor(1, thread_name_prefix="campaign-cluster")
        self._future = self._pool.submit(self._start, cfg)
        self._taken = False

    def _start(self, cfg: EngineConfig) -> tuple[Any, Any, float]:
        client, cluster = _client(cfg)
        return client, cluster, time.perf_counter() - self._t0

    def get(self) -> tuple[Any, Any, float]:
        """``(client, cluster or None, set-up wall time [s])``; the caller closes them."""
        self._taken = True
        try:
            return self._future.result()
        finally:
            self._pool.shutdown(wait=False)

    def close(self) -> None:
        """Close the cluster if :meth:`get` never handed it over (nothing to fly, Ctrl-C)."""
        if self._taken:
            return
        self._taken = True
        try:
            client, cluster, _ = self._future.result()
        except Exception:  # noqa: BLE001 - it never came up: nothing to close
            return
        finally:
            self._pool.shutdown(wait=False)
        client.close()
        if cluster is not None:
            cluster.close()


def run_engine(items: list[tuple[int, dict[str, Any]]], runs_dir: Path, cfg: EngineConfig,
               on_record: Callable[[dict[str, Any]], None] | None = None,
               started: ClusterStart | None = None,
               while_flying: Callable[[], None] | None = None) -> EngineOutcome:
    """Fly ``(run, document)`` items on the cluster (``started``'s, or one started here),
    writing each record as it comes; ``while_flying()`` runs here once the tasks are sent
    (this process's own work, done while the workers fly)."""
    t0 = time.perf_counter()
    if started is not None:
        client, cluster, setup_s = started.get()
    else:
        client, cluster = _client(cfg)
        setup_s = time.perf_counter() - t0
    lost: list[str] = []
    flown = 0
    interrupted = False
    futures: list[Any] = []
    try:
        n_workers = max(len(client.scheduler_info().get("workers", {})), 1)
        t1 = time.perf_counter()
        from distributed import as_completed

        token = uuid.uuid4().hex[:8]  # a resumed campaign on the same scheduler: new keys
        futures = [client.submit(fly_batch_task, b, pure=False,
                                 key=f"runs-{b[0][0]}-{b[-1][0]}-{token}")
                   for b in batches(items, n_workers, cfg.batch_runs)]
        try:
            if while_flying is not None:
                while_flying()
            for fut in as_completed(futures):
                try:
                    records = fut.result()
                except Exception as e:  # noqa: BLE001 - a lost task leaves its runs unfinished
                    lost.append(f"{fut.key}: {type(e).__name__}: {e}")
                    continue
                for rec in records:
                    write_record(runs_dir, rec)
                    flown += 1
                    if on_record is not None:
                        on_record(rec)
        except KeyboardInterrupt:
            interrupted = True
            client.cancel(futures)
        wall_s = time.perf_counter() - t1
    finally:
        client.close()
        if cluster is not None:
            cluster.close()
    return EngineOutcome(flown, lost, interrupted, setup_s, wall_s, n_workers)


class Progress:
    """Runs done, pass rate so far and ETA on a TTY (tqdm); silent otherwise."""

    def __init__(self, total: int, done: int, passed: int, enabled: bool, name: str):
        self.passed, self.done = passed, done
        self.bar = None
        if enabled and sys.stderr.isatty():
            from tqdm import tqdm

            self.bar = tqdm(total=total, initial=done, desc=name, unit="run", smoothing=0.1)
            self._postfix()

    def _postfix(self) -> None:
        if self.bar is not None and self.done:
            self.bar.set_postfix_str(f"pass {100.0 * self.passed / self.done:.1f} %")

    def update(self, passed: bool) -> None:
        self.done += 1
        self.passed += int(passed)
        if self.bar is not None:
            self.bar.update(1)
            self._postfix()

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()


def pending(items: Iterable[tuple[int, dict[str, Any]]], finished: set[int]
            ) -> list[tuple[int, dict[str, Any]]]:
    """The items whose run has no record yet."""
    return [it for it in items if it[0] not in finished]
