"""Generate the native FMUs' interface from the project's Var tables.

One declaration, three products that cannot drift: from a slave class's ``VARIABLES``
(:class:`torus_fmu.fmu.base.Var`) this module writes

* ``config.h`` -- the C value references (``VR_<name>``), the variable table the FMI
  layer checks every set call against (kind, start value, accepted interval and the
  Python check's own message), the counts, the instantiation token, and every list the
  C model indexes (:class:`CTable`: the states, inputs and event indicators, and each
  model's own, e.g. RollingTorus's derived outputs ``out[OUT_energy]``), so that the C
  side never mirrors a Python list by position;
* ``modelDescription.xml`` for FMI 2.0 and for FMI 3.0 (Model Exchange and
  Co-Simulation): the same names, value references, causalities, units and display
  units, start values, descriptions and min/max as the pythonfmu FMUs, plus what Model
  Exchange needs (``der(...)`` of the continuous states, event-indicator variables).

The accepted interval of a parameter comes from its ``check`` function, looked up in
:data:`CHECKS` by name and verified by probing the function itself; a check this module
does not know is a build error (never silently unchecked in C).
"""

from __future__ import annotations

import hashlib
import math
import uuid
import xml.etree.ElementTree as ET
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

from torus_fmu.fmu.base import LOG_CATEGORIES, Var
from torus_fmu.fmu.model_description import fmt as _fmt
from torus_fmu.fmu.model_description import real_attributes, unit_definitions
from torus_fmu.fmu.variables import next_free_vr, value_references

__all__ = ["CHECKS", "CTable", "NativeModel", "NVar", "config_h", "next_vr", "tables",
           "model_description_fmi2", "model_description_fmi3", "native_variables"]

_HALF_PI = 0.5 * math.pi

#: name of a Var check function -> accepted interval (lo, lo_open, hi, hi_open)
CHECKS: dict[str, tuple[float | None, bool, float | None, bool]] = {
    "positive": (0.0, True, None, False),
    "non_negative": (0.0, False, None, False),
    "_castor": (-_HALF_PI, True, _HALF_PI, True),
    "_roll_start": (-_HALF_PI, True, _HALF_PI, True),
    "_phi_max": (0.0, True, _HALF_PI, True),
    "_tolerance": (1e-14, False, 1.0, True),
}

KINDS = ("KIND_PARAMETER", "KIND_INPUT", "KIND_STATE", "KIND_OUTPUT", "KIND_LOCAL")
#: FMI types of the native FMUs (values live as doubles in the C table; a Boolean is 0/1)
TYPES = {"Real": "T_REAL", "Boolean": "T_BOOLEAN"}


@dataclass(frozen=True)
class NVar:
    """A variable of a native FMU: a project Var, or a Model Exchange local."""

    name: str
    vr: int
    causality: str
    variability: str
    kind: str
    unit: str
    description: str
    start: float | None
    initial: str | None = None
    min: float | None = None
    max: float | None = None
    interval: tuple[float | None, bool, float | None, bool] = (None, False, None, False)
    check_message: str = ""
    derivative_of: str | None = None
    depends_on_inputs: bool = False
    type: str = "Real"
    #: the value the C table starts with (also for calculated variables)
    c_start: float = 0.0


@dataclass(frozen=True)
class CTable:
    """A list of variables the C model indexes by name, generated into ``config.h``:

    ``#define <count> n``, ``#define <prefix><name> i`` for each name (its index in the
    list) and, for each ``arrays`` entry ``MACRO: template``, ``#define MACRO {VR_...}``:
    the value references of ``template.format(name)`` in list order (an initializer:
    ``static const unsigned STATE_VR[N_STATES] = STATE_VRS;``). With ``names_macro`` the
    names as a C string-array initializer too."""

    count: str
    prefix: str
    names: Sequence[str]
    arrays: dict[str, str] = field(default_factory=dict)
    doc: str = ""
    names_macro: str | None = None


@dataclass(frozen=True)
class NativeModel:
    """What the generator needs to know about one native FMU."""

    name: str
    cls: type
    description: str
    #: names of the continuous states (Model Exchange), in state-vector order
    states: Sequence[str] = ()
    #: event indicators: (name, unit, description) -- an existing output's name or a new
    #: local computed by the model
    indicators: Sequence[tuple[str, str, str]] = ()
    #: C sources of the model directory (besides the shared layer)
    sources: Sequence[str] = ("model.c",)
    headers: Sequence[str] = ("model.h",)
    #: ME continuous states that are internal (not Vars): (name, unit, description)
    internal_states: Sequence[tuple[str, str, str]] = ()
    default_experiment: dict = field(default_factory=dict)
    #: numbers the C model shares with the Python slave (``#define NAME value`` in
    #: config.h), taken from the Python module so they cannot drift
    constants: dict[str, float] = field(default_factory=dict)
    #: pinned value references of the native-only variables (internal states,
    #: ``der(state)``, event-indicator locals): name -> vr (see :func:`native_variables`)
    local_vrs: dict[str, int] = field(default_factory=dict)
    #: the model's own lists the C code indexes (besides the states, inputs and event
    #: indicators, which every model gets: see :func:`tables`)
    tables: Sequence[CTable] = ()
    #: exact directional (and FMI 3.0 adjoint) derivatives in the C model (its
    #: ``model_directional``); declared in the model descriptions
    directional_derivatives: bool = False
    #: the structural dependencies of derivatives and outputs, ``name -> names of the
    #: states and inputs``, for the ModelStructure (default: every state, and the inputs
    #: with feedthrough); a callable, evaluated when a description is written
    dependencies: Callable[[], dict[str, Sequence[str]]] | None = None
    #: the parameters each derivative and output depends on (``name -> parameter names``),
    #: for the InitialUnknowns' dependencies (default: every parameter); a callable
    parameter_dependencies: Callable[[], dict[str, Sequence[str]]] | None = None
    #: what each calculated continuous state is initialized from (``state -> names of the
    #: inputs and parameters``; default: its ``<state>_start`` parameter when there is one,
    #: else every input and parameter); a callable
    initial_states: Callable[[], dict[str, Sequence[str]]] | None = None
    #: C files generated at build time, ``() -> {file name: content}``
    generated_sources: Callable[[], dict[str, bytes]] | None = None


def _interval(var: Var) -> tuple[tuple[float | None, bool, float | None, bool], str]:
    """The accepted interval of ``var.check`` and its refusal message (verified)."""
    if var.check is None:
        return (None, False, None, False), ""
    name = getattr(var.check, "__name__", repr(var.check))
    if name not in CHECKS:
        raise ValueError(f"{var.name}: the check {name!r} has no C counterpart in "
                         "torus_fmu.native.generate.CHECKS; add its interval there")
    lo, lo_open, hi, hi_open = CHECKS[name]

    def accepts(x: float) -> bool:
        if lo is not None and not (x > lo if lo_open else x >= lo):
            return False
        return not (hi is not None and not (x < hi if hi_open else x <= hi))

    probes = [0.0, 1.0, -1.0, 1e-300, -1e-300, 1e300, -1e300, 0.5, 2.0, 1e-14, 1e-15]
    for b in (lo, hi):
        if b is not None:
            probes += [b, math.nextafter(b, math.inf), math.nextafter(b, -math.inf),
                       b + 1.0, b - 1.0]
    message = ""
    for x in probes:
        ok = var.check(x) is None
        if ok != accepts(x):
            raise ValueError(f"{var.name}: the check {name!r} disagrees with its C interval "
                             f"{CHECKS[name]} at {x!r}")
        if not ok and not message:
            message = var.check(x)
    return (lo, lo_open, hi, hi_open), message


def native_variables(model: NativeModel) -> list[NVar]:
    """The FMU's variables: every Var of the class, with its pinned value reference (the
    same as in the pythonfmu FMU), then the native-only locals -- the internal states,
    ``der(state)`` of each continuous state and the new event-indicator locals -- with
    theirs from :attr:`NativeModel.local_vrs`, so that one value reference means the same
    variable in both FMUs and adding a variable anywhere renumbers none (a build error
    names a number used twice, and the next free one)."""
    out: list[NVar] = []
    parameters = {v.name for v in model.cls.VARIABLES if v.causality == "parameter"}
    free = next_vr(model)
    vr_of = value_references(model.cls.VARIABLES, model.local_vrs.values())
    for v in model.cls.VARIABLES:
        if v.type not in TYPES:
            raise ValueError(f"{v.name}: {v.type} variables are not supported natively "
                             f"(only {', '.join(TYPES)})")
        if v.causality == "parameter":
            kind = "KIND_PARAMETER"
        elif v.causality == "input":
            kind = "KIND_INPUT"
        elif v.name in model.states and v.initial == "exact":
            kind = "KIND_STATE"
        elif v.causality == "output":
            kind = "KIND_OUTPUT"
        else:
            kind = "KIND_LOCAL"
        interval, message = _interval(v)
        if kind == "KIND_OUTPUT" and v.name in model.states and v.name + "_start" in parameters:
            # a calculated state output: its initial value is a parameter (layer.c says so)
            message = (f"its initial value is the parameter {v.name}_start: set "
                       f"{v.name}_start instead")
        calculated = kind in ("KIND_OUTPUT", "KIND_LOCAL")
        real = v.type == "Real"
        out.append(NVar(v.name, vr_of[v.name], v.causality, v.fmi_variability, kind,
                        v.unit if real else "", v.description,
                        None if calculated else float(v.start),
                        initial="exact" if kind == "KIND_STATE" else None,
                        min=v.min, max=v.max, interval=interval, check_message=message,
                        depends_on_inputs=v.depends_on_inputs, type=v.type,
                        c_start=float(v.start)))
    # the native-only locals: (name, unit, description, derivative of)
    locals_ = [(name, unit, desc, None) for name, unit, desc in model.internal_states]
    units = {v.name: v.unit for v in out} | {n: u for n, u, _ in model.internal_states}
    for s in model.states:
        if s not in units:
            raise ValueError(f"state {s!r} is not a variable of {model.name}")
        unit = {"rad": "rad/s", "m": "m/s", "rad/s": "rad/s2", "m/s": "m/s2"}.get(units[s], "1")
        locals_.append((f"der({s})", unit, f"Time derivative of {s}", s))
    locals_ += [(name, unit, desc, None) for name, unit, desc in model.indicators
                if name not in units]
    for name, unit, desc, of in locals_:
        if name in model.local_vrs:
            vr = model.local_vrs[name]
        elif model.local_vrs:
            raise ValueError(f"{model.name}: the native variable {name!r} has no pinned value "
                             f"reference in local_vrs (the next free is {free})")
        else:
            vr = len(out)
        out.append(NVar(name, vr, "local", "continuous", "KIND_LOCAL", unit, desc, None,
                        derivative_of=of))
    owner: dict[int, str] = {}
    for v in out:
        if v.vr in owner or v.vr == model.local_vrs.get("time"):
            raise ValueError(f"{model.name}: value reference {v.vr} is both "
                             f"{owner.get(v.vr, 'time')!r} and {v.name!r} (the next free is "
                             f"{free})")
        owner[v.vr] = v.name
    return out


def next_vr(model: NativeModel) -> int:
    """The value reference a new variable of ``model`` takes: one past every number its
    Var table and its native-only variables use (by the model's name:
    :func:`torus_fmu.native.make.next_vr`)."""
    return next_free_vr(model.cls.VARIABLES, model.local_vrs.values())


def n_vars(nvars: list[NVar]) -> int:
    """The size of the C variable table (``N_VARS``): it is indexed by value reference, a
    number no variable has (a removed one, FMI 3.0's ``time``) is a row of no type."""
    return max((v.vr for v in nvars), default=-1) + 1


def time_vr(model: NativeModel, nvars: list[NVar]) -> int:
    """FMI 3.0's independent variable ``time``: pinned in :attr:`NativeModel.local_vrs`,
    else the first value reference after the table."""
    return model.local_vrs.get("time", n_vars(nvars))


def c_name(name: str) -> str:
    """``der(phi)`` -> ``der_phi`` (the C identifier after ``VR_``)."""
    return name.replace("(", "_").replace(")", "").replace(".", "_")


def _c_float(x: float | None) -> str:
    if x is None:
        return "0.0"
    if math.isinf(x):
        return "INFINITY" if x > 0 else "(-INFINITY)"
    return repr(float(x))


def _c_string(s: str) -> str:
    return '"' + s.replace("\\", "\\\\").replace('"', '\\"') + '"'


def tables(model: NativeModel, nvars: list[NVar]) -> list[CTable]:
    """Every list of ``config.h``: the continuous states (``ST_<name>``, ``STATE_VRS``,
    ``DER_VRS`` and, when each state has a ``<name>_start`` parameter, ``START_VRS``), the
    inputs (``IN_<name>``, ``INPUT_VRS``), the event indicators (``EI_<name>``,
    ``INDICATOR_VRS``), then the model's own :attr:`NativeModel.tables`."""
    names = {v.name for v in nvars}
    states = {"STATE_VRS": "{}", "DER_VRS": "der({})"}
    if model.states and all(s + "_start" in names for s in model.states):
        states["START_VRS"] = "{}_start"
    return [CTable("N_STATES", "ST_", tuple(model.states), states,
                   "continuous states (Model Exchange), in state-vector order"),
            CTable("N_INPUTS", "IN_", tuple(v.name for v in nvars if v.causality == "input"),
                   {"INPUT_VRS": "{}"}, "inputs"),
            CTable("N_EVENT_INDICATORS", "EI_", tuple(n for n, _, _ in model.indicators),
                   {"INDICATOR_VRS": "{}"}, "event indicators (z[EI_<name>])"),
            *model.tables]


def _table_lines(table: CTable, vr_of: dict[str, int]) -> list[str]:
    lines = [f"/* {table.doc or table.count} */", f"#define {table.count} {len(table.names)}"]
    lines += [f"#define {table.prefix}{c_name(n)} {i}" for i, n in enumerate(table.names)]
    for macro, template in table.arrays.items() if table.names else ():
        refs = []
        for n in table.names:
            name = template.format(n)
            if name not in vr_of:
                raise ValueError(f"{table.count}: {name!r} is not a variable of the model")
            refs.append(f"VR_{c_name(name)}")
        lines.append(f"#define {macro} {{{', '.join(refs)}}}")
    if table.names_macro and table.names:
        lines.append(f"#define {table.names_macro} "
                     f"{{{', '.join(_c_string(n) for n in table.names)}}}")
    return lines + [""]


def _body(model: NativeModel, nvars: list[NVar]) -> str:
    lines = [f"#define MODEL_NAME {_c_string(model.name)}",
             f"#define N_VARS {n_vars(nvars)}",
             f"#define PROVIDES_DIRECTIONAL_DERIVATIVES {int(model.directional_derivatives)}",
             ""]
    for name, value in model.constants.items():
        lines.append(f"#define {name} {_c_float(value)}")
    for v in nvars:
        lines.append(f"#define VR_{c_name(v.name)} {v.vr}")
    lines += ["/* FMI 3.0's independent variable (not in the table) */",
              f"#define VR_time {time_vr(model, nvars)}", ""]
    vr_of = {v.name: v.vr for v in nvars}
    for table in tables(model, nvars):
        lines += _table_lines(table, vr_of)
    lines += ["#define VAR_TABLE { \\"]
    by_vr = {v.vr: v for v in nvars}
    for vr in range(n_vars(nvars)):  # (indexed by value reference)
        v = by_vr.get(vr)
        if v is None:  # no variable has this number: refused like an unknown one
            lines.append(f'    {{"", KIND_LOCAL, -1, 0.0, 0, 0, 0, 0, 0.0, 0.0, ""}}, '
                         f'/* {vr}: none */ \\')
            continue
        lo, lo_open, hi, hi_open = v.interval
        lines.append(
            f"    {{{_c_string(v.name)}, {v.kind}, {TYPES[v.type]}, {_c_float(v.c_start)}, "
            f"{int(lo is not None)}, {int(lo_open)}, {int(hi is not None)}, {int(hi_open)}, "
            f"{_c_float(lo)}, {_c_float(hi)}, {_c_string(v.check_message)}}}, \\")
    lines.append("}")
    return "\n".join(lines) + "\n"


def instantiation_token(model: NativeModel, nvars: list[NVar], sources: bytes = b"") -> str:
    """A deterministic GUID: a hash of the interface and the C sources."""
    digest = hashlib.sha256(_body(model, nvars).encode() + sources
                            + model.description.encode()).hexdigest()
    return "{" + str(uuid.uuid5(uuid.NAMESPACE_URL, "torus_fmu.native/" + digest)) + "}"


def config_h(model: NativeModel, nvars: list[NVar], token: str) -> str:
    """The generated ``config.h`` of a model."""
    return (f"/* GENERATED by torus_fmu.native.generate from {model.cls.__module__}."
            f"{model.cls.__qualname__}.VARIABLES -- do not edit */\n"
            "#ifndef CONFIG_H\n#define CONFIG_H\n\n#include <math.h>\n\n"
            f"#define MODEL_IDENTIFIER {model.name}\n"
            f"#define INSTANTIATION_TOKEN {_c_string(token)}\n"
            + _body(model, nvars) + "\n#endif\n")


# ------------------------------------------------------------------ model descriptions
def _fmt_start(v: NVar) -> str:
    """A start value as the model description writes it (``true``/``false`` for Booleans)."""
    if v.type == "Boolean":
        return "true" if v.start else "false"
    return _fmt(v.start)


def _units(root: ET.Element, nvars: list[NVar], fmi3: bool) -> None:
    used: list[str] = ["s"] if fmi3 else []
    for v in nvars:
        if v.type == "Real":
            real_attributes(v.name, v.unit)  # (checks the unit)
            if v.unit not in used:
                used.append(v.unit)
    root.append(unit_definitions(used, always_base=fmi3))


def _header(model: NativeModel, fmi3: bool, token: str) -> ET.Element:
    from torus_fmu import __version__

    attrs = {"fmiVersion": "3.0" if fmi3 else "2.0", "modelName": model.name}
    attrs["instantiationToken" if fmi3 else "guid"] = token
    attrs.update(description=model.description, author="torus_fmu developers",
                 version=__version__, license="MIT",
                 generationTool=f"torus_fmu {__version__} (native C)",
                 variableNamingConvention="structured")
    if not fmi3:
        attrs["numberOfEventIndicators"] = str(len(model.indicators))
    return ET.Element("fmiModelDescription", attrs)


def _log_categories(root: ET.Element) -> None:
    lc = ET.SubElement(root, "LogCategories")
    for name, desc in LOG_CATEGORIES.items():
        ET.SubElement(lc, "Category", name=name, description=desc)


def _experiment(root: ET.Element, model: NativeModel) -> None:
    de = model.default_experiment or getattr(model.cls, "DEFAULT_EXPERIMENT", {})
    keys = {"start_time": "startTime", "stop_time": "stopTime", "step_size": "stepSize",
            "tolerance": "tolerance"}
    if de:
        ET.SubElement(root, "DefaultExperiment",
                      {keys[k]: _fmt(v) for k, v in de.items() if v is not None})


def _finish(root: ET.Element) -> bytes:
    ET.indent(root, "  ")
    return ET.tostring(root, encoding="UTF-8", xml_declaration=True)


def _dependencies(model: NativeModel, nvars: list[NVar], v: NVar) -> list[NVar]:
    """What an output or derivative depends on: the states (itself, for a state output)
    and, with direct feedthrough, the inputs."""
    by_name = {x.name: x for x in nvars}
    states = [by_name[s] for s in model.states]
    inputs = [x for x in nvars if x.causality == "input"]
    if v.name in model.states:
        return [v]
    declared = model.dependencies() if model.dependencies else {}
    if v.name in declared:  # the model's structural dependencies
        return sorted((by_name[n] for n in declared[v.name]), key=lambda x: x.vr)
    deps = list(states)
    if v.depends_on_inputs or v.derivative_of is not None:
        deps += inputs
    if not model.states and not v.depends_on_inputs:
        return []
    return sorted(deps, key=lambda x: x.vr)


def _initial_unknowns(model: NativeModel, nvars: list[NVar]) -> list[NVar]:
    """Calculated outputs, derivatives and the internal (calculated) states."""
    internal = {n for n, _, _ in model.internal_states}
    return [v for v in nvars if (v.causality == "output" and v.initial != "exact")
            or v.derivative_of or v.name in internal]


def _initial_dependencies(model: NativeModel, nvars: list[NVar], v: NVar) -> list[NVar]:
    """What an initial unknown depends on, always listed (CasADi, for one, reads no
    default): the knowns of Initialization Mode (the inputs and the parameters, the start
    values among them) the continuous-time structure of :func:`_dependencies` leads to --
    each state replaced by what it is initialized from (a calculated state output by its
    ``<name>_start`` parameter, see :attr:`NativeModel.initial_states`), each input kept --
    and the parameters the unknown depends on itself
    (:attr:`NativeModel.parameter_dependencies`; every parameter by default)."""
    by_name = {x.name: x for x in nvars}
    inputs = [x for x in nvars if x.causality == "input"]
    parameters = [x for x in nvars if x.causality == "parameter"]
    initial = model.initial_states() if model.initial_states else {}

    def of_state(name: str) -> list[NVar]:
        if name in initial:
            return [by_name[n] for n in initial[name]]
        start = by_name.get(name + "_start")
        return [start] if start is not None else inputs + parameters

    if v.name in model.states:
        deps = of_state(v.name)
    else:
        declared = model.parameter_dependencies() if model.parameter_dependencies else {}
        deps = ([by_name[n] for n in declared[v.name]] if v.name in declared
                else list(parameters))
        for d in _dependencies(model, nvars, v):
            deps += of_state(d.name) if d.name in model.states else [d]
    unique = {d.name: d for d in deps}
    return sorted(unique.values(), key=lambda x: x.vr)


def model_description_fmi2(model: NativeModel, nvars: list[NVar], token: str,
                           sources: Sequence[str]) -> bytes:
    """FMI 2.0 modelDescription.xml (Model Exchange and Co-Simulation)."""
    root = _header(model, False, token)
    flags = {"modelIdentifier": model.name, "canGetAndSetFMUstate": "true",
             "canSerializeFMUstate": "true", "canNotUseMemoryManagementFunctions": "true",
             "canBeInstantiatedOnlyOncePerProcess": "false"}
    if model.directional_derivatives:
        flags["providesDirectionalDerivative"] = "true"
    me = ET.SubElement(root, "ModelExchange", {**flags,
                                                "completedIntegratorStepNotNeeded": "true"})
    cs = ET.SubElement(root, "CoSimulation", {**flags,
                                               "canHandleVariableCommunicationStepSize": "true",
                                               "canInterpolateInputs": "false"})
    for el in (me, cs):
        sf = ET.SubElement(el, "SourceFiles")
        for s in sources:
            ET.SubElement(sf, "File", name=s)
    _units(root, nvars, False)
    _log_categories(root)
    _experiment(root, model)
    mv = ET.SubElement(root, "ModelVariables")
    index = {v.name: i + 1 for i, v in enumerate(nvars)}
    for v in nvars:
        attrs = {"name": v.name, "valueReference": str(v.vr), "description": v.description,
                 "causality": v.causality, "variability": v.variability}
        if v.initial:
            attrs["initial"] = v.initial
        sv = ET.SubElement(mv, "ScalarVariable", attrs)
        if v.type != "Real":
            ET.SubElement(sv, v.type, {} if v.start is None else {"start": _fmt_start(v)})
            continue
        real = real_attributes(v.name, v.unit, v.min, v.max)
        if v.derivative_of:
            real["derivative"] = str(index[v.derivative_of])
        if v.start is not None:
            real["start"] = _fmt_start(v)
        ET.SubElement(sv, "Real", real)
    ms = ET.SubElement(root, "ModelStructure")

    def unknown(parent: ET.Element, v: NVar, deps: list[NVar] | None) -> None:
        attrs = {"index": str(index[v.name])}
        if deps is not None:
            attrs["dependencies"] = " ".join(str(index[d.name]) for d in deps)
            if deps:
                attrs["dependenciesKind"] = " ".join("dependent" for _ in deps)
        ET.SubElement(parent, "Unknown", attrs)

    outputs = [v for v in nvars if v.causality == "output"]
    if outputs:
        el = ET.SubElement(ms, "Outputs")
        for v in outputs:
            unknown(el, v, _dependencies(model, nvars, v))
    ders = [v for v in nvars if v.derivative_of]
    if ders:
        el = ET.SubElement(ms, "Derivatives")
        for v in ders:
            unknown(el, v, _dependencies(model, nvars, v))
    initial = _initial_unknowns(model, nvars)
    if initial:
        el = ET.SubElement(ms, "InitialUnknowns")
        for v in sorted(initial, key=lambda x: index[x.name]):
            unknown(el, v, _initial_dependencies(model, nvars, v))
    return _finish(root)


def model_description_fmi3(model: NativeModel, nvars: list[NVar], token: str) -> bytes:
    """FMI 3.0 modelDescription.xml (Model Exchange and Co-Simulation)."""
    root = _header(model, True, token)
    flags = {"modelIdentifier": model.name, "canGetAndSetFMUState": "true",
             "canSerializeFMUState": "true"}
    if model.directional_derivatives:
        flags.update(providesDirectionalDerivatives="true", providesAdjointDerivatives="true")
    ET.SubElement(root, "ModelExchange", {**flags, "needsCompletedIntegratorStep": "false"})
    ET.SubElement(root, "CoSimulation", {**flags,
                                         "canHandleVariableCommunicationStepSize": "true",
                                         "hasEventMode": "false",
                                         "canReturnEarlyAfterIntermediateUpdate": "false",
                                         "providesIntermediateUpdate": "false"})
    _units(root, nvars, True)
    _log_categories(root)
    _experiment(root, model)
    mv = ET.SubElement(root, "ModelVariables")
    by_name = {v.name: v for v in nvars}
    # FMI 3.0 wants exactly one independent variable (its value reference pinned too)
    ET.SubElement(mv, "Float64", name="time", valueReference=str(time_vr(model, nvars)),
                  causality="independent", variability="continuous", unit="s",
                  description="Simulation time")
    for v in nvars:
        attrs = {"name": v.name, "valueReference": str(v.vr), "description": v.description,
                 "causality": v.causality, "variability": v.variability}
        if v.initial:
            attrs["initial"] = v.initial
        if v.type != "Real":
            if v.start is not None:
                attrs["start"] = _fmt_start(v)
            ET.SubElement(mv, v.type, attrs)
            continue
        attrs.update(real_attributes(v.name, v.unit, v.min, v.max))
        if v.derivative_of:
            attrs["derivative"] = str(by_name[v.derivative_of].vr)
        if v.start is not None:
            attrs["start"] = _fmt_start(v)
        ET.SubElement(mv, "Float64", attrs)
    ms = ET.SubElement(root, "ModelStructure")

    def unknown(tag: str, v: NVar, deps: list[NVar] | None) -> None:
        attrs = {"valueReference": str(v.vr)}
        if deps is not None:
            attrs["dependencies"] = " ".join(str(d.vr) for d in deps)
            if deps:
                attrs["dependenciesKind"] = " ".join("dependent" for _ in deps)
        ET.SubElement(ms, tag, attrs)

    outputs = [v for v in nvars if v.causality == "output"]
    ders = [v for v in nvars if v.derivative_of]
    for v in outputs:
        unknown("Output", v, _dependencies(model, nvars, v))
    for v in ders:
        unknown("ContinuousStateDerivative", v, _dependencies(model, nvars, v))
    for v in _initial_unknowns(model, nvars):
        unknown("InitialUnknown", v, _initial_dependencies(model, nvars, v))
    for name, _, _ in model.indicators:
        unknown("EventIndicator", by_name[name], _dependencies(model, nvars, by_name[name]))
    return _finish(root)


def build_description(model: NativeModel, sources: Sequence[str]) -> bytes:
    """FMI 3.0 ``sources/buildDescription.xml``."""
    root = ET.Element("fmiBuildDescription", fmiVersion="3.0")
    bc = ET.SubElement(root, "BuildConfiguration", modelIdentifier=model.name)
    fs = ET.SubElement(bc, "SourceFileSet", language="C99")
    for s in sources:
        ET.SubElement(fs, "SourceFile", name=s)
    ET.SubElement(bc, "Library", name="m")
    return _finish(root)
