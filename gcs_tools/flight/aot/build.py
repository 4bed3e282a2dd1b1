"""``python -m gcs_tools.flight.aot.build``: compile the single-flight path ahead of time.

Exports, through ``numba.pycc.CC`` (a plain C extension: importing it imports no numba):

- ``fly_segment``: :func:`gcs_tools.flight.kernel.fly_segment`, the control periods between
  two command times, with the argument types ``numba.typeof`` gives the arguments
  :meth:`gcs_tools.flight.fleet.CompiledFleet.segment_args` builds for a real flight (a
  short paper flight set up here; still air and an active environment pass the same types);
- ``csv_rows``: :func:`gcs_tools.flight.float_text.csv_rows` with the types of
  :func:`gcs_tools.flight.float_text.csv_rows_arguments`' arguments;
- ``reset_memory``, ``enter_mode``, ``control_step`` (``autopilot.control.law``) and
  ``finite_nav`` (``autopilot.core._finite_nav``): the ``autopilot.core.LawKernels`` a core
  of ``simulate`` calls at reset and at command times (``simulate.law_kernels``);
- the stand-ins (:data:`STAND_INS`): the kernels a flight with a plant environment calls
  from Python (its first row flies in Python, ``kernel_env.load``; the BLAS-order check;
  the ground-track columns), each for the argument types of those calls; the loader puts
  them in ``autopilot.protocol.jit.STAND_INS``, where a call of exactly those types runs
  the export instead of making numba's dispatcher.

With them neither a still-air nor a disturbed ``simulate`` calls a numba function or imports
numba: the modules on its path define their kernels with ``autopilot.protocol.jit.njit``,
which makes numba's dispatcher on first use only.

Both are the same Python functions numba's JIT compiles, through the same numba pipeline
without fast-math; pycc targets a generic x86-64 CPU (no FMA instructions: ``llvm.fma`` in
``kernel_env.fma`` becomes libm's correctly rounded ``fma``, and nothing else may contract
without fast-math flags), so both paths compute the same IEEE operations: the tests hold
the outputs equal byte for byte. The extension is written to a temporary name, then renamed
next to :mod:`gcs_tools.flight.aot.loader` with its stamp (the sources' digest before the
compile; a source edited during the build leaves a stale stamp, so the JIT path flies)
and the exported argument types, which the loader checks on every call (pycc's wrappers
would read a strided or mistyped array as the declared layout: a clear ``TypeError``
instead).
"""

from __future__ import annotations

import argparse
import importlib
import json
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
    """The numba signature of ``fly_segment`` on the arguments of a real flight's first
    call (row 0; nothing is flown, so no numba function runs here)."""
    import numba as nb

    from gcs_tools.flight.fleet import CompiledFleet
    from gcs_tools.flight.scenario import parse_scenario
    from gcs_tools.flight.simulate import Flight

    flight = Flight(parse_scenario(dict(_EXAMPLE), "aot example"))
    fleet = CompiledFleet([flight])
    fleet.stage_law()
    args = fleet.segment_args(0, 0)
    return nb.types.UniTuple(nb.int64, 2)(*(nb.typeof(a) for a in args))


def law_signatures() -> dict[str, Any]:
    """The numba signatures of the law functions ``autopilot.core.AutopilotCore`` calls
    (``LawKernels``), on the arrays a core passes them (its packed parameters, on-board
    model and engine are read-only)."""
    import numba as nb
    import numpy as np

    from autopilot.control import law
    from autopilot.control.params import ControlParams
    from autopilot.modes import Targets
    from autopilot.onboard_model import AircraftConstants, load_engine, load_morelli

    P, coef = ControlParams().validate().to_array(), load_morelli()
    ac, eng = AircraftConstants().to_array(), load_engine()
    mem, nav, tgt = np.zeros(law.M_N), np.zeros(law.N_N), Targets().to_array()
    fixed = [nb.typeof(a) for a in (P, coef, ac, eng)]
    vec = nb.float64[::1]
    return {
        "reset_memory": vec(*fixed, nb.typeof(nav)),
        "enter_mode": vec(*fixed, nb.typeof(mem), nb.typeof(nav)),
        "control_step": nb.types.Tuple((vec, vec))(*fixed, nb.typeof(mem), nb.typeof(nav),
                                                   nb.typeof(tgt), nb.float64),
        "finite_nav": nb.boolean(nb.typeof(nav)),
    }


def csv_signature() -> Any:
    """The numba signature of ``csv_rows`` on the arguments ``csv_text`` passes it."""
    import numba as nb
    import numpy as np

    from gcs_tools.flight.float_text import csv_rows_arguments

    args = csv_rows_arguments(np.zeros((2, 3)), 1, ["A", "B"])
    return nb.int64(*(nb.typeof(a) for a in args))


STAND_INS: dict[str, tuple[tuple[str, ...], ...]] = {
    "sitl.eom.dcm_nb": (("f8", "f8", "f8", "f8"),),
    "sitl.sky.turbulence.turbulence_step": (
        ("f8[::1]", "f8[:, ::1]", "i8", "f8", "f8", "b1", "f8[::1]", "f8", "b1", "f8[::1]",
         "f8", "b1", "f8[::1]"),),
    "sitl.plant.plant_outputs": (("f8[::1]", "f8[::1]", "f8[::1]"),),
    "sitl.plant.plant_advance": (("f8[::1]", "f8[::1]", "f8", "i8", "f8[::1]"),),
    "sitl.sensors.frame_values": (("f8[::1]", "f8[::1]", "f8[::1]"),),
    "sitl.sensors._write_datagram": (
        ("i8", "f8[::1]", "i8", "i8", "i8", "i8", "u1[::1]", "f8[::1]", "u1[::1]"),),
    "gcs_tools.flight.kernel_env._blas_probe": (
        ("f8[:, ::1]", "f8[:, ::1]", "f8[:, ::1]", "f8[:, ::1]", "f8[:, ::1]", "f8[::1]"),),
    "gcs_tools.flight.kernel.ground_velocity_ne": (("f8[:, ::1]",), ("f8[:, :]",)),
    "gcs_tools.flight.kernel.ground_course_deg": (("f8[:, ::1]",),),
    "autopilot.protocol.plantparse.parse_plant": (("u1[::1]r", "i8", "i8"),),
}
"""The kernels a flight with a plant environment calls from Python (``numba.typeof`` of
their arguments at each call: ``f8`` float64, ``i8`` int64, ``b1`` bool, arrays as numba
writes them, ``r`` read-only): its first row (``Flight.python_row``: the environment's
first air, the plant's outputs and RK4, the sensor frame and its decode), the BLAS-order
check and the record's ground track (``kernel.fill_still_air_wind_columns``). Compiled as stand-ins
(``autopilot.protocol.jit.STAND_INS``), so that flight sets no numba up either; a call with
other types goes to numba (tests/test_aot.py flies every environment feature and asserts
that numba stays unimported)."""


def stand_in_signatures() -> dict[str, tuple[str, Any]]:
    """Export name -> (kernel name, numba signature) of every :data:`STAND_INS` entry (the
    return type as numba infers it: its cached compile of those argument types)."""
    out = {}
    for name, signatures in STAND_INS.items():
        module, _, qualname = name.rpartition(".")
        lazy = getattr(importlib.import_module(module), qualname)
        for j, arg_types in enumerate(signatures):
            args = tuple(_numba_type(t) for t in arg_types)
            dispatcher = lazy.real()
            dispatcher.compile(args)
            result = dispatcher.overloads[args].signature.return_type
            out[f"si_{qualname.strip('_')}_{j}"] = (name, result(*args))
    return out


def _numba_type(t: str) -> Any:
    """The numba type of a :data:`STAND_INS` argument (``f8``, ``f8[::1]``, ``f8[:, :]``...)."""
    import numba as nb

    dtype = {"f8": nb.float64, "i8": nb.int64, "b1": nb.boolean, "u1": nb.uint8}[t[:2]]
    if "[" not in t:
        return dtype
    return nb.types.Array(dtype, t.count(",") + 1, "C" if "::1]" in t else "A",
                          readonly=t.endswith("r"))


def _arg_spec(t: Any) -> Any:
    """An argument's type for the loader's check (``loader.check_arguments``): ``[dtype,
    ndim, layout]`` of an array, else the scalar's name (``int64``, ``float64``, ``bool``)."""
    import numba as nb

    if isinstance(t, nb.types.Array):
        return [str(t.dtype), t.ndim, t.layout] + ([] if t.mutable else ["readonly"])
    return str(t)


def build(verbose: bool = False) -> Path:
    """Compile the extension and stamp it; returns the extension's path."""
    from numba.pycc import CC

    from autopilot import core
    from autopilot.control import law
    from gcs_tools.flight import float_text, kernel

    digest = loader.source_digest()
    out_dir = loader.build_dir()
    with tempfile.TemporaryDirectory(prefix="f16-aot-", dir=out_dir) as tmp:
        cc = CC(loader.MODULE_NAME)
        cc.output_dir = tmp
        cc.verbose = verbose
        sigs = {"fly_segment": segment_signature(), "csv_rows": csv_signature(),
                **law_signatures()}
        funcs: dict[str, Any] = {
            "fly_segment": kernel.fly_segment, "csv_rows": float_text.csv_rows,
            "reset_memory": law.reset_memory, "enter_mode": law.enter_mode,
            "control_step": law.control_step, "finite_nav": core._finite_nav}
        stand_ins = stand_in_signatures()
        for export, (name, sig) in stand_ins.items():
            module, _, qualname = name.rpartition(".")
            sigs[export] = sig
            funcs[export] = getattr(importlib.import_module(module), qualname)
        for name, sig in sigs.items():
            cc.export(name, sig)(funcs[name].py_func)
        cc.compile()
        built = Path(tmp) / cc.output_file
        for old in out_dir.glob(f"{loader.MODULE_NAME}*"):
            old.unlink()
        target = out_dir / built.name
        shutil.move(str(built), target)
    stamp = {"digest": digest, "arguments": {n: [_arg_spec(t) for t in sig.args]
                                             for n, sig in sigs.items()},
             "stand_ins": {export: name for export, (name, _) in stand_ins.items()}}
    (out_dir / loader.STAMP_NAME).write_text(json.dumps(stamp, indent=1) + "\n",
                                             encoding="utf-8")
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
