"""Find the ahead-of-time build and say whether it is current (no numba import here).

The stamp next to the extension holds :func:`source_digest` as it was when the extension was
compiled; :func:`compiled` loads the extension only when the digest of the sources on disk now
is that one (a checkout whose plant, laws or kernel changed since the build flies the JIT path
until ``make aot`` runs again).
"""

from __future__ import annotations

import hashlib
import importlib.machinery
import importlib.util
import json
import os
import sys
from collections.abc import Callable
from functools import cache
from pathlib import Path
from types import SimpleNamespace
from typing import Any

MODULE_NAME = "_f16_flight_aot"
"""The extension's module name (``gcs_tools/flight/aot/_f16_flight_aot.<abi>.so``)."""
STAMP_NAME = f"{MODULE_NAME}.stamp"
"""The stamp file next to it (JSON): ``digest``, :func:`source_digest` at build time, and
``arguments``, each export's argument types (checked by :class:`Checked`)."""
ENV = "F16_GCS_AOT"
"""``off`` (or ``0``, empty) disables the build in a process (the JIT path flies)."""
_FORMAT = 1

USES: dict[str, int] = {}
"""How many times :func:`compiled` handed the build out, per caller name (for the tests:
a flag on simulation counters, not on wall time)."""


def build_dir() -> Path:
    """Where the extension and its stamp live: this package's directory."""
    return Path(__file__).resolve().parent


def _source_files() -> list[Path]:
    """Every file whose content the compiled code depends on: the plant (``sitl``), the
    autopilot (laws, codec, protocol), the kernel modules and the build script, and the data
    files next to them (not this loader: it only reads the stamp)."""
    flight = build_dir().parent
    root = flight.parent.parent
    files: list[Path] = []
    for package in ("sitl", "autopilot"):  # os.walk: a quarter of rglob's cost per process
        for directory, _, names in os.walk(root / package):
            files += [Path(directory, n) for n in names if n.endswith((".py", ".json"))]
    files += [flight / name for name in ("kernel.py", "kernel_env.py", "float_text.py")]
    files.append(build_dir() / "build.py")  # the signatures
    return sorted(files)


def _versions() -> bytes:
    """The interpreter, and the version files of numba, llvmlite and numpy (read, not
    imported: ``importlib.metadata`` alone would cost ~0.1 s of start-up)."""
    parts = [sys.version, sys.platform, str(importlib.machinery.EXTENSION_SUFFIXES)]
    out = "\n".join(parts).encode()
    for package, name in (("numba", "_version.py"), ("llvmlite", "_version.py"),
                          ("numpy", "version.py")):
        spec = importlib.util.find_spec(package)
        origin = None if spec is None else spec.origin
        path = None if origin is None else Path(origin).parent / name
        out += f"\n{package}\n".encode() + (path.read_bytes() if path is not None
                                               and path.is_file() else b"-")
    return out


_DIGESTS: dict[tuple[tuple[str, int, int], ...], str] = {}
"""Digests computed in this process, by the files' ``(path, mtime_ns, size)``: a process
asks twice (``simulate.runs_numba``, then :func:`compiled`) and reads the sources once."""


def source_digest() -> str:
    """SHA-256 of the format, the interpreter and numba/llvmlite/numpy versions, and the
    path and bytes of every :func:`_source_files` file (computed again in a process only
    when a file's modification time or size changed)."""
    files = _source_files()
    seen = []
    for p in files:
        st = p.stat()
        seen.append((str(p), st.st_mtime_ns, st.st_size))
    key = tuple(seen)
    digest = _DIGESTS.get(key)
    if digest is None:
        h = hashlib.sha256(f"f16 aot {_FORMAT}\n".encode() + _versions() + b"\n")
        root = build_dir().parent.parent.parent
        for p in files:
            h.update(p.relative_to(root).as_posix().encode() + b"\0")
            h.update(p.read_bytes())
            h.update(b"\0")
        digest = _DIGESTS[key] = h.hexdigest()
    return digest


def extension_path() -> Path | None:
    """The built extension's file, or None when there is none."""
    for suffix in importlib.machinery.EXTENSION_SUFFIXES:
        p = build_dir() / f"{MODULE_NAME}{suffix}"
        if p.is_file():
            return p
    return None


def _read_stamp() -> dict[str, Any] | None:
    try:
        stamp = json.loads((build_dir() / STAMP_NAME).read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    ok = (isinstance(stamp, dict) and isinstance(stamp.get("digest"), str)
          and isinstance(stamp.get("arguments"), dict))
    return stamp if ok else None


def status() -> str:
    """``"current"``, ``"off"``, ``"missing"`` or ``"stale"`` (what :func:`compiled` found)."""
    if os.environ.get(ENV, "on").strip().lower() in ("", "0", "off"):
        return "off"
    stamp = _read_stamp()
    if extension_path() is None or stamp is None:
        return "missing"
    return "current" if stamp["digest"] == source_digest() else "stale"


def _matches(value: Any, spec: Any) -> bool:
    """True when ``value`` is what the exported argument type ``spec`` reads correctly."""
    import numpy as np

    if isinstance(spec, list):
        dtype, ndim, layout = spec[:3]
        return (isinstance(value, np.ndarray) and value.dtype.name == dtype
                and value.ndim == ndim and (layout != "C" or value.flags.c_contiguous)
                and value.flags.aligned)
    if spec == "bool":
        return isinstance(value, (bool, np.bool_))
    if spec == "int64":
        return isinstance(value, (int, np.integer)) and not isinstance(value, (bool, np.bool_))
    if spec == "float64":
        return isinstance(value, (float, int, np.floating, np.integer))
    return False


class Checked:
    """An exported function behind a check of its arguments against the types it was
    compiled for (a mismatch is a ``TypeError`` naming the argument, never a misread)."""

    def __init__(self, name: str, function: Callable[..., Any], specs: list[Any]) -> None:
        self.name = name
        self.function = function
        self.specs = specs

    def __call__(self, *args: Any) -> Any:
        if len(args) != len(self.specs):
            raise TypeError(f"{self.name}: {len(args)} arguments, compiled for "
                            f"{len(self.specs)}")
        for j, (value, spec) in enumerate(zip(args, self.specs, strict=True)):
            if not _matches(value, spec):
                got = (f"{value.dtype.name} {value.ndim}-d, C-contiguous "
                       f"{value.flags.c_contiguous}" if hasattr(value, "dtype")
                       else type(value).__name__)
                raise TypeError(f"{self.name}: argument {j} is {got}; the ahead-of-time "
                                f"build takes {spec}")
        return self.function(*args)


def has_stand_ins() -> bool:
    """True when the build (current or not) carries stand-ins (``build.STAND_INS``)."""
    stamp = _read_stamp()
    return bool(stamp is not None and stamp.get("stand_ins"))


def _typeof_is(value: Any, spec: Any) -> bool:
    """True when ``numba.typeof(value)`` is exactly the exported argument type ``spec`` (the
    type numba's JIT would compile for this call: a stand-in must run the same code)."""
    import numpy as np

    if isinstance(spec, list):
        dtype, ndim, layout = spec[:3]
        readonly = spec[3:] == ["readonly"]
        if not (isinstance(value, np.ndarray) and value.dtype.name == dtype
                and value.ndim == ndim and value.flags.aligned
                and value.flags.writeable != readonly):
            return False
        flags = value.flags
        return layout == ("C" if flags.c_contiguous else "F" if flags.f_contiguous else "A")
    if spec == "float64":
        return type(value) is float or type(value) is np.float64
    if spec == "int64":
        return ((type(value) is int and -2**63 <= value < 2**63) or type(value) is np.int64)
    if spec == "bool":
        return type(value) is bool or type(value) is np.bool_
    return False


class StandIn:
    """The exported stand-ins of one kernel (``autopilot.protocol.jit.STAND_INS``)."""

    def __init__(self, variants: list[tuple[Callable[..., Any], list[Any]]]) -> None:
        self.variants = variants

    def matches(self, args: tuple[Any, ...]) -> Callable[..., Any] | None:
        """The export compiled for exactly these arguments' types, or None."""
        for function, specs in self.variants:
            if len(args) == len(specs) and all(
                    _typeof_is(a, s) for a, s in zip(args, specs, strict=True)):
                USES["stand-in"] = USES.get("stand-in", 0) + 1
                return function
        return None


def _install_stand_ins(module: Any, stamp: dict[str, Any]) -> None:
    """The build's stand-ins (``build.STAND_INS``) into ``autopilot.protocol.jit``."""
    from autopilot.protocol import jit

    kernels: dict[str, list[tuple[Callable[..., Any], list[Any]]]] = {}
    for export, name in stamp.get("stand_ins", {}).items():
        kernels.setdefault(name, []).append((getattr(module, export),
                                             stamp["arguments"][export]))
    for name, variants in kernels.items():
        jit.STAND_INS[name] = StandIn(variants)


@cache
def _load() -> SimpleNamespace | None:
    if status() != "current":
        return None
    ext, stamp = extension_path(), _read_stamp()
    assert ext is not None and stamp is not None
    try:
        spec = importlib.util.spec_from_file_location(MODULE_NAME, ext)
        if spec is None or spec.loader is None:
            return None
        module = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(module)
        built = SimpleNamespace(**{name: Checked(name, getattr(module, name), specs)
                                   for name, specs in stamp["arguments"].items()})
        _install_stand_ins(module, stamp)
        return built
    except (ImportError, OSError, AttributeError):
        return None  # built for another interpreter or machine, or foreign: the JIT path


def compiled(caller: str = "") -> SimpleNamespace | None:
    """The current ahead-of-time build (its exported functions as attributes, each behind
    :class:`Checked`), or None (off, missing, stale or not loadable: use numba's
    dispatchers). Counted in :data:`USES` under ``caller``."""
    module = _load()
    if module is not None:
        USES[caller] = USES.get(caller, 0) + 1
    else:  # off or stale now: the stand-ins of an earlier load step aside too
        from autopilot.protocol import jit

        for name in [n for n, s in jit.STAND_INS.items() if isinstance(s, StandIn)]:
            del jit.STAND_INS[name]
    return module


def aot_or(name: str, dispatcher: Any) -> Any:
    """The build's export ``name`` when the build is current (counted under ``name``), else
    ``dispatcher`` (numba's)."""
    built = compiled(name)
    return dispatcher if built is None else getattr(built, name)
