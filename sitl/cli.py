"""``f16-sitl``: trim the plant, fly it open loop, and serve it over MAVLink (lockstep UDP)."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

from autopilot.protocol import SIM_PORT
from sitl.mass import MassProperties
from sitl.plant import AERO_MODELS, PlantConfig


def _add_condition(p: argparse.ArgumentParser) -> None:
    p.add_argument("--altitude-m", type=float, required=True, help="altitude above MSL [m]")
    p.add_argument("--airspeed-mps", type=float, required=True, help="true airspeed [m/s]")
    p.add_argument("--xcg", type=float, default=0.35, help="CG, fraction of c_bar (0.35)")
    p.add_argument("--aero", choices=AERO_MODELS, default="hifi", help="aerodynamic model")
    p.add_argument("--gamma-deg", type=float, default=0.0, help="flight-path angle [deg]")
    p.add_argument("--turn-rate-deg-s", type=float, default=0.0,
                   help="coordinated turn rate [deg/s] (0: wings level)")


def _config(args: argparse.Namespace) -> PlantConfig:
    return PlantConfig(aero=args.aero, mass=MassProperties(x_cg=args.xcg))


def _cmd_trim(args: argparse.Namespace) -> int:
    from sitl.trim import TrimTarget, trim

    target = TrimTarget(args.altitude_m, args.airspeed_mps, args.gamma_deg, args.turn_rate_deg_s)
    result = trim(target, _config(args))
    summary = result.summary()
    if args.json:
        record = {"aero": args.aero, "altitude_m": args.altitude_m,
                  "airspeed_mps": args.airspeed_mps, "xcg": args.xcg,
                  "gamma_deg": args.gamma_deg, "turn_rate_deg_s": args.turn_rate_deg_s,
                  **summary}
        print(json.dumps(record))
    else:
        print(f"trim {args.aero} at {args.altitude_m:g} m, {args.airspeed_mps:g} m/s, "
              f"x_cg {args.xcg:g}:")
        for k, v in summary.items():
            print(f"  {k:<14} {v: .6g}")
    return 0


def _cmd_fly(args: argparse.Namespace) -> int:
    from sitl.demo import open_loop_summary

    print(open_loop_summary(_config(args), args.altitude_m, args.airspeed_mps, args.duration_s))
    return 0


def _cmd_serve(args: argparse.Namespace) -> int:
    if args.stop_on_stdin_eof:  # first: a launcher that dies during the trim is heard too
        from autopilot.protocol.lifeline import stop_on_stdin_eof

        stop_on_stdin_eof("f16-sitl")
    import numpy as np

    from autopilot.protocol import INSTANCE_PORT_STEP
    from sitl.app import ServeConfig, parse_address, run
    from sitl.clock import PacingConfig, parse_speed
    from sitl.plant import DEFAULT_PLANT_DT_S, build_params, plant_advance
    from sitl.server import PlantServer, ServerConfig
    from sitl.trim import TrimTarget, trim

    if args.instance < 0:
        raise ValueError(f"--instance must be >= 0, got {args.instance}")
    shift = INSTANCE_PORT_STEP * args.instance
    server_config = ServerConfig(
        pacing=PacingConfig(speed=parse_speed(args.speed)),
        peer_timeout_s=args.peer_timeout_s,
        republish_interval_s=args.republish_s,
        duration_s=args.duration_s,
        initial_peer=parse_address(args.peer, shift) if args.peer else None,
        hold_at_s=0.0 if args.hold_at_start else None,
        record=args.log_csv is not None,
        session_id=args.session_id,
        live_params=args.sim_params,
    )
    config = ServeConfig(listen=parse_address(args.listen, shift), server=server_config,
                         status_interval_s=args.status_interval_s, quiet=args.quiet,
                         log_csv=args.log_csv, log_binary=args.log_format == "f64")
    env = _environment(args)
    if args.plant == "jsbsim":
        return _serve_jsbsim(args, config, server_config, env)
    plant = env.uncertainty.plant_config(_config(args)) if env is not None else _config(args)
    params = build_params(plant)
    target = TrimTarget(args.altitude_m, args.airspeed_mps, args.gamma_deg, args.turn_rate_deg_s)
    result = trim(target, plant, params)
    x0, u0 = result.state.copy(), np.asarray(result.controls, dtype=float).copy()
    plant_advance(x0.copy(), u0, DEFAULT_PLANT_DT_S, 1, params)  # load the compiled code now
    running = None
    if env is not None or args.sim_params:
        from sitl.environment import Environment, PlantEnvironment

        running = PlantEnvironment(env if env is not None else Environment(), params,
                                   server_config.plant_dt_s,
                                   server_config.control_period_us * 1e-6,
                                   plant.geometry.span_m)
        x0 = running.initial_state(x0)
    if not args.quiet:
        s = result.summary()
        print(f"f16-sitl: trimmed {args.aero} at {args.altitude_m:g} m, "
              f"{args.airspeed_mps:g} m/s, x_cg {args.xcg:g}: alpha {s['alpha_deg']:.4f} deg, "
              f"elevator {s['elevator_deg']:.4f} deg, throttle {s['throttle']:.4f}",
              file=sys.stderr, flush=True)
    signer = _signer(args)
    return run(config, lambda now: PlantServer(server_config, params, x0, u0, now, running,
                                               signer))


def _serve_jsbsim(args: argparse.Namespace, config: Any, server_config: Any, env: Any) -> int:
    """``serve --plant jsbsim``: JSBSim's F-16 (``sitl.jsbsim``) behind the same server."""
    import numpy as np

    from sitl.app import run
    from sitl.jsbsim.environment import jsbsim_environment
    from sitl.plant import build_params
    from sitl.server import PlantServer

    if args.aero != "hifi" or args.xcg != 0.35:
        raise ValueError("--plant jsbsim flies JSBSim's own aerodynamics, mass and CG: --aero "
                         "and --xcg do not apply (the environment's uncertainty: moves them)")
    params = build_params()
    running = jsbsim_environment(args.altitude_m, args.airspeed_mps, params, env,
                                 args.turn_rate_deg_s, args.gamma_deg)
    tr = running.trim
    x0, u0 = running.initial_state(tr.state), np.asarray(tr.controls, dtype=float).copy()
    if not args.quiet:
        s = tr.summary()
        print(f"f16-sitl: trimmed jsbsim f16 at {args.altitude_m:g} m, {args.airspeed_mps:g} "
              f"m/s: alpha {s['alpha_deg']:.4f} deg, elevator {s['elevator_deg']:.4f} deg, "
              f"throttle {s['throttle']:.4f}", file=sys.stderr, flush=True)
    signer = _signer(args)
    return run(config, lambda now: PlantServer(server_config, params, x0, u0, now, running,
                                               signer))


def _signer(args: argparse.Namespace) -> Any:
    if args.signing_key is None:
        return None
    import time

    from autopilot.protocol.framesign import frame_signer_from_file

    return frame_signer_from_file(args.signing_key, "sitl", time.time())


def _environment(args: argparse.Namespace) -> Any:
    """The ``sitl.environment.Environment`` of ``--environment`` and the sky flags (the
    flags override the file); None when neither is given (the plant as it always was)."""
    flags = {"wind_mps": args.wind_mps, "wind_from_deg": args.wind_from_deg,
             "turbulence": args.turbulence, "seed": args.seed, "sensors": args.sensors}
    if args.environment is None and all(v is None for v in flags.values()):
        return None
    from sitl.environment import Environment, load_environment, parse_environment

    env = load_environment(args.environment) if args.environment else Environment()
    data = env.model_dump(exclude_unset=True)
    d = data.setdefault("disturbances", {})
    wind = d.setdefault("wind", {})
    if args.wind_mps is not None:
        wind["speed_mps"] = args.wind_mps
    if args.wind_from_deg is not None:
        wind["from_deg"] = args.wind_from_deg
    if args.turbulence is not None:
        d["turbulence"] = None if args.turbulence == "none" else {"level": args.turbulence}
    if args.seed is not None:
        d["seed"] = args.seed
    if args.sensors is not None:
        d["sensors"] = args.sensors
    return parse_environment(data, "flags")


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="f16-sitl", description=__doc__)
    sub = parser.add_subparsers(dest="command", required=True)
    p_trim = sub.add_parser("trim", help="trim the plant at a flight condition")
    _add_condition(p_trim)
    p_trim.add_argument("--json", action="store_true", help="print one JSON object")
    p_trim.set_defaults(func=_cmd_trim)
    p_fly = sub.add_parser("fly", help="trim, then fly open loop with the trim controls held")
    _add_condition(p_fly)
    p_fly.add_argument("--duration-s", type=float, default=60.0, help="flight time [s]")
    p_fly.set_defaults(func=_cmd_fly)
    p_serve = sub.add_parser("serve", help="trim, then serve the plant over MAVLink/UDP in "
                             "lockstep with an autopilot")
    _add_condition(p_serve)
    p_serve.add_argument("--plant", choices=("tp1538", "jsbsim"), default="tp1538",
                         help="the plant: ours (NASA TP-1538 data) or JSBSim's F-16 with its "
                         "FCS bypassed (sitl.jsbsim) (tp1538)")
    p_serve.add_argument("--listen", default=f"127.0.0.1:{SIM_PORT}",
                         help=f"HOST:PORT the autopilot sends to (127.0.0.1:{SIM_PORT}; "
                         "port 0 picks a free one, printed as 'listening on HOST:PORT')")
    p_serve.add_argument("--peer", default=None, metavar="HOST:PORT",
                         help="publish the first sample there before any autopilot has spoken "
                         "(otherwise only to addresses that send a MAVLink frame, e.g. a "
                         "HEARTBEAT)")
    p_serve.add_argument("--speed", default="1",
                         help="pacing against the wall clock: 1 = real time, N = N times "
                         "faster, max = unpaced (lockstep always; the trajectory is the same)")
    p_serve.add_argument("--instance", type=int, default=0,
                         help="shift every port by 10 * I (0)")
    p_serve.add_argument("--duration-s", type=float, default=None,
                         help="stop after this much simulation time [s] (default: run until "
                         "SIGINT/SIGTERM)")
    p_serve.add_argument("--peer-timeout-s", type=float, default=1.0,
                         help="wall time without a valid reply before the peer is lost (1.0)")
    p_serve.add_argument("--republish-s", type=float, default=None,
                         help="re-send an unanswered sample this often, wall time (default: "
                         "adaptive, 2x the median round trip within 1-50 ms in lockstep, "
                         "0.5 s while waiting for or holding a peer)")
    p_serve.add_argument("--session-id", type=int, default=None, metavar="N",
                         help="plant session id carried in every frame, 1..16777215 (default: "
                         "random at start; the autopilot takes a new id for a new plant)")
    p_serve.add_argument("--status-interval-s", type=float, default=1.0,
                         help="status line period on stderr, wall time; 0 disables (1.0)")
    p_serve.add_argument("--sim-params", action="store_true",
                         help="answer the live SIM_WIND_SPD, SIM_WIND_DIR, SIM_WIND_Z and "
                         "SIM_WIND_TURB parameters on the plant's component (sitl.simparams; "
                         "through the autopilot's ground-station port) (off)")
    p_serve.add_argument("--hold-at-start", action="store_true",
                         help="start held at t = 0 (sim-time hold, MAV_CMD_USER_3 on the plant "
                         "socket moves or clears it; see sitl.server)")
    p_serve.add_argument("--log-csv", type=Path, default=None, metavar="FILE",
                         help="write each published sample's true state and controls to FILE")
    p_serve.add_argument("--log-format", choices=("csv", "f64"), default="csv",
                         help="--log-csv FILE as CSV (repr floats) or as float64 rows "
                         "(autopilot.protocol.binlog; the launcher's) (csv)")
    p_serve.add_argument("--environment", type=Path, default=None, metavar="FILE.yaml",
                         help="disturbances: and uncertainty: sections (sitl.environment); "
                         "the flags below override it")
    p_serve.add_argument("--wind-mps", type=float, default=None,
                         help="steady horizontal wind speed [m/s] (0)")
    p_serve.add_argument("--wind-from-deg", type=float, default=None,
                         help="direction the wind blows from, clockwise from north [deg] (0)")
    p_serve.add_argument("--turbulence", default=None,
                         choices=("none", "light", "moderate", "severe"),
                         help="Dryden turbulence, MIL-F-8785C intensity level (none)")
    p_serve.add_argument("--seed", type=int, default=None,
                         help="seed of every random stream of the run (0)")
    p_serve.add_argument("--sensors", default=None, choices=("none", "realistic"),
                         help="sensor errors preset (none: ideal sensors)")
    p_serve.add_argument("--signing-key", type=Path, default=None, metavar="FILE",
                         help="MAVLink 2 signing of the plant link: FILE holds a passphrase "
                              "(key = SHA-256 of it) or 64 hex digits; every frame out is "
                              "signed, every frame in must be (give the autopilot the same "
                              "FILE as --sim-signing-key); off by default")
    p_serve.add_argument("--quiet", action="store_true",
                         help="no periodic status or peer notices on stderr")
    p_serve.add_argument("--stop-on-stdin-eof", action="store_true",
                         help="stop (as on SIGTERM) when standard input reaches end of file: "
                              "f16-gcs run --launch holds the pipe's other end, so the plant "
                              "stops when the launcher dies, even by SIGKILL; off by default")
    p_serve.set_defaults(func=_cmd_serve)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return int(args.func(args))
    except ValueError as exc:  # TrimError and bad configurations
        print(f"f16-sitl: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
