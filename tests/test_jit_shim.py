"""``autopilot.protocol.jit``: numba's ``njit`` made on first use (issue 12).

Importing a module of lazy kernels imports no numba; a lazy kernel called from compiled code
(as a global, captured in a factory's closure, inlined with ``inline="always"``, inside a
``prange`` loop, an intrinsic) compiles and gives numba's results; dispatcher attributes
are forwarded to the real dispatcher, made once.
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from autopilot.protocol import jit

ROOT = Path(__file__).resolve().parents[1]


@jit.njit(inline="always")
def _square(x):
    return x * x


@jit.njit
def _square_plus_one(x):
    return _square(x) + 1.0


def _make_doubler(f):
    @jit.njit
    def doubled(x):
        return 2.0 * f(x)

    return doubled


@jit.njit(parallel=True)
def _squares(xs):
    out = np.empty_like(xs)
    for i in jit.prange(xs.shape[0]):
        out[i] = _square(xs[i])
    return out


@jit.intrinsic
def _fma(typingctx, a, b, c):  # noqa: ARG001 - numba's intrinsic signature
    from llvmlite import ir
    from numba.core import cgutils, types

    def codegen(context, builder, signature, args):  # noqa: ARG001
        d = ir.DoubleType()
        f = cgutils.get_or_insert_function(builder.module, ir.FunctionType(d, [d, d, d]),
                                           "llvm.fma.f64")
        return builder.call(f, args)

    return types.float64(types.float64, types.float64, types.float64), codegen


@jit.njit
def _fused(a, b, c):
    return _fma(a, b, c)


def test_defining_lazy_kernels_imports_no_numba() -> None:
    code = ("import sys\nimport sitl.plant, autopilot.core, gcs_tools.flight.kernel_env\n"
            "import gcs_tools.flight.fleet\nprint('numba' in sys.modules)\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         cwd=ROOT, check=True, timeout=120).stdout.split()
    assert out == ["False"]


def test_a_lazy_global_and_closure_compile_inside_numba() -> None:
    assert _square_plus_one(3.0) == 10.0
    assert _make_doubler(_square)(3.0) == 18.0
    assert _make_doubler(_square_plus_one)(2.0) == 10.0


def test_inline_always_inlines_a_lazy_callee() -> None:
    _square_plus_one(1.5)
    assert "inline" not in _square_plus_one.targetoptions
    assert _square.targetoptions["inline"] == "always"
    # inlined where it is called (global, closure, prange body): never compiled on its own
    assert _square.signatures == []


def test_prange_and_an_intrinsic() -> None:
    xs = np.arange(5.0)
    np.testing.assert_array_equal(_squares(xs), xs * xs)
    # one rounding: 0.1 * 10 - 1 is 0 with two roundings, 2**-54 fused
    assert 0.1 * 10.0 - 1.0 == 0.0 and _fused(0.1, 10.0, -1.0) == 2.0 ** -54


def test_attributes_are_the_real_dispatchers() -> None:
    from numba.core.registry import CPUDispatcher

    real = _square_plus_one.real()
    assert isinstance(real, CPUDispatcher) and _square_plus_one.real() is real
    assert _square_plus_one.py_func is real.py_func
    assert _square_plus_one.__name__ == "_square_plus_one"
    _square_plus_one(2.0)
    assert _square_plus_one.signatures == real.signatures and real.overloads


def test_eager_signatures_are_refused() -> None:
    with pytest.raises(TypeError, match="options only"):
        jit.njit("float64(float64)")


def test_pickles_as_its_name_or_its_function() -> None:
    import pickle

    from numba.core.serialize import dumps

    assert pickle.loads(pickle.dumps(_square_plus_one)) is _square_plus_one
    made = _make_doubler(_square)
    assert dumps(made) == dumps(made)  # numba's closure cache key: the same bytes each time
