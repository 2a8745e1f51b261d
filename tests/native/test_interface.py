"""The native FMUs have the pythonfmu FMUs' interface: generated from the same Var
tables, so names, value references, types, causalities, variabilities, units and display
units, start values, descriptions and min/max agree variable by variable; the native FMUs
add only what Model Exchange needs (der(...) of the states, event-indicator locals), on
value references the pythonfmu FMUs do not use."""

from __future__ import annotations

import pytest
from fmpy import read_model_description

from torus_fmu.native.generate import native_variables
from torus_fmu.native.make import NATIVE_MODELS, VERSIONS, models

FIELDS = ("valueReference", "causality", "variability", "initial", "unit", "displayUnit",
          "description", "min", "max")


def _vars(path):
    md = read_model_description(str(path))
    return md, {v.name: v for v in md.modelVariables}


@pytest.mark.parametrize("name", NATIVE_MODELS)
@pytest.mark.parametrize("version", VERSIONS)
def test_same_interface_as_pythonfmu(native_fmu, built_fmus, name, version):
    _, py = _vars(built_fmus[name].fmu)
    md, nat = _vars(native_fmu(name, version))
    for vname, pv in py.items():
        assert vname in nat, f"{vname} missing in the native {name}"
        nv = nat[vname]
        for f in FIELDS:
            a, b = getattr(pv, f), getattr(nv, f)
            if f == "initial" and a is None:
                continue  # pythonfmu leaves FMI's default implicit
            assert a == b or (f in ("min", "max") and float(a) == float(b)), (vname, f, a, b)
        assert nv.type == pv.type or (pv.type, nv.type) == ("Real", "Float64"), vname
        if pv.start is not None and pv.causality != "output" or pv.initial == "exact":
            assert pv.start == nv.start or float(pv.start) == float(nv.start), vname
    extra = [v for v in nat if v not in py and not (version == 3 and v == "time")]
    if version == 3:  # FMI 3.0's one independent variable
        assert nat["time"].causality == "independent" and nat["time"].unit == "s"
    model = models()[name]
    allowed = {f"der({s})" for s in model.states} | {n for n, _, _ in model.indicators}
    allowed |= {n for n, _, _ in model.internal_states}
    assert set(extra) <= allowed, extra
    assert all(nat[v].causality == "local" for v in extra)
    # one value reference means one variable: the native-only ones are not pythonfmu's
    py_vrs = {v.valueReference for v in py.values()}
    assert not py_vrs & {nat[v].valueReference for v in extra}, extra
    assert len({v.valueReference for v in nat.values()}) == len(nat)


@pytest.mark.parametrize("name", NATIVE_MODELS)
def test_generated_table_follows_the_var_table(name):
    """Every Var of the slave class is in the C table, with its pinned value reference,
    its start value and the interval its check accepts (a Var added in Python appears in
    C, or the build fails with the check it cannot translate)."""
    model = models()[name]
    nvars = native_variables(model)
    shared = model.cls.VARIABLES
    for i, var in enumerate(shared):
        nv = nvars[i]
        assert (nv.name, nv.vr, nv.causality, nv.type) == (var.name, var.vr, var.causality,
                                                             var.type)
        assert nv.unit == (var.unit if var.type == "Real" else "")
        if nv.start is not None:
            assert nv.start == var.start
        if var.check is not None:
            lo, lo_open, hi, hi_open = nv.interval
            for x in (-1e9, -1.0, -1e-9, 0.0, 1e-15, 1e-9, 0.5, 1.0, 1.5, 1e9):
                ok_c = (lo is None or (x > lo if lo_open else x >= lo)) and (
                    hi is None or (x < hi if hi_open else x <= hi))
                assert ok_c == (var.check(x) is None), (var.name, x)


@pytest.mark.parametrize("name", NATIVE_MODELS)
def test_c_model_implements_every_var(name):
    """Every Var of the Python slave is used by the C model (``VR_<name>``, the
    ``V(<name>)`` accessor or a generated list's ``<PREFIX><name>`` index, e.g.
    ``out[OUT_energy]``, appears in the model's C sources, or a generated value-reference
    list holding it does, e.g. ``START_VRS``): a Var added in Python without C support
    fails here by name instead of becoming a silently ignored native variable. The lists
    marked ``per_name`` (``CTable.per_name``: RollingTorus's derived outputs, whose
    ``DERIVED_VRS`` copies every ``out[]`` back whatever ``torus_outputs`` wrote, its
    parameter key, the controller's differentiable parameters) hold every name of their
    kind, so they count as no use: the C model must name each variable itself -- a new
    derived output without its ``out[OUT_<name>] = ...`` line in ``torus.c`` fails here.
    (That the C value is the Python one: tests/native/test_core.py; that each parameter
    changes what the model computes: tests/fmu/test_parameters_are_read.py.)"""
    import re

    from torus_fmu.native.generate import c_name, native_variables, tables
    from torus_fmu.native.make import C_DIR

    model = models()[name]
    text = "".join(p.read_text() for p in (C_DIR / name).glob("*.c"))
    used = {a or b for a, b in re.findall(r"\bVR_(\w+)|\bV\((\w+)\)", text)}
    for table in tables(model, native_variables(model)):
        for n in table.names:
            if re.search(rf"\b{table.prefix}{c_name(n)}\b", text):
                used.add(c_name(n))
        for macro, template in () if table.per_name else table.arrays.items():
            if re.search(rf"\b{macro}\b", text):
                used.update(c_name(template.format(n)) for n in table.names)
    lacking = tuple(v.name for v in model.cls.VARIABLES if c_name(v.name) not in used)
    assert lacking == (), f"the native {name} lacks these Vars of the Python FMU: {lacking}"


def test_derived_outputs_are_each_written():
    """Each derived output of RollingTorus has its own assignment ``out[OUT_<name>] =`` in
    ``torus_outputs`` (torus.c): the list's ``DERIVED_VRS`` copies ``out[]`` whatever was
    written, so an output the C code does not compute would read an unset slot."""
    import re

    from torus_fmu.fmu.rolling_torus import DERIVED_OUTPUTS
    from torus_fmu.native.make import C_DIR

    text = (C_DIR / "RollingTorus" / "torus.c").read_text()
    written = set(re.findall(r"\bout\[OUT_(\w+)\]\s*=[^=]", text))
    assert DERIVED_OUTPUTS, "no derived outputs in the table"
    missing = [n for n in DERIVED_OUTPUTS if n not in written]
    assert not missing, f"torus.c's torus_outputs does not write out[OUT_<name>] for {missing}"
