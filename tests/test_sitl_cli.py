"""``f16-sitl trim`` as a user runs it: a real process, JSON out, clear failures."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest


def run(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "sitl.cli", *args], capture_output=True,
                          text=True, timeout=120)


@pytest.mark.parametrize("aero", ["hifi", "lofi"])
def test_trim_json(aero):
    p = run("trim", "--altitude-m", "900", "--airspeed-mps", "250", "--xcg", "0.35",
            "--aero", aero, "--json")
    assert p.returncode == 0, p.stderr
    record = json.loads(p.stdout)
    for key in ("alpha_deg", "theta_deg", "elevator_deg", "aileron_deg", "rudder_deg",
                "throttle", "thrust_n", "lef_deg", "residual"):
        assert key in record
    assert record["residual"] < 1e-9
    assert -2.0 < record["alpha_deg"] < 2.0  # 250 m/s at 900 m: near-zero incidence
    assert 0.2 < record["throttle"] < 0.6
    assert record["thrust_n"] > 10000.0


def test_unreachable_trim_exits_nonzero_with_reason():
    p = run("trim", "--altitude-m", "10000", "--airspeed-mps", "40", "--json")
    assert p.returncode != 0
    assert p.stdout == ""
    assert "cannot trim at 10000 m, 40 m/s" in p.stderr and "lift" in p.stderr
