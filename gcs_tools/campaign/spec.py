"""Campaign specs (``f16-gcs campaign SPEC.yaml``): a validated pydantic model, refused before
anything runs with the key named.

A spec is YAML::

    name: robustness-paper
    scenario: ../scenarios/paper-altitude.yaml     # relative to the spec; or an inline
                                                   # scenario; or a list of them (experiments)
    runs: 1024
    seed: 7
    sampling: sobol                                # sobol | lhs | random (scipy.stats.qmc)
    vary:                                          # dotted scenario key -> distribution
      uncertainty.Cm: {uniform: [0.8, 1.2]}
      aircraft.xcg: {uniform: [0.30, 0.38]}
      disturbances.turbulence.level: {choice: [light, moderate]}
      trim.altitude_m: {grid: [1000, 5000]}
    targets:                                       # optional; default: `make demo`'s table
      climb-rate error: {metric: steps.0.max_climb_rate_error_mps, max: 1.0}
    params: {BS_MBIAS_TAU: 0.05}                   # optional: autopilot parameters of every run

``params`` (autopilot parameters by their MAVLink names,
``autopilot.control.params.PARAM_TABLE``, checked as a scenario command's ``params``) are set
in every run before anything else: merged into each experiment's first command at 0 s (one is
inserted when the experiment has none; a parameter that command sets itself keeps the
experiment's value), so the resolved ``runs/K/scenario.yaml`` carries them and ``f16-gcs
simulate`` on it flies the run exactly; ``runs.parquet`` shows each as ``param.params.NAME``.

Keys are the scenario's own (``aircraft.xcg``, ``trim.altitude_m``, ``uncertainty.Cm``,
``disturbances.wind.speed_mps``, ``commands.1.altitude_m``: a list index is a number), set
in the scenario document before it is validated, so every bound of the scenario format holds.
Distributions: ``{uniform: [lo, hi]}``, ``{normal: [mean, sd]}``, ``{choice: [...]}`` (one
value of the list, equally likely) and ``{grid: [...]}`` (every value: the grid keys, and the
experiments when ``scenario`` is a list, form a full factorial) and ``{offset: [KEY,
DELTA]}`` (the run's value of another varied numeric key plus DELTA). ``runs`` must be a multiple
of the number of grid cells G: the ``runs / G`` sampled points (uniform, normal, choice keys,
one ``sampling`` design of that many points) are each flown in every cell, run ``K`` being
point ``K // G`` in cell ``K % G``.

A target is ``{metric: DOTTED.PATH, max: X, min: Y, abs: false}`` on a leaf of the run's
``metrics.json`` (keys and list indices joined by ``.``); a run meets it when the value is
finite and within the bounds. Without ``targets:`` each run is judged by the table ``make
demo`` prints for its experiment (``gcs_tools.flight.demo.checks_for``: the paper targets
by scenario name, the surface checks for every scenario).

Checks made before anything runs (a :class:`CampaignError` naming the key): unknown fields,
a bad distribution (``uniform`` with ``lo >= hi``, ``normal`` with ``sd <= 0``, an empty
``choice``), ``runs <= 0`` or not a multiple of the grid, an unreadable or invalid scenario,
and for every varied key each extreme value (both ends of a uniform, the mean of a normal,
every choice and grid value) substituted into every experiment and validated as a scenario:
an unknown dotted key or a value outside the scenario's bounds is refused here. A normal
sample outside the bounds, or a trim that does not exist, is a failed run with its reason.
"""

from __future__ import annotations

import copy
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal, TypeGuard

from pydantic import BaseModel, ConfigDict, Field, ValidationError, model_validator

from gcs_tools.flight.scenario import (
    ScenarioError,
    check_params,
    format_validation_error,
    parse_scenario,
)

RUNS_MAX = 1_000_000
"""Most runs a spec may ask for (more is a typo)."""

_STRICT = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)

Scalar = float | int | str | bool
KINDS = ("uniform", "normal", "choice", "grid", "offset")
"""The kinds of :class:`Distribution`."""


class CampaignError(ValueError):
    """A campaign spec that cannot run; the message names the spec key."""


class Distribution(BaseModel):
    """How one scenario key varies: exactly one of the four kinds."""

    model_config = _STRICT

    uniform: list[float] | None = Field(default=None, min_length=2, max_length=2)
    """``[lo, hi]``: uniform on the interval."""
    normal: list[float] | None = Field(default=None, min_length=2, max_length=2)
    """``[mean, sd]``: Gaussian."""
    choice: list[Scalar] | None = Field(default=None, min_length=1)
    """One of the values, equally likely (sampled)."""
    grid: list[Scalar] | None = Field(default=None, min_length=1)
    """Every value (a factor of the full factorial)."""
    offset: tuple[str, float] | None = None
    """``[KEY, DELTA]``: the value of another varied numeric key plus DELTA (e.g. a command
    relative to the trim: ``commands.1.altitude_m: {offset: [trim.altitude_m, 100]}``)."""

    @model_validator(mode="after")
    def _one(self) -> Distribution:
        given = [k for k in KINDS if getattr(self, k) is not None]
        if len(given) != 1:
            raise ValueError("give exactly one of uniform, normal, choice, grid, offset")
        if self.uniform is not None and not self.uniform[0] < self.uniform[1]:
            raise ValueError(f"uniform: [{self.uniform[0]:g}, {self.uniform[1]:g}] needs lo < hi")
        if self.normal is not None and not self.normal[1] > 0.0:
            raise ValueError(f"normal: sd {self.normal[1]:g} must be > 0")
        return self

    @property
    def kind(self) -> str:
        return next(k for k in KINDS if getattr(self, k) is not None)

    @property
    def sampled(self) -> bool:
        """True for the kinds drawn from the sampling design (uniform, normal, choice)."""
        return self.grid is None and self.offset is None

    def at(self, u: float) -> Scalar:
        """The value at the design coordinate ``u`` in [0, 1) (sampled kinds)."""
        if self.uniform is not None:
            lo, hi = self.uniform
            return float(lo + u * (hi - lo))
        if self.normal is not None:
            from scipy.stats import norm

            # a design coordinate of exactly 0 or 1 would be an infinite deviate
            u = min(max(u, 1e-12), 1.0 - 1e-12)
            return float(norm.ppf(u, loc=self.normal[0], scale=self.normal[1]))
        assert self.choice is not None
        return self.choice[min(int(u * len(self.choice)), len(self.choice) - 1)]

    def extremes(self) -> list[Scalar]:
        """Values checked against the scenario before running (an offset's are its key's
        plus the delta: :func:`check_campaign`)."""
        if self.uniform is not None:
            return list(self.uniform)
        if self.normal is not None:
            return [self.normal[0]]
        return list(self.choice if self.choice is not None else self.grid or [])


class TargetSpec(BaseModel):
    """A pass/fail test on one metric of a run."""

    model_config = _STRICT

    metric: str = Field(min_length=1, pattern=r"^[A-Za-z0-9_]+(\.[A-Za-z0-9_]+)*$")
    """Dotted path of a leaf of ``metrics.json`` (list indices as numbers)."""
    max: float | None = None
    """The value must be ``<= max``."""
    min: float | None = None
    """The value must be ``>= min``."""
    abs: bool = False
    """Test the magnitude of the value."""

    @model_validator(mode="after")
    def _bounded(self) -> TargetSpec:
        if self.max is None and self.min is None:
            raise ValueError("give max, min or both")
        if self.max is not None and self.min is not None and self.min > self.max:
            raise ValueError(f"min {self.min:g} > max {self.max:g}")
        return self

    @property
    def limit(self) -> float:
        """The bound reported with the value (``max`` when given)."""
        return self.max if self.max is not None else self.min  # type: ignore[return-value]


class CampaignSpec(BaseModel):
    """The file as written (see the module docstring)."""

    model_config = _STRICT

    name: str = Field(min_length=1, max_length=100, pattern=r"^[A-Za-z0-9_.-]+$")
    """Identifier."""
    scenario: str | dict[str, Any] | list[str | dict[str, Any]]
    """Scenario file (relative to the spec), inline scenario, or a list of them."""
    runs: int = Field(gt=0, le=RUNS_MAX, strict=True)
    """Number of flights."""
    seed: int = Field(default=0, ge=0, le=2**63 - 1, strict=True)
    """Seed of the sampling design and of the runs' disturbance seeds."""
    sampling: Literal["sobol", "lhs", "random"] = "sobol"
    """Design of the sampled keys (``scipy.stats.qmc.Sobol``, ``LatinHypercube``, or
    independent uniform draws)."""
    vary: dict[str, Distribution] = Field(default_factory=dict)
    """Dotted scenario key -> distribution."""
    targets: dict[str, TargetSpec] | None = None
    """Name -> target; None: the demo's table of each experiment."""
    batch_runs: int | None = Field(default=None, gt=0, le=10_000, strict=True)
    """Runs per task sent to a worker (None: chosen from the runs and the workers)."""
    params: dict[str, float] | None = None
    """Autopilot parameters (MAVLink name -> value) set at 0 s in every run (module
    docstring); None: the defaults."""

    @model_validator(mode="after")
    def _keys(self) -> CampaignSpec:
        for key in self.vary:
            if not key or any(not p for p in key.split(".")):
                raise ValueError(f"vary: {key!r} is not a dotted key")
            if key.split(".")[0] in ("name",):
                raise ValueError(f"vary.{key}: the scenario name is not a parameter")
        if "scenario" in self.vary:
            raise ValueError("vary.scenario: give the experiments as a list in `scenario:`")
        return self


@dataclass(frozen=True)
class Experiment:
    """One base scenario of a campaign."""

    name: str
    """Its scenario name."""
    document: dict[str, Any]
    """The scenario document as read (before any key is set)."""


@dataclass(frozen=True)
class Campaign:
    """A spec with its experiments loaded, checked and ready to sample."""

    spec: CampaignSpec
    experiments: tuple[Experiment, ...]
    source: str
    """Where the spec came from (for messages)."""

    @property
    def grid_keys(self) -> list[str]:
        return [k for k, d in self.spec.vary.items() if d.grid is not None]

    @property
    def derived_keys(self) -> list[str]:
        return [k for k, d in self.spec.vary.items() if d.offset is not None]

    @property
    def sampled_keys(self) -> list[str]:
        return [k for k, d in self.spec.vary.items() if d.sampled]

    @property
    def cells(self) -> int:
        """Grid cells G: experiments x every grid key's values."""
        n = len(self.experiments)
        for k in self.grid_keys:
            n *= len(self.spec.vary[k].grid or [])
        return n

    @property
    def param_keys(self) -> list[str]:
        """What varies between runs (the plots and the sensitivity): the experiment (when
        several) then the varied keys."""
        return (["scenario"] if len(self.experiments) > 1 else []) + list(self.spec.vary)

    @property
    def column_keys(self) -> list[str]:
        """The ``param.*`` columns of ``runs.parquet``: :attr:`param_keys`, then the spec's
        autopilot ``params`` (the same in every run) as ``params.NAME``."""
        return self.param_keys + [f"params.{name}" for name in self.spec.params or {}]


def with_params(document: dict[str, Any], params: dict[str, float] | None) -> dict[str, Any]:
    """A copy of a scenario document whose first command at 0 s also sets ``params`` (one is
    inserted when there is none; names the command sets itself keep its values)."""
    doc = copy.deepcopy(document)
    if not params:
        return doc
    commands = doc.get("commands")
    if not isinstance(commands, list):
        return doc  # not a scenario: parse_scenario names the problem
    first = commands[0] if commands and isinstance(commands[0], dict) else None
    if first is None or first.get("at_s") != 0:
        first = {"at_s": 0}
        commands.insert(0, first)
    own = first.get("params")
    first["params"] = {**params, **(own if isinstance(own, dict) else {})}
    return doc


def set_key(document: dict[str, Any], key: str, value: Any) -> None:
    """Set the dotted ``key`` in a scenario document, creating missing mappings (a number is
    a list index, which must exist); ``KeyError`` saying where the path breaks."""
    parts = key.split(".")
    node: Any = document
    for i, part in enumerate(parts):
        last = i == len(parts) - 1
        where = ".".join(parts[:i]) or "the scenario"
        if isinstance(node, list):
            if not part.isdigit() or int(part) >= len(node):
                raise KeyError(f"{where} is a list of {len(node)}: {part!r} is not an index")
            if last:
                node[int(part)] = value
            else:
                node = node[int(part)]
            continue
        if not isinstance(node, dict):
            raise KeyError(f"{where} is a value ({node!r}), not a section")
        if last:
            node[part] = value
        else:
            if node.get(part) is None:
                node[part] = {}
            node = node[part]


def _parse_spec(data: Any, source: str) -> CampaignSpec:
    if not isinstance(data, dict):
        raise CampaignError(f"{source}: the document must be a mapping, got "
                            f"{type(data).__name__}")
    try:
        return CampaignSpec.model_validate(data)
    except ValidationError as e:
        raise CampaignError(format_validation_error(e, source)) from None


def _experiment(entry: str | dict[str, Any], base: Path, where: str,
                params: dict[str, float] | None) -> Experiment:
    import yaml

    if isinstance(entry, str):
        path = base / entry
        try:
            doc = yaml.safe_load(path.read_text(encoding="utf-8"))
        except (OSError, UnicodeDecodeError, yaml.YAMLError) as e:
            raise CampaignError(f"{where}: cannot read {path}: {e}") from None
        label = f"{where} ({path})"
    else:
        doc, label = entry, where
    try:
        scenario = parse_scenario(with_params(doc, params), label)
        scenario.commands  # noqa: B018 - raises ScenarioError for wait steps
    except ScenarioError as e:
        raise CampaignError(str(e)) from None
    return Experiment(scenario.name, with_params(doc, params))


def check_campaign(spec: CampaignSpec, source: str = "campaign",
                   base_dir: str | Path = ".") -> Campaign:
    """Load the experiments and check every varied key against them (module docstring)."""
    entries = spec.scenario if isinstance(spec.scenario, list) else [spec.scenario]
    if not entries:
        raise CampaignError(f"{source}: scenario: the list of experiments is empty")
    many = isinstance(spec.scenario, list)
    if spec.params is not None:
        try:
            check_params(spec.params)
        except ValueError as e:
            raise CampaignError(f"{source}: {e}") from None
    exps = tuple(_experiment(e, Path(base_dir), f"{source}: scenario"
                             + (f"[{i}]" if many else ""), spec.params)
                 for i, e in enumerate(entries))
    names = [e.name for e in exps]
    if len(set(names)) != len(names):
        raise CampaignError(f"{source}: scenario: two experiments share a name ({names})")
    campaign = Campaign(spec, exps, source)
    for key, dist in spec.vary.items():
        values = dist.extremes()
        if dist.offset is not None:
            ref, delta = dist.offset
            base = spec.vary.get(ref)
            if base is None or base.offset is not None:
                raise CampaignError(f"{source}: vary.{key}.offset: {ref!r} is not a varied "
                                    f"key (uniform, normal, choice or grid)")
            if not all(is_number(v) for v in base.extremes()):
                raise CampaignError(f"{source}: vary.{key}.offset: {ref!r} is not numeric")
            values = [v + delta for v in base.extremes()]  # type: ignore[operator]
        for exp in exps:
            for value in values:
                doc = copy.deepcopy(exp.document)
                try:
                    set_key(doc, key, value)
                    parse_scenario(doc, exp.name)
                except KeyError as e:
                    raise CampaignError(f"{source}: vary.{key}: not a key of scenario "
                                        f"{exp.name}: {e.args[0]}") from None
                except ScenarioError as e:
                    if "Extra inputs are not permitted" in str(e):
                        raise CampaignError(f"{source}: vary.{key}: not a key of scenario "
                                            f"{exp.name} ({e})") from None
                    raise CampaignError(f"{source}: vary.{key}: {value!r} does not make a "
                                        f"valid scenario of {exp.name}: {e}") from None
    if spec.runs % campaign.cells:
        raise CampaignError(f"{source}: runs: {spec.runs} is not a multiple of the "
                            f"{campaign.cells} grid cells (experiments x grid values)")
    if spec.vary.get("disturbances.seed") is not None and any(
            not isinstance(v, int) or isinstance(v, bool)
            for v in spec.vary["disturbances.seed"].extremes()):
        raise CampaignError(f"{source}: vary.disturbances.seed: seeds are whole numbers "
                            f"(use choice or grid)")
    for name in spec.targets or {}:
        if not name.strip():
            raise CampaignError(f"{source}: targets: a target needs a name")
    return campaign


def parse_campaign(data: Any, source: str = "campaign", base_dir: str | Path = ".") -> Campaign:
    """Validate a parsed spec document (scenario paths relative to ``base_dir``)."""
    return check_campaign(_parse_spec(data, source), source, base_dir)


def load_campaign(path: str | Path) -> Campaign:
    """Read and check a YAML spec file; :class:`CampaignError` naming the key."""
    import yaml

    p = Path(path)
    try:
        data = yaml.safe_load(p.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError) as e:
        raise CampaignError(f"{p}: cannot read: {e}") from None
    except yaml.YAMLError as e:
        raise CampaignError(f"{p}: not valid YAML: {e}") from None
    return parse_campaign(data, str(p), p.parent)


def is_number(v: Any) -> TypeGuard[float]:
    """A finite int or float (not a bool)."""
    return isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v)
