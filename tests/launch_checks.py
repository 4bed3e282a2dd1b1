"""The launcher tests' shared checks: the lockstep proof's comparison and process hygiene.

The proof: a scenario flown offline (``simulate`` + ``write_outputs``) and through the two real
processes (``f16-gcs run --launch``, or :func:`gcs_tools.flight.launcher.launch`) gives the
same bytes of every file in :data:`COMPARED`. :func:`check_launch_identity` is that whole
block; :func:`write_record` and :func:`assert_same_outputs` are its pieces for a test that
launches its own way (through fault relays). :func:`our_processes` finds the processes a
test started (by its ``tmp_path`` in their command lines).

Imported as ``tests.launch_checks`` (its asserts are rewritten by pytest: ``conftest.py``).
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from gcs_tools.cli import main as gcs_main
from gcs_tools.flight.scenario import Scenario, parse_scenario
from gcs_tools.flight.simulate import SimulationResult, simulate, write_outputs

COMPARED = ("timeseries.csv", "metrics.json")
"""The outputs that must be byte-identical offline and over UDP."""


def write_yaml(path: Path, doc: dict[str, Any]) -> Path:
    """``doc`` as a scenario file at ``path``."""
    import yaml

    path.write_text(yaml.safe_dump(doc))
    return path


def write_record(source: dict[str, Any] | Scenario | SimulationResult, out: Path) -> Path:
    """The outputs of ``source`` in ``out``, without figures: a scenario document or a parsed
    scenario flown offline, or a record already flown (offline or launched)."""
    if isinstance(source, dict):
        source = parse_scenario(source)
    result = source if isinstance(source, SimulationResult) else simulate(source)
    write_outputs(result, out, figures=False)
    return out


def launch_cli(scenario_yaml: Path, out: Path, capsys: Any, *args: str) -> Path:
    """``f16-gcs run SCENARIO --launch ARGS --out OUT --no-figures``, which must exit 0 (the
    failure message is its stderr)."""
    assert gcs_main(["run", str(scenario_yaml), "--launch", *args, "--out", str(out),
                     "--no-figures"]) == 0, capsys.readouterr().err
    return out


def assert_same_outputs(got: Path, want: Path, tag: object = None) -> None:
    """Every file of :data:`COMPARED` in ``got`` holds the bytes of the one in ``want``; the
    failure message is the file's name, or ``(tag, name)`` with a ``tag``."""
    for name in COMPARED:
        assert (got / name).read_bytes() == (want / name).read_bytes(), (
            name if tag is None else (tag, name))


def check_launch_identity(doc: dict[str, Any], tmp_path: Path, capsys: Any, *,
                          speeds: Sequence[str | None] = (None,),
                          offline: Path | Scenario | SimulationResult | None = None,
                          scenario_yaml: Path | None = None) -> Path:
    """The lockstep proof on ``doc``: offline (``offline``: a directory already written, or
    what to fly into ``tmp_path / "offline"``; None: ``doc`` itself), then ``run --launch``
    at each of ``speeds`` (``--speed S``; None: the default) into ``tmp_path / "udp"`` (one
    speed) or ``tmp_path / "udp-S"`` (several, failures tagged with ``S``), each with the
    offline bytes. ``scenario_yaml``: the scenario file when the test has written it.
    Returns the offline directory."""
    if not isinstance(offline, Path):
        offline = write_record(doc if offline is None else offline, tmp_path / "offline")
    scn = scenario_yaml or write_yaml(tmp_path / "scenario.yaml", doc)
    several = len(speeds) > 1
    for speed in speeds:
        out = tmp_path / (f"udp-{speed}" if several else "udp")
        launch_cli(scn, out, capsys, *(("--speed", speed) if speed is not None else ()))
        assert_same_outputs(out, offline, speed if several else None)
    return offline


def our_processes(tag: str) -> list[int]:
    """PIDs whose command line mentions ``tag`` (a test's tmp_path), other than us."""
    out = []
    for d in Path("/proc").iterdir():
        if not d.name.isdigit() or int(d.name) == os.getpid():
            continue
        try:
            cmd = (d / "cmdline").read_bytes().replace(b"\0", b" ").decode(errors="replace")
        except OSError:
            continue
        if tag in cmd:
            out.append(int(d.name))
    return out
