"""Process start-up of the offline tools: what makes a warm ``f16-gcs simulate`` reach its
first step sooner without changing what it computes.

Numba, when it sets up its CPU target (at the first call of any compiled function, cached
or not), probes for BLAS by importing ``scipy.linalg.cython_blas`` and
``scipy.linalg.cython_lapack`` (``numba.np.arraymath._check_blas``,
``numba.np.linalg.ensure_blas``). Importing them the ordinary way runs the whole
``scipy.linalg`` package first (its solvers, ``scipy._lib``'s array-API layer, which
touches every NumPy submodule, ``numpy.f2py`` included): ~0.2-0.4 s of CPU on this machine
for two extension modules that load in ~20 ms and import nothing of SciPy.
:func:`preload_blas_for_numba` loads just those two extension modules under their own names,
so numba's probe (and its run-time look-up of the BLAS/LAPACK function pointers, which
imports the same module names) finds them; ``scipy.linalg`` itself is imported only by code
that uses it (a trim that is not cached: ``sitl.trim``), and then gets its two submodule
attributes as an ordinary import gives them. The compiled code and every number are the
same: only what Python imports, and when, differs.
"""

from __future__ import annotations

import importlib.abc
import importlib.machinery
import importlib.util
import sys
from pathlib import Path
from types import ModuleType
from typing import Any

BLAS_MODULES = ("scipy.linalg.cython_blas", "scipy.linalg.cython_lapack")
"""The extension modules numba's BLAS probe imports."""
_PACKAGE = "scipy.linalg"


def preload_blas_for_numba() -> bool:
    """Load :data:`BLAS_MODULES` without running ``scipy.linalg/__init__`` (module
    docstring); True if they are in ``sys.modules`` now. Does nothing when numba's target
    is already set up or ``scipy.linalg`` is already imported; a failure (no SciPy, another
    layout) leaves the ordinary import to numba."""
    if _PACKAGE in sys.modules or "numba.np.arraymath" in sys.modules:
        return all(m in sys.modules for m in BLAS_MODULES)
    try:
        scipy_spec = importlib.util.find_spec("scipy")
        if scipy_spec is None or not scipy_spec.submodule_search_locations:
            return False
        linalg_dir = Path(next(iter(scipy_spec.submodule_search_locations))) / "linalg"
        files = {}
        for name in BLAS_MODULES:
            stem = name.rpartition(".")[2]
            found = [linalg_dir / f"{stem}{s}" for s in importlib.machinery.EXTENSION_SUFFIXES
                     if (linalg_dir / f"{stem}{s}").is_file()]
            if not found:
                return False
            files[name] = found[0]
        for name, path in files.items():
            spec = importlib.util.spec_from_file_location(name, path)
            if spec is None or spec.loader is None:
                return False
            module = importlib.util.module_from_spec(spec)
            sys.modules[name] = module
            try:
                spec.loader.exec_module(module)
            except BaseException:
                del sys.modules[name]
                raise
    except (ImportError, OSError, ValueError):
        return False
    sys.meta_path.insert(0, _AttachSubmodules())
    return True


class _AttachSubmodules(importlib.abc.MetaPathFinder):
    """When ``scipy.linalg`` is imported later, set its ``cython_blas`` and ``cython_lapack``
    attributes after its ``__init__`` ran (an ordinary import of a submodule sets them; the
    preloaded ones were imported before their package), then step out of ``sys.meta_path``."""

    def find_spec(self, fullname: str, path: Any, target: Any = None) -> Any:
        if fullname != _PACKAGE:
            return None
        sys.meta_path.remove(self)
        spec = importlib.util.find_spec(fullname)
        if spec is None or spec.loader is None:
            return spec
        loader = spec.loader
        real_exec = loader.exec_module  # type: ignore[attr-defined]

        def exec_module(module: ModuleType) -> None:
            real_exec(module)
            for name in BLAS_MODULES:
                if name in sys.modules and not hasattr(module, name.rpartition(".")[2]):
                    setattr(module, name.rpartition(".")[2], sys.modules[name])

        loader.exec_module = exec_module  # type: ignore[method-assign]
        return spec
