"""``python -m gcs_tools.flight.aot.build``: compile the single-flight path ahead of time.

Exports, through ``numba.pycc.CC`` (a plain C extension: importing it imports no numba):

- ``fly_segment``: :func:`gcs_tools.flight.kernel.fly_segment`, the control periods between
  two command times, with the argument types ``numba.typeof`` gives the arguments
  :meth:`gcs_tools.flight.kernel.CompiledFleet.segment_args` builds for a real flight (a
  short paper flight set up here; still air and an active environment pass the same types);
- ``csv_rows``: :func:`gcs_tools.flight.float_text.csv_rows` with the types of
  :func:`gcs_tools.flight.float_text.csv_rows_arguments`' arguments.

Both are the same Python functions numba's JIT compiles, through the same numba pipeline
without fast-math; pycc targets a generic x86-64 CPU (no FMA instructions: ``llvm.fma`` in
``kernel_env.fma`` becomes libm's correctly rounded ``fma``, and nothing else may contract
without fast-math flags), so both paths compute the same IEEE operations: the tests hold
the outputs equal byte for byte. The extension is written to a temporary name, then renamed
next to :mod:`gcs_tools.flight.aot.loader` with its stamp (the sources' digest before the
compile; a source edited during the build leaves a stale stamp, so the JIT path flies).
"""

from __future__ import annotations

import argparse
import shutil
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

from gcs_tools.flight.aot import loader

_EXAMPLE = {
    "name": "aot-signature", "aircraft": {"aero": "hifi", "xcg": 0.35},
    "trim": {"altitude_m": 4500, "airspeed_mps": 175}, "duration_s": 0.05,
    "commands": [{"at_s": 0, "mode": "AUTOPILOT"}, {"at_s": 0.02, "altitude_m": 4400}],
}
"""A short flight whose real arguments give the exported signatures."""


def segment_signature() -> Any:
    """The numba signature of ``fly_segment`` on the arguments of a real flight's call."""
    import numba as nb

    from gcs_tools.flight.kernel import CompiledFleet
    from gcs_tools.flight.scenario import parse_scenario
    from gcs_tools.flight.simulate import Flight

    flight = Flight(parse_scenario(dict(_EXAMPLE), "aot example"))
    fleet = CompiledFleet([flight])
    flight.python_row(0)
    fleet.ks[0] = 1
    fleet.stage_law()
    args = fleet.segment_args(0, flight.next_command_row())
    return nb.types.UniTuple(nb.int64, 2)(*(nb.typeof(a) for a in args))


def csv_signature() -> Any:
    """The numba signature of ``csv_rows`` on the arguments ``csv_text`` passes it."""
    import numba as nb
    import numpy as np

    from gcs_tools.flight.float_text import csv_rows_arguments

    args = csv_rows_arguments(np.zeros((2, 3)), 1, ["A", "B"])
    return nb.int64(*(nb.typeof(a) for a in args))


def build(verbose: bool = False) -> Path:
    """Compile the extension and stamp it; returns the extension's path."""
    from numba.pycc import CC

    from gcs_tools.flight import float_text, kernel

    digest = loader.source_digest()
    out_dir = loader.build_dir()
    with tempfile.TemporaryDirectory(prefix="f16-aot-", dir=out_dir) as tmp:
        cc = CC(loader.MODULE_NAME)
        cc.output_dir = tmp
        cc.verbose = verbose
        cc.export("fly_segment", segment_signature())(kernel.fly_segment.py_func)
        cc.export("csv_rows", csv_signature())(float_text.csv_rows.py_func)
        cc.compile()
        built = Path(tmp) / cc.output_file
        for old in out_dir.glob(f"{loader.MODULE_NAME}*"):
            old.unlink()
        target = out_dir / built.name
        shutil.move(str(built), target)
    (out_dir / loader.STAMP_NAME).write_text(digest + "\n", encoding="utf-8")
    return target


def main(argv: list[str] | None = None) -> int:
    """Build unless the present build is current (``--force``: always)."""
    ap = argparse.ArgumentParser(prog="python -m gcs_tools.flight.aot.build",
                                 description=__doc__.splitlines()[0] if __doc__ else None)
    ap.add_argument("--force", action="store_true", help="rebuild even if current")
    ap.add_argument("--verbose", action="store_true", help="show the compiler's commands")
    args = ap.parse_args(argv)
    if not args.force and loader.status() == "current":
        print(f"aot: {loader.extension_path()} is current")
        return 0
    t0 = time.perf_counter()
    path = build(args.verbose)
    print(f"aot: built {path} in {time.perf_counter() - t0:.1f} s ({loader.status()})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
