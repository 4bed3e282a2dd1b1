"""``f16-sitl``: trim the plant, fly it open loop, and (later) serve it over MAVLink."""

from __future__ import annotations

import argparse
import json
import sys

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
