"""Every declared parameter is read by the model, in the pythonfmu FMUs and the native ones.

For each parameter of an FMU's ``Var`` table (``causality == "parameter"``), the FMU is
run through fmpy as a user runs it -- set the parameters, initialize, a few communication
steps with constant inputs, every output read after each step -- once with the
parameters of :data:`SCENARIOS` and once with this one changed; what the user sees (the
outputs, the statuses, the step where a run ended) must differ. A parameter declared in
Python but ignored by a model (the law not passed the value, the C model never reading
``V(<name>)``) fails here by name. A parameter is changed to the first value of
:func:`_candidates` that its own check accepts and that changes what is seen: halved,
doubled, a hundredth, a hundred times, a ten-thousandth, 0.1, 1, 0.01, 10 (a clamp's
limit reaches the signal at one of them); a Boolean is negated.

The scenario makes each parameter act: a leaned, turning wheel with both torques, whose
friction need crosses ``mu_road`` during the run (so the monitor's flag and
``slip_ends_run`` matter); the controller near its set point (the drive torque
unsaturated, the steer torque at its limit) and its references stepped at the start (the
filters move). The pythonfmu controller's wheel parameters, each a redesign of the
schedule, are ``slow`` (``-m slow``).
"""

from __future__ import annotations

import functools

import pytest
from fmpy.fmi1 import FMICallException

from torus_fmu.cosim.fmi_driver import OK, Slave
from torus_fmu.fmu.rolling_torus import RollingTorus
from torus_fmu.fmu.steering_controller import WHEEL_PARAMETERS, SteeringController
from torus_fmu.native.make import compiler

CLASSES = {"RollingTorus": RollingTorus, "SteeringController": SteeringController}
#: (parameters and start values, inputs held over the run); mu_road inside the range
#: mu_required spans (0.059 .. 0.077 over this run: measured with both RollingTorus FMUs)
SCENARIOS = {
    "RollingTorus": ({"phi_start": 0.2, "phi_dot_start": 0.3, "psi_dot_start": 1.0,
                      "mu_road": 0.068},
                     {"tau_drive": -0.5, "tau_steer": 0.3}),
    "SteeringController": ({"phi_ref": 0.05, "speed_ref": 2.5},
                           {"phi": 0.02, "phi_dot": 0.05, "theta_dot": -8.3, "psi_dot": 0.1,
                            "speed": 2.4, "phi_ref": 0.1, "speed_ref": 2.8}),
}
N_STEPS, H = 30, 0.01
KINDS = ("pythonfmu", "native")


def _params(name: str) -> list[str]:
    return [v.name for v in CLASSES[name].VARIABLES if v.causality == "parameter"]


def _marks(kind: str, name: str, param: str) -> tuple:
    # a wheel parameter of the pythonfmu controller redesigns the whole schedule in plain
    # Python at initialization (10-20 s on a shared machine): run with -m slow
    if kind == "pythonfmu" and name == "SteeringController" and param in WHEEL_PARAMETERS:
        return (pytest.mark.slow,)
    return ()


CASES = [pytest.param(kind, name, p, id=f"{kind}-{name}-{p}", marks=_marks(kind, name, p))
         for kind in KINDS for name in CLASSES for p in _params(name)]


@pytest.fixture(scope="module")
def fmu_of(built_fmus):
    dest = next(iter(built_fmus.values())).fmu.parent

    def get(kind: str, name: str):
        if kind == "pythonfmu":
            return built_fmus[name].fmu
        if compiler() is None:
            pytest.skip("no C compiler found (set CC or install gcc): native FMUs not built")
        return dest / "native" / "fmi2" / f"{name}.fmu"
    return get


def _set(s: Slave, values: dict) -> None:
    for n, value in values.items():
        vr = [s.vr[n]]
        if s.variables[n].type == "Boolean":
            s.slave.setBoolean(vr, [bool(value)])
        else:
            s.slave.setReal(vr, [float(value)])


@functools.cache
def _seen(fmu: str, name: str, changed: tuple) -> tuple:
    """What a user sees of one run: each step's status and every output after it (the
    initialization's status if it fails)."""
    params, inputs = SCENARIOS[name]
    with Slave(fmu, logging=False) as s:
        outs = [v.name for v in s.md.modelVariables if v.causality == "output"]
        reals = [s.vr[n] for n in outs if s.variables[n].type in ("Real", "Float64")]
        bools = [s.vr[n] for n in outs if s.variables[n].type == "Boolean"]
        s.slave.setupExperiment(startTime=0.0)
        _set(s, {**params, **dict(changed)})
        s.slave.enterInitializationMode()
        status, _ = s.call("exitInitializationMode")
        if status != OK:
            return ("initialization", status)
        seen = []
        for _ in range(N_STEPS):
            _set(s, inputs)
            status = s.step(H)
            seen.append((status, tuple(s.slave.getReal(reals)),
                         tuple(s.slave.getBoolean(bools)) if bools else ()))
            if status != OK:
                break
        return tuple(seen)


def _candidates(var) -> list:
    """Values to change ``var`` to, in order: those its check and its bounds accept."""
    if var.type == "Boolean":
        return [not var.start]
    start = float(var.start)
    out = []
    for x in (start * 0.5, start * 2.0, start * 0.01, start * 100.0, start * 1e-4, 0.1,
              1.0, 0.01, 10.0):
        if x == start or x in out:
            continue
        if var.check is not None and var.check(x) is not None:
            continue
        if (var.min is not None and x < var.min) or (var.max is not None and x > var.max):
            continue
        out.append(x)
    return out


@pytest.mark.parametrize(("kind", "name", "param"), CASES)
def test_every_parameter_changes_what_the_model_computes(fmu_of, kind, name, param):
    """Changing the parameter changes the outputs or the run (see the module doc)."""
    fmu = str(fmu_of(kind, name))
    var = next(v for v in CLASSES[name].VARIABLES if v.name == param)
    base = _seen(fmu, name, ())
    assert base[0] != "initialization", f"the scenario of {name} fails to initialize"
    tried = []
    for x in _candidates(var):
        try:
            seen = _seen(fmu, name, ((param, x),))
        except FMICallException as exc:  # refused when set (a rule across parameters)
            tried.append(f"{x!r} (refused: {exc})")
            continue
        if seen != base:
            return
        tried.append(repr(x))
    pytest.fail(f"the {kind} {name} ignores its parameter {param}: nothing a user sees "
                f"changed with {param} = {', '.join(tried) or 'no accepted value'} instead of "
                f"{var.start!r} (is it passed to the model? read by the C model, V({param})?)")
