"""The derived JSBSim aircraft: the installed ``f16.xml`` with its flight control system
replaced by direct surface inputs, written at run time (nothing of JSBSim's is copied into
the repository).

JSBSim's F-16 (``jsbsim.get_default_root_dir()/aircraft/f16/f16.xml``) flies through its
own fly-by-wire laws (roll-rate, g and yaw-load PIDs, ``<flight_control name="F-16 FC">``).
Here that element is removed and a ``<flight_control>`` of our own takes its place, so that
the autopilot's commands reach the surfaces the aerodynamic tables read:

- ``fcs/elevator-cmd-norm``, ``fcs/aileron-cmd-norm``, ``fcs/rudder-cmd-norm`` (what
  JSBSim's trim adjusts) times the surface limit is the position command [rad], clipped to
  the limit, then JSBSim actuators with our lag (20.2 1/s) and rate limits
  (``sitl.actuators.ActuatorLimits``; read from the inputs ``sitl/<surface>-lag-rps`` and
  ``-rate-rps``, which an actuator fault changes in flight) give the surface position
  ``fcs/sitl-<surface>-actuator``, and that times ``sitl/<surface>-effectiveness`` (1 but
  for model error or a loss-of-effectiveness fault) is ``fcs/elevator-pos-rad``,
  ``fcs/aileron-pos-rad``, ``fcs/rudder-pos-rad``, which the aerodynamic tables read (the
  deflection they see, as ``sitl.plant.ModelError`` defines it). Sign: JSBSim's positive
  aileron rolls right (``Clda > 0``), ours rolls left (positive = right aileron down), so
  the aileron command is negated on the way in (and the position on the way out,
  ``sitl.jsbsim.plant``).
- The leading-edge flap is the F-16's law, as in our plant (``sitl.actuators``): ``1.38
  (2 s + 7.25)/(s + 7.25) alpha - 9.05 qbar/ps + 1.45`` [deg] written as ``1.38 (2 alpha -
  x) ...`` with ``x`` the 7.25/(s+7.25) lag of alpha (a JSBSim actuator's lag, our state
  ``lef_lag_rad``), clipped to 0..25 deg, then an actuator (1/0.136 1/s, 25 deg/s) on
  ``fcs/lef-pos-rad``. JSBSim's own schedule (0 / 15 / 25 deg steps in alpha) is replaced.
- ``fcs/throttle-cmd-norm`` is our throttle lever; military power is at 0.77 of its travel
  on both plants (``sitl.engine.tgear``), so JSBSim's F100 (``augmethod`` 2: position 0..1
  idle to military, 1..2 military to maximum) gets ``tgear(lever) / 50``.
- Trailing-edge flaps (flaperons), speed brake and landing gear stay retracted (our plant
  has none of them); the pushback and hook systems and the pushback external force are
  ground handling and are dropped.
- The aerodynamics read the rates relative to the rotating air mass and carry the model
  error (``sitl.jsbsim.model_error``).
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from pathlib import Path

from sitl.actuators import LEF_LAG_POLE_RPS, ActuatorLimits
from sitl.jsbsim.model_error import (
    GUST_RATE_PROPERTY,
    AircraftError,
    _el,
    _sub,
    apply_aero_error,
    apply_mass_error,
    route_gust_rates,
    thrust_error_reaction,
)
from sitl.units import DEG_TO_RAD

AIRCRAFT_NAME = "f16sitl"
"""Name of the derived aircraft (its directory and file under the run's aircraft path)."""
SOURCE_AIRCRAFT = "f16"
"""The installed JSBSim aircraft it is derived from."""
LEF_LAG_PROPERTY = "fcs/sitl-lef-alpha-lag-rad"
"""The LEF law's 7.25/(s+7.25) lag of alpha [rad] (our ``lef_lag_rad`` state)."""
MILITARY_LEVER = 0.77
"""Throttle lever at military power (``sitl.engine.tgear``'s break point) [-]."""


def jsbsim_root() -> Path:
    """The installed ``jsbsim`` package's data directory (aircraft, engine, systems)."""
    import jsbsim

    return Path(jsbsim.get_default_root_dir())


def _clip(parent: ET.Element, lo: float, hi: float) -> None:
    c = _sub(parent, "clipto")
    _sub(c, "min", repr(lo))
    _sub(c, "max", repr(hi))


def _surface_channel(fcs: ET.Element, name: str, sign: float, max_rad: float,
                     rate_rps: float, lag_rps: float, effectiveness: float) -> None:
    """``fcs/<name>-cmd-norm`` x limit (signed), clipped, then the actuator (its lag and
    rate limit read from ``sitl/<name>-lag-rps`` and ``sitl/<name>-rate-rps``, so that a
    fault changes them in flight) on ``fcs/sitl-<name>-actuator`` (the surface position),
    then times ``sitl/<name>-effectiveness`` on ``fcs/<name>-pos-rad`` (the deflection the
    aerodynamic tables see: ``sitl.plant.ModelError``'s surface effectiveness)."""
    _property(fcs, surface_property(name, "lag-rps"), lag_rps)
    _property(fcs, surface_property(name, "rate-rps"), rate_rps)
    _property(fcs, surface_property(name, "effectiveness"), effectiveness)
    ch = _sub(fcs, "channel", name=name)
    g = _sub(ch, "pure_gain", name=f"fcs/sitl-{name}-cmd-rad")
    _sub(g, "input", f"fcs/{name}-cmd-norm")
    _sub(g, "gain", repr(sign * max_rad))
    _clip(g, -max_rad, max_rad)
    a = _sub(ch, "actuator", name=actuator_property(name))
    _sub(a, "input", f"fcs/sitl-{name}-cmd-rad")
    _sub(a, "lag", surface_property(name, "lag-rps"))
    _sub(a, "rate_limit", surface_property(name, "rate-rps"))
    _clip(a, -max_rad, max_rad)
    seen = _sub(ch, "fcs_function", name=f"fcs/sitl-{name}-seen-rad")
    prod = _sub(_sub(seen, "function"), "product")
    _sub(prod, "property", actuator_property(name))
    _sub(prod, "property", surface_property(name, "effectiveness"))
    _sub(seen, "output", f"fcs/{name}-pos-rad")


def surface_property(surface: str, what: str) -> str:
    """Our input property ``sitl/<surface>-<what>`` (``lag-rps``, ``rate-rps``,
    ``effectiveness``) of a surface channel."""
    return f"sitl/{surface}-{what}"


def actuator_property(surface: str) -> str:
    """The surface position [rad] (JSBSim's sign): the actuator's output."""
    return f"fcs/sitl-{surface}-actuator"


def _property(parent: ET.Element, name: str, value: float) -> None:
    """A property declared with its initial value (JSBSim's ``<property value=...>``)."""
    _sub(parent, "property", name, value=repr(float(value)))


def _lef_channel(fcs: ET.Element, lim: ActuatorLimits) -> None:
    ch = _sub(fcs, "channel", name="lef")
    # an actuator, not a lag_filter: in JSBSim's trim mode it passes its input through, so a
    # trim starts with the filter settled (x = alpha), as ours does
    lag = _sub(ch, "actuator", name=LEF_LAG_PROPERTY)
    _sub(lag, "input", "aero/alpha-rad")
    _sub(lag, "lag", repr(LEF_LAG_POLE_RPS))
    f = _sub(ch, "fcs_function", name="fcs/sitl-lef-cmd-rad")
    fn = _sub(f, "function")
    s = _sub(fn, "sum")
    # 1.38 (2 alpha - x) [rad] + (1.45 - 9.05 qbar/ps) [deg] (sitl.actuators.lef_command_deg)
    p = _sub(s, "product")
    _sub(p, "value", "1.38")
    d = _sub(p, "difference")
    dp = _sub(d, "product")
    _sub(dp, "value", "2.0")
    _sub(dp, "property", "aero/alpha-rad")
    _sub(d, "property", LEF_LAG_PROPERTY)
    _sub(s, "value", repr(1.45 * DEG_TO_RAD))
    q = _sub(s, "product")
    _sub(q, "value", repr(-9.05 * DEG_TO_RAD))
    qq = _sub(q, "quotient")
    _sub(qq, "property", "aero/qbar-psf")
    _sub(qq, "property", "atmosphere/P-psf")
    _clip(f, 0.0, lim.lef_max_deg * DEG_TO_RAD)
    a = _sub(ch, "actuator", name="fcs/sitl-lef-actuator")
    _sub(a, "input", "fcs/sitl-lef-cmd-rad")
    _sub(a, "lag", repr(lim.lef_bandwidth_rps))
    _sub(a, "rate_limit", repr(lim.lef_rate_deg_s * DEG_TO_RAD))
    _clip(a, 0.0, lim.lef_max_deg * DEG_TO_RAD)
    _sub(a, "output", "fcs/lef-pos-rad")


def _fixed_channel(fcs: ET.Element) -> None:
    """Throttle gearing, and the devices our plant does not have held retracted."""
    ch = _sub(fcs, "channel", name="fixed")
    t = _sub(ch, "fcs_function", name="fcs/sitl-throttle-pos")
    fn = _sub(t, "function")
    tab = _sub(fn, "table")
    _sub(tab, "independentVar", "fcs/throttle-cmd-norm")
    _sub(tab, "tableData", f"\n 0.0 0.0\n {MILITARY_LEVER!r} 1.0\n 1.0 2.0\n")
    _clip(t, 0.0, 2.0)
    _sub(t, "output", "fcs/throttle-pos-norm")
    for prop in ("fcs/flaperon-mix-rad", "fcs/speedbrake-pos-rad", "gear/gear-pos-norm"):
        sw = _sub(ch, "switch", name=f"fcs/sitl-{prop.split('/')[1]}")
        _sub(sw, "default", value="0.0")
        _sub(sw, "output", prop)


def bypassed_fcs(lim: ActuatorLimits, error: AircraftError | None = None) -> ET.Element:
    """Our ``<flight_control>``: see the module docstring."""
    error = error or AircraftError()
    fcs = _el("flight_control", name="f16-sitl direct surfaces")
    k = lim.surface_bandwidth_rps
    e = error.aero
    for axis in "pqr":
        _property(fcs, GUST_RATE_PROPERTY[axis], 0.0)
    _surface_channel(fcs, "elevator", 1.0, lim.elevator_max_deg * DEG_TO_RAD,
                     lim.elevator_rate_deg_s * DEG_TO_RAD, k, e.elevator)
    _surface_channel(fcs, "aileron", -1.0, lim.aileron_max_deg * DEG_TO_RAD,
                     lim.aileron_rate_deg_s * DEG_TO_RAD, k, e.aileron)
    _surface_channel(fcs, "rudder", 1.0, lim.rudder_max_deg * DEG_TO_RAD,
                     lim.rudder_rate_deg_s * DEG_TO_RAD, k, e.rudder)
    _lef_channel(fcs, lim)
    _fixed_channel(fcs)
    return fcs


def derived_aircraft_xml(source: Path, lim: ActuatorLimits,
                         error: AircraftError | None = None,
                         empty_inertia: tuple[float, ...] | None = None) -> bytes:
    """The text of the derived aircraft file from the installed ``source`` f16.xml, with
    the model error ``error`` (``sitl.jsbsim.model_error``; ``empty_inertia``: the empty
    aircraft's ixx, iyy, izz, ixz that give its inertia error)."""
    error = error or AircraftError()
    tree = ET.parse(source)
    root = tree.getroot()
    old = root.find("flight_control")
    aero = root.find("aerodynamics")
    if old is None or aero is None:
        raise ValueError(f"{source}: no <flight_control> to replace or no <aerodynamics>")
    index = list(root).index(old)
    root.remove(old)
    root.insert(index, bypassed_fcs(lim, error))
    for e in list(root):
        if e.tag == "system" or e.tag == "external_reactions":
            root.remove(e)
    route_gust_rates(aero)
    apply_aero_error(aero, error.aero)
    chord_ft = float(root.findtext("metrics/chord", "nan"))
    apply_mass_error(root, error, chord_ft * 12.0, empty_inertia)
    if error.aero.thrust != 1.0:
        root.insert(list(root).index(aero), thrust_error_reaction(root, error.aero.thrust))
    root.set("name", AIRCRAFT_NAME)
    return ET.tostring(root, encoding="utf-8", xml_declaration=True)


def write_derived_aircraft(directory: Path, lim: ActuatorLimits | None = None,
                           error: AircraftError | None = None,
                           empty_inertia: tuple[float, ...] | None = None) -> Path:
    """Write ``directory/aircraft/f16sitl/f16sitl.xml``; returns ``directory/aircraft`` (the
    aircraft path to give JSBSim)."""
    lim = lim or ActuatorLimits()
    out = directory / "aircraft" / AIRCRAFT_NAME
    out.mkdir(parents=True, exist_ok=True)
    (out / f"{AIRCRAFT_NAME}.xml").write_bytes(
        derived_aircraft_xml(source_aircraft(), lim, error, empty_inertia))
    return directory / "aircraft"


def source_aircraft() -> Path:
    """The installed ``f16.xml``."""
    return jsbsim_root() / "aircraft" / SOURCE_AIRCRAFT / f"{SOURCE_AIRCRAFT}.xml"
