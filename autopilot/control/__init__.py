"""Backstepping control laws of the autopilot (prefilters, inner law, outer loops, limits).

The kernels are ``numba.njit(cache=True)``, made on first use
(``autopilot.protocol.jit.njit``). Numba's cache is keyed on each function's own
source file, not on the files of the functions it calls: after editing a kernel in another
module, clear the ``__pycache__/*.nbi|*.nbc`` files (``make clean`` does not).
"""
