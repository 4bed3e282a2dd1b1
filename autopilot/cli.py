"""``f16-autopilot``: the backstepping autopilot process (``--controller lqr | ndi``: the
baselines of issue 14 instead).

Runs the control laws on the plant's simulation time (the lockstep peer of ``f16-sitl
serve``) and serves any number of MAVLink ground stations: by default it sends to
127.0.0.1:14550 (ground station) and 127.0.0.1:14540 (API, MAVSDK) and answers whoever
talks to it; ``--gcs-listen`` also serves ground stations that connect out to it.

MAVProxy names the modes of a generic fixed-wing autopilot by ArduPlane's table unless
pymavlink finds a custom mode map in ``~/.pymavlink/custom_mode_map.json``;
``f16-autopilot --write-mode-map`` installs ours (ATTITUDE 1, PILOT 2, AUTOPILOT 3, MISSION 4)
there.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import os
import signal
import sys
from importlib import resources
from pathlib import Path

from autopilot import protocol
from autopilot.protocol import CustomMode

MODE_MAP_RESOURCE = "mavproxy_modes.json"
"""The MAVProxy/pymavlink custom mode map shipped in ``autopilot/data``."""
DEFAULT_MODE_MAP_PATH = Path("~/.pymavlink/custom_mode_map.json")
"""Where pymavlink (hence MAVProxy) looks for a custom mode map."""


def parse_address(text: str, port_shift: int = 0, allow_zero: bool = False
                  ) -> tuple[str, int]:
    """``protocol.parse_address`` with port 0 refused unless ``allow_zero``."""
    return protocol.parse_address(text, port_shift, allow_zero)


def _origin(text: str) -> tuple[float, float]:
    try:
        lat, lon = (float(v) for v in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected LAT,LON in degrees, got {text!r}") from None
    return lat, lon


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="f16-autopilot", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--sim", default=f"127.0.0.1:{protocol.SIM_PORT}", metavar="HOST:PORT",
                   help=f"the plant's address (127.0.0.1:{protocol.SIM_PORT})")
    p.add_argument("--gcs", type=str, action="append", default=None, metavar="HOST:PORT",
                   help="send telemetry to this ground station (repeatable; replaces the "
                        f"defaults 127.0.0.1:{protocol.GCS_PORT} and :{protocol.API_PORT}; "
                        "'none' for no target)")
    p.add_argument("--gcs-listen", default=None, metavar="HOST:PORT",
                   help="also serve ground stations that send to this address (port 0: a "
                        "free one, printed at start)")
    p.add_argument("--instance", type=int, default=0, metavar="I",
                   help="shift every port by 10*I, as f16-sitl does (0..99)")
    p.add_argument("--mode", choices=[m.name for m in (CustomMode.ATTITUDE, CustomMode.PILOT,
                                                        CustomMode.AUTOPILOT)],
                   default="ATTITUDE", help="mode at the first plant frame (ATTITUDE)")
    p.add_argument("--origin", type=_origin, default=None, metavar="LAT,LON",
                   help="geodetic position of the plant's NED origin [deg] "
                        "(default 34.9054,-117.8837, Edwards AFB)")
    p.add_argument("--plant-timeout-s", type=float, default=1.0,
                   help="declare the plant link lost after this silence [s, wall] (1)")
    p.add_argument("--manual-timeout-s", type=float, default=1.0,
                   help="MANUAL_CONTROL silence in PILOT that engages AUTOPILOT "
                        "[s, simulation time] (1)")
    p.add_argument("--log-csv", type=Path, default=None, metavar="FILE",
                   help="write one row per flown plant frame (simulation time, mode, "
                        "diagnostics, decoded state, command) to FILE")
    p.add_argument("--log-format", choices=("csv", "f64"), default="csv",
                   help="--log-csv FILE as CSV (repr floats) or as float64 rows "
                        "(autopilot.protocol.binlog; the launcher's) (csv)")
    p.add_argument("--prime-first-frame", action="store_true",
                   help="take the first plant frame for the reset only and fly it when the "
                        "plant sends it again (a launcher's t = 0 commands go in between)")
    p.add_argument("--signing-key", type=Path, default=None, metavar="FILE",
                   help="MAVLink 2 signing with the ground stations: FILE holds a passphrase "
                        "(key = SHA-256 of its UTF-8 bytes, MAVProxy's 'signing key') or 64 "
                        "hex digits; everything sent is signed, everything received must be "
                        "(HEARTBEAT and RADIO_STATUS excepted); off by default")
    p.add_argument("--sim-signing-key", type=Path, default=None, metavar="FILE",
                   help="MAVLink 2 signing of the plant link (the FILE given to f16-sitl "
                        "serve --signing-key); off by default")
    p.add_argument("--stop-on-stdin-eof", action="store_true",
                   help="stop (as on SIGTERM) when standard input reaches end of file: "
                        "f16-gcs run --launch holds the pipe's other end, so the autopilot "
                        "stops when the launcher dies, even by SIGKILL; off by default")
    p.add_argument("--controller", choices=("backstepping", "lqr", "ndi"),
                   default="backstepping",
                   help="inner alpha/beta/phi law (parameter CTRL_LAW, switchable in flight "
                        "from a ground station): the paper's backstepping, the gain-scheduled "
                        "PI-LQR or the nonlinear dynamic inversion baseline (backstepping)")
    p.add_argument("--write-mode-map", nargs="?", const=str(DEFAULT_MODE_MAP_PATH),
                   default=None, metavar="PATH",
                   help="install the MAVProxy mode map (default ~/.pymavlink/"
                        "custom_mode_map.json, merged with an existing map) and exit")
    return p


def mode_map() -> dict[str, dict[str, str]]:
    """The shipped MAVProxy custom mode map ({MAV_TYPE: {custom_mode: name}})."""
    text = resources.files("autopilot").joinpath("data", MODE_MAP_RESOURCE).read_text()
    return json.loads(text)


def write_mode_map(path: str | os.PathLike[str]) -> Path:
    """Merge :func:`mode_map` into the JSON map at ``path`` (created if missing).

    Note: the entry is per MAV_TYPE, so MAVProxy then names every fixed-wing vehicle's modes
    by this table (ArduPlane's included) until the entry is removed.
    """
    target = Path(path).expanduser()
    current: dict[str, object] = {}
    if target.exists():
        try:
            loaded = json.loads(target.read_text() or "{}")
        except json.JSONDecodeError as e:
            raise ValueError(f"{target} is not valid JSON ({e}); not overwritten") from None
        if not isinstance(loaded, dict):
            raise ValueError(f"{target} does not hold a JSON object; not overwritten")
        current = loaded
    current.update(mode_map())
    target.parent.mkdir(parents=True, exist_ok=True)
    target.write_text(json.dumps(current, indent=1) + "\n")
    return target


def config_from_args(args: argparse.Namespace):  # -> autopilot.app.AppConfig
    """The frozen configuration of the process (the only place options are read)."""
    from autopilot.app import AppConfig
    from autopilot.mavlink.gcs import GcsConfig
    from autopilot.mavlink.node import NodeConfig
    from autopilot.protocol.geodesy import GeoOrigin

    if not 0 <= args.instance <= 99:
        raise ValueError(f"--instance must be in 0..99, got {args.instance}")
    shift = protocol.INSTANCE_PORT_STEP * args.instance
    sim = parse_address(args.sim, shift)
    gcs_texts = args.gcs if args.gcs is not None else [f"127.0.0.1:{protocol.GCS_PORT}",
                                                        f"127.0.0.1:{protocol.API_PORT}"]
    targets = []
    for text in gcs_texts:
        if text.strip().lower() == "none":
            continue
        try:
            targets.append(parse_address(text, shift))
        except ValueError as e:
            raise ValueError(f"--gcs: {e}") from None
    listen = parse_address(args.gcs_listen, shift, allow_zero=True) if args.gcs_listen \
        else None
    origin = GeoOrigin(*args.origin) if args.origin else GeoOrigin()
    gcs = GcsConfig(targets=tuple(dict.fromkeys(targets)), origin=origin,
                    manual_timeout_s=args.manual_timeout_s, instance=args.instance)
    from autopilot.control.params import CTRL_LAW_NAMES, ControlParams

    node = NodeConfig(sim_addr=sim, gcs=gcs, initial_mode=CustomMode[args.mode],
                      params=ControlParams(ctrl_law=CTRL_LAW_NAMES[args.controller]),
                      plant_timeout_s=args.plant_timeout_s,
                      prime_first_frame=args.prime_first_frame,
                      record=args.log_csv is not None)
    loopback = all(h in ("127.0.0.1", "localhost", "::1") for h, _ in targets)
    from autopilot.protocol.signing import load_signing_key

    for key in (args.signing_key, args.sim_signing_key):
        if key is not None:
            load_signing_key(key)  # SigningKeyError (a ValueError) names the file and why
    return AppConfig(node=node.validate(), gcs_listen=listen,
                     gcs_bind_host="127.0.0.1" if loopback else "0.0.0.0",
                     log_csv=args.log_csv, log_binary=args.log_format == "f64",
                     signing_key=args.signing_key, sim_signing_key=args.sim_signing_key)


def _interrupt(signum: int, frame: object) -> None:
    raise KeyboardInterrupt


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    if args.stop_on_stdin_eof:  # first: a launcher that dies while the laws load is heard too
        from autopilot.protocol.lifeline import stop_on_stdin_eof

        stop_on_stdin_eof("f16-autopilot")
    if args.write_mode_map is not None:
        try:
            path = write_mode_map(args.write_mode_map)
        except (OSError, ValueError) as e:
            print(f"f16-autopilot: error: {e}", file=sys.stderr)
            return 2
        print(f"f16-autopilot: MAVProxy mode map written to {path}")
        return 0
    try:
        config = config_from_args(args)
    except ValueError as e:
        print(f"f16-autopilot: error: {e}", file=sys.stderr)
        return 2
    # SIGTERM during start-up (loading the laws takes a second) exits cleanly too; once
    # serving, the event loop's handlers take over
    try:
        previous = signal.signal(signal.SIGTERM, _interrupt)
    except ValueError:  # not the main thread: leave signals alone
        previous = None
    try:
        from autopilot.app import BindError, serve

        return asyncio.run(serve(config))
    except BindError as e:
        print(f"f16-autopilot: error: {e}", file=sys.stderr)
        return 3
    except OSError as e:  # the step log cannot be written
        print(f"f16-autopilot: error: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:  # a signal before the handlers were installed
        return 0
    finally:
        if previous is not None:
            signal.signal(signal.SIGTERM, previous)


if __name__ == "__main__":
    sys.exit(main())
