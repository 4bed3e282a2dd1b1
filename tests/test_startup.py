"""Start-up of ``f16-gcs simulate``: the BLAS preload (``gcs_tools.flight.startup``)
satisfies numba's probe and leaves ``scipy.linalg`` unimported until someone imports it,
then whole; the wall-clock stamps (``F16_GCS_TIMINGS``, the benchmark's breakdown) are
written only when asked, in phase order, without changing a byte of the outputs."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

from gcs_tools.cli import TIMINGS_ENV, main

SHORT = {
    "name": "stamps",
    "trim": {"altitude_m": 4500, "airspeed_mps": 175},
    "duration_s": 0.5,
    "commands": [{"at_s": 0, "mode": "AUTOPILOT"}, {"at_s": 0.2, "airspeed_mps": 180}],
}


def test_timings_stamps_change_no_output(tmp_path: Path, monkeypatch: pytest.MonkeyPatch
                                         ) -> None:
    scenario = tmp_path / "s.yaml"
    scenario.write_text(yaml.safe_dump(SHORT), encoding="utf-8")
    monkeypatch.delenv(TIMINGS_ENV, raising=False)
    argv = ["simulate", str(scenario), "--no-progress", "--no-figures", "--out"]
    assert main([*argv, str(tmp_path / "plain")]) == 0
    stamps = tmp_path / "stamps.json"
    assert not stamps.exists()
    monkeypatch.setenv(TIMINGS_ENV, str(stamps))
    assert main([*argv, str(tmp_path / "timed")]) == 0
    marks = json.loads(stamps.read_text(encoding="utf-8"))
    assert list(marks) == ["main", "loaded", "flown", "written"]
    assert list(marks.values()) == sorted(marks.values())
    for name in ("timeseries.csv", "metrics.json"):
        assert (tmp_path / "plain" / name).read_bytes() == (tmp_path / "timed" / name).read_bytes()


PRELOAD = """
import sys
from gcs_tools.flight.startup import preload_blas_for_numba
assert preload_blas_for_numba()
import numpy as np
from gcs_tools.flight.float_text import repr_bytes
assert repr_bytes(np.array([0.1])) == [b"0.1"]  # a cached function: numba's target is set up
import numba.np.arraymath, numba.np.linalg
assert numba.np.arraymath._HAVE_BLAS
numba.np.linalg.ensure_blas(); numba.np.linalg.ensure_lapack()
assert "scipy.linalg" not in sys.modules
import scipy.linalg
assert scipy.linalg.cython_blas is sys.modules["scipy.linalg.cython_blas"]
assert scipy.linalg.cython_lapack is sys.modules["scipy.linalg.cython_lapack"]
a = np.array([[2.0, 1.0], [1.0, 3.0]])
assert np.allclose(scipy.linalg.solve(a, [1.0, 2.0]), np.linalg.solve(a, [1.0, 2.0]))
print("ok")
"""


def test_preload_keeps_numba_blas_and_scipy_linalg() -> None:
    out = subprocess.run([sys.executable, "-c", PRELOAD], capture_output=True, text=True,
                         check=False)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "ok"


def test_the_links_message_ids_are_the_dialects() -> None:
    """``sitl.link`` names the MAVLink message ids it routes as numbers (the dialect is
    imported at the first frame pymavlink decodes): they are pymavlink's."""
    from pymavlink.dialects.v20 import ardupilotmega as mav

    from sitl import link

    assert link._ID_COMMAND_LONG == mav.MAVLINK_MSG_ID_COMMAND_LONG
    assert link._ID_PARAMS == {mav.MAVLINK_MSG_ID_PARAM_REQUEST_LIST,
                               mav.MAVLINK_MSG_ID_PARAM_REQUEST_READ,
                               mav.MAVLINK_MSG_ID_PARAM_SET}
