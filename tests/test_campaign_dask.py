"""Campaigns on real Dask clusters (worker processes on 127.0.0.1): the same table from a
LocalCluster of one worker, from one of two workers, and from a separately started ``dask
scheduler`` with a ``dask worker`` process; Ctrl-C (a real SIGINT to the campaign process)
keeps the finished runs and ``--resume`` completes the same table; a run reproduced by
``f16-gcs simulate`` on its resolved scenario; a trim that does not exist is a failed row."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import pytest
import yaml

from gcs_tools.cli import main

BIN = Path(sys.executable).parent
SPEC = {
    "name": "tiny",
    "scenario": {"name": "tiny-pilot", "trim": {"altitude_m": 12000, "airspeed_mps": 175},
                 "duration_s": 1.0,
                 "commands": [{"at_s": 0, "mode": "PILOT"}, {"at_s": 0.5, "nz_g": 2}]},
    "runs": 6, "seed": 5, "sampling": "lhs", "batch_runs": 1,
    "vary": {"uncertainty.Cm": {"uniform": [0.9, 1.1]},
             "trim.airspeed_mps": {"grid": [175, 180, 90]}},  # 12,000 m at 90 m/s: no trim
}
GUARD_S = 600.0
"""Longest wait for a process (a guard against hanging, never a measured figure)."""


def _table(out: Path):  # noqa: ANN202 - a pyarrow Table
    import pyarrow.parquet as pq

    t = pq.read_table(out / "runs.parquet")
    return t.drop_columns([c for c in t.column_names if c.startswith("time.")])


@pytest.fixture(scope="module")
def spec_path(tmp_path_factory: pytest.TempPathFactory) -> Path:
    p = tmp_path_factory.mktemp("spec") / "tiny.yaml"
    p.write_text(yaml.safe_dump(SPEC))
    return p


@pytest.fixture(scope="module")
def scheduler(tmp_path_factory: pytest.TempPathFactory) -> Iterator[str]:
    """A `dask scheduler` and a `dask worker` started as separate processes."""
    d = tmp_path_factory.mktemp("dask")
    info = d / "scheduler.json"
    common = ["--no-dashboard", "--dashboard-address", "127.0.0.1:0"]  # loopback only
    sched = subprocess.Popen([str(BIN / "dask"), "scheduler", "--host", "127.0.0.1", "--port",
                              "0", "--scheduler-file", str(info), *common],
                             stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    procs = [sched]
    try:
        deadline = time.monotonic() + GUARD_S
        while not info.exists() or not info.read_text().strip():
            assert sched.poll() is None and time.monotonic() < deadline, "scheduler did not start"
            time.sleep(0.2)
        address = json.loads(info.read_text())["address"]
        assert address.startswith("tcp://127.0.0.1:")
        procs.append(subprocess.Popen(
            [str(BIN / "dask"), "worker", address, "--host", "127.0.0.1", "--nworkers", "1",
             "--nthreads", "1", *common], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL))
        yield address
    finally:
        for p in reversed(procs):
            p.terminate()
        for p in reversed(procs):
            try:
                p.wait(timeout=30)
            except subprocess.TimeoutExpired:
                p.kill()


@pytest.fixture(scope="module")
def reference(spec_path: Path, scheduler: str, tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The campaign on the separately started cluster."""
    out = tmp_path_factory.mktemp("ext")
    assert main(["campaign", str(spec_path), "--out", str(out), "--scheduler", scheduler,
                 "--no-progress"]) == 0
    return out


def test_same_table_from_one_worker_and_an_external_cluster(reference: Path, spec_path: Path,
                                                            tmp_path: Path) -> None:
    assert main(["campaign", str(spec_path), "--out", str(tmp_path), "--workers", "1",
                 "--no-progress", "--no-figures"]) == 0
    ref = _table(reference)
    assert _table(tmp_path).equals(ref)
    rows = ref.to_pylist()
    assert [r["run"] for r in rows] == list(range(6))
    failed = [r for r in rows if r["param.trim.airspeed_mps"] == 90]
    flown = [r for r in rows if r["param.trim.airspeed_mps"] != 90]
    assert len(failed) == 2 and all("cannot trim" in r["error"] and not r["passed"]
                                    for r in failed)
    assert all(r["error"] is None and r["metric.rows"] == 101 for r in flown)
    assert {"run", "seed", "param.uncertainty.Cm", "passed", "error"} <= set(ref.column_names)
    assert all(c.split(".")[0] in ("run", "seed", "param", "metric", "pass", "passed", "error")
               for c in ref.column_names)
    summary = json.loads((reference / "summary.json").read_text())
    assert summary["runs"] == 6 and summary["errors"] == 2
    assert summary["passed"] == sum(r["passed"] for r in rows)
    worst = summary["targets"]["surface time on rate limit (sum)"]["worst"]
    assert len(worst) == 5 and all(w["error"] for w in worst[:2])
    plots = {p.name for p in (reference / "plots").glob("*.png")}
    assert "pass_rate.png" in plots
    assert any(p.startswith("scatter_") for p in plots)


def test_interrupted_two_workers_then_resumed_gives_the_same_table(
        reference: Path, spec_path: Path, scheduler: str, tmp_path: Path) -> None:
    proc = subprocess.Popen([str(BIN / "f16-gcs"), "campaign", str(spec_path), "--out",
                             str(tmp_path), "--workers", "2", "--no-progress", "--no-figures"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + GUARD_S
    flown = tmp_path / "runs" / "0" / "record.json"  # run 0 is a flight (175 m/s)
    while not flown.exists():
        assert proc.poll() is None and time.monotonic() < deadline, proc.communicate()
        time.sleep(0.05)
    os.kill(proc.pid, signal.SIGINT)
    _, err = proc.communicate(timeout=GUARD_S)
    assert proc.returncode == 130, err
    assert "interrupted" in err
    kept = sorted(int(p.parent.name) for p in (tmp_path / "runs").glob("*/record.json"))
    assert 0 in kept and len(kept) < 6
    partial = _table(tmp_path)
    assert partial.column("run").to_pylist() == kept
    assert json.loads((tmp_path / "summary.json").read_text())["interrupted"] is True
    ref_rows = {r["run"]: r for r in _table(reference).to_pylist()}
    for r in partial.to_pylist():  # what two workers flew is what the others flew
        assert {k: v for k, v in r.items() if k in ref_rows[r["run"]]} == {
            k: v for k, v in ref_rows[r["run"]].items() if k in r}
    assert main(["campaign", str(spec_path), "--out", str(tmp_path), "--scheduler", scheduler,
                 "--resume", "--no-progress", "--no-figures"]) == 0
    assert _table(tmp_path).equals(_table(reference))


def test_a_run_is_reproduced_by_simulate_on_its_scenario(reference: Path, spec_path: Path,
                                                         tmp_path: Path) -> None:
    k = 4
    scenario = reference / "runs" / str(k) / "scenario.yaml"
    assert main(["simulate", str(scenario), "--out", str(tmp_path / "sim"), "--no-figures",
                 "--no-progress"]) == 0
    record = json.loads((reference / "runs" / str(k) / "record.json").read_text())
    assert json.loads((tmp_path / "sim" / "metrics.json").read_text()) == record["metrics"]
    assert main(["campaign", str(spec_path), "--out", str(reference), "--only", str(k)]) == 0
    run_dir = reference / "runs" / str(k)
    for name in ("timeseries.csv", "metrics.json"):
        assert (run_dir / name).read_bytes() == (tmp_path / "sim" / name).read_bytes()
    assert (run_dir / "attitude.png").exists()
    assert main(["campaign", str(spec_path), "--out", str(reference), "--only", "6"]) == 2
    assert main(["campaign", str(spec_path), "--out", str(reference), "--only", "2"]) == 1
