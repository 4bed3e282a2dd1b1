"""``numba.njit`` that imports numba on first use (shared by ``sitl``, ``autopilot``, the kernel).

A process that flies only the ahead-of-time build (``gcs_tools.flight.aot``) calls no numba
function, yet every plant and law module defines its kernels at import. Decorating them with
:func:`njit` from here keeps the Python function and the options only; the real
``numba.njit(**options)(py_func)`` is made (numba imported) the first time the kernel is
called or asked for a dispatcher attribute (``py_func``, ``signatures``, ``overloads``...).
It is the same function under the same options, so numba's on-disk cache entries and the
compiled code are those of a plain ``@numba.njit``.

Inside compiled code a lazy kernel named as a global or captured in a closure is typed
through ``_numba_type_`` (numba's ``typeof`` protocol) as the real dispatcher's type, and the
inlining pass reads ``targetoptions`` / ``py_func`` through attribute forwarding, so
``inline="always"`` inlines as before. ``prange`` is numba's, looked up on first access
(``from autopilot.protocol import jit as nb``; ``nb.prange`` in a parallel kernel).

A kernel may have an ahead-of-time compiled stand-in (:data:`STAND_INS`, installed by
``gcs_tools.flight.aot.loader`` when its build is current): a call from Python whose
arguments it was compiled for runs it, and numba stays unimported; any other call makes the
dispatcher as above.

Imports: nothing at import; numba when a kernel is first used.
"""

from __future__ import annotations

import functools
import sys
from collections.abc import Callable
from typing import Any

STAND_INS: dict[str, Any] = {}
"""Ahead-of-time compiled stand-ins of kernels, by ``module.qualname`` of the Python
function: each has ``matches(args)``, the compiled function for exactly these argument types
(numba's ``typeof`` of each: dtype, dimensions, layout, writability) or None."""


class LazyDispatcher:
    """A ``numba.njit`` dispatcher made on first use (see the module docstring)."""

    def __init__(self, py_func: Callable[..., Any], options: dict[str, Any]) -> None:
        self._lazy_py_func = py_func
        self._lazy_options = dict(options)
        self._lazy_real: Any = None
        self._lazy_name = f"{py_func.__module__}.{py_func.__qualname__}"
        functools.update_wrapper(self, py_func)

    def real(self) -> Any:
        """The numba dispatcher (numba imported and the dispatcher made on the first call)."""
        if self._lazy_real is None:
            import numba

            real = numba.njit(**self._lazy_options)(self._lazy_py_func)
            self._lazy_real = real
            if self._lazy_name not in STAND_INS:
                # From now on a call goes to the dispatcher without a Python frame in
                # between: a class of this one object whose ``__call__`` is the dispatcher.
                self.__class__ = type(type(self).__name__, (type(self),),
                                      {"__call__": staticmethod(real), "__slots__": ()})
        return self._lazy_real

    def __call__(self, *args: Any, **kwargs: Any) -> Any:
        if STAND_INS and not kwargs:
            stand_in = STAND_INS.get(self._lazy_name)
            compiled = None if stand_in is None else stand_in.matches(args)
            if compiled is not None:
                return compiled(*args)
        real = self._lazy_real
        if real is None:
            real = self.real()
        # No empty keyword dict passed on: numba's dispatcher takes a slower path with one.
        return real(*args, **kwargs) if kwargs else real(*args)

    def __getattr__(self, name: str) -> Any:
        # Only names not set on this object arrive here; dunders stay this object's own
        # (copy, pickle and inspect probe them and must not import numba).
        if name.startswith("__") or name.startswith("_lazy_"):
            raise AttributeError(name)
        return getattr(self.real(), name)

    @property
    def _numba_type_(self) -> Any:
        """numba's type of the real dispatcher (how compiled callers type this object)."""
        return self.real()._numba_type_

    def __reduce__(self) -> str | tuple[Any, ...]:
        # Deterministic bytes (numba hashes a closure's captured values into its cache key):
        # a module-level kernel by its name (as pickle does a function), a factory-made one
        # by its function and options.
        module = sys.modules.get(self._lazy_py_func.__module__)
        qualname = self._lazy_py_func.__qualname__
        if module is not None and "<locals>" not in qualname:
            found: Any = module
            for part in qualname.split("."):
                found = getattr(found, part, None)
            if found is self:
                return qualname
        return (LazyDispatcher, (self._lazy_py_func, self._lazy_options))

    def __repr__(self) -> str:
        return f"<LazyDispatcher {self._lazy_py_func.__qualname__} {self._lazy_options}>"


class LazyIntrinsic:
    """``numba.extending.intrinsic(defn)`` made on first use (typed like the real one)."""

    def __init__(self, defn: Callable[..., Any]) -> None:
        self._lazy_defn = defn
        self._lazy_real: Any = None
        functools.update_wrapper(self, defn)

    def real(self) -> Any:
        """The numba intrinsic (numba imported on the first call)."""
        if self._lazy_real is None:
            from numba.extending import intrinsic as numba_intrinsic

            self._lazy_real = numba_intrinsic(self._lazy_defn)
        return self._lazy_real

    @property
    def _numba_type_(self) -> Any:
        # An intrinsic is typed through numba's global registry (keyed on the real object).
        from numba.core.registry import cpu_target

        real = self.real()
        cpu_target.typing_context.refresh()
        return cpu_target.typing_context.resolve_value_type(real)

    def __call__(self, *args: Any, **kwargs: Any) -> Any:
        return self.real()(*args, **kwargs)

    def __reduce__(self) -> tuple[Any, ...]:
        return (LazyIntrinsic, (self._lazy_defn,))


def njit(*args: Any, **options: Any) -> Any:
    """``numba.njit`` with the same call forms (``@njit``, ``@njit(**options)``,
    ``njit(**options)(f)``), made lazily. A signature argument is refused (compiling eagerly
    would import numba at import time)."""
    if args and callable(args[0]) and len(args) == 1:
        return LazyDispatcher(args[0], options)
    if args:
        raise TypeError("jit.njit takes options only (no eager signatures)")
    return lambda py_func: LazyDispatcher(py_func, options)


def intrinsic(defn: Callable[..., Any]) -> LazyIntrinsic:
    """``numba.extending.intrinsic``, made lazily."""
    return LazyIntrinsic(defn)


def __getattr__(name: str) -> Any:
    # ``prange`` (and only that) on first access: parallel kernels name it as ``nb.prange``.
    if name == "prange":
        import numba

        return numba.prange
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
