"""Trims remembered: ``sitl.trim.trim`` is a pure function of the plant parameters, the target
and the plant's code, so a converged trim is kept and handed back instead of solved again.

In the process (a campaign flies many runs at few conditions) and on disk (a second
``f16-gcs simulate`` of a scenario then starts without importing scipy.optimize and without
the solver: ~1 s of a 300 s flight's process on a 2-core machine). The disk entry's key is the
SHA-256 of the parameter vector's bytes (tables, mass, geometry, model error), the target, and
the sources of every ``sitl`` module (a changed plant is a new key); the values are stored as
``repr`` floats (exact round trip). Failed trims are never stored (the error is raised afresh).
A missing, unreadable or foreign entry is solved again; writes are atomic (temporary file,
then rename), so parallel runs can share the directory.

``F16_TRIM_CACHE``: the directory (default ``$XDG_CACHE_HOME/f16-sitl/trim``, else
``~/.cache/f16-sitl/trim``); ``off`` (or ``0``, empty) disables the disk part.
"""

from __future__ import annotations

import hashlib
import json
import os
from functools import cache
from pathlib import Path
from typing import Any

import numpy as np

_FORMAT = 1
_MEMORY: dict[str, Any] = {}
_MEMORY_MAX = 256


def cache_dir() -> Path | None:
    """The disk cache's directory, or None when it is off."""
    v = os.environ.get("F16_TRIM_CACHE")
    if v is not None:
        return None if v.strip().lower() in ("", "0", "off") else Path(v)
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "f16-sitl" / "trim"


@cache
def _plant_code_digest() -> bytes:
    """SHA-256 of the ``sitl`` package's sources (the plant, trim and their tables' code)."""
    import sitl

    root = Path(sitl.__file__).parent
    h = hashlib.sha256()
    for p in sorted(root.rglob("*.py")):
        h.update(p.relative_to(root).as_posix().encode())
        h.update(p.read_bytes())
    return h.digest()


def _key(target: Any, params: np.ndarray) -> str:
    h = hashlib.sha256()
    h.update(f"trim-cache {_FORMAT}\n".encode())
    h.update(_plant_code_digest())
    h.update(repr((float(target.altitude_m), float(target.airspeed_mps),
                   float(target.flight_path_deg), float(target.turn_rate_deg_s))).encode())
    h.update(np.ascontiguousarray(params, dtype=np.float64).tobytes())
    return h.hexdigest()


def cached_trim(target: Any, config: Any, params: np.ndarray) -> Any:
    """``sitl.trim.trim(target, config, params)``, remembered (see the module docstring)."""
    from sitl.trim import TrimResult

    key = _key(target, params)
    hit = _MEMORY.get(key)
    if hit is None:
        hit = _load(key)
    if hit is None:
        from sitl.trim import trim

        result = trim(target, config, params)
        hit = _to_json(result)
        _store(key, hit)
    if len(_MEMORY) >= _MEMORY_MAX:
        _MEMORY.clear()
    _MEMORY[key] = hit
    return TrimResult(state=np.array(hit["state"], dtype=float),
                      controls=np.array(hit["controls"], dtype=float),
                      **{k: float(hit[k]) for k in _SCALARS})


_SCALARS = ("alpha_rad", "beta_rad", "phi_rad", "theta_rad", "thrust_n", "lef_rad", "residual")


def _to_json(result: Any) -> dict[str, Any]:
    d: dict[str, Any] = {k: float(getattr(result, k)) for k in _SCALARS}
    d["state"] = [float(v) for v in result.state]
    d["controls"] = [float(v) for v in result.controls]
    return d


def _load(key: str) -> dict[str, Any] | None:
    directory = cache_dir()
    if directory is None:
        return None
    try:
        d = json.loads((directory / f"{key}.json").read_text(encoding="utf-8"))
        if d.get("key") != key:
            return None
        entry: dict[str, Any] = d["trim"]
        if not all(k in entry for k in (*_SCALARS, "state", "controls")):
            return None
        return entry
    except (OSError, ValueError, KeyError, TypeError, AttributeError):
        return None


def _store(key: str, entry: dict[str, Any]) -> None:
    directory = cache_dir()
    if directory is None:
        return
    import tempfile  # only a new entry needs it (shutil, random: ~10 ms of start-up)

    try:
        directory.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=directory, suffix=".tmp")
        with os.fdopen(fd, "w", encoding="utf-8") as f:
            json.dump({"key": key, "trim": entry}, f)  # floats as repr: exact
        os.replace(tmp, directory / f"{key}.json")
    except OSError:
        pass  # a read-only or full disk: the trim is solved again next time
