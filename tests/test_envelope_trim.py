"""High-alpha trims (issue 13): the book's lo-fi 130 ft/s sea-level case through the lo-fi
extrapolation, and the hi-fi trim saying why it stops at its table edge."""

from __future__ import annotations

import pytest

from sitl.mass import MassProperties
from sitl.plant import PlantConfig
from sitl.trim import TrimError, TrimTarget, trim
from sitl.units import FT_TO_M


def _config(aero: str) -> PlantConfig:
    return PlantConfig(aero=aero, mass=MassProperties(x_cg=0.35))


def test_lofi_trim_book_high_alpha_case() -> None:
    """S&L 3rd ed. Table 3.6-2, 130 ft/s at sea level, x_cg 0.35: alpha 45.6 deg, elevator
    20.1 deg, throttle 0.816 (printed digits), alpha beyond the tables' 45 deg as the
    book's Fortran extrapolates."""
    s = trim(TrimTarget(0.0, 130.0 * FT_TO_M), _config("lofi")).summary()
    assert round(s["alpha_deg"], 1) == 45.6
    assert round(s["elevator_deg"], 1) == 20.1
    assert round(s["throttle"], 3) == 0.816
    assert s["residual"] < 1e-12


def test_hifi_trim_says_why_it_stops_at_the_table_edge() -> None:
    with pytest.raises(TrimError) as e:
        trim(TrimTarget(0.0, 130.0 * FT_TO_M), _config("hifi"))
    msg = str(e.value)
    assert "the hi-fi trim is bounded at alpha 45 deg" in msg
    assert "leading-edge-flap tables end there" in msg
