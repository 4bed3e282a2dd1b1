"""The ``f16-gcs campaign`` subcommand: arguments -> :mod:`gcs_tools.campaign.run`.

Exit status: 0 when every run of the spec has finished (whatever its verdict: the table
says), 1 when runs are left unfinished (a lost task), 2 for a bad spec or arguments, 130
after Ctrl-C (the finished runs are kept: ``--resume`` goes on).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

EXIT_OK, EXIT_FAILED, EXIT_BAD_INPUT, EXIT_INTERRUPTED = 0, 1, 2, 130


def _positive(text: str) -> int:
    n = int(text)
    if n <= 0:
        raise argparse.ArgumentTypeError(f"{text}: must be a positive whole number")
    return n


def _non_negative(text: str) -> int:
    n = int(text)
    if n < 0:
        raise argparse.ArgumentTypeError(f"{text}: must be a run index >= 0")
    return n


def _say(s: str) -> None:
    print(f"f16-gcs campaign: {s}", file=sys.stderr)


def _only(args: argparse.Namespace, campaign: object) -> int:
    from gcs_tools.campaign.run import fly_only
    from gcs_tools.flight.scenario import ScenarioError
    from gcs_tools.flight.simulate import SimulationError

    try:
        run_dir, res = fly_only(campaign, args.out, args.only,  # type: ignore[arg-type]
                                figures=not args.no_figures)
    except IndexError as e:
        _say(f"--only: {e}")
        return EXIT_BAD_INPUT
    except ScenarioError as e:
        _say(f"run {args.only} is not a valid scenario (a failed run): {e}")
        return EXIT_FAILED
    if isinstance(res, SimulationError):
        _say(f"run {args.only} failed: {res}")
        return EXIT_FAILED
    print(f"run {args.only}: {res.rows} steps -> {run_dir}")
    return EXIT_OK


def campaign_main(args: argparse.Namespace) -> int:
    from gcs_tools.campaign.engine import EngineConfig
    from gcs_tools.campaign.run import run_campaign
    from gcs_tools.campaign.spec import CampaignError, load_campaign

    try:
        campaign = load_campaign(args.spec)
    except CampaignError as e:
        print(f"f16-gcs campaign: invalid spec:\n{e}", file=sys.stderr)
        return EXIT_BAD_INPUT
    if args.only is not None:
        return _only(args, campaign)
    if args.scheduler is not None and args.workers is not None:
        _say("--workers is for the local cluster; a --scheduler has its own workers")
        return EXIT_BAD_INPUT
    cfg = EngineConfig(scheduler=args.scheduler, workers=args.workers,
                       batch_runs=campaign.spec.batch_runs, progress=not args.no_progress)
    try:
        outcome = run_campaign(campaign, args.out, cfg, resume=args.resume,
                               figures=not args.no_figures, say=_say)
    except OSError as e:  # includes a scheduler that cannot be reached (TimeoutError)
        where = f" (scheduler {args.scheduler})" if args.scheduler is not None else ""
        _say(f"error{where}: {type(e).__name__}: {e}")
        return EXIT_FAILED
    s = outcome.summary
    rate = "n/a" if s["pass_rate"] is None else f"{100.0 * s['pass_rate']:.1f} %"
    print(f"{campaign.spec.name}: {s['runs']}/{campaign.spec.runs} runs, {s['passed']} met "
          f"every target ({rate}), {s['errors']} failed -> {args.out}")
    for lost in outcome.lost:
        _say(f"lost task (its runs stay unfinished, --resume flies them): {lost}")
    if outcome.interrupted:
        _say("interrupted: the finished runs are kept (--resume goes on)")
        return EXIT_INTERRUPTED
    return EXIT_OK if s["runs"] == campaign.spec.runs else EXIT_FAILED


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("campaign", help="Monte Carlo campaign of offline flights on Dask",
                       description="Fly a campaign spec: every run's resolved scenario in "
                       "DIR/runs/K/scenario.yaml, the table in DIR/runs.parquet, "
                       "DIR/summary.json and plots, on a local Dask cluster or --scheduler.")
    p.add_argument("spec", type=Path, help="campaign spec YAML")
    p.add_argument("--out", type=Path, required=True, help="output directory")
    p.add_argument("--scheduler", default=None,
                   help="address of a running Dask scheduler (tcp://HOST:PORT); default: a "
                   "LocalCluster on this machine")
    p.add_argument("--workers", type=_positive, default=None,
                   help="local worker processes (default: this machine's cores)")
    p.add_argument("--resume", action="store_true", help="keep finished runs, fly the rest")
    p.add_argument("--only", type=_non_negative, default=None, metavar="K",
                   help="fly run K here and write its time series, metrics and figures")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument("--no-figures", action="store_true", help="no PNG plots")
    p.set_defaults(func=campaign_main)
