"""The native SteeringController's directional derivatives against the Python law.

The C derivatives (``SteeringController/model.c``: the tangent-linear code of the law)
are checked against nine-point central differences of :mod:`torus_fmu.core.control_law` --
``SteeringLaw.output`` (the torques), ``set_point`` (the filtered references), and the
continuous-time law the FMU's Model Exchange integrates (the filters'
``omega^3 / (s + omega)^3`` with the clamped references as targets, the integrators of
the errors frozen while a torque saturates) -- over 10^3 random law states, inputs and
parameters (torque limits, filter poles), away from the law's kinks (a stencil that
crosses a grid line of the schedule, a clamp of the references or of the torques, or the
saturation switch is redrawn).

Why the tolerance is what it is: inside one cell of the schedule the law is a polynomial
in each known, of degree <= 8 (the cubic Hermite equilibrium times the bilinear gains is
of degree 4 in a filter state; 8 in v_f where the set point sits on the roll limit, which
moves it along both axes of the cell at once; the filter equation is cubic in its pole),
so the nine-point (eighth-order) central difference, exact for degree <= 8, has no
truncation error: what remains is round-off, ~``eps |intermediate| / h``, the intermediate
products (gains of ~10^3 N m times rates) ~10^3 larger than the rows. With
``h = 1e-3 max(1, |z|)`` that is ~1e-13 of a row's size (measured: see the printed worst);
the bound is 1e-9 relative (per row, to the row's largest entry and value), far below the
central differences' 1e-3 on the filters' poles that this replaces in ``linearize``.
The same in Initialization Mode, where the law's states are initial unknowns (the law
reset at the references). Also: FMI 3.0's directional and adjoint derivatives agree with
FMI 2.0's; the
ModelStructure lists the derivatives' non-zeros (plus the saturation switch's
dependencies of the integrators); bad calls are answered with an error and a message.

The knowns are read from the Var table, never listed by hand: the law's states, the inputs
and the parameters declared ``differentiable`` (the same list the C code's columns are
generated from, ``DPARAM_VRS``); every parameter of the controller is either one of those
or a wheel parameter (which selects the gain schedule), and each differentiable one must
have its random range in :data:`RANGES`. With the derivatives, the FMU's values are
compared with the Python law's (the reference here), so a parameter the reference does
not pass to the law fails too: a new parameter of the law in Python and in the C primal
but without its tangent code fails the derivatives, not silently.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
import zipfile

import numpy as np
import pytest
from fmpy.fmi1 import FMICallException

from torus_fmu.core.control_law import GainSchedule, SteeringLaw, _locate, packaged_schedule
from torus_fmu.cosim.linearization import FMULinearizer
from torus_fmu.fmu.steering_controller import (
    WHEEL_PARAMETERS,
    SteeringController,
    law_arguments,
)
from torus_fmu.native.make import (
    CONTROLLER_STATES,
    controller_dependencies,
    differentiable_parameters,
)

STATES = CONTROLLER_STATES
INPUTS = tuple(v.name for v in SteeringController.VARIABLES if v.causality == "input")
#: the parameters of the derivatives (Var.differentiable, as DPARAM_VRS in C)
PARAMS = differentiable_parameters(SteeringController)
START = {v.name: v.start for v in SteeringController.VARIABLES}
#: each differentiable parameter's random range, as factors of its start value (a range
#: where it matters: the limits reached, the poles fast and slow; the derivative test
#: checks that each acts in 2 % of the cases at least)
RANGES = {"tau_steer_max": (0.3, 2.0), "tau_drive_max": (0.3, 2.0),
          "roll_ref_omega": (0.3, 3.0), "speed_ref_omega": (0.3, 3.0)}
KNOWNS = (*STATES, *INPUTS, *PARAMS)
#: the unknowns besides the derivatives: the Real outputs declared differentiable (DOUT_VRS)
OUTPUTS = tuple(v.name for v in SteeringController.VARIABLES
                if v.causality == "output" and v.differentiable)
ROWS = (*(f"der({s})" for s in STATES), *OUTPUTS)
N_CASES = 1000
N_GROUPS = 10  # parameter sets (an FMU instance each)
TOL = 1e-9
STEP = 1e-3  # (relative) of the central differences: see the module doc

SCHEDULE = GainSchedule(packaged_schedule())


def _law(z):
    s = dict(zip(KNOWNS, z))
    law = SteeringLaw(SCHEDULE, **law_arguments(s))  # as the FMU's own law
    law.set_state({**{n: s[n] for n in STATES}, "phi_target": s["phi_ref"],
                   "v_target": s["speed_ref"]})
    return s, law


def _reference(z):
    """The unknowns of ROWS from the Python law at the knowns z."""
    s, law = _law(z)
    meas = (s["phi"], s["phi_dot"], s["psi_dot"], s["speed"])
    tau_steer, tau_drive = law.output(*meas)
    (phi_t, v_t), (phi_r, v_r) = law.targets, law.set_point
    w, ws = law.roll_omega, law.speed_omega
    frozen = law.saturated(*meas)
    der = [s["phi_dot_f"], s["phi_ddot_f"],
           w ** 3 * (phi_t - s["phi_f"]) - 3 * w * w * s["phi_dot_f"] - 3 * w * s["phi_ddot_f"],
           s["v_dot_f"], s["v_ddot_f"],
           ws ** 3 * (v_t - s["v_f"]) - 3 * ws * ws * s["v_dot_f"] - 3 * ws * s["v_ddot_f"],
           0.0 if frozen else s["phi"] - phi_r, 0.0 if frozen else s["speed"] - v_r]
    return np.array([*der, tau_steer, tau_drive, phi_r, v_r])


def _branches(z):
    """Which piece of the law z is on: the schedule's cells at the set point and at the
    targets, the clamps of the references, the saturation of each torque."""
    s, law = _law(z)
    g = SCHEDULE
    out = []
    for phi, v in ((s["phi_f"], s["v_f"]), (s["phi_ref"], s["speed_ref"])):
        lo, hi = g.speed_range()
        vc = min(max(v, lo), hi)
        i, _ = _locate(g.speed_grid, vc)
        lim_raw = np.interp(vc, g.speed_grid, g.phi_max)
        lim = g.roll_limit(vc)
        out += [v <= lo, v >= hi, i, lim < lim_raw - 1e-15, phi <= -lim, phi >= lim]
        pc = min(max(phi, -lim), lim)
        out.append(_locate(g.phi_grid, pc)[0])
    u_dr, u_st = law._raw_uncached(s["phi"], s["phi_dot"], s["psi_dot"], s["speed"])
    out += [u_st >= law.tau_steer_max, u_st <= -law.tau_steer_max,
            u_dr >= law.tau_drive_max, u_dr <= -law.tau_drive_max]
    return tuple(out)


#: the nine-point (eighth-order) central difference: offsets 1..4 (times h), weights
_STENCIL = ((1, 4 / 5), (2, -1 / 5), (3, 4 / 105), (4, -1 / 280))


def _differences(z, evaluate=None, branches=None):
    """Nine-point central differences of ``evaluate`` (default _reference) at z, column
    by column; None where a stencil point is on another piece of the law (``branches``,
    default _branches)."""
    evaluate, branches = evaluate or _reference, branches or _branches
    base = branches(z)
    cols = []
    for j in range(len(z)):
        # a parameter (z ends with them: a positive scale, a limit) relative to its
        # value: the stencil stays on its side of zero whatever its size
        h = STEP * (abs(z[j]) if j >= len(z) - len(PARAMS) else max(1.0, abs(z[j])))
        col = 0.0
        for k, weight in _STENCIL:
            vals = []
            for d in (k * h, -k * h):
                zz = list(z)
                zz[j] += d
                if branches(zz) != base:
                    return None
                vals.append(evaluate(zz))
            col = col + weight * (vals[0] - vals[1])
        cols.append(col / h)
    return np.array(cols).T


def test_every_parameter_is_differentiable_or_the_wheel():
    """The law is differentiable in each of its parameters: a parameter of the controller
    that is not a wheel parameter (those select the gain schedule: refused as knowns) is
    declared ``differentiable``, so that the derivative tests below draw it and the C code
    gives its column; and each has a random range."""
    params = [v.name for v in SteeringController.VARIABLES if v.causality == "parameter"]
    neither = [n for n in params if n not in PARAMS and n not in WHEEL_PARAMETERS]
    assert not neither, (f"{neither}: declare differentiable=True in "
                         "SteeringController.VARIABLES (or make it a wheel parameter)")
    assert set(RANGES) == set(PARAMS), (
        f"random ranges for {sorted(set(PARAMS) - set(RANGES))} missing in RANGES "
        f"(and not parameters: {sorted(set(RANGES) - set(PARAMS))})")


def _random_params(rng):
    lacking = [n for n in PARAMS if n not in RANGES]
    if lacking:
        pytest.fail(f"no random range in RANGES for the differentiable parameters {lacking}")
    return {n: START[n] * rng.uniform(*RANGES[n]) for n in PARAMS}


def _random_point(rng, params):
    """Law states and inputs: filter states over (and beyond) the scheduled region; near
    the scheduled equilibrium (slow filters, measurements close to it: the torques mostly
    unsaturated) or anywhere (mostly saturated)."""
    near = rng.random() < 0.7
    spread = 0.003 if near else 0.3
    phi_f, v_f = rng.uniform(-0.6, 0.6), rng.uniform(0.0, 4.4)
    x = [phi_f, *rng.normal(0.0, spread, 2), v_f, *rng.normal(0.0, spread, 2),
         *rng.normal(0.0, 0.01, 2)]
    phi_r, v_r = SteeringLaw(SCHEDULE, 1.0, 1.0).references(phi_f, v_f)
    thd, psid, _, _ = SCHEDULE.lookup(phi_r, v_r)
    refs = [phi_f + rng.normal(0.0, 0.002), v_f + rng.normal(0.0, 0.01)] if near else [
        rng.uniform(-0.6, 0.6), rng.uniform(0.0, 4.4)]
    u = [phi_r + rng.normal(0.0, spread), rng.normal(0.0, spread),
         thd + rng.normal(0.0, spread), psid + rng.normal(0.0, spread),
         v_r + rng.normal(0.0, spread), *refs]
    return x, u, [*x, *u, *(params[n] for n in PARAMS)]


def _values(lin, x, u):
    """The FMU's values of ROWS at (x, u): its derivatives and outputs."""
    dx, y = lin.evaluate(np.array(x), np.array(u))
    return np.concatenate([dx, y])


def _jacobian(lin, x, u):
    """The FMU's exact derivatives of ROWS with respect to KNOWNS at (x, u)."""
    lin.evaluate(np.array(x), np.array(u))
    unknowns = [lin.vars[n].valueReference for n in ROWS]
    cols = []
    for name in KNOWNS:
        known = [lin.vars[name].valueReference]
        if lin.version == 2:
            cols.append(lin.f.getDirectionalDerivative(unknowns, known, [1.0]))
        else:
            cols.append(lin.f.getDirectionalDerivative(unknowns, known, [1.0],
                                                       len(unknowns)))
    return np.array(cols).T


def test_directional_derivatives_match_the_python_law(native_fmu, rng):
    """10^3 random cases, FMI 2.0: the worst per-row relative error <= TOL."""
    path = native_fmu("SteeringController", 2)
    worst, n, saturated, clamped, skipped = 0.0, 0, 0, 0, 0
    mattered = dict.fromkeys(PARAMS, 0)  # cases where the parameter moves a row
    for _ in range(N_GROUPS):
        params = _random_params(rng)
        with FMULinearizer(path, parameters=params, outputs=OUTPUTS) as lin:
            assert lin.states == STATES and lin.inputs == INPUTS
            done = 0
            while done < N_CASES // N_GROUPS:
                x, u, z = _random_point(rng, params)
                fd = _differences(z)
                if fd is None:
                    skipped += 1
                    continue
                ref = _reference(z)
                # the reference is the FMU's law (its parameters passed): same values
                np.testing.assert_allclose(_values(lin, x, u), ref, rtol=1e-12,
                                           atol=1e-12 * max(1.0, np.abs(ref).max()),
                                           err_msg=f"{params} {x} {u}")
                jc = _jacobian(lin, x, u)
                value = np.abs(ref)
                scale = np.maximum(np.abs(fd).max(axis=1), value)
                err = np.abs(jc - fd).max(axis=1) / np.where(scale > 0, scale, 1.0)
                worst = max(worst, float(err.max()))
                assert err.max() <= TOL, (params, x, u, ROWS[int(err.argmax())], err.max())
                for i, name in enumerate(PARAMS):
                    col = np.abs(fd[:, len(STATES) + len(INPUTS) + i])
                    mattered[name] += bool((col > 1e-6 * np.maximum(scale, 1e-300)).any())
                b = _branches(z)
                saturated += any(b[-4:])
                clamped += any(b[3:6]) or any(b[10:13])
                done += 1
                n += 1
    assert n == N_CASES
    assert saturated > 50 and n - saturated > 500 and clamped > 50, (saturated, clamped)
    # each parameter's column was tested where it is not zero: a range of RANGES where
    # the parameter never acts (a clamp never reached) would test nothing
    idle = {k: c for k, c in mattered.items() if c < N_CASES // 50}
    assert not idle, (f"parameters that changed no row in at least 2 % of the {n} cases "
                      f"(widen their RANGES so they act): {idle}")
    print(f"parameters acting: {mattered}")
    print(f"{n} cases ({saturated} saturated, {clamped} with clamped references, {skipped} "
          f"redrawn at a kink): worst per-row relative error {worst:.2e}")


def test_fmi3_directional_and_adjoint_agree_with_fmi2(native_fmu, rng):
    params = _random_params(rng)
    with FMULinearizer(native_fmu("SteeringController", 2), parameters=params,
                       outputs=OUTPUTS) as l2, \
            FMULinearizer(native_fmu("SteeringController", 3), parameters=params,
                          outputs=OUTPUTS) as l3:
        unknowns = [l3.vars[n].valueReference for n in ROWS]
        knowns = [l3.vars[n].valueReference for n in KNOWNS]
        for _ in range(50):
            x, u, _ = _random_point(rng, params)
            j2, j3 = _jacobian(l2, x, u), _jacobian(l3, x, u)
            assert np.array_equal(j2, j3)
            for i in range(len(ROWS)):  # seed e_i over the unknowns: row i over the knowns
                seed = [0.0] * len(ROWS)
                seed[i] = 1.0
                row = l3.f.getAdjointDerivative(unknowns, knowns, seed, len(knowns))
                np.testing.assert_allclose(row, j3[i], rtol=1e-15, atol=0.0)
            w = rng.normal(size=len(knowns))  # a combined seed is the matrix product
            got = l3.f.getDirectionalDerivative(unknowns, knowns, list(w), len(unknowns))
            np.testing.assert_allclose(got, j3 @ w, rtol=1e-12, atol=1e-12 * np.abs(j3).max())


def test_model_structure_is_the_derivatives_sparsity(native_fmu, rng):
    """Every listed dependency is non-zero somewhere, every unlisted one zero everywhere
    (states and inputs), but for the integrators' dependencies through the saturation
    switch: their partial derivatives are zero (the switch jumps)."""
    from .helpers import model_structure

    path = native_fmu("SteeringController", 2)
    root, declared = model_structure(path)
    assert declared == {k: set(v) for k, v in controller_dependencies().items()}
    for tag in ("ModelExchange", "CoSimulation"):
        assert root.find(tag).get("providesDirectionalDerivative") == "true"
    root3 = ET.fromstring(zipfile.ZipFile(native_fmu("SteeringController", 3))
                          .read("modelDescription.xml"))
    for tag in ("ModelExchange", "CoSimulation"):
        el = root3.find(tag)
        assert el.get("providesDirectionalDerivatives") == "true"
        assert el.get("providesAdjointDerivatives") == "true"
    nonzero: dict[str, set] = {r: set() for r in ROWS}
    params = {n: START[n] for n in PARAMS}
    with FMULinearizer(path, parameters=params, outputs=OUTPUTS) as lin:
        for _ in range(300):
            x, u, _ = _random_point(rng, params)
            j = _jacobian(lin, x, u)
            for i, r in enumerate(ROWS):
                nonzero[r].update(k for k, v in zip(KNOWNS[:15], j[i, :15]) if v != 0.0)
    switch = set(controller_dependencies()["tau_steer"]) - {"phi", "phi_f", "v_f"}
    for unknown, deps in declared.items():
        if unknown == "der(z_phi)":
            assert nonzero[unknown] == {"phi", "phi_f", "v_f"} and switch <= deps
        elif unknown == "der(z_v)":
            assert nonzero[unknown] == {"speed", "v_f"} and switch <= deps
        else:
            assert nonzero[unknown] == deps, (unknown, nonzero[unknown], deps)


@pytest.mark.parametrize("version", [2, 3])
def test_bad_calls_are_answered(native_fmu, version):
    from .helpers import ERROR, Native

    path = native_fmu("SteeringController", version)
    with Native(path, "ModelExchange") as me:
        dd = "getDirectionalDerivative"

        def args(known, unk=("tau_steer",)):
            vrs = [me.vr[n] for n in unk]
            return (vrs, [me.vr[known]], [1.0]) if version == 2 else (
                vrs, [me.vr[known]], [1.0], len(vrs))

        st, _ = me.call(dd, *args("phi"))
        assert st == ERROR and "not before initialization mode" in me.messages[-1][2]
        me.initialize()
        st, col = me.call(dd, *args("phi"))
        assert st != ERROR and math.isfinite(col[0])
        st, _ = me.call(dd, *args("r"))
        assert st == ERROR and "wheel parameter r" in me.messages[-1][2]
        st, _ = me.call(dd, *args("phi", ("phi",)))
        assert st == ERROR and "not an unknown" in me.messages[-1][2]
        with pytest.raises(FMICallException):
            if version == 2:
                me.f.getDirectionalDerivative([me.vr["tau_steer"]], [9999], [1.0])
            else:
                me.f.getDirectionalDerivative([me.vr["tau_steer"]], [9999], [1.0], 1)


def _initial(z0):
    """The initial unknowns (ROWS, then the law's states) from the Python law reset at
    the references, for the inputs and parameters z0 (KNOWNS without the states)."""
    s = dict(zip(KNOWNS[8:], z0))
    phi_r, v_r = SteeringLaw(SCHEDULE, 1.0, 1.0).references(s["phi_ref"], s["speed_ref"])
    x = [phi_r, 0.0, 0.0, v_r, 0.0, 0.0, 0.0, 0.0]
    return x, [*x, *z0]


def test_initialization_mode(native_fmu, rng):
    """In Initialization Mode the law's states are initial unknowns (the law reset at the
    references): the derivatives of every initial unknown with respect to the inputs and
    the parameters, against nine-point central differences of the Python law reset so;
    the states are not knowns there."""
    from fmpy import instantiate_fmu

    from torus_fmu.cosim.fmi_driver import extracted

    unzip, md = extracted(native_fmu("SteeringController", 2))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    f = instantiate_fmu(unzip, md, fmi_type="ModelExchange")
    unknowns = [vr[n] for n in (*ROWS, *STATES)]
    knowns = [vr[n] for n in KNOWNS[8:]]
    try:
        f.setupExperiment(startTime=0.0)
        f.enterInitializationMode()
        worst, n = 0.0, 0
        while n < 100:
            params = _random_params(rng)
            _, u, _ = _random_point(rng, params)
            z0 = [*u, *(params[k] for k in PARAMS)]
            x, z = _initial(z0)
            fd = _differences(z0, lambda zz0: np.concatenate([_reference(_initial(zz0)[1]),
                                                              _initial(zz0)[0]]),
                              lambda zz0: _branches(_initial(zz0)[1]))
            if fd is None:
                continue  # a kink in a stencil: redrawn
            f.setReal(knowns, z0)
            jc = np.array([f.getDirectionalDerivative(unknowns, [k], [1.0]) for k in knowns]).T
            value = np.abs(np.concatenate([_reference(z), x]))
            scale = np.maximum(np.abs(fd).max(axis=1), value)
            err = np.abs(jc - fd).max(axis=1) / np.where(scale > 0, scale, 1.0)
            worst = max(worst, float(err.max()))
            assert err.max() <= TOL, (z0, [*ROWS, *STATES][int(err.argmax())], err.max())
            n += 1
        with pytest.raises(FMICallException):  # the states are not knowns here
            f.getDirectionalDerivative(unknowns, [vr["phi_f"]], [1.0])
        print(f"{n} cases in Initialization Mode: worst per-row relative error {worst:.2e}")
    finally:
        f.freeInstance()


@pytest.mark.parametrize("version", [2, 3])
def test_co_simulation_gives_the_same_derivatives(native_fmu, rng, version):
    """A Co-Simulation instance after steps: the derivatives of its outputs (what a
    master needs, d outputs / d inputs) and of the rest at its law's state are those of
    Model Exchange at that state, bit for bit."""
    from fmpy import instantiate_fmu

    from torus_fmu.cosim.fmi_driver import extracted

    path = native_fmu("SteeringController", version)
    unzip, md = extracted(path)
    vr = {v.name: v.valueReference for v in md.modelVariables}
    cs = instantiate_fmu(unzip, md, fmi_type="CoSimulation")
    get, put = (cs.getReal, cs.setReal) if version == 2 else (cs.getFloat64, cs.setFloat64)
    unknowns = [vr[n] for n in ROWS]

    def column(f, known):
        if version == 2:
            return f.getDirectionalDerivative(unknowns, [vr[known]], [1.0])
        return f.getDirectionalDerivative(unknowns, [vr[known]], [1.0], len(unknowns))

    params = _random_params(rng)
    try:
        put([vr[n] for n in PARAMS], [params[n] for n in PARAMS])
        if version == 2:
            cs.setupExperiment(startTime=0.0)
            cs.enterInitializationMode()
        else:
            cs.enterInitializationMode(startTime=0.0)
        cs.exitInitializationMode()
        with FMULinearizer(path, parameters=params, outputs=OUTPUTS) as me:
            t = 0.0
            for _ in range(20):
                _, u, _ = _random_point(rng, params)
                put([vr[n] for n in INPUTS], u)
                if version == 2:
                    cs.doStep(t, 0.01)
                else:
                    cs.doStep(t, 0.01, True)
                t += 0.01
                x = get([vr[n] for n in STATES])
                me.evaluate(np.array(x), np.array(u))
                for known in KNOWNS:
                    assert list(column(cs, known)) == list(column(me.f, known)), known
    finally:
        cs.terminate()
        cs.freeInstance()
