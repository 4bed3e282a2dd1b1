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
import os
import sys
from functools import cache
from pathlib import Path
from types import ModuleType

MODULE_NAME = "_f16_flight_aot"
"""The extension's module name (``gcs_tools/flight/aot/_f16_flight_aot.<abi>.so``)."""
STAMP_NAME = f"{MODULE_NAME}.stamp"
"""The stamp file next to it: :func:`source_digest` at build time."""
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
    autopilot (laws, codec, protocol), the kernel modules and the build itself, and the data
    files next to them."""
    flight = build_dir().parent
    root = flight.parent.parent
    files: list[Path] = []
    for package in ("sitl", "autopilot"):
        base = root / package
        files += [p for p in base.rglob("*") if p.suffix in (".py", ".json") and p.is_file()]
    files += [flight / name for name in ("kernel.py", "kernel_env.py", "float_text.py")]
    files += [build_dir() / name for name in ("build.py", "loader.py")]
    return sorted(files)


def _versions() -> str:
    from importlib import metadata

    parts = [sys.version, sys.platform, str(importlib.machinery.EXTENSION_SUFFIXES)]
    for dist in ("numba", "llvmlite", "numpy"):
        try:
            parts.append(f"{dist} {metadata.version(dist)}")
        except metadata.PackageNotFoundError:
            parts.append(f"{dist} -")
    return "\n".join(parts)


def source_digest() -> str:
    """SHA-256 of the format, the interpreter and numba/llvmlite/numpy versions, and the
    path and bytes of every :func:`_source_files` file."""
    h = hashlib.sha256(f"f16 aot {_FORMAT}\n{_versions()}\n".encode())
    root = build_dir().parent.parent.parent
    for p in _source_files():
        h.update(p.relative_to(root).as_posix().encode() + b"\0")
        h.update(p.read_bytes())
        h.update(b"\0")
    return h.hexdigest()


def extension_path() -> Path | None:
    """The built extension's file, or None when there is none."""
    for suffix in importlib.machinery.EXTENSION_SUFFIXES:
        p = build_dir() / f"{MODULE_NAME}{suffix}"
        if p.is_file():
            return p
    return None


def status() -> str:
    """``"current"``, ``"off"``, ``"missing"`` or ``"stale"`` (what :func:`compiled` found)."""
    if os.environ.get(ENV, "on").strip().lower() in ("", "0", "off"):
        return "off"
    ext = extension_path()
    stamp = build_dir() / STAMP_NAME
    if ext is None or not stamp.is_file():
        return "missing"
    try:
        recorded = stamp.read_text(encoding="utf-8").strip()
    except OSError:
        return "missing"
    return "current" if recorded == source_digest() else "stale"


@cache
def _load() -> ModuleType | None:
    if status() != "current":
        return None
    ext = extension_path()
    assert ext is not None
    try:
        spec = importlib.util.spec_from_file_location(MODULE_NAME, ext)
        if spec is None or spec.loader is None:
            return None
        module = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(module)
    except (ImportError, OSError):
        return None  # built for another interpreter or machine: the JIT path
    return module


def compiled(caller: str = "") -> ModuleType | None:
    """The current ahead-of-time extension (attributes ``fly_segment`` and ``csv_rows``), or
    None (off, missing, stale or not loadable: use numba's dispatchers). Counted in
    :data:`USES` under ``caller``."""
    module = _load()
    if module is not None:
        USES[caller] = USES.get(caller, 0) + 1
    return module
