"""The ahead-of-time build of the single-flight path (``numba.pycc``).

``python -m gcs_tools.flight.aot.build`` (``make aot``, which ``make demo`` and ``make test``
run) compiles the compiled loop's entry :func:`gcs_tools.flight.kernel.fly_segment` and the CSV
formatter :func:`gcs_tools.flight.float_text.csv_rows` into a plain C extension next to this
package, with the signatures ``numba.typeof`` gives their real arguments, and stamps it with a
digest of the sources it was compiled from (:func:`loader.source_digest`).
:func:`loader.compiled` hands the extension out only when its stamp is the present sources'
digest: a missing, stale or unloadable build falls back to numba's dispatchers silently (the
same numbers: the same functions, no fast-math, so no FMA contraction on either path).
``F16_GCS_AOT=off`` turns the build off in a process. The build also carries stand-ins of
the kernels a disturbed flight calls from Python (``build.STAND_INS``), installed in
``autopilot.protocol.jit.STAND_INS`` when the build loads (and stepped aside when it is off
or stale at a later look).
"""
