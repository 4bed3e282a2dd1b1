"""Pacing of the lockstep loop against the wall clock: pure arithmetic, no sleeping, no I/O.

Simulation time is the plant's step counter (integer microseconds); it never comes from the
wall clock or from packet counts. The pacer only answers *when* (monotonic wall time) the
sample at a given simulation time may go out, for a speed factor ``speed`` (1 = real time,
N = N times faster, ``math.inf`` = unpaced):

    due(t_us) = wall_0 + (t_us - t_0_us) * 1e-6 / speed

from an anchor ``(t_0_us, wall_0)`` set when lockstep (re)starts. A sample that is late (a
slow step, a slow peer) is due at once and the ones after it follow back to back until the
schedule is met again: catch-up, never sleeping to make up and never skipping a step. When
the lag exceeds ``max_lag_s`` (a stall, a paused peer) the pacer re-anchors at the late
sample instead of racing through the backlog, and counts a *slip*. None of this changes the
trajectory: the plant takes exactly the same steps at any speed.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

__all__ = ["MAX_SPEED", "Pacer", "PacingConfig", "format_speed", "parse_speed"]

MAX_SPEED = math.inf
"""Speed factor of an unpaced run (``--speed max``)."""


def parse_speed(text: str) -> float:
    """``"1"``, ``"25"``, ``"0.5"`` or ``"max"`` -> speed factor (``math.inf`` for max).

    Raises ``ValueError`` for anything else (zero, negative, NaN, words).
    """
    t = text.strip().lower()
    if t == "max":
        return MAX_SPEED
    try:
        v = float(t)
    except ValueError:
        raise ValueError(f"speed must be a positive number or 'max', got {text!r}") from None
    if not (v > 0.0) or math.isinf(v):
        raise ValueError(f"speed must be a positive number or 'max', got {text!r}")
    return v


def format_speed(speed: float) -> str:
    """Inverse of :func:`parse_speed` for messages: ``"max"`` or ``"2x"``."""
    return "max" if math.isinf(speed) else f"{speed:g}x"


@dataclass(frozen=True)
class PacingConfig:
    """How the lockstep loop is paced against the wall clock."""

    speed: float = 1.0
    """Simulation seconds per wall-clock second; ``math.inf`` runs unpaced [-]."""
    max_lag_s: float = 0.5
    """Largest lag behind the schedule that is caught up; beyond it the schedule restarts at
    the late sample (counted as a slip) [s, wall clock]."""

    def __post_init__(self) -> None:
        if not self.speed > 0.0:
            raise ValueError(f"speed must be positive, got {self.speed}")
        if not self.max_lag_s >= 0.0:
            raise ValueError(f"max_lag_s must be >= 0, got {self.max_lag_s}")


class Pacer:
    """Wall-clock schedule of simulation samples (see the module docstring). Never sleeps.

    Call :meth:`anchor` when lockstep starts or resumes, then :meth:`release` before sending
    each sample: it returns the seconds still to wait (0.0 when due) and re-anchors when the
    sample is more than ``max_lag_s`` late. Times are ``time.monotonic()``-like floats [s].
    """

    def __init__(self, config: PacingConfig) -> None:
        self.config = config
        self._inv_speed_us = 0.0 if math.isinf(config.speed) else 1e-6 / config.speed
        self._t0_us = 0
        self._wall0 = -math.inf
        self.anchored = False
        """False until the first :meth:`anchor`: every sample is due."""
        self.slips = 0
        """Times the schedule was restarted because the lag exceeded ``max_lag_s``."""

    @property
    def paced(self) -> bool:
        """False for an unpaced (``max``) run."""
        return self._inv_speed_us != 0.0

    def anchor(self, t_us: int, now: float) -> None:
        """Sample ``t_us`` is due at wall time ``now``; later samples follow at 1/speed."""
        self._t0_us = int(t_us)
        self._wall0 = float(now)
        self.anchored = True

    def due_at(self, t_us: int) -> float:
        """Wall time at which sample ``t_us`` is due (``-inf``: at once)."""
        if not self.anchored or not self.paced:
            return -math.inf
        return self._wall0 + (int(t_us) - self._t0_us) * self._inv_speed_us

    def lag_s(self, t_us: int, now: float) -> float:
        """How late sample ``t_us`` is at ``now`` [s]; negative while it is early."""
        due = self.due_at(t_us)
        return 0.0 if due == -math.inf else now - due

    def release(self, t_us: int, now: float) -> float:
        """Seconds to wait before sample ``t_us`` may go out (0.0: send it now).

        A sample late by more than ``max_lag_s`` re-anchors the schedule at ``(t_us, now)``
        and counts a slip; a sample late by less is due at once (catch-up).
        """
        due = self.due_at(t_us)
        if due == -math.inf:
            return 0.0
        wait = due - now
        if wait > 0.0:
            return wait
        if -wait > self.config.max_lag_s:
            self.slips += 1
            self.anchor(t_us, now)
        return 0.0
