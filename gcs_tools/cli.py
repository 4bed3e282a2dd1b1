"""``f16-gcs``: command-line ground station.

Subcommands:
- ``simulate SCENARIO.yaml --out DIR``: fly a scenario offline (plant and autopilot in one
  process, through the MAVLink codec) and write ``timeseries.csv``, ``metrics.json`` and
  figures.
- ``run MISSION.yaml [--connect ENDPOINT] [--record FILE.rrd] [--tlog FILE.tlog] [--out DIR]``:
  fly a scenario (commands, ``wait`` steps, ``expect`` checks) on whatever autopilot is
  listening, as a ground station (``gcs_tools.flight.live_run``); exit 0 only when every command was
  acknowledged and every expectation held.
- ``run SCENARIO.yaml --launch [--speed N|max] --out DIR [--record FILE.rrd]``: start
  ``f16-sitl serve`` and ``f16-autopilot`` on ephemeral ports, fly the scenario's commands
  over MAVLink as a ground station at exact simulation steps (``gcs_tools.flight.launcher``; wait
  steps are refused), stop both, write the same outputs as ``simulate`` (bit for bit the
  same ``timeseries.csv``) and check the expectations on that record.
- ``campaign SPEC.yaml --out DIR [--scheduler ADDRESS] [--workers N] [--resume] [--only K]``:
  a Monte Carlo campaign of offline flights on Dask (``gcs_tools.campaign``).
- ``record --connect HOST:PORT --out FILE.rrd [--tlog FILE.tlog] [--serve|--spawn]``: be a
  ground station of a running autopilot and record its telemetry to Rerun (and a tlog).

Each subcommand is a ``_add_<name>(subparsers)`` that registers its parser and sets
``func``, a ``(args) -> int`` handler: adding one is a function and a line in ``_parser``.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

from gcs_tools import gcs_commands, mission_cli
from gcs_tools.campaign import command as campaign_command

DEFAULT_CONNECT = "udpin:0.0.0.0:14550"
"""Where an autopilot sends its telemetry by default
(``gcs_tools.link.protocol.DEFAULT_ENDPOINT``)."""

EXIT_OK = 0
EXIT_FAILED = 1
"""The run stopped (refused command, diverged flight)."""
EXIT_BAD_INPUT = 2
"""Bad scenario or arguments (argparse uses 2 as well)."""


TIMINGS_ENV = "F16_GCS_TIMINGS"
"""Environment variable: a file path to which ``simulate`` writes the wall-clock times
(``time.time()`` [s]) at which it entered ``main`` (``"main"``), had its scenario loaded
(``"loaded"``: read and validated, NumPy imported), had flown it (``"flown"``: the plant's
and the laws' imports, trim, the build's load, every control step, the metrics) and had
written
its outputs (``"written"``), as JSON; the benchmark's breakdown
(``benchmarks/bench_closed_loop.py``). Unset: nothing is timed or written."""


def _stamp(stamps: dict[str, float] | None, what: str) -> None:
    if stamps is not None:
        import time

        stamps[what] = time.time()


def _simulate(args: argparse.Namespace) -> int:
    stamps = getattr(args, "stamps", None)
    from gcs_tools.flight.scenario_plain import ScenarioError, load_for_simulate
    from gcs_tools.flight.simulate import SimulationError, runs_numba, simulate, write_outputs

    try:  # a plain still-air scenario without pydantic; anything else by the models
        scenario = load_for_simulate(args.scenario)
        if runs_numba(scenario):  # before numba's first call: numba without scipy.linalg
            from gcs_tools.flight.startup import preload_blas_for_numba

            preload_blas_for_numba()
        _stamp(stamps, "loaded")
        result = simulate(scenario, progress=not args.no_progress)
        _stamp(stamps, "flown")
    except ScenarioError as e:
        print(f"f16-gcs simulate: invalid scenario:\n{e}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except SimulationError as e:
        print(f"f16-gcs simulate: {e}", file=sys.stderr)
        if e.result is not None and e.result.rows >= 1:
            out = write_outputs(e.result, args.out)
            print(f"partial record ({e.result.rows} rows) written to {out}", file=sys.stderr)
        return EXIT_FAILED
    out = write_outputs(result, args.out, figures=not args.no_figures)
    _stamp(stamps, "written")
    if stamps is not None:
        import json
        import os

        Path(os.environ[TIMINGS_ENV]).write_text(json.dumps(stamps) + "\n", encoding="utf-8")
    print(f"{scenario.name}: {result.rows} steps ({scenario.duration_s:g} s) -> {out}")
    if scenario.expect:
        from gcs_tools.flight.live_run import check_expectations, offline_series, write_report

        checks = check_expectations(scenario.expect, offline_series(result))
        held = _report_expectations(checks)
        write_report(out / "report.json", scenario.name, held,
                     [f"{e.text}: FAILED ({e.detail})" for e in checks if not e.ok], checks)
        return EXIT_OK if held else EXIT_FAILED
    return EXIT_OK


def _add_simulate(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("simulate", help="fly a scenario offline, write CSV, metrics, figures",
                       description="Fly a scenario file offline: plant and autopilot in one "
                       "process, every control step through the MAVLink encode/decode.")
    p.add_argument("scenario", type=Path, help="scenario YAML file")
    p.add_argument("--out", type=Path, required=True, help="output directory")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument("--no-figures", action="store_true", help="CSV and metrics only")
    p.set_defaults(func=_simulate)


def _report_expectations(results: list[Any]) -> bool:
    """Print each expectation's verdict; True when all held."""
    for e in results:
        print(f"{'ok' if e.ok else 'FAILED'}: {e.text} ({e.detail})",
              file=sys.stdout if e.ok else sys.stderr)
    return all(e.ok for e in results)


def _run(args: argparse.Namespace) -> int:
    from gcs_tools.flight.scenario import ScenarioError, load_scenario

    try:
        scenario = load_scenario(args.scenario)
    except ScenarioError as e:
        print(f"f16-gcs run: invalid scenario:\n{e}", file=sys.stderr)
        return EXIT_BAD_INPUT
    if args.launch:
        if args.signing_key is not None:
            print("f16-gcs run: --signing-key is for a live autopilot; --launch runs both "
                  "processes unsigned on private loopback ports", file=sys.stderr)
            return EXIT_BAD_INPUT
        return _run_launch(args, scenario)
    if args.speed is not None:
        print("f16-gcs run: --speed needs --launch (a live run flies at the plant's pace)",
              file=sys.stderr)
        return EXIT_BAD_INPUT
    if scenario.disturbed:  # the sections are the plant's: say so rather than ignore them
        print(f"f16-gcs run: note: the disturbances:/uncertainty: sections are the plant's; a "
              f"live run flies whatever the running plant was started with (`f16-sitl serve "
              f"--environment {args.scenario}` applies them)", file=sys.stderr)
    return _run_live(args, scenario)


def _run_live(args: argparse.Namespace, scenario: Any) -> int:
    from gcs_tools.flight.live_run import LiveConfig, run_live, write_live_outputs
    from gcs_tools.link.endpoints import Endpoint

    try:
        Endpoint.parse(args.connect)
    except ValueError as e:
        print(f"f16-gcs run: invalid input: {e}", file=sys.stderr)
        return EXIT_BAD_INPUT
    cfg = LiveConfig(connect=args.connect, connect_timeout_s=args.connect_timeout_s,
                     record=args.record, tlog=args.tlog, signing_key=args.signing_key)
    try:
        res = run_live(scenario, cfg)
    except KeyboardInterrupt:
        print("f16-gcs run: interrupted", file=sys.stderr)
        return 130
    except OSError as e:
        print(f"f16-gcs run: error: {e}", file=sys.stderr)
        return EXIT_FAILED
    _report_expectations(res.expectations)
    if args.out is not None:
        write_live_outputs(res, args.out)
    for f in res.failures:
        if not f.startswith("expect["):
            print(f"f16-gcs run: FAILED: {f}", file=sys.stderr)
    accepted = sum(1 for s in res.steps if s["result"] in ("ACCEPTED", "MET"))
    print(f"{scenario.name}: {accepted}/{len(scenario.steps)} steps, {len(res.rows)} "
          f"telemetry samples, {sum(e.ok for e in res.expectations)}/"
          f"{len(res.expectations)} expectations held: {'OK' if res.ok else 'FAILED'}"
          + (f" -> {args.out}" if args.out is not None else ""))
    return EXIT_OK if res.ok else EXIT_FAILED


def _run_launch(args: argparse.Namespace, scenario: Any) -> int:
    from gcs_tools.flight.launcher import LaunchConfig, LaunchError, launch
    from gcs_tools.flight.live_run import check_expectations, offline_series, write_report
    from gcs_tools.flight.scenario import ScenarioError
    from gcs_tools.flight.simulate import SimulationError, write_outputs

    speed = args.speed if args.speed is not None else "max"
    if args.out is None:
        print("f16-gcs run: --launch needs --out DIR", file=sys.stderr)
        return EXIT_BAD_INPUT
    try:
        from sitl.clock import parse_speed

        parse_speed(speed)
        scenario.commands  # noqa: B018 - raises ScenarioError for wait steps
        result = launch(scenario, args.out / "logs", LaunchConfig(speed=speed, tlog=args.tlog),
                        say=lambda s: print(f"f16-gcs run: {s}", file=sys.stderr))
    except (ScenarioError, ValueError) as e:
        print(f"f16-gcs run: invalid input:\n{e}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except SimulationError as e:
        print(f"f16-gcs run: {e}", file=sys.stderr)
        if e.result is not None and e.result.rows >= 1:
            out = write_outputs(e.result, args.out, figures=False)
            print(f"partial record ({e.result.rows} rows) written to {out}", file=sys.stderr)
            if args.record is not None:
                from gcs_tools.recording.offline import record_timeseries

                record_timeseries(e.result, args.record)
        return EXIT_FAILED
    except (LaunchError, OSError) as e:
        print(f"f16-gcs run: error: {e}", file=sys.stderr)
        return EXIT_FAILED
    except KeyboardInterrupt:  # both processes were stopped by launch()
        print("f16-gcs run: interrupted; both processes stopped", file=sys.stderr)
        return 130
    out = write_outputs(result, args.out, figures=not args.no_figures)
    if args.record is not None:
        from gcs_tools.recording.offline import record_timeseries

        record_timeseries(result, args.record)
    checks = check_expectations(scenario.expect, offline_series(result))
    held = _report_expectations(checks)
    write_report(args.out / "report.json", scenario.name, held,
                 [f"{e.text}: FAILED ({e.detail})" for e in checks if not e.ok], checks)
    print(f"{scenario.name}: {result.rows} steps ({scenario.duration_s:g} s) over UDP at "
          f"speed {speed} -> {out}" + ("" if held else ": expectations FAILED"))
    return EXIT_OK if held else EXIT_FAILED


def _add_run(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("run", help="fly a scenario/mission on a live autopilot, or through "
                       "both real processes started for it (--launch)",
                       description="Without --launch: connect to a listening autopilot "
                       "(--connect), fly the scenario's commands and wait steps on its "
                       "telemetry's simulation time, each command awaiting its ACK, then "
                       "check the expectations. With --launch: start f16-sitl serve and "
                       "f16-autopilot on ephemeral ports, fly the commands at exact "
                       "simulation steps (no wait steps), write the same outputs as simulate "
                       "and check the expectations on that record. Exit 0 only when every "
                       "command was accepted and every expectation held.")
    p.add_argument("scenario", type=Path, help="scenario / mission YAML file")
    p.add_argument("--launch", action="store_true", help="start both processes")
    p.add_argument("--connect", default=DEFAULT_CONNECT,
                   help=f"autopilot endpoint without --launch ({DEFAULT_CONNECT}; "
                   "udpout:HOST:PORT for an autopilot's --gcs-listen)")
    p.add_argument("--connect-timeout-s", type=float, default=15.0,
                   help="wall time for the vehicle's first HEARTBEAT and telemetry (15)")
    p.add_argument("--speed", default=None, help="plant pacing with --launch: 1, N or max (max)")
    p.add_argument("--out", type=Path, default=None,
                   help="output directory (required with --launch): live, telemetry.csv at "
                   "the telemetry rate + report.json; --launch, simulate's outputs + "
                   "report.json")
    p.add_argument("--record", type=Path, default=None, help="Rerun .rrd of the flight")
    p.add_argument("--tlog", type=Path, default=None,
                   help="MAVLink .tlog of the ground station's link (live run, or the "
                   "launcher's with --launch)")
    p.add_argument("--no-figures", action="store_true", help="CSV and metrics only")
    gcs_commands.add_signing_key(p)
    p.set_defaults(func=_run)


def _record(args: argparse.Namespace) -> int:
    from gcs_tools.link.endpoints import Endpoint
    from gcs_tools.recording.tlog import record_udp

    try:
        connect = Endpoint.parse(args.connect)
    except ValueError as e:
        print(f"f16-gcs record: invalid input: {e}", file=sys.stderr)
        return EXIT_BAD_INPUT
    if args.out is None and args.tlog is None and not (args.serve or args.spawn):
        print("f16-gcs record: nothing to record to: give --out, --tlog, --serve or --spawn",
              file=sys.stderr)
        return EXIT_BAD_INPUT
    open_kwargs: dict[str, Any] = {}
    if args.serve:
        open_kwargs.update(serve=True, grpc_port=args.grpc_port, web_port=args.web_port)
    if args.spawn:
        open_kwargs["spawn"] = True
    try:
        stats = record_udp(connect, args.out, args.tlog, duration_s=args.duration_s,
                           signing_key=args.signing_key, **open_kwargs)
    except (OSError, ValueError) as e:
        print(f"f16-gcs record: {e}", file=sys.stderr)
        return EXIT_FAILED
    print(f"recorded: {stats}")
    return EXIT_OK


def _add_record(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("record", help="record a live autopilot's telemetry to Rerun / tlog",
                       description="Connect to an autopilot as a ground station (UDP, sends "
                       "heartbeats to HOST:PORT) and record its telemetry on simulation time.")
    p.add_argument("--connect", required=True,
                   help="autopilot endpoint HOST:PORT or udpout:HOST:PORT (sends first), "
                   "udpin:HOST:PORT (listens)")
    p.add_argument("--out", type=Path, default=None, help=".rrd file written as it flies")
    p.add_argument("--tlog", type=Path, default=None, help="MAVLink .tlog beside the .rrd")
    p.add_argument("--serve", action="store_true", help="serve gRPC for remote viewers")
    p.add_argument("--live", "--spawn", dest="spawn", action="store_true",
                   help="also show it live: spawn a local Rerun viewer")
    p.add_argument("--grpc-port", type=int, default=9876, help="gRPC port with --serve")
    p.add_argument("--web-port", type=int, default=None, help="web viewer port with --serve")
    p.add_argument("--duration-s", type=float, default=None,
                   help="stop after this much wall time (default: until SIGINT/SIGTERM)")
    gcs_commands.add_signing_key(p)
    p.set_defaults(func=_record)


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="f16-gcs", description="F-16 SITL ground station.")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    _add_simulate(sub)
    _add_run(sub)
    _add_record(sub)
    campaign_command.register(sub)  # campaign SPEC.yaml --out DIR ...
    gcs_commands.register(sub)  # status, mode, altitude, speed, attitude, nz, param, ...
    mission_cli.register(sub)  # mission upload FILE | download [--out FILE] | clear
    return parser


def main(argv: list[str] | None = None) -> int:
    import os

    stamps: dict[str, float] | None = None
    if os.environ.get(TIMINGS_ENV):
        stamps = {}
        _stamp(stamps, "main")
    parser = _parser()
    args = parser.parse_args(argv)
    args.stamps = stamps
    if getattr(args, "func", None) is None:
        parser.print_help()
        return EXIT_OK
    if argv is None and args.func is _simulate:
        _one_blas_thread()
    code = int(args.func(args))
    if argv is None and args.func is _simulate:
        _before_exit()
    return code


BLAS_THREADS_ENV = "OPENBLAS_NUM_THREADS"
"""OpenBLAS's thread count, read once when NumPy loads it."""


def _one_blas_thread() -> None:
    """Before NumPy is imported, in ``simulate``'s own process: one OpenBLAS thread unless
    the environment says otherwise. One flight multiplies 3x3 matrices (below OpenBLAS's
    threading thresholds: one thread computes them anyway, the same bits), yet NumPy's import
    starts a pool of one thread per core for them: ~25 ms of CPU, more of wall time on a
    busy machine."""
    import os

    if "numpy" not in sys.modules:
        os.environ.setdefault(BLAS_THREADS_ENV, "1")


def _before_exit() -> None:
    """The process ends when ``main`` returns (its own command line, ``argv is None``):
    spare the interpreter's finalization the garbage collector's passes over every object
    (numba's and pydantic's included: ~0.4 s of CPU after a 300 s ``simulate``, more than
    the CSV). Everything ``simulate`` writes is closed by then; objects are still freed by
    reference counting, only cycles are left to the end of the process."""
    import gc

    gc.disable()
    gc.freeze()


if __name__ == "__main__":
    sys.exit(main())
