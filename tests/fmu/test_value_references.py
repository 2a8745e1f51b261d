"""Value references are pinned (``Var(..., vr=)``, ``NativeModel.local_vrs``): a tool's
saved configuration (an SSP, a connection file, a master's script) refers to them.

The built model descriptions -- pythonfmu, native FMI 2.0 and FMI 3.0 -- carry exactly
the pinned numbers, the released ones (``value_references.json``) never change, and
adding a variable anywhere in a table renumbers no other."""

from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path

import pytest
from fmpy import read_model_description

from torus_fmu.fmu.base import FmuSlaveBase
from torus_fmu.fmu.rolling_torus import RollingTorus
from torus_fmu.fmu.steering_controller import SteeringController
from torus_fmu.fmu.variables import Var, next_free_vr, value_references
from torus_fmu.native.generate import native_variables, time_vr
from torus_fmu.native.make import compiler, models

LOCK = Path(__file__).with_name("value_references.json")
CLASSES = {"RollingTorus": RollingTorus, "SteeringController": SteeringController}


@pytest.fixture(scope="module")
def built_vrs(built_fmus) -> dict[str, dict[str, dict[str, int]]]:
    """kind (pythonfmu, native-fmi2, native-fmi3) -> model -> name -> value reference, read
    back from the session build's model descriptions."""
    out: dict[str, dict[str, dict[str, int]]] = {}
    dest = next(iter(built_fmus.values())).fmu.parent
    fmus = [("pythonfmu", r.fmu) for r in built_fmus.values()]
    if compiler() is not None:
        fmus += [(f"native-fmi{v}", dest / "native" / f"fmi{v}" / f"{m}.fmu")
                 for v in (2, 3) for m in CLASSES]
    for kind, fmu in fmus:
        md = read_model_description(str(fmu))
        out.setdefault(kind, {})[md.modelName] = {v.name: v.valueReference
                                                  for v in md.modelVariables}
    return out


def test_released_value_references_never_change(built_vrs):
    lock = json.loads(LOCK.read_text())
    problems = []
    for kind, by_model in lock.items():
        if kind.startswith("_") or (kind.startswith("native") and compiler() is None):
            continue
        for model, released in by_model.items():
            got = built_vrs[kind][model]
            for name, vr in released.items():
                if name not in got:
                    problems.append(f"{kind} {model}: {name} (value reference {vr}) is gone")
                elif got[name] != vr:
                    problems.append(f"{kind} {model}: {name} moved from value reference {vr} "
                                    f"to {got[name]}")
    assert not problems, ("released value references changed (a saved SSP or connection "
                          "file would now address another variable):\n  "
                          + "\n  ".join(problems))


@pytest.mark.parametrize("model", list(CLASSES))
def test_model_descriptions_carry_the_pinned_numbers(built_vrs, model):
    """pythonfmu: each Var's ``vr``; native: the same, plus the native-only variables'
    ``local_vrs`` and (FMI 3.0) ``time``."""
    cls = CLASSES[model]
    assert all(v.vr is not None for v in cls.VARIABLES), "every variable pins its vr="
    assert built_vrs["pythonfmu"][model] == value_references(cls.VARIABLES)
    if compiler() is None:
        pytest.skip("no C compiler: native FMUs not built")
    native = models()[model]
    nvars = {v.name: v.vr for v in native_variables(native)}
    assert built_vrs["native-fmi2"][model] == nvars
    assert built_vrs["native-fmi3"][model] == {**nvars, "time": time_vr(native, list(
        native_variables(native)))}
    for name, vr in value_references(cls.VARIABLES).items():
        assert nvars[name] == vr, f"{name}: native {nvars[name]}, pythonfmu {vr}"


def _with(cls: type, new: Var, at: int) -> type:
    """A subclass of ``cls`` whose table has ``new`` inserted at position ``at``."""
    table = list(cls.VARIABLES)
    table.insert(at, new)
    return type(cls.__name__, (cls,), {"VARIABLES": tuple(table)})


@pytest.mark.parametrize("at", [0, 17, len(RollingTorus.VARIABLES)])
def test_adding_a_variable_anywhere_renumbers_no_other(at):
    native = models()["RollingTorus"]
    before = {v.name: v.vr for v in native_variables(native)}
    free = next_free_vr(RollingTorus.VARIABLES, native.local_vrs.values())
    assert free == max([*before.values(), native.local_vrs["time"]]) + 1
    new = Var("probe_27", "output", "J", "A variable added", lazy=True, vr=free)
    cls = _with(RollingTorus, new, at)
    after = {v.name: v.vr for v in native_variables(dataclasses.replace(native, cls=cls))}
    assert after == {**before, "probe_27": free}
    slave = cls(instance_name="t", resources=None)
    assert {v.name: v.value_reference for v in slave.vars.values()} == {
        **value_references(RollingTorus.VARIABLES), "probe_27": free}
    # the value lives at its number; a number below it no variable has (in the pythonfmu
    # FMU: the native-only ones) is refused like an unknown one
    slave.probe_27 = 1.5
    assert slave.get_real([free]) == [1.5]
    hole = min(set(range(free)) - set(value_references(cls.VARIABLES).values()))
    errors: list[str] = []
    slave.log_error = errors.append
    assert math.isnan(FmuSlaveBase.get_real(slave, [hole])[0])
    assert errors == [f"fmi2GetReal: no Real variable with value reference {hole}"]


def test_a_variable_without_its_number_is_a_build_error():
    native = models()["RollingTorus"]
    cls = _with(RollingTorus, Var("probe_27", "output", "J", "A variable added"), 5)
    free = next_free_vr(RollingTorus.VARIABLES, native.local_vrs.values())
    with pytest.raises(ValueError, match=f"probe_27 pin no vr=.*next free is {free}"):
        native_variables(dataclasses.replace(native, cls=cls))
    taken = _with(RollingTorus, Var("probe_27", "output", "J", "A variable added",
                                     vr=7), 5)
    with pytest.raises(ValueError, match=f"value reference 7 is already 'probe_27'.s "
                                         rf"\(the next free is {free}\)"):
        native_variables(dataclasses.replace(native, cls=taken))
    # the pythonfmu side alone says where the number is found
    with pytest.raises(ValueError, match="next free in both is torus_fmu.native.make"):
        value_references(taken.VARIABLES)
    clash = _with(RollingTorus, Var("probe_27", "output", "J", "A variable added",
                                     vr=native.local_vrs["der(phi)"]), 5)
    with pytest.raises(ValueError, match=r"both 'der\(phi\)' and 'probe_27'|"
                                         r"both 'probe_27' and 'der\(phi\)'"):
        native_variables(dataclasses.replace(native, cls=clash))
