"""The native Model Exchange FMUs as optimal-control tools drive them (issue 33, item 1).

CasADi's ``DaeBuilder`` (and other tools) give a Model Exchange FMU the values of its
continuous states through ``fmi2SetReal`` / ``fmi3SetFloat64`` after initialization and
read the derivatives. FMI 3.0.2 allows that on continuous-time states in Event Mode and
Continuous-Time Mode; for FMI 2.0 the FMUs accept it as a documented lenient extension.
Here, through fmpy, for both models and both FMI versions: a state set that way gives
exactly what ``SetContinuousStates`` gives (derivatives, outputs recomputed, the check of
a state's value), the call is all or nothing, Co-Simulation keeps refusing, and every
refusal says what works in that mode. Then the ModelStructure: every unknown lists its
dependencies, the InitialUnknowns' being the non-zeros of the directional derivatives in
Initialization Mode (RollingTorus) and what the controller's states start from.
"""

from __future__ import annotations

import ctypes
import math
import xml.etree.ElementTree as ET
import zipfile

import numpy as np
import pytest
from fmpy import instantiate_fmu

from torus_fmu import paper_wheel
from torus_fmu.cosim.fmi_driver import extracted
from torus_fmu.fmu.rolling_torus import START_PARAMETERS, STATE_OUTPUTS
from torus_fmu.native.exact_derivatives import ROWS
from torus_fmu.native.make import CONTROLLER_STATES

from .helpers import ERROR, OK, Native
from .test_derivatives import InitFMU, _random_point

#: a state of each model where the law's and the wheel's numbers are ordinary
POINTS = {
    "RollingTorus": (dict(zip(STATE_OUTPUTS, (0.2, -0.4, 0.3, 1.0, -2.0, 0.1, -2.3, 0.4))),
                     {"tau_drive": 0.4, "tau_steer": -0.3}),
    "SteeringController": (dict(zip(CONTROLLER_STATES, (0.1, 0.02, -0.01, 2.9, 0.1, 0.0,
                                                        0.01, -0.02))),
                           {"phi": 0.12, "phi_dot": 0.01, "theta_dot": -9.0, "psi_dot": 0.5,
                            "speed": 3.0, "phi_ref": 0.15, "speed_ref": 3.0}),
}
OUTPUTS = {"RollingTorus": ("speed", "F_normal", "energy", "mu_required"),
           "SteeringController": ("tau_steer", "tau_drive")}


def _vector(f: Native, fname: str) -> list[float]:
    x = (ctypes.c_double * 8)()
    assert f.call(fname, x, 8)[0] == OK
    return list(x)


def _states(f: Native) -> list[float]:
    return _vector(f, "getContinuousStates")


def _derivatives(f: Native) -> list[float]:
    return _vector(f, "getDerivatives" if f.version == 2 else "getContinuousStateDerivatives")


def _set_states(f: Native, x: list[float]) -> int:
    return f.call("setContinuousStates", (ctypes.c_double * len(x))(*x), len(x))[0]


@pytest.mark.parametrize("name", ["RollingTorus", "SteeringController"])
@pytest.mark.parametrize("version", [2, 3])
@pytest.mark.parametrize("mode", ["continuous-time", "event"])
def test_a_state_set_is_set_continuous_states(native_fmu, name, version, mode):
    """Setting the states by value reference in Continuous-Time Mode or Event Mode gives
    the same derivatives and outputs, bit for bit, as SetContinuousStates with the same
    vector (a twin instance), and GetContinuousStates returns them."""
    states, inputs = POINTS[name]
    path = native_fmu(name, version)
    with Native(path, "ModelExchange") as a, Native(path, "ModelExchange") as b:
        for f in (a, b):
            assert f.initialize() == OK  # (Continuous-Time Mode)
            if mode == "event":
                assert f.call("enterEventMode")[0] == OK
            assert f.set(**inputs) == OK
        assert a.set(**states) == OK, a.texts(ERROR)
        x = list(states.values())
        if mode == "event":  # (SetContinuousStates is a Continuous-Time Mode call)
            assert b.call("enterContinuousTimeMode")[0] == OK
        assert _set_states(b, x) == OK
        if mode == "event":
            assert b.call("enterEventMode")[0] == OK
        assert _states(a) == x
        assert _derivatives(a) == _derivatives(b)
        assert a.get(*OUTPUTS[name]) == b.get(*OUTPUTS[name])
        assert a.get(*[f"der({s})" for s in states]) == _derivatives(b)
        assert not a.texts(ERROR)


def test_the_derivatives_of_states_set_by_value_are_the_cores(native_fmu, rng):
    """20 random states and torques set through fmi2SetReal after initialization: the
    derivatives are the physics core's (6), (7) (TorusModel.make_rhs) to 1e-12."""
    rhs = paper_wheel().make_rhs()  # (the FMU's default parameters)
    with Native(native_fmu("RollingTorus", 2), "ModelExchange", logging=False) as f:
        assert f.initialize() == OK
        for _ in range(20):
            z = _random_point(rng)
            z[0] = float(np.clip(z[0], -1.0, 1.0))
            assert f.set(**dict(zip(STATE_OUTPUTS, z[:8])), tau_drive=z[8],
                         tau_steer=z[9]) == OK
            want = rhs(z[:8], z[8], z[9])
            got = _derivatives(f)
            scale = max(abs(w) for w in want)
            assert max(abs(g - w) for g, w in zip(got, want)) <= 1e-12 * scale, (z, got, want)


@pytest.mark.parametrize("version", [2, 3])
def test_a_refused_state_value_sets_nothing(native_fmu, version):
    """A non-finite state value is refused as SetContinuousStates refuses it: the call is
    all or nothing (the input set with it keeps its old value) and says why."""
    with Native(native_fmu("RollingTorus", version), "ModelExchange") as f:
        assert f.initialize() == OK
        before = f.get("phi", "tau_drive")
        assert f.set(tau_drive=3.0, phi=math.nan) == ERROR
        assert f.get("phi", "tau_drive") == before
        assert "phi = nan refused: a continuous state must be finite" in f.texts(ERROR)[-1]
        assert _set_states(f, [math.inf] + [0.0] * 7) == ERROR
        assert "a continuous state must be finite" in f.texts(ERROR)[-1]


@pytest.mark.parametrize("version", [2, 3])
def test_co_simulation_keeps_refusing_and_says_what_works(native_fmu, version):
    """Co-Simulation: a state cannot be set after initialization; the message names
    DoStep and SetFMUState, not phi_start (which cannot be set then either). Before
    initialization the message still names phi_start (in both interfaces); after it, in
    Model Exchange, the start parameter's refusal names the state itself."""
    path = native_fmu("RollingTorus", version)
    with Native(path) as cs, Native(path, "ModelExchange") as me:
        assert cs.set(phi=0.1) == ERROR
        assert "set phi_start instead" in cs.texts(ERROR)[-1]
        cs.call("reset")
        assert cs.initialize() == OK
        assert cs.set(phi=0.1) == ERROR
        text = cs.texts(ERROR)[-1]
        assert "phi is a calculated output: it cannot be set after initialization" in text
        assert "DoStep" in text and "SetFMUState" in text and "phi_start" not in text
        assert cs.set(phi_start=0.1) == ERROR
        assert "DoStep" in cs.texts(ERROR)[-1]
        assert me.set(phi=0.1) == ERROR
        assert "Event Mode and Continuous-Time Mode" in me.texts(ERROR)[-1]
        me.call("reset")
        assert me.initialize() == OK
        assert me.set(phi_start=0.1) == ERROR
        assert ("the state phi itself can be set in Event Mode and Continuous-Time Mode"
                in me.texts(ERROR)[-1])
        assert me.set(m=2.0) == ERROR  # a parameter stays fixed
        assert "fixed parameter" in me.texts(ERROR)[-1]


# ------------------------------------------------------------------ ModelStructure
def _structure(path) -> tuple[dict[str, dict[str, set[str]]], dict[str, str]]:
    """Every group of the ModelStructure: tag -> unknown -> names it depends on (FMI 2.0
    indices or FMI 3.0 value references resolved); asserts every unknown lists them, with
    one dependenciesKind per dependency."""
    root = ET.fromstring(zipfile.ZipFile(path).read("modelDescription.xml"))
    fmi3 = root.get("fmiVersion").startswith("3")
    variables = list(root.find("ModelVariables"))
    if fmi3:
        name_of = {v.get("valueReference"): v.get("name") for v in variables}
        kind_of = {v.get("name"): v.get("causality") for v in variables}
        items = [(u.tag, u) for u in root.find("ModelStructure")]
    else:
        name_of = {str(i + 1): v.get("name") for i, v in enumerate(variables)}
        kind_of = {v.get("name"): v.get("causality") for v in variables}
        items = [(g.tag, u) for g in root.find("ModelStructure") for u in g]
    out: dict[str, dict[str, set[str]]] = {}
    for tag, u in items:
        key = u.get("valueReference" if fmi3 else "index")
        deps = u.get("dependencies")
        assert deps is not None, (path.name, tag, name_of[key])
        deps = deps.split()
        kinds = (u.get("dependenciesKind") or "").split()
        assert kinds == ["dependent"] * len(deps), (tag, name_of[key])
        out.setdefault(tag, {})[name_of[key]] = {name_of[d] for d in deps}
    return out, kind_of


@pytest.mark.parametrize("name", ["RollingTorus", "SteeringController"])
@pytest.mark.parametrize("version", [2, 3])
def test_every_unknown_lists_its_dependencies(native_fmu, name, version):
    """FMI 2.0 Outputs, Derivatives, InitialUnknowns; FMI 3.0 Output,
    ContinuousStateDerivative, InitialUnknown, EventIndicator: each lists its dependencies
    (CasADi reads no default). The initial unknowns depend on knowns of Initialization
    Mode only (inputs and parameters), the others on states and inputs; both versions say
    the same."""
    groups, kind_of = _structure(native_fmu(name, version))
    initial = groups.pop("InitialUnknowns" if version == 2 else "InitialUnknown")
    assert {kind_of[d] for deps in initial.values() for d in deps} <= {"input", "parameter"}
    states = set(POINTS[name][0])
    for deps in (d for g in groups.values() for d in g.values()):
        assert deps <= states | {n for n, k in kind_of.items() if k == "input"}
    other, _ = _structure(native_fmu(name, 5 - version))
    assert initial == other.pop("InitialUnknowns" if version == 3 else "InitialUnknown")


def test_rolling_torus_initial_unknowns_are_the_derivatives_non_zeros(native_fmu, rng):
    """In Initialization Mode the knowns are the start values, the inputs and the
    parameters: at 30 random start points (castor angle 0.3, where the steer torque has a
    roll component) the non-zeros of every Real initial unknown are exactly the listed
    dependencies -- from the directional derivatives of the standard torus (k2 = k4 = 0),
    and for the profile's parameters, whose derivatives the FMU provides only there, from
    central differences of a curvature profile (k2 = 0.1: there c2 and c3 depend on rho
    too)."""
    path = native_fmu("RollingTorus", 2)
    groups, kind_of = _structure(path)
    initial = {k: v for k, v in groups["InitialUnknowns"].items() if k != "no_slip"}
    unknowns = [*ROWS, *STATE_OUTPUTS]
    assert set(initial) == set(unknowns)
    profile = ("r", "rho", "k2", "k4")
    provided = [n for n, k in kind_of.items() if k == "parameter"
                and n not in ("slip_ends_run", "k2", "k4")]
    fmu = InitFMU(path)
    found: dict[str, set[str]] = {u: set() for u in unknowns}
    try:
        vrs = [fmu.vr[u] for u in unknowns]
        start = dict(zip(profile, fmu.f.getReal([fmu.vr[p] for p in profile])))
        for _ in range(30):
            z = _random_point(rng)
            z[0] = float(np.clip(z[0], -1.0, 1.0))
            base = {**dict(zip(START_PARAMETERS, z[:8])), "tau_drive": z[8],
                    "tau_steer": z[9], "castor_angle": 0.3, "k2": 0.0}
            fmu.set(base)
            for known in [*START_PARAMETERS, "tau_drive", "tau_steer", *provided]:
                col = fmu.column(fmu.vr[known], vrs)
                found.update({u: found[u] | {known} for u, v in zip(unknowns, col) if v != 0})
            curved = {**base, **start, "k2": 0.1}
            for p in profile:
                vals = []
                for d in (1e-4, -1e-4):
                    fmu.set({**curved, p: curved[p] + d})
                    vals.append(np.array(fmu.f.getReal(vrs)))
                found.update({u: found[u] | {p} for u, a, b in zip(unknowns, *vals) if a != b})
            fmu.set({**curved, "k2": 0.0})
    finally:
        fmu.close()
    for u in unknowns:
        assert found[u] == initial[u], (u, found[u], initial[u])


def test_controller_initial_states_start_where_listed(native_fmu):
    """The controller's states in Initialization Mode: changing an input changes exactly
    the states that list it (the roll filter starts at the roll reference clamped to the
    scheduled region, whose limit depends on the speed reference: at a reference beyond
    it); the other states start at zero whatever the inputs."""
    path = native_fmu("SteeringController", 2)
    groups, _ = _structure(path)
    initial = {s: groups["InitialUnknowns"][s] for s in CONTROLLER_STATES}
    _, inputs = POINTS["SteeringController"]
    unzip, md = extracted(path)
    vr = {v.name: v.valueReference for v in md.modelVariables}
    f = instantiate_fmu(unzip, md, fmi_type="ModelExchange")
    f.setupExperiment(startTime=0.0)
    f.enterInitializationMode()
    vrs = [vr[s] for s in CONTROLLER_STATES]
    changed: dict[str, set[str]] = {s: set() for s in CONTROLLER_STATES}
    try:
        # inside the roll limit; beyond it, at a speed where the limit depends on the speed
        for phi_ref, speed_ref in ((0.15, 3.0), (1.5, 0.5)):
            base = {**inputs, "phi_ref": phi_ref, "speed_ref": speed_ref}
            for known in inputs:
                f.setReal([vr[n] for n in base], list(base.values()))
                a = f.getReal(vrs)
                f.setReal([vr[known]], [base[known] * 1.01 + 0.01])
                b = f.getReal(vrs)
                for s, x, y in zip(CONTROLLER_STATES, a, b):
                    if x != y:
                        changed[s].add(known)
    finally:
        f.freeInstance()
    assert changed == initial
