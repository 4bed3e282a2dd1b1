"""The runs of a campaign: the sampling design, the grid, and each run's resolved scenario.

Run ``K`` of a campaign with G grid cells is design point ``K // G`` in cell ``K % G``
(:mod:`gcs_tools.campaign.spec`). The design of the sampled keys is one matrix of
``runs / G`` points in the unit hypercube, seeded by the spec's ``seed``:
``scipy.stats.qmc.Sobol`` (scrambled; Owen 1998) or ``LatinHypercube`` (McKay, Beckman and
Conover 1979), or independent uniforms (``numpy.random.default_rng``); each coordinate is
mapped to its key's distribution (the inverse CDF for ``normal``). Every run also has its own
seed, ``SeedSequence([seed, K])``: it becomes the scenario's ``disturbances.seed`` (the
turbulence and sensor noise streams) when the scenario has a ``disturbances:`` section and
the spec does not vary that key itself.

A Sobol design is a sequence: the first points of a longer design are the points of a
shorter one (same seed and keys), so a campaign of fewer runs flies exactly the first runs
of the longer one, and ``--resume`` of the longer one in the same DIR keeps them (random and
Latin hypercube designs do not have this property).

The resolved scenario is the experiment's document with the values set: written to
``runs/K/scenario.yaml``, ``f16-gcs simulate`` on it flies run K exactly.
"""

from __future__ import annotations

import copy
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from gcs_tools.campaign.spec import Campaign, Scalar, set_key
from gcs_tools.flight.scenario import Scenario, ScenarioError, parse_scenario


@dataclass(frozen=True)
class RunSpec:
    """One run, resolved."""

    run: int
    """Index K."""
    seed: int
    """The run's own seed (module docstring)."""
    experiment: str
    """Name of the experiment (scenario) it flies."""
    params: dict[str, Scalar]
    """``param.*`` values: the experiment (when several) and every varied key."""
    document: dict[str, Any]
    """The resolved scenario document."""

    def scenario(self) -> Scenario:
        """The validated scenario (:class:`ScenarioError` when a sample left the bounds)."""
        return parse_scenario(self.document, f"run {self.run}")


def design(campaign: Campaign) -> np.ndarray:
    """The ``(points, sampled keys)`` design matrix in [0, 1)."""
    spec = campaign.spec
    points = spec.runs // campaign.cells
    dims = len(campaign.sampled_keys)
    if dims == 0:
        return np.zeros((points, 0))
    rng = np.random.default_rng(spec.seed)
    if spec.sampling == "random":
        return rng.random((points, dims))
    from scipy.stats import qmc

    if spec.sampling == "lhs":
        return qmc.LatinHypercube(d=dims, rng=rng).random(points)
    with warnings.catch_warnings():  # balance needs 2^m points: any count is still valid
        warnings.filterwarnings("ignore", message=".*balance properties.*")
        return qmc.Sobol(d=dims, scramble=True, rng=rng).random(points)


def run_seed(campaign_seed: int, run: int) -> int:
    """Run ``run``'s own seed (63 bits, a valid ``disturbances.seed``)."""
    state = np.random.SeedSequence([campaign_seed, run]).generate_state(1, np.uint64)
    return int(state[0]) >> 1


def _cell(campaign: Campaign, cell: int) -> tuple[int, dict[str, Scalar]]:
    """Experiment index and grid values of a cell (mixed radix, experiments fastest)."""
    n_exp = len(campaign.experiments)
    exp, rest = cell % n_exp, cell // n_exp
    values: dict[str, Scalar] = {}
    for key in campaign.grid_keys:
        grid = campaign.spec.vary[key].grid or []
        values[key] = grid[rest % len(grid)]
        rest //= len(grid)
    return exp, values


def resolve_run(campaign: Campaign, run: int, matrix: np.ndarray | None = None) -> RunSpec:
    """Run ``run`` of the campaign (``matrix``: :func:`design`, computed when not given)."""
    spec = campaign.spec
    if not 0 <= run < spec.runs:
        raise IndexError(f"run {run} is not in 0..{spec.runs - 1}")
    m = design(campaign) if matrix is None else matrix
    exp_index, values = _cell(campaign, run % campaign.cells)
    point = m[run // campaign.cells]
    for j, key in enumerate(campaign.sampled_keys):
        values[key] = spec.vary[key].at(float(point[j]))
    for key in campaign.derived_keys:
        ref, delta = spec.vary[key].offset  # type: ignore[misc]
        values[key] = values[ref] + delta  # type: ignore[operator]
    exp = campaign.experiments[exp_index]
    doc = copy.deepcopy(exp.document)
    seed = run_seed(spec.seed, run)
    for key in spec.vary:  # the spec's order
        set_key(doc, key, values[key])
    if isinstance(doc.get("disturbances"), dict) and "disturbances.seed" not in spec.vary:
        doc["disturbances"]["seed"] = seed
    params: dict[str, Scalar] = {"scenario": exp.name} if len(campaign.experiments) > 1 else {}
    params.update({k: values[k] for k in spec.vary})
    params.update({f"params.{k}": v for k, v in (spec.params or {}).items()})
    return RunSpec(run, seed, exp.name, params, doc)


def resolve_runs(campaign: Campaign) -> list[RunSpec]:
    """Every run, in order."""
    m = design(campaign)
    return [resolve_run(campaign, k, m) for k in range(campaign.spec.runs)]


def scenario_yaml(campaign: Campaign, run: RunSpec) -> str:
    """The text of ``runs/K/scenario.yaml`` (floats in shortest round-trip form)."""
    import yaml

    head = (f"# run {run.run} of campaign {campaign.spec.name} ({campaign.source}): "
            f"`f16-gcs simulate` on this file flies the run exactly\n")
    params = "".join(f"#   {k} = {v!r}\n" for k, v in run.params.items())
    return head + params + yaml.dump(run.document, Dumper=safe_dumper(), sort_keys=False,
                                     default_flow_style=None, width=100)


def safe_dumper() -> Any:
    """``yaml.safe_dump``'s dumper with libyaml's emitter when PyYAML has it
    (``CSafeDumper``: the same representer, the same text, ~4x faster; a test holds the
    two texts equal), else the pure-Python ``SafeDumper``."""
    import yaml

    return yaml.CSafeDumper if yaml.__with_libyaml__ else yaml.SafeDumper


def write_scenario(campaign: Campaign, run: RunSpec, runs_dir: Path) -> Path:
    """Write ``runs_dir/K/scenario.yaml`` (unchanged files are left alone)."""
    path = runs_dir / str(run.run) / "scenario.yaml"
    text = scenario_yaml(campaign, run)
    if not (path.exists() and path.read_text(encoding="utf-8") == text):
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(text, encoding="utf-8")
    return path


def check_resolution(run: RunSpec) -> str | None:
    """Why the run's scenario is not valid (a sample outside the bounds), or None."""
    try:
        run.scenario()
    except ScenarioError as e:
        return str(e)
    return None
