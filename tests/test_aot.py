"""The ahead-of-time build of the single-flight path (``gcs_tools.flight.aot``, issue 12):
``make test`` builds it; when it is current ``simulate`` flies through it (counted, not
timed), with the JIT path's bytes on a paper scenario and on a disturbed one; importing it
imports no numba, and a still-air ``f16-gcs simulate`` then imports no numba at all (every
kernel is an ``autopilot.protocol.jit`` dispatcher, made on first use); a stale stamp or
``F16_GCS_AOT=off`` falls back to numba's dispatchers."""

from __future__ import annotations

import os
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

import pytest
from test_compiled_environment import GUSTY
from test_compiled_loop import assert_same, paper

from gcs_tools.flight import simulate as sim
from gcs_tools.flight.aot import loader
from gcs_tools.flight.scenario import Scenario

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture
def fresh_loader(monkeypatch: pytest.MonkeyPatch) -> Iterator[pytest.MonkeyPatch]:
    """The loader's per-process memory forgotten before and after the test."""
    loader._load.cache_clear()
    yield monkeypatch
    monkeypatch.undo()
    loader._load.cache_clear()


def _fly(scenario: Scenario, out: Path) -> tuple[sim.SimulationResult, bytes, bytes]:
    r = sim.simulate(scenario)
    sim.write_outputs(r, out, figures=False)
    return r, (out / "timeseries.csv").read_bytes(), (out / "metrics.json").read_bytes()


def test_the_build_is_current() -> None:
    assert loader.status() == "current", (
        f"the ahead-of-time build is {loader.status()}: run `make aot` "
        "(python -m gcs_tools.flight.aot.build)")


@pytest.mark.parametrize("scenario", [paper("paper-altitude", 8.0), GUSTY],
                         ids=["paper-altitude", "gusty"])
def test_simulate_flies_the_build_with_the_jit_bytes(
        scenario: Scenario, tmp_path: Path, fresh_loader: pytest.MonkeyPatch) -> None:
    before = dict(loader.USES)
    aot, aot_csv, aot_json = _fly(scenario, tmp_path / "aot")
    assert loader.USES.get("fly_segment", 0) > before.get("fly_segment", 0)
    assert loader.USES.get("csv_rows", 0) == before.get("csv_rows", 0) + 1
    fresh_loader.setenv(loader.ENV, "off")
    loader._load.cache_clear()
    uses = dict(loader.USES)
    jit, jit_csv, jit_json = _fly(scenario, tmp_path / "jit")
    assert loader.USES == uses  # the JIT path did not touch the build
    assert_same(aot, jit)
    assert aot_csv == jit_csv and aot_json == jit_json


def test_a_stale_or_disabled_build_is_not_used(fresh_loader: pytest.MonkeyPatch) -> None:
    fresh_loader.setattr(loader, "source_digest", lambda: "0" * 64)
    assert loader.status() == "stale" and loader.compiled("test") is None
    fresh_loader.undo()
    loader._load.cache_clear()
    fresh_loader.setenv(loader.ENV, "off")
    assert loader.status() == "off" and loader.compiled("test") is None


def test_importing_the_build_imports_no_numba() -> None:
    code = ("import sys\nfrom gcs_tools.flight.aot import loader\n"
            "m = loader.compiled()\n"
            "print(m is not None, 'numba' in sys.modules, 'scipy' in sys.modules)\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         cwd=ROOT, check=True, timeout=120).stdout.split()
    assert out == ["True", "False", "False"]


def test_a_still_air_simulate_imports_no_numba(tmp_path: Path) -> None:
    """``f16-gcs simulate`` of a paper scenario with the build current: numba is never
    imported (the kernels are ``autopilot.protocol.jit`` dispatchers, made on first use),
    and the outputs are those of the JIT path (``test_simulate_flies_the_build...``)."""
    scenario = tmp_path / "short.yaml"
    text = (ROOT / "scenarios" / "paper-altitude.yaml").read_text(encoding="utf-8")
    scenario.write_text(text.replace("duration_s: 60\n", "duration_s: 6\n"), encoding="utf-8")
    code = f"""
import sys
from gcs_tools.cli import main
from gcs_tools.flight.aot import loader
rc = main(["simulate", {str(scenario)!r}, "--out", {str(tmp_path / "out")!r}, "--no-figures"])
print(rc, 'numba' in sys.modules, 'llvmlite' in sys.modules, sorted(loader.USES))
"""
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         cwd=ROOT, check=True, timeout=300).stdout.strip().splitlines()
    assert out[-1] == "0 False False ['csv_rows', 'fly_segment', 'law']"


@pytest.mark.parametrize("name", ["GUSTY", "DELAYED"])
def test_a_disturbed_simulate_imports_no_numba_and_writes_the_jit_bytes(
        name: str, tmp_path: Path) -> None:
    """``f16-gcs simulate`` of a flight with every plant-environment feature (turbulence of
    both forms, sheared wind, gusts, every fault kind, sensor errors, GPS timing, delay):
    its first row's kernels, the BLAS-order check and the ground-track columns run the
    build's stand-ins (``build.STAND_INS``), so numba is never imported; the bytes are the
    JIT path's (``F16_GCS_AOT=off`` in another process)."""
    import test_compiled_environment as tce
    import yaml

    scenario = tmp_path / f"{name}.yaml"
    doc = getattr(tce, name).model_dump(mode="json", by_alias=True, exclude_none=True)
    scenario.write_text(yaml.safe_dump(doc), encoding="utf-8")
    code = """
import sys
from gcs_tools.cli import main
from gcs_tools.flight.aot import loader
rc = main(sys.argv[1:])
print(rc, 'numba' in sys.modules, 'llvmlite' in sys.modules, sorted(loader.USES))
"""
    lines = {}
    for aot in ("on", "off"):
        argv = ["simulate", str(scenario), "--out", str(tmp_path / aot), "--no-figures"]
        out = subprocess.run([sys.executable, "-c", code, *argv], capture_output=True,
                             text=True, cwd=ROOT, check=True, timeout=600,
                             env={**os.environ, loader.ENV: aot})
        lines[aot] = out.stdout.strip().splitlines()[-1]
    assert lines["on"] == ("0 False False ['csv_rows', 'environment', 'fly_segment', 'law', "
                           "'stand-in']")
    assert lines["off"].startswith("0 True")
    for f in ("timeseries.csv", "metrics.json"):
        assert (tmp_path / "on" / f).read_bytes() == (tmp_path / "off" / f).read_bytes(), f
