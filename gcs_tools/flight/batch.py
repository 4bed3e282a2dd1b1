"""Many flights in one compiled call: :func:`fly_many`.

N scenarios (different aircraft, trims, commands, model errors, durations) are flown
together by :class:`gcs_tools.flight.fleet.CompiledFleet`: one numba call with a parallel
loop over the aircraft advances all of them to the next command time of any aircraft, THE
command handler of each applies that aircraft's due commands in Python, and the call
continues. Each result is bit for bit the result of :func:`gcs_tools.flight.simulate.simulate`
of that scenario (a test holds them equal), so a campaign can fly its runs in batches and
still have every run reproduced by ``f16-gcs simulate`` on its resolved scenario.

Scenarios with an active plant environment (wind, turbulence, gusts, sensor errors, delay,
actuator faults) fly in the same compiled calls (``gcs_tools.flight.kernel_env``); those
``Flight.compiles`` refuses (the JSBSim plant) are flown one after another by the Python
loop (``simulate``'s path for them), in the same call and in their place in the result list.
The threads of the parallel loop are numba's (``NUMBA_NUM_THREADS``, default: the cores).
"""

from __future__ import annotations

from collections.abc import Sequence

from gcs_tools.flight.scenario import Scenario, ScenarioError
from gcs_tools.flight.simulate import Flight, SimulationError, SimulationResult

__all__ = ["fly_many"]


def fly_many(scenarios: Sequence[Scenario]) -> list[SimulationResult | SimulationError]:
    """Fly every scenario; per scenario, in order, its :class:`SimulationResult` or the
    :class:`SimulationError` ``simulate`` raises for it (``result`` holds the partial
    record). A scenario ``simulate`` refuses before flying (a :class:`ScenarioError`: no
    trim, a bad alpha offset) comes back as a ``SimulationError`` with that message and
    ``result`` None, so one bad run does not stop the others."""
    from gcs_tools.flight.fleet import CompiledFleet

    out: list[SimulationResult | SimulationError | None] = [None] * len(scenarios)
    compiled: list[tuple[int, Flight]] = []
    for i, scenario in enumerate(scenarios):
        try:
            flight = Flight(scenario)
        except ScenarioError as e:
            out[i] = SimulationError(str(e), None)
            continue
        if flight.compiles:
            compiled.append((i, flight))
            continue
        try:
            flight.fly_python(_NoBar())
            out[i] = flight.result(flight.n_rows, True)
        except SimulationError as e:
            out[i] = e
    if compiled:
        errors = CompiledFleet([f for _, f in compiled]).fly()
        for (i, flight), error in zip(compiled, errors, strict=True):
            out[i] = error if error is not None else flight.result(flight.n_rows, True)
    return [r for r in out if r is not None]


class _NoBar:
    def update(self, n: int) -> None:
        pass
