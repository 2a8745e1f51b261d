"""Complete pythonfmu's modelDescription.xml into a valid, self-describing FMI 2.0 one.

pythonfmu 0.7.0 writes variables without units and a ModelStructure without
dependencies or InitialUnknowns (``fmpy validate`` rejects that). From the
slave's :class:`~torus_fmu.fmu.base.Var` list, :func:`complete_model_description`

* adds ``UnitDefinitions`` for every unit used (SI base-unit exponents; angles with
  the display units deg and deg/s),
* sets ``unit``/``displayUnit``/``min``/``max`` and the description of every variable,
* rebuilds ``ModelStructure``: every output in ``Outputs`` with its direct
  dependencies on the inputs (``dependencies=""`` for outputs that only depend on
  the state), and ``InitialUnknowns`` for every output that is not ``initial="exact"``,
* sets the co-simulation capability flags and the DefaultExperiment.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from collections.abc import Mapping, Sequence

from .base import Var

__all__ = ["UNITS", "DISPLAY_UNITS", "complete_model_description"]

_DEG = 180.0 / math.pi

#: unit name -> SI base-unit exponents (FMI 2.0 BaseUnit attributes)
UNITS: dict[str, dict[str, int]] = {
    "1": {},
    "s": {"s": 1},
    "rad": {"rad": 1},
    "rad/s": {"rad": 1, "s": -1},
    "rad/s2": {"rad": 1, "s": -2},
    "1/s": {"s": -1},
    "m": {"m": 1},
    "m/s": {"m": 1, "s": -1},
    "m/s2": {"m": 1, "s": -2},
    "kg": {"kg": 1},
    "kg.m2": {"kg": 1, "m": 2},
    "N": {"kg": 1, "m": 1, "s": -2},
    "N.m": {"kg": 1, "m": 2, "s": -2},
    "N.m/rad": {"kg": 1, "m": 2, "s": -2, "rad": -1},
    "N.m.s/rad": {"kg": 1, "m": 2, "s": -1, "rad": -1},
    "N.m.s": {"kg": 1, "m": 2, "s": -1},
    "J": {"kg": 1, "m": 2, "s": -2},
    "W": {"kg": 1, "m": 2, "s": -3},
}

#: unit name -> (display unit name, factor): display value = factor * SI value
DISPLAY_UNITS: dict[str, tuple[str, float]] = {
    "rad": ("deg", _DEG),
    "rad/s": ("deg/s", _DEG),
    "rad/s2": ("deg/s2", _DEG),
}

_CS_FLAGS = {
    "canHandleVariableCommunicationStepSize": "true",
    "canGetAndSetFMUstate": "true",
    "canSerializeFMUstate": "true",
    "canInterpolateInputs": "false",
    "canBeInstantiatedOnlyOncePerProcess": "false",
    "canNotUseMemoryManagementFunctions": "true",
}

# FMI 2.0 order of the children of fmiModelDescription
_ORDER = ("ModelExchange", "CoSimulation", "UnitDefinitions", "TypeDefinitions",
          "LogCategories", "DefaultExperiment", "VendorAnnotations", "ModelVariables",
          "ModelStructure")


def fmt(value: float) -> str:
    """A float as the model descriptions write it (Python's repr: round-trips exactly)."""
    return repr(float(value))


def real_attributes(name: str, unit: str, min: float | None = None,
                    max: float | None = None) -> dict[str, str]:
    """``unit``, ``displayUnit`` (when :data:`DISPLAY_UNITS` has one), ``min``, ``max`` of a
    Real variable, in this order (the pythonfmu and the native model descriptions share it);
    raises ``ValueError`` for a unit not in :data:`UNITS`."""
    if unit not in UNITS:
        raise ValueError(f"{name}: unit {unit!r} is not in UNITS")
    out = {"unit": unit}
    if unit in DISPLAY_UNITS:
        out["displayUnit"] = DISPLAY_UNITS[unit][0]
    if min is not None:
        out["min"] = fmt(min)
    if max is not None:
        out["max"] = fmt(max)
    return out


def unit_definitions(units: Sequence[str], always_base: bool = False) -> ET.Element:
    """The ``UnitDefinitions`` element of ``units`` (in that order): each unit's SI base
    exponents (omitted for a dimensionless unit unless ``always_base``, as FMI 3 wants
    them) and its display unit."""
    ud = ET.Element("UnitDefinitions")
    for unit in units:
        u = ET.SubElement(ud, "Unit", name=unit)
        base = UNITS[unit]
        if base or always_base:
            ET.SubElement(u, "BaseUnit", {k: str(v) for k, v in base.items()})
        if unit in DISPLAY_UNITS:
            dname, factor = DISPLAY_UNITS[unit]
            ET.SubElement(u, "DisplayUnit", name=dname, factor=fmt(factor))
    return ud


def complete_model_description(xml: bytes | str, variables: Sequence[Var], *,
                               default_experiment: Mapping[str, float] | None = None,
                               description: str | None = None) -> bytes:
    """Return the completed modelDescription.xml (UTF-8 bytes).

    ``variables`` is the slave's ``VARIABLES``, in registration order (= the
    ScalarVariable order pythonfmu wrote). ``default_experiment`` maps
    ``startTime``/``stopTime``/``stepSize``/``tolerance`` to values.
    Raises ``ValueError`` when a variable is missing or a unit is unknown.
    """
    root = ET.fromstring(xml)
    if description:
        root.set("description", description)
    cs = root.find("CoSimulation")
    if cs is None:
        raise ValueError("no CoSimulation element in the model description")
    for key, value in _CS_FLAGS.items():
        cs.set(key, value)

    mv = root.find("ModelVariables")
    svs = list(mv.findall("ScalarVariable"))
    by_name = {sv.get("name"): (i + 1, sv) for i, sv in enumerate(svs)}
    specs = {v.name: v for v in variables}
    missing = [v.name for v in variables if v.name not in by_name]
    extra = [n for n in by_name if n not in specs]
    if missing or extra:
        raise ValueError(f"model variables do not match: missing {missing}, extra {extra}")

    used_units: list[str] = []
    for name, (_, sv) in by_name.items():
        spec = specs[name]
        if spec.description:
            sv.set("description", spec.description)
        child = sv[0]
        if child.tag != "Real":
            continue
        attrs = dict(child.attrib)
        child.attrib.clear()
        for key, value in real_attributes(name, spec.unit, spec.min, spec.max).items():
            child.set(key, value)
        if spec.unit not in used_units:
            used_units.append(spec.unit)
        for key, value in attrs.items():
            child.set(key, value)

    # UnitDefinitions
    for old in root.findall("UnitDefinitions"):
        root.remove(old)
    root.append(unit_definitions(used_units))

    # DefaultExperiment
    if default_experiment:
        for old in root.findall("DefaultExperiment"):
            root.remove(old)
        ET.SubElement(root, "DefaultExperiment",
                      {k: fmt(v) for k, v in default_experiment.items() if v is not None})

    # ModelStructure
    for old in root.findall("ModelStructure"):
        root.remove(old)
    ms = ET.Element("ModelStructure")
    inputs = [str(by_name[v.name][0]) for v in variables if v.causality == "input"]
    outputs = [v for v in variables if v.causality == "output"]
    if outputs:
        out_el = ET.SubElement(ms, "Outputs")
        for v in outputs:
            deps = inputs if v.depends_on_inputs else []
            attrs = {"index": str(by_name[v.name][0]), "dependencies": " ".join(deps)}
            if deps:
                attrs["dependenciesKind"] = " ".join("dependent" for _ in deps)
            ET.SubElement(out_el, "Unknown", attrs)
    initial_unknowns = [v for v in outputs if v.initial != "exact"]
    if initial_unknowns:
        iu = ET.SubElement(ms, "InitialUnknowns")
        for v in initial_unknowns:
            ET.SubElement(iu, "Unknown", index=str(by_name[v.name][0]))
    root.append(ms)

    # children in the order of the FMI 2.0 schema
    children = list(root)
    for c in children:
        root.remove(c)
    children.sort(key=lambda c: _ORDER.index(c.tag) if c.tag in _ORDER else len(_ORDER))
    root.extend(children)
    ET.indent(root, "  ")
    return ET.tostring(root, encoding="UTF-8", xml_declaration=True)
