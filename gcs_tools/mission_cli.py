"""``f16-gcs mission upload FILE | download [--out FILE] | clear`` (QGroundControl ``.plan``
or QGC WPL 110 files; the protocol is :mod:`gcs_tools.link.mission`)."""

from __future__ import annotations

import argparse
import sys
from typing import Any

from gcs_tools import gcs_commands as gc


def _upload(args: argparse.Namespace) -> int:
    from gcs_tools.link import mission as mc  # the link stack: only when a command runs

    try:
        items = mc.load(args.file)
    except (OSError, ValueError, KeyError) as e:
        print(f"f16-gcs mission upload: {e}", file=sys.stderr)
        return 2

    async def body(c: Any) -> int:
        try:
            await mc.upload(c, items)
        except mc.MissionRefused as e:
            print(f"f16-gcs mission upload: {e}", file=sys.stderr)
            return gc.EXIT_FAILED
        print(f"uploaded {len(items)} items from {args.file}")
        return gc.EXIT_OK

    return gc.live(args, body)


def _download(args: argparse.Namespace) -> int:
    from gcs_tools.link import mission as mc

    async def body(c: Any) -> int:
        items = await mc.download(c)
        if args.out:
            mc.save(args.out, items)
            print(f"downloaded {len(items)} items to {args.out}")
        else:
            for i, it in enumerate(items):
                print(f"{i:3d} cmd {it.command:5d} frame {it.frame:2d} p1-4 {it.param1:g} "
                      f"{it.param2:g} {it.param3:g} {it.param4:g} x {it.x:.7f} y {it.y:.7f} "
                      f"z {it.z:g}")
        return gc.EXIT_OK

    return gc.live(args, body)


def _clear(args: argparse.Namespace) -> int:
    from gcs_tools.link import mission as mc

    async def body(c: Any) -> int:
        try:
            await mc.clear(c)
        except mc.MissionRefused as e:
            print(f"f16-gcs mission clear: {e}", file=sys.stderr)
            return gc.EXIT_FAILED
        print("mission cleared")
        return gc.EXIT_OK

    return gc.live(args, body)


def register(sub: argparse._SubParsersAction) -> None:
    """Add ``mission`` (upload, download, clear) to ``f16-gcs``'s subparsers."""
    p = sub.add_parser("mission", help="upload, download or clear the vehicle's mission",
                       description="Mission transfer (QGroundControl .plan or QGC WPL 110).")
    msub = p.add_subparsers(dest="mission_command", metavar="ACTION", required=True)
    q = gc.live_parser(msub, "upload", "upload a .plan or .waypoints file")
    q.add_argument("file")
    q.set_defaults(func=_upload, gcs_command="mission upload")
    q = gc.live_parser(msub, "download", "download the mission (print, or --out FILE)")
    q.add_argument("--out", default=None, help="write a .plan (by suffix) or QGC WPL 110 file")
    q.set_defaults(func=_download, gcs_command="mission download")
    q = gc.live_parser(msub, "clear", "clear the mission")
    q.set_defaults(func=_clear, gcs_command="mission clear")
