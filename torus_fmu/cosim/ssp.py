"""SSP 1.0 archives of a coupled system: written and read with ElementTree.

:func:`write_ssp` writes a self-contained, standard SSP 1.0 file:

* ``SystemStructure.ssd``: the system, one ``Component`` per unit with the connectors
  it connects, the connections, and the ``DefaultExperiment`` (start and stop time; the
  communication step, which SSP 1.0 has no attribute for, as the OSP
  ``FixedStepAlgorithm`` annotation that libcosim reads);
* both FMUs under ``resources/``;
* the start values of each unit (parameters, initial-state parameters, constant input
  values; an output's start value is refused: SSP tools set only parameters and inputs)
  as ``resources/<unit>.ssv``, bound by a ``ParameterBinding`` of its component (bare
  names: what component-level tools such as libcosim apply), and all of them once more
  as ``resources/<system>.ssv``, bound to the system with hierarchical names
  (``torus.phi_start``: the form ``fmpy.ssp.simulation.simulate_ssp`` takes as its
  ``parameter_set``). Both are written from the same values; :func:`read_ssp` refuses an
  archive where they disagree.

One scenario, one parameter-set name: every ``.ssv`` is a ``ParameterSet`` named after
the system (the scenario, e.g. ``StabilizedTurn``). SSP engines of the OSP convention
apply component bindings only through one parameter-set name chosen per run and ignore
system-level bindings; with one name for all of them, choosing the scenario's name
applies every component's set, and the component sets alone hold everything the run
needs (``read_ssp(..., parameter_set=name)`` reads an archive that way). The system-level
set is kept for fmpy.ssp, which applies no binding of the archive itself and takes one
hierarchical ``parameter_set``: it is the one file such a user reads
(:func:`fmpy_arguments`); it repeats the component sets and is checked against them.

Connectors are listed only for connected variables: ``fmpy.ssp`` sets every input
connector from its connections each step (starting at 0), so an input given a constant
value by a parameter set must not be a connector. Every file validates against the SSP
1.0 schemas fmpy ships (:func:`validate_ssp`).
"""

from __future__ import annotations

import math
import os
import tempfile
import xml.etree.ElementTree as ET
import zipfile
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from .master import Unit, split_name

__all__ = ["NS", "SSPContents", "fmpy_arguments", "parameter_set_names", "read_ssp",
           "validate_ssp", "write_ssp"]

#: XML namespaces of SSP 1.0 and of the OSP annotation
NS = {
    "ssc": "http://ssp-standard.org/SSP1/SystemStructureCommon",
    "ssd": "http://ssp-standard.org/SSP1/SystemStructureDescription",
    "ssv": "http://ssp-standard.org/SSP1/SystemStructureParameterValues",
    "osp": "http://opensimulationplatform.com/SSP/OSPAnnotations",
}
for _prefix, _uri in NS.items():
    ET.register_namespace(_prefix, _uri)

_SSD = "SystemStructure.ssd"
#: the SSP 1.0 parameter type of an FMI 2.0 or 3.0 variable type
_TYPES = {"Real": "Real", "Integer": "Integer", "Enumeration": "Integer",
          "Boolean": "Boolean", "String": "String", "Float64": "Real", "Int32": "Integer",
          "Int64": "Integer"}


def _q(prefix: str, tag: str) -> str:
    return f"{{{NS[prefix]}}}{tag}"


def _literal(value: float | int | bool | str, kind: str) -> str:
    if kind == "Real":
        value = float(value)
        if not math.isfinite(value):
            raise ValueError(f"a parameter value must be finite, got {value!r}")
        return repr(value)
    if kind == "Boolean":
        return "true" if value else "false"
    return str(int(value)) if kind == "Integer" else str(value)


def _parse(text: str, kind: str) -> float | int | bool | str:
    if kind == "Real":
        return float(text)
    if kind == "Integer":
        return int(text)
    if kind == "Boolean":
        return text.strip().lower() in ("true", "1")
    return text


def _xml(root: ET.Element) -> bytes:
    ET.indent(root)
    return ET.tostring(root, encoding="UTF-8", xml_declaration=True) + b"\n"


def _ssv(name: str, values: Iterable[tuple[str, str, Any]]) -> bytes:
    """A parameter set: ``values`` are ``(name, type, value)``."""
    root = ET.Element(_q("ssv", "ParameterSet"), version="1.0", name=name)
    params = ET.SubElement(root, _q("ssv", "Parameters"))
    for n, kind, v in values:
        p = ET.SubElement(params, _q("ssv", "Parameter"), name=n)
        ET.SubElement(p, _q("ssv", kind), value=_literal(v, kind))
    return _xml(root)


def write_ssp(path: str | os.PathLike, units: Sequence[Unit],
              connections: Iterable[tuple[str, str]], step_size: float,
              stop_time: float | None = None, start_time: float = 0.0,
              system_name: str = "TorusSystem", description: str = "",
              outputs: Iterable[str] = ()) -> Path:
    """Write the coupled system as an SSP 1.0 archive (see the module doc); its path.

    ``outputs`` (``"<unit>.<variable>"``) are listed as output connectors though nothing
    is connected to them: what engines that record connectors (fmpy.ssp) then record."""
    from fmpy import read_model_description

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    connections = [(str(a), str(b)) for a, b in connections]
    variables = {u.name: {v.name: v for v in read_model_description(
        str(u.fmu), validate=False).modelVariables} for u in units}
    used: dict[str, dict[str, str]] = {u.name: {} for u in units}   # unit -> var -> kind
    for src, dst in connections:
        (su, sv), (du, dv) = split_name(src), split_name(dst)
        used[su][sv] = "output"
        used[du][dv] = "input"
    for q in outputs:
        un, vn = split_name(q)
        if vn not in variables[un] or variables[un][vn].causality != "output":
            raise ValueError(f"{q} is not an output of {un}")
        used[un].setdefault(vn, "output")
    typed: dict[str, list[tuple[str, str, Any]]] = {}
    for u in units:
        typed[u.name] = []
        for n, v in u.start_values.items():
            if n not in variables[u.name]:
                raise KeyError(f"{u.name}: the FMU {Path(u.fmu).name} has no variable {n!r}")
            causality = variables[u.name][n].causality
            if causality not in ("parameter", "input"):
                hint = (f"; set the parameter {n}_start instead"
                        if f"{n}_start" in variables[u.name] else "")
                raise ValueError(f"{u.name}.{n} is an {causality}: SSP tools apply parameter "
                                 f"sets to parameters and inputs only{hint}")
            typed[u.name].append((n, _TYPES[variables[u.name][n].type], v))
    sources: dict[str, str] = {}   # fmu path -> archive name
    for u in units:
        base = Path(u.fmu).name
        if base in sources.values() and sources.get(str(Path(u.fmu))) != base:
            base = f"{u.name}_{base}"
        sources[str(Path(u.fmu))] = base

    root = ET.Element(_q("ssd", "SystemStructureDescription"), version="1.0",
                      name=system_name, generationTool="torus_fmu.cosim")
    system = ET.SubElement(root, _q("ssd", "System"), name=system_name,
                           **({"description": description} if description else {}))
    if any(typed.values()):
        binding = ET.SubElement(ET.SubElement(system, _q("ssd", "ParameterBindings")),
                                _q("ssd", "ParameterBinding"))
        binding.set("source", f"resources/{system_name}.ssv")
    elements = ET.SubElement(system, _q("ssd", "Elements"))
    for u in units:
        comp = ET.SubElement(elements, _q("ssd", "Component"), name=u.name,
                             source="resources/" + sources[str(Path(u.fmu))],
                             type="application/x-fmu-sharedlibrary")
        if used[u.name]:
            conns = ET.SubElement(comp, _q("ssd", "Connectors"))
            for vn, kind in used[u.name].items():
                c = ET.SubElement(conns, _q("ssd", "Connector"), name=vn, kind=kind)
                ET.SubElement(c, _q("ssc", _TYPES[variables[u.name][vn].type]))
        if typed[u.name]:
            ET.SubElement(ET.SubElement(comp, _q("ssd", "ParameterBindings")),
                          _q("ssd", "ParameterBinding"), source=f"resources/{u.name}.ssv")
    if connections:
        conns = ET.SubElement(system, _q("ssd", "Connections"))
        for src, dst in connections:
            (su, sv), (du, dv) = split_name(src), split_name(dst)
            ET.SubElement(conns, _q("ssd", "Connection"), startElement=su,
                          startConnector=sv, endElement=du, endConnector=dv)
    de = ET.SubElement(root, _q("ssd", "DefaultExperiment"),
                       startTime=_literal(start_time, "Real"),
                       **({"stopTime": _literal(stop_time, "Real")}
                          if stop_time is not None else {}))
    ann = ET.SubElement(ET.SubElement(de, _q("ssd", "Annotations")), _q("ssc", "Annotation"),
                        type="com.opensimulationplatform")
    ET.SubElement(ET.SubElement(ann, _q("osp", "Algorithm")), _q("osp", "FixedStepAlgorithm"),
                  baseStepSize=_literal(step_size, "Real"))

    tmp = path.with_suffix(path.suffix + ".tmp")
    with zipfile.ZipFile(tmp, "w", zipfile.ZIP_DEFLATED) as z:
        z.writestr(_SSD, _xml(root))
        for fmu_path, base in sources.items():
            z.write(fmu_path, "resources/" + base)
        for u in units:
            if typed[u.name]:   # named after the scenario (see the module doc)
                z.writestr(f"resources/{u.name}.ssv", _ssv(system_name, typed[u.name]))
        if any(typed.values()):
            z.writestr(f"resources/{system_name}.ssv", _ssv(
                system_name, [(f"{u}.{n}", k, v) for u, vals in typed.items()
                              for n, k, v in vals]))
    os.replace(tmp, path)
    return path


def validate_ssp(ssp_path: str | os.PathLike) -> list[str]:
    """Problems of an archive against the SSP 1.0 schemas fmpy ships (empty: valid).

    Checks ``SystemStructure.ssd`` and every ``.ssv`` in the archive.
    """
    import fmpy.ssp
    from lxml import etree

    schema_dir = Path(fmpy.ssp.__file__).parent / "schema"
    problems = []
    with zipfile.ZipFile(ssp_path) as z:
        names = [n for n in z.namelist() if n == _SSD or n.endswith(".ssv")]
        if _SSD not in names:
            return [f"{_SSD} is missing"]
        for n in names:
            xsd = "SystemStructureDescription.xsd" if n == _SSD else \
                "SystemStructureParameterValues.xsd"
            schema = etree.XMLSchema(file=str(schema_dir / xsd))
            doc = etree.fromstring(z.read(n))
            if not schema.validate(doc):
                problems += [f"{n}:{e.line}: {e.message}" for e in schema.error_log]
    return problems


@dataclass
class SSPContents:
    """What :func:`read_ssp` found: components (with start values), connections, experiment."""

    units: list[Unit]
    connections: list[tuple[str, str]]
    step_size: float | None
    start_time: float
    stop_time: float | None
    root: Path
    system_parameter_set: str | None = None   # archive name of the system-level .ssv

    def run_settings(self, step_size: float | None = None,
                     stop_time: float | None = None) -> tuple[float, float]:
        """``(step, stop time)``: the arguments where given, else the SSP's own."""
        h = step_size or self.step_size
        stop = stop_time if stop_time is not None else self.stop_time
        if h is None or stop is None:
            raise ValueError("step_size and stop_time are needed (not in the SSP)")
        return h, stop


def _read_ssv(data: bytes) -> dict[str, Any]:
    root = ET.fromstring(data)
    out = {}
    for p in root.iterfind("ssv:Parameters/ssv:Parameter", NS):
        for kind in ("Real", "Integer", "Boolean", "String"):
            el = p.find(f"ssv:{kind}", NS)
            if el is not None:
                out[p.get("name")] = _parse(el.get("value"), kind)
                break
    return out


def _bindings(element: ET.Element, z: zipfile.ZipFile, name: str | None = None
              ) -> tuple[dict[str, Any], str | None]:
    """The values bound to ``element`` and the archive name of its last ``.ssv``; with
    ``name``, only the parameter sets of that name."""
    values: dict[str, Any] = {}
    source = None
    for b in element.iterfind("ssd:ParameterBindings/ssd:ParameterBinding", NS):
        prefix = b.get("prefix", "")
        if b.get("source") is not None:
            ps = ET.fromstring(z.read(b.get("source")))
        else:
            ps = b.find("ssd:ParameterValues/ssv:ParameterSet", NS)
        if ps is None or (name is not None and ps.get("name") != name):
            continue
        source = b.get("source", source)
        values.update({prefix + k: v for k, v in _read_ssv(ET.tostring(ps)).items()})
    return values, source


def parameter_set_names(ssp_path: str | os.PathLike) -> dict[str, str]:
    """Archive name -> ``ParameterSet`` name of every ``.ssv`` of the archive."""
    with zipfile.ZipFile(ssp_path) as z:
        return {n: ET.fromstring(z.read(n)).get("name") for n in z.namelist()
                if n.endswith(".ssv")}


def read_ssp(ssp_path: str | os.PathLike, extract_to: str | os.PathLike,
             parameter_set: str | None = None) -> SSPContents:
    """Unpack an SSP into ``extract_to`` and read it (validated against the SSP 1.0 schemas).

    The start values of a component are its own bindings; the system's bindings
    (hierarchical names ``<unit>.<name>``) add to them, and a value given differently in
    both is an error. With ``parameter_set``, read it as an SSP engine of the OSP
    convention does: only the component bindings of parameter sets of that name, no
    system-level binding.
    """
    problems = validate_ssp(ssp_path)
    if problems:
        raise ValueError(f"{ssp_path} is not a valid SSP 1.0 archive: " + "; ".join(problems))
    root_dir = Path(extract_to)
    with zipfile.ZipFile(ssp_path) as z:
        z.extractall(root_dir)
        root = ET.fromstring(z.read(_SSD))
        system = root.find("ssd:System", NS)
        sys_values, sys_source = _bindings(system, z) if parameter_set is None else ({}, None)
        units = []
        for comp in system.iterfind("ssd:Elements/ssd:Component", NS):
            values, _ = _bindings(comp, z, parameter_set)
            name = comp.get("name")
            for q, v in sys_values.items():
                un, vn = split_name(q)
                if un != name:
                    continue
                if vn in values and values[vn] != v:
                    raise ValueError(f"{ssp_path}: {q} is {v!r} in the system's parameter set "
                                     f"but {values[vn]!r} in the component's")
                values[vn] = v
            units.append(Unit(name, root_dir / comp.get("source"), values))
    conns = [(f"{c.get('startElement')}.{c.get('startConnector')}",
              f"{c.get('endElement')}.{c.get('endConnector')}")
             for c in system.iterfind("ssd:Connections/ssd:Connection", NS)]
    step = stop = None
    start = 0.0
    de = root.find("ssd:DefaultExperiment", NS)
    if de is not None:
        start = float(de.get("startTime", 0.0))
        stop = float(de.get("stopTime")) if de.get("stopTime") is not None else None
        fs = de.find(".//osp:FixedStepAlgorithm", NS)
        if fs is not None:
            step = float(fs.get("baseStepSize"))
    return SSPContents(units, conns, step, start, stop, root_dir, sys_source)


def fmpy_arguments(ssp_path: str | os.PathLike) -> dict[str, Any]:
    """The keyword arguments of ``fmpy.ssp.simulation.simulate_ssp`` that the SSP itself
    holds: ``start_time``, ``stop_time``, ``step_size`` (DefaultExperiment) and the
    system-level ``.ssv`` as ``parameter_set`` (``fmpy.ssp.ssd.read_ssv``)."""
    from fmpy.ssp.ssd import read_ssv

    with tempfile.TemporaryDirectory(prefix="torus_ssp_") as tmp:
        c = read_ssp(ssp_path, tmp)
    out: dict[str, Any] = {"start_time": c.start_time, "stop_time": c.stop_time,
                           "step_size": c.step_size}
    if c.system_parameter_set is not None:
        out["parameter_set"] = read_ssv(str(ssp_path), c.system_parameter_set)
    return out

