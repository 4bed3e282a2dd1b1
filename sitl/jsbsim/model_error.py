"""Model error and angular gusts on JSBSim's F-16: edits of the derived aircraft definition.

``sitl.environment.Uncertainty`` on our plant scales coefficient totals, surface deflections,
thrust, mass, inertia and moves the CG (``sitl.plant.ModelError``, ``sitl.mass``). On
JSBSim's F-16 the same factors are written into the derived aircraft (``sitl.jsbsim.
aircraft``) before it is loaded, so that the trim and the flight are the erroneous
aircraft's; nothing changes when there is no error (the element trees are left as they are,
and the runs stay bit for bit the same):

- ``Cl``, ``Cm``, ``Cn``: every function of JSBSim's ``ROLL`` / ``PITCH`` / ``YAW`` axis
  (its moment about the aerodynamic reference point, ``metrics/AERORP``) is multiplied by
  the factor; ``Cm_offset`` / ``Cn_offset`` are one more function ``qbar S c_bar dCm`` /
  ``qbar S b dCn``. The CG transfer of the forces, which JSBSim adds after the axes
  (``FGAerodynamics``: ``vMoments = vMomentsMRC + vDXYZcg x vForces``), is not scaled: the
  CG sits 0.018 c_bar from JSBSim's reference point, so this differs from our plant's
  factor on the total after the transfer by ``0.018 CZ`` in Cm (~4 % of the trim Cm
  change per 20 % at 4500 m / 175 m/s).
- ``CX``, ``CY``, ``CZ`` are body-axis factors. JSBSim's F-16 builds its forces in wind
  axes (``DRAG``, ``SIDE``, ``LIFT``); with a factor the three axes are replaced by body
  axes ``X``, ``Y``, ``Z`` (JSBSim's ``atBodyXYZ``): the original functions become
  pre-functions, their sums D, S, L are rotated by JSBSim's own wind-to-body matrix
  (``FGAuxiliary::Tw2b``, ``vForces = Tw2b (-D, S, -L)``) and each body component is
  multiplied by its factor.
- ``elevator``, ``aileron``, ``rudder``: the initial value of the surface's
  ``sitl/<surface>-effectiveness`` (``sitl.jsbsim.aircraft``: the deflection the tables see,
  as on our plant).
- ``thrust``: an external body-axis force ``(k - 1) x propulsion/engine/thrust-lbs`` at the
  thruster's location and direction (JSBSim's engine file is not edited).
- ``mass``: every mass (empty weight, the pilot's point mass, the fuel contents and
  capacities) times the factor: the total is exactly ``k`` times JSBSim's and the CG stays.
- ``xcg``: every mass location (empty CG, point masses, tanks) moved aft by ``(xcg -
  0.35) c_bar``: JSBSim's CG moves by exactly that and the inertia about it stays.
- ``inertia``: the empty aircraft's moments (``ixx``, ``iyy``, ``izz``, ``ixz``) set so that
  the TOTAL inertia at the start (point masses and fuel included, read from a first load of
  the aircraft) is ``k`` times JSBSim's nominal total (:func:`empty_inertia_for`).

Angular gusts (p_g, q_g, r_g of ``sitl.sky``): JSBSim's ``atmosphere/[pqr]-turb-rad_sec``
are outputs of its own turbulence model and cannot be written (a write is ignored), so the
aerodynamics of the derived aircraft read ``aero/sitl-[pqr]-aero-rad_sec`` = JSBSim's
``velocities/[pqr]-aero-rad_sec`` (body rates relative to the air, ``FGAuxiliary``) minus
``sitl/[pqr]-gust-rad_sec`` (ours; 0 in still air, so ``x - 0.0 = x`` bit for bit): the
aerodynamics sees the body rates minus the air mass's rotation, as in ``sitl.plant``
(Etkin 1972, Sect. 13.3).
"""

from __future__ import annotations

import copy
import math
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field

from sitl.plant import ModelError

GUST_RATE_PROPERTY = {"p": "sitl/p-gust-rad_sec", "q": "sitl/q-gust-rad_sec",
                      "r": "sitl/r-gust-rad_sec"}
"""Our angular gust inputs (body, [rad/s]) of the derived aircraft."""
AERO_RATE_PROPERTY = {a: f"aero/sitl-{a}-aero-rad_sec" for a in "pqr"}
"""The rates the derived aerodynamics reads: JSBSim's air-relative rates minus ours."""
XCG_REFERENCE = 0.35
"""The aircraft's CG on both plants [fraction of c_bar] (``sitl.mass``)."""
INERTIA_TAGS = ("ixx", "iyy", "izz", "ixz")
INERTIA_PROPERTIES = tuple(f"inertia/{t}-slugs_ft2" for t in INERTIA_TAGS)
"""JSBSim's total inertia at the CG [slug ft^2] (in the aircraft file's convention)."""


@dataclass(frozen=True)
class AircraftError:
    """Plant-only model error of JSBSim's F-16 (``sitl.environment.Uncertainty``)."""

    aero: ModelError = field(default_factory=ModelError)
    """Coefficient factors and offsets, surface effectiveness, thrust."""
    mass: float = 1.0
    """Factor on every mass [-]."""
    inertia: float = 1.0
    """Factor on the total moments of inertia [-]."""
    xcg: float = XCG_REFERENCE
    """The true CG [fraction of c_bar]; 0.35 is JSBSim's own."""

    def __post_init__(self) -> None:
        for name in ("mass", "inertia", "xcg"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0.0):
                raise ValueError(f"aircraft error {name} must be finite and > 0, got {v}")

    @property
    def nominal(self) -> bool:
        return self == AircraftError()


def _el(tag: str, text: str | None = None, **attrib: str) -> ET.Element:
    e = ET.Element(tag, attrib)
    if text is not None:
        e.text = text
    return e


def _sub(parent: ET.Element, tag: str, text: str | None = None, **attrib: str) -> ET.Element:
    e = _el(tag, text, **attrib)
    parent.append(e)
    return e


def _product(*children: ET.Element) -> ET.Element:
    p = _el("product")
    p.extend(children)
    return p


def _prop(name: str) -> ET.Element:
    return _el("property", name)


def _value(v: float) -> ET.Element:
    return _el("value", repr(float(v)))


def _trig(fn: str, name: str) -> ET.Element:
    t = _el(fn)
    t.append(_prop(name))
    return t


# -- angular gusts ---------------------------------------------------------------------------

def route_gust_rates(aero: ET.Element) -> None:
    """The aerodynamics reads the rates relative to the rotating air mass (module docstring)."""
    jsbsim_rate = {a: f"velocities/{a}-aero-rad_sec" for a in "pqr"}
    for e in aero.iter():
        if e.tag in ("property", "independentVar") and e.text is not None:
            for a, name in jsbsim_rate.items():
                if e.text.strip() == name:
                    e.text = AERO_RATE_PROPERTY[a]
    for i, a in enumerate("pqr"):
        f = _el("function", name=AERO_RATE_PROPERTY[a])
        d = _sub(f, "difference")
        d.append(_prop(jsbsim_rate[a]))
        d.append(_prop(GUST_RATE_PROPERTY[a]))
        aero.insert(i, f)


# -- aerodynamic coefficients ------------------------------------------------------------------

def _axis(aero: ET.Element, name: str) -> ET.Element:
    for a in aero.findall("axis"):
        if a.get("name") == name:
            return a
    raise ValueError(f"JSBSim's f16.xml has no aerodynamic axis {name}")


def _scale_axis(axis: ET.Element, k: float) -> None:
    """Every function of ``axis`` times ``k``."""
    for f in axis.findall("function"):
        body = [c for c in f if c.tag != "description"]
        if len(body) != 1:
            raise ValueError(f"aerodynamic function {f.get('name')}: expected one operation")
        f.remove(body[0])
        f.append(_product(_value(k), body[0]))


def _offset_function(name: str, length: str, offset: float) -> ET.Element:
    f = _el("function", name=name)
    f.append(_product(_prop("aero/qbar-psf"), _prop("metrics/Sw-sqft"), _prop(length),
                      _value(offset)))
    return f


def _wind_to_body(aero: ET.Element, kx: float, ky: float, kz: float) -> None:
    """DRAG/SIDE/LIFT -> body X/Y/Z with factors (module docstring)."""
    sums = {}
    at = 0
    for axis_name in ("DRAG", "SIDE", "LIFT"):
        axis = _axis(aero, axis_name)
        total = _el("function", name=f"aero/sitl-{axis_name.lower()}-lbs")
        s = _sub(total, "sum")
        for f in axis.findall("function"):
            aero.insert(list(aero).index(axis), f)
            axis.remove(f)
            s.append(_prop(str(f.get("name"))))
        aero.insert(list(aero).index(axis), total)
        sums[axis_name] = str(total.get("name"))
        at = list(aero).index(axis)
        aero.remove(axis)
    d, s_, lift = _prop(sums["DRAG"]), _prop(sums["SIDE"]), _prop(sums["LIFT"])
    a, b = "aero/alpha-rad", "aero/beta-rad"

    def term(sign: float, force: ET.Element, *trig: ET.Element) -> ET.Element:
        return _product(_value(sign), force, *trig)

    # Tw2b (FGAuxiliary): rows [ca cb, -ca sb, -sa], [sb, cb, 0], [sa cb, -sa sb, ca]
    # applied to (-D, S, -L)
    rows = {
        "X": (kx, [term(-1.0, d, _trig("cos", a), _trig("cos", b)),
                   term(-1.0, s_, _trig("cos", a), _trig("sin", b)),
                   term(1.0, lift, _trig("sin", a))]),
        "Y": (ky, [term(-1.0, d, _trig("sin", b)), term(1.0, s_, _trig("cos", b))]),
        "Z": (kz, [term(-1.0, d, _trig("sin", a), _trig("cos", b)),
                   term(-1.0, s_, _trig("sin", a), _trig("sin", b)),
                   term(-1.0, lift, _trig("cos", a))]),
    }
    for i, (name, (k, terms)) in enumerate(rows.items()):
        axis = _el("axis", name=name)
        f = _sub(axis, "function", name=f"aero/sitl-force-{name.lower()}-lbs")
        total = _el("sum")
        total.extend(terms)
        f.append(_product(_value(k), total))
        aero.insert(at + i, axis)


def apply_aero_error(aero: ET.Element, err: ModelError) -> None:
    """Write ``err``'s coefficient factors and offsets into ``<aerodynamics>``."""
    for axis_name, k in (("ROLL", err.cl), ("PITCH", err.cm), ("YAW", err.cn)):
        if k != 1.0:
            _scale_axis(_axis(aero, axis_name), k)
    if err.cm_offset != 0.0:
        _axis(aero, "PITCH").append(_offset_function("aero/coefficient/sitl-Cm-offset",
                                                     "metrics/cbarw-ft", err.cm_offset))
    if err.cn_offset != 0.0:
        _axis(aero, "YAW").append(_offset_function("aero/coefficient/sitl-Cn-offset",
                                                   "metrics/bw-ft", err.cn_offset))
    if (err.cx, err.cy, err.cz) != (1.0, 1.0, 1.0):
        _wind_to_body(aero, err.cx, err.cy, err.cz)


def thrust_error_reaction(root: ET.Element, k: float) -> ET.Element:
    """``<external_reactions>`` with the force ``(k - 1) x thrust`` along the thruster."""
    thruster = root.find("propulsion/engine/thruster")
    loc = None if thruster is None else thruster.find("location")
    orient = None if thruster is None else thruster.find("orient")
    if loc is None or orient is None or any(float(orient.findtext(t, "0")) != 0.0
                                            for t in ("roll", "pitch", "yaw")):
        raise ValueError("JSBSim's f16.xml: expected one thruster along the body x axis")
    ext = _el("external_reactions")
    force = _sub(ext, "force", name="sitl-thrust-error", frame="BODY", unit="LBS")
    fn = _sub(force, "function")
    fn.append(_product(_value(k - 1.0), _prop("propulsion/engine/thrust-lbs")))
    force.append(copy.deepcopy(loc))
    direction = _sub(force, "direction")
    for axis, v in (("x", "1"), ("y", "0"), ("z", "0")):
        _sub(direction, axis, v)
    return ext


# -- mass, CG, inertia -----------------------------------------------------------------------

def _scale_text(e: ET.Element | None, k: float, what: str) -> None:
    if e is None or e.text is None:
        raise ValueError(f"JSBSim's f16.xml: no {what}")
    e.text = f" {float(e.text) * k!r} "


def _shift_x(location: ET.Element | None, dx_in: float, what: str) -> None:
    if location is None or location.get("unit", "IN") != "IN":
        raise ValueError(f"JSBSim's f16.xml: {what} has no location in inches")
    x = location.find("x")
    if x is None or x.text is None:
        raise ValueError(f"JSBSim's f16.xml: {what} has no x")
    x.text = f" {float(x.text) + dx_in!r} "


def apply_mass_error(root: ET.Element, err: AircraftError, chord_in: float,
                     empty_inertia: tuple[float, ...] | None) -> None:
    """Masses, CG and (given) the empty aircraft's inertia (module docstring)."""
    mb = root.find("mass_balance")
    prop = root.find("propulsion")
    if mb is None or prop is None:
        raise ValueError("JSBSim's f16.xml: no mass_balance or propulsion")
    tanks = prop.findall("tank")
    points = mb.findall("pointmass")
    if err.mass != 1.0:
        _scale_text(mb.find("emptywt"), err.mass, "emptywt")
        for pm in points:
            _scale_text(pm.find("weight"), err.mass, "point mass weight")
        for t in tanks:
            _scale_text(t.find("capacity"), err.mass, "tank capacity")
            _scale_text(t.find("contents"), err.mass, "tank contents")
    dx_in = (err.xcg - XCG_REFERENCE) * chord_in
    if dx_in != 0.0:  # JSBSim's structural x grows aft
        cg = [e for e in mb.findall("location") if e.get("name") == "CG"]
        _shift_x(cg[0] if cg else None, dx_in, "the empty CG")
        for pm in points:
            _shift_x(pm.find("location"), dx_in, "a point mass")
        for t in tanks:
            _shift_x(t.find("location"), dx_in, "a tank")
    if empty_inertia is not None:
        for tag, v in zip(INERTIA_TAGS, empty_inertia, strict=True):
            e = mb.find(tag)
            if e is None or e.get("unit", "SLUG*FT2") != "SLUG*FT2":
                raise ValueError(f"JSBSim's f16.xml: no {tag} in SLUG*FT2")
            e.text = f" {v!r} "


def xml_inertia(root: ET.Element) -> tuple[float, ...]:
    """The empty aircraft's ``ixx, iyy, izz, ixz`` of the aircraft file [slug ft^2]."""
    mb = root.find("mass_balance")
    assert mb is not None
    return tuple(float(mb.findtext(t, "0")) for t in INERTIA_TAGS)


def empty_inertia_for(k: float, empty_xml: tuple[float, ...],
                      total_nominal: tuple[float, ...], total_scaled: tuple[float, ...]
                      ) -> tuple[float, ...]:
    """Empty-aircraft moments that make the total ``k`` x JSBSim's nominal total: the
    point masses and fuel add ``total_scaled - empty_xml`` (measured on the aircraft with
    its masses and CG already in error), so ``empty = k total_nominal - (total_scaled -
    empty_xml)``."""
    return tuple(k * t - (ts - e) for e, t, ts in zip(empty_xml, total_nominal, total_scaled,
                                                      strict=True))
