"""``f16-gcs`` subcommands of a live ground station and of recordings.

:func:`register` adds them to ``f16-gcs``'s subparsers (``gcs_commands.register(sub)`` in
``gcs_tools.cli._parser``):

- live (all take ``--connect ENDPOINT``, default ``udpin:0.0.0.0:14550``, and
  ``--timeout-s``): ``status [--once]``, ``mode NAME``, ``altitude M [--rate M_S]``,
  ``speed M_S``, ``attitude [--alpha DEG] [--beta DEG] [--roll DEG]``, ``nz G [--roll DEG]``,
  ``heading DEG``, ``param list|get NAME|set NAME VALUE [--component COMPID]``;
- files: ``replay FILE.rrd [--dry-run]``, ``convert FILE.tlog --out FILE.rrd``,
  ``snapshot FILE.rrd --out FILE.png``.

Exit status: 0 when the autopilot ACCEPTED; 1 when it refused (the result name and its
STATUSTEXT reason on stderr), did not answer, or a file operation failed; 2 for bad input.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Awaitable, Callable
from pathlib import Path
from typing import Any

from sitl.units import RAD_TO_DEG

EXIT_OK = 0
EXIT_FAILED = 1
EXIT_BAD_INPUT = 2

_DEFAULT_CONNECT = "udpin:0.0.0.0:14550"


def _fmt(v: float | None, scale: float = 1.0, spec: str = "6.1f") -> str:
    return "-" if v is None else format(v * scale, spec)


def status_line(s: Any) -> str:
    """One line of a :class:`gcs_tools.link.client.Telemetry` sample (degrees for display)."""
    link = s.link
    drops = f"lost {link.lost}"
    if link.vehicle_errors_comm is not None:
        drops += f" ap_drop {link.vehicle_errors_comm}"
    return (f"t {_fmt(s.time_s, 1.0, '7.2f')} s  {s.mode:<9} "
            f"alpha {_fmt(s.alpha_rad, RAD_TO_DEG, '5.1f')}  "
            f"beta {_fmt(s.beta_rad, RAD_TO_DEG, '5.1f')}  "
            f"roll {_fmt(s.roll_rad, RAD_TO_DEG, '6.1f')} deg  nz {_fmt(s.nz_g, 1.0, '5.2f')} g  "
            f"alt {_fmt(s.altitude_m, 1.0, '7.1f')} m  vz {_fmt(s.climb_rate_mps, 1.0, '6.1f')}  "
            f"V {_fmt(s.airspeed_mps, 1.0, '5.1f')} m/s  "
            f"el/ail/rud {_fmt(s.elevator_rad, RAD_TO_DEG, '5.1f')}/"
            f"{_fmt(s.aileron_rad, RAD_TO_DEG, '5.1f')}/"
            f"{_fmt(s.rudder_rad, RAD_TO_DEG, '5.1f')} deg  "
            f"thr {_fmt(s.throttle, 100.0, '3.0f')}%  "
            f"link {link.messages_per_s:5.0f} msg/s {drops}")


# --- live commands -----------------------------------------------------------------------
def live(args: argparse.Namespace, body: Callable[[Any], Awaitable[int]]) -> int:
    """Connect, run ``body(client)``, map the client's errors to exit codes."""
    import asyncio  # here, not at the top: `f16-gcs simulate` needs no event loop

    from gcs_tools.link.client import CommandRefused, GcsClient, GcsError, ParamRefused

    name = f"f16-gcs {args.gcs_command}"

    async def run() -> int:
        async with GcsClient.connect(args.connect, timeout_s=args.timeout_s,
                                     signing_key=args.signing_key) as c:
            return await body(c)

    try:
        return asyncio.run(run())
    except CommandRefused as e:
        print(f"{name}: {e.result_name}" + (f": {e.reason}" if e.reason else ""),
              file=sys.stderr)
        return EXIT_FAILED
    except ParamRefused as e:
        print(f"{name}: refused: {e.reason}", file=sys.stderr)
        return EXIT_FAILED
    except (GcsError, TimeoutError, OSError) as e:
        print(f"{name}: {e}", file=sys.stderr)
        return EXIT_FAILED
    except ValueError as e:
        print(f"{name}: {e}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        return EXIT_OK


def _ack_body(call: Callable[[Any], Awaitable[Any]], what: str
              ) -> Callable[[Any], Awaitable[int]]:
    async def body(c: Any) -> int:
        ack = await call(c)
        print(f"{what}: {ack.result_name}")
        return EXIT_OK
    return body


def _status(args: argparse.Namespace) -> int:
    import asyncio

    async def body(c: Any) -> int:
        await c.wait_for(lambda s: s.time_s is not None and s.altitude_m is not None,
                         args.timeout_s)
        try:  # every stream once, and a link rate (the slow ones come at 5 Hz)
            await c.wait_for(lambda s: None not in (s.alpha_rad, s.nz_g, s.elevator_rad)
                             and s.link.messages_per_s > 0.0, min(args.timeout_s, 3.0))
        except TimeoutError:
            pass
        if args.once:
            print(status_line(c.latest))
            return EXIT_OK
        tty = sys.stdout.isatty()
        loop = asyncio.get_running_loop()
        end = None if args.duration_s is None else loop.time() + args.duration_s
        while end is None or loop.time() < end:
            line = status_line(c.latest)
            if tty:
                print("\r\x1b[2K" + line, end="", flush=True)
            else:
                print(line, flush=True)
            await asyncio.sleep(0.2)
        if tty:
            print()
        return EXIT_OK
    return live(args, body)


def _mode(args: argparse.Namespace) -> int:
    from gcs_tools.link.client import mode_number

    try:
        number = mode_number(args.name)
    except ValueError as e:
        print(f"f16-gcs mode: {e}", file=sys.stderr)
        return EXIT_BAD_INPUT
    return live(args, _ack_body(lambda c: c.set_mode(number), f"mode {args.name.upper()}"))


def _altitude(args: argparse.Namespace) -> int:
    return live(args, _ack_body(lambda c: c.set_altitude(args.altitude_m, args.rate),
                                 f"altitude {args.altitude_m:g} m"))


def _speed(args: argparse.Namespace) -> int:
    return live(args, _ack_body(lambda c: c.set_speed(args.airspeed_mps),
                                 f"speed {args.airspeed_mps:g} m/s"))


def _attitude(args: argparse.Namespace) -> int:
    return live(args, _ack_body(lambda c: c.set_attitude(args.alpha, args.beta, args.roll),
                                 "attitude"))


def _nz(args: argparse.Namespace) -> int:
    return live(args, _ack_body(lambda c: c.set_load_factor(args.nz_g, args.roll),
                                 f"nz {args.nz_g:g} g"))


def _heading(args: argparse.Namespace) -> int:
    return live(args, _ack_body(lambda c: c.set_heading(args.heading_deg),
                                 f"heading {args.heading_deg:g} deg"))


def _param(args: argparse.Namespace) -> int:
    async def body(c: Any) -> int:
        if args.component is not None:
            # another component of the vehicle's system (the plant's SIM_* parameters: the
            # autopilot routes by target component, autopilot.mavlink.gcs.routing); its
            # answers are then the only ones taken
            c.proto.target = (c.proto.target[0], args.component)
        if args.action == "list":
            for name, value in (await c.param_list()).items():
                print(f"{name:<16} {value:g}")
        elif args.action == "get":
            print(f"{await c.param_get(args.name):g}")
        else:
            print(f"{args.name.upper()} = {await c.param_set(args.name, args.value):g}")
        return EXIT_OK

    if args.component is not None and not 1 <= args.component <= 255:
        print(f"f16-gcs param: --component must be 1..255, got {args.component}",
              file=sys.stderr)
        return EXIT_BAD_INPUT
    if args.action in ("get", "set") and args.name is None:
        print(f"f16-gcs param {args.action}: NAME is required", file=sys.stderr)
        return EXIT_BAD_INPUT
    if args.action == "set" and args.value is None:
        print("f16-gcs param set: VALUE is required", file=sys.stderr)
        return EXIT_BAD_INPUT
    return live(args, body)


# --- file commands -----------------------------------------------------------------------
def rerun_executable() -> str:
    """The venv's ``rerun`` launcher (beside this interpreter), else the one on PATH."""
    here = Path(sys.executable).with_name("rerun")
    if here.exists():
        return str(here)
    import shutil

    found = shutil.which("rerun")
    if found is None:
        raise FileNotFoundError("the rerun executable is not installed (pip install rerun-sdk)")
    return found


def _replay(args: argparse.Namespace) -> int:
    if not args.file.exists():
        print(f"f16-gcs replay: {args.file}: no such file", file=sys.stderr)
        return EXIT_BAD_INPUT
    try:
        cmd = [rerun_executable(), str(args.file)]
    except FileNotFoundError as e:
        print(f"f16-gcs replay: {e}", file=sys.stderr)
        return EXIT_FAILED
    if args.dry_run:
        print(" ".join(cmd))
        return EXIT_OK
    import subprocess

    try:
        return subprocess.call(cmd)
    except KeyboardInterrupt:
        return EXIT_OK


def _convert(args: argparse.Namespace) -> int:
    from gcs_tools.recording.tlog import convert_tlog

    if not args.file.exists():
        print(f"f16-gcs convert: {args.file}: no such file", file=sys.stderr)
        return EXIT_BAD_INPUT
    try:
        report = convert_tlog(args.file, args.out)
    except (OSError, ValueError) as e:
        print(f"f16-gcs convert: {e}", file=sys.stderr)
        return EXIT_FAILED
    print(f"{args.file} -> {args.out}: {report}")
    return EXIT_OK


def _snapshot(args: argparse.Namespace) -> int:
    from gcs_tools.recording.snapshots import snapshot

    if not args.file.exists():
        print(f"f16-gcs snapshot: {args.file}: no such file", file=sys.stderr)
        return EXIT_BAD_INPUT
    try:
        report = snapshot(args.file, args.out, time_s=args.time_s)
    except (OSError, RuntimeError, ValueError) as e:
        print(f"f16-gcs snapshot: {e}", file=sys.stderr)
        return EXIT_FAILED
    print(f"{args.file} -> {args.out}: {report}")
    return EXIT_OK


# --- registration ------------------------------------------------------------------------
def add_signing_key(p: argparse.ArgumentParser) -> None:
    """``--signing-key FILE`` of every live subcommand."""
    p.add_argument("--signing-key", type=Path, default=None, metavar="FILE",
                   help="MAVLink 2 signing: FILE holds a passphrase (key = SHA-256 of it, "
                        "MAVProxy's 'signing key') or 64 hex digits, as given to "
                        "f16-autopilot --signing-key; off by default")


def live_parser(sub: argparse._SubParsersAction, name: str, help_: str
                ) -> argparse.ArgumentParser:
    p = sub.add_parser(name, help=help_, description=help_)
    p.add_argument("--connect", default=_DEFAULT_CONNECT, metavar="ENDPOINT",
                   help="udpin:HOST:PORT (listen; the autopilot sends to 14550) or "
                   "udpout:HOST:PORT (an autopilot's --gcs-listen socket); default "
                   f"{_DEFAULT_CONNECT}")
    p.add_argument("--timeout-s", type=float, default=10.0,
                   help="wait this long for the vehicle's HEARTBEAT [s] (default 10)")
    add_signing_key(p)
    p.set_defaults(gcs_command=name)
    return p


def register(sub: argparse._SubParsersAction) -> None:
    """Add every subcommand of this module to ``f16-gcs``'s subparsers."""
    p = live_parser(sub, "status", "live one-line status of the vehicle (~5 Hz)")
    p.add_argument("--once", action="store_true", help="print one line and exit")
    p.add_argument("--duration-s", type=float, default=None,
                   help="stop after this wall time [s] (default: until Ctrl-C)")
    p.set_defaults(func=_status)

    p = live_parser(sub, "mode", "switch the flight mode (ATTITUDE, PILOT, AUTOPILOT)")
    p.add_argument("name", help="mode name or number")
    p.set_defaults(func=_mode)

    p = live_parser(sub, "altitude", "AUTOPILOT altitude target")
    p.add_argument("altitude_m", type=float, metavar="M", help="altitude MSL [m]")
    p.add_argument("--rate", type=float, default=None, metavar="M_S",
                   help="climb/descent rate [m/s] (default: the largest, LIM_CLIMB)")
    p.set_defaults(func=_altitude)

    p = live_parser(sub, "speed", "airspeed target")
    p.add_argument("airspeed_mps", type=float, metavar="M_S", help="airspeed [m/s]")
    p.set_defaults(func=_speed)

    p = live_parser(sub, "attitude", "ATTITUDE-mode targets (omitted ones are kept)")
    p.add_argument("--alpha", type=float, default=None, metavar="DEG", help="alpha [deg]")
    p.add_argument("--beta", type=float, default=None, metavar="DEG", help="beta [deg]")
    p.add_argument("--roll", type=float, default=None, metavar="DEG", help="roll [deg]")
    p.set_defaults(func=_attitude)

    p = live_parser(sub, "nz", "PILOT load-factor target")
    p.add_argument("nz_g", type=float, metavar="G", help="load factor n_z [g]")
    p.add_argument("--roll", type=float, default=None, metavar="DEG", help="roll [deg]")
    p.set_defaults(func=_nz)

    p = live_parser(sub, "heading", "AUTOPILOT heading hold")
    p.add_argument("heading_deg", type=float, metavar="DEG", help="heading [deg from north]")
    p.set_defaults(func=_heading)

    p = live_parser(sub, "param", "list, read or write parameters")
    p.add_argument("action", choices=("list", "get", "set"))
    p.add_argument("name", nargs="?", default=None, help="parameter name (get, set)")
    p.add_argument("value", nargs="?", type=float, default=None, help="new value (set)")
    p.add_argument("--component", type=int, default=None, metavar="COMPID",
                   help="talk to this component of the vehicle's system instead of the "
                   "autopilot, through it: 51 is the plant (f16-sitl serve --sim-params: "
                   "SIM_WIND_SPD, SIM_WIND_DIR, SIM_WIND_Z, SIM_WIND_TURB)")
    p.set_defaults(func=_param)

    p = sub.add_parser("replay", help="open a recording in the Rerun viewer",
                       description="Open FILE.rrd in the Rerun viewer (the venv's rerun).")
    p.add_argument("file", type=Path, metavar="FILE.rrd")
    p.add_argument("--dry-run", action="store_true", help="print the command, do not run it")
    p.set_defaults(func=_replay)

    p = sub.add_parser("convert", help="convert a MAVLink .tlog to a Rerun .rrd",
                       description="Convert a .tlog (ours or any autopilot's) to .rrd.")
    p.add_argument("file", type=Path, metavar="FILE.tlog")
    p.add_argument("--out", type=Path, required=True, metavar="FILE.rrd")
    p.set_defaults(func=_convert)

    p = sub.add_parser("snapshot", help="render a recording to PNG (headless)",
                       description="Render FILE.rrd with its blueprint to a PNG, headlessly "
                       "(needs a Vulkan driver, e.g. lavapipe).")
    p.add_argument("file", type=Path, metavar="FILE.rrd")
    p.add_argument("--out", type=Path, required=True, metavar="FILE.png")
    p.add_argument("--time-s", type=float, default=None,
                   help="simulation time to show [s] (default: the end)")
    p.set_defaults(func=_snapshot)


def _main(argv: list[str] | None = None) -> int:
    """Stand-alone parser of these subcommands only (tests; ``python -m``)."""
    parser = argparse.ArgumentParser(prog="f16-gcs")
    register(parser.add_subparsers(dest="command", metavar="COMMAND", required=True))
    args = parser.parse_args(argv)
    return int(args.func(args))


if __name__ == "__main__":
    sys.exit(_main())
