"""The native RollingTorus's directional derivatives against the Python core.

The C derivatives are generated from the Python core by sympy (torus_fmu.native.
derivatives); here they are checked against an independent reference: the complex-step
derivatives (exact to round-off) of the Python right-hand side and outputs, over 10^4
random cases -- states, torques, castor angles and contact profiles (standard tori, thin
disks, polynomial curvature profiles) -- through fmpy, in
Initialization Mode (where the states are the ``<state>_start`` parameters and every
parameter may be set), at 1e-8 relative (per row, to the row's largest entry). Also:
FMI 3.0's directional and adjoint derivatives agree with FMI 2.0's; the model
description's ModelStructure lists exactly the derivatives' non-zeros; the capability
flags; bad calls are answered with an error status and a message.

The rows are every Real output of the built model description that the Var table
declares differentiable (``Var.differentiable``; the others are refused) and the
derivatives -- read from the FMU, not from the generator's own list -- and the complex
step runs the core on the ``math`` of :mod:`torus_fmu.core.formula_functions` (the
functions a core formula may use, the same names the sympy trace provides).
"""

from __future__ import annotations

import cmath
import math
import xml.etree.ElementTree as ET
import zipfile
from unittest import mock

import numpy as np
import pytest
from fmpy import instantiate_fmu
from fmpy.fmi1 import FMICallException

from torus_fmu.core import dynamics, profiles
from torus_fmu.core.dynamics import TorusModel, TorusParameters
from torus_fmu.core.formula_functions import namespace
from torus_fmu.core.profiles import ProfileError, profile_from_parameters
from torus_fmu.cosim.fmi_driver import extracted
from torus_fmu.fmu.rolling_torus import STATE_OUTPUTS, RollingTorus

KNOWNS = (*STATE_OUTPUTS, "tau_drive", "tau_steer")
N_CASES = 10_000
N_GROUPS = 50  # (profile, castor angle) pairs; N_CASES / N_GROUPS states and torques each


def _random_group(rng):
    """(parameters of the FMU, TorusModel) of a random valid wheel."""
    while True:
        kind = rng.integers(3)
        r = float(rng.uniform(0.05, 0.5))
        rho = 0.0 if kind == 1 and rng.random() < 0.5 else float(rng.uniform(0.0, 0.25))
        k2, k4 = (0.0, 0.0) if kind < 2 else (float(rng.uniform(-0.3, 0.6)),
                                              float(rng.uniform(-0.1, 0.2)))
        p = dict(r=r, rho=rho, k2=k2, k4=k4, m=float(rng.uniform(1.0, 30.0)),
                 Ix=float(rng.uniform(0.05, 1.0)), Iy=float(rng.uniform(0.05, 1.5)),
                 g=float(rng.uniform(1.0, 20.0)),
                 castor_angle=float(rng.uniform(-1.2, 1.2)))
        try:
            prof = profile_from_parameters(r, rho, k2, k4)
            model = TorusModel(TorusParameters(p["m"], p["Ix"], p["Iy"], p["g"],
                                               p["castor_angle"], prof), phi_max=1.3)
        except ProfileError:
            continue
        return p, model


class _Cx(complex):
    """A complex number that compares (and negates) by its real part: the profile's
    table look-up (``phi < 0``, bisection) then works on a complex-step argument."""

    def __lt__(self, other):
        return self.real < (other.real if isinstance(other, complex) else other)

    def __gt__(self, other):
        return self.real > (other.real if isinstance(other, complex) else other)

    def __neg__(self):
        return _Cx(-complex(self))


_CMATH = namespace("the complex-step reference of tests/native/test_derivatives.py",
                   sin=cmath.sin, cos=cmath.cos, inf=math.inf, pi=math.pi,
                   hypot=lambda a, b: cmath.sqrt(a * a + b * b))
_DIFFERENTIABLE = {v.name for v in RollingTorus.VARIABLES if v.differentiable}


def _rows(md):
    """The unknowns with derivatives, from a built model description: der(state) of each
    state, then the Real outputs the table declares differentiable but the states."""
    ders = [d.variable.name for d in md.derivatives]
    outs = [v.name for v in md.modelVariables if v.causality == "output"
            and v.type in ("Real", "Float64") and v.name in _DIFFERENTIABLE
            and v.name not in STATE_OUTPUTS]
    return tuple(ders + outs)


_DIFFERENTIABLE_PARAMETERS = tuple(v.name for v in RollingTorus.VARIABLES
                                   if v.causality == "parameter" and v.differentiable)
_H = 1e-30  # complex step: no subtractive cancellation, so any small step is exact


def _reference(model, z, rows):
    """d(rows)/d(state, inputs) of the Python core by the complex step
    ``Im f(z + i h e_j) / h`` (exact to round-off; the core's own code on complex
    numbers: its ``math`` is the complex one of the allowed functions for the call)."""
    cols = []
    # (_mu's ``if fn > 0`` cannot compare a complex number: its smooth branch, as the
    # trace takes it; the complex hypot is the namespace's)
    with mock.patch.object(dynamics, "math", _CMATH), \
            mock.patch.object(profiles, "math", _CMATH), \
            mock.patch.object(dynamics, "_mu", lambda fl, ft, fn: _CMATH.hypot(fl, ft) / fn):
        rhs = model.make_rhs()
        for j in range(10):
            zz = [_Cx(v) for v in z]
            zz[j] = _Cx(z[j], _H)
            y = zz[:8]
            out = model.outputs(y, zz[8], zz[9])
            f = list(rhs(y, zz[8], zz[9])) + [out[n] for n in rows[8:]]
            cols.append([complex(v).imag / _H for v in f])
    return np.array(cols).T


class InitFMU:
    """A Model Exchange instance held in Initialization Mode: every parameter and the
    ``<state>_start`` values can be set, and the derivatives are taken there."""

    def __init__(self, path):
        unzip, md = extracted(path)
        self.version = 3 if md.fmiVersion.startswith("3") else 2
        self.vr = {v.name: v.valueReference for v in md.modelVariables}
        self.f = instantiate_fmu(unzip, md, fmi_type="ModelExchange")
        if self.version == 2:
            self.f.setupExperiment(startTime=0.0)
            self.f.enterInitializationMode()
        else:
            self.f.enterInitializationMode(startTime=0.0)
        self.rows = _rows(md)
        self.unknowns = [self.vr[n] for n in self.rows]
        self.knowns = [self.vr[n + "_start"] for n in STATE_OUTPUTS] + [
            self.vr["tau_drive"], self.vr["tau_steer"]]

    def set(self, values):
        vrs = [self.vr[n] for n in values]
        (self.f.setReal if self.version == 2 else self.f.setFloat64)(vrs, list(values.values()))

    def column(self, known, unknowns=None):
        unknowns = self.unknowns if unknowns is None else unknowns
        if self.version == 2:
            return np.array(self.f.getDirectionalDerivative(unknowns, [known], [1.0]))
        return np.array(self.f.getDirectionalDerivative(unknowns, [known], [1.0],
                                                        len(unknowns)))

    def jacobian(self):
        return np.array([self.column(k) for k in self.knowns]).T

    def close(self):
        self.f.freeInstance()  # (fmi2Terminate is not allowed in Initialization Mode)


def _random_point(rng):
    phi = float(rng.uniform(-1.2, 1.2))
    y = [phi, *rng.uniform(-10, 10, 4), *rng.uniform(-3, 3, 3)]
    return y + list(rng.uniform(-5, 5, 2))


def test_directional_derivatives_match_the_python_core(native_fmu):
    """10^4 random cases, FMI 2.0: the worst per-row relative error <= 1e-8."""
    rng = np.random.default_rng(24)
    fmu = InitFMU(native_fmu("RollingTorus", 2))
    rows = fmu.rows
    assert len(rows) > 8 and "energy" in rows, rows
    worst, n, kinds = 0.0, 0, set()
    try:
        for _ in range(N_GROUPS):
            params, model = _random_group(rng)
            fmu.set(params)
            kinds.add(type(model.params.profile).__name__ + (" rho=0" if params["rho"] == 0
                                                            else ""))
            done = 0
            while done < N_CASES // N_GROUPS:
                z = _random_point(rng)
                out = model.outputs(z[:8], z[8], z[9])
                if not out["F_normal"] > 0.05 * params["m"] * params["g"]:
                    continue  # mu_required = inf there (its derivative is set to 0)
                fmu.set({**{n + "_start": v for n, v in zip(STATE_OUTPUTS, z[:8])},
                         "tau_drive": z[8], "tau_steer": z[9]})
                jc, jp = fmu.jacobian(), _reference(model, z, rows)
                scale = np.abs(jp).max(axis=1)
                err = np.abs(jc - jp).max(axis=1) / np.where(scale > 0, scale, 1.0)
                worst = max(worst, float(err.max()))
                assert err.max() <= 1e-8, (params, z, rows[int(err.argmax())], err.max())
                done += 1
                n += 1
    finally:
        fmu.close()
    assert n == N_CASES
    assert {"StandardTorus", "StandardTorus rho=0", "PolynomialProfile"} <= kinds, kinds
    print(f"{n} cases: worst per-row relative error {worst:.2e}")


def test_fmi3_directional_and_adjoint_agree_with_fmi2(native_fmu):
    rng = np.random.default_rng(3)
    f2, f3 = InitFMU(native_fmu("RollingTorus", 2)), InitFMU(native_fmu("RollingTorus", 3))
    try:
        for _ in range(10):
            params, _ = _random_group(rng)
            for _ in range(20):
                z = _random_point(rng)
                values = {**params, **{n + "_start": v for n, v in zip(STATE_OUTPUTS, z[:8])},
                          "tau_drive": z[8], "tau_steer": z[9]}
                f2.set(values)
                f3.set(values)
                j2, j3 = f2.jacobian(), f3.jacobian()
                assert np.array_equal(j2, j3)
                # the adjoint: seed e_i over the unknowns gives row i over the knowns
                for i in (0, 5, 7, 12, 15):
                    seed = [0.0] * len(f3.unknowns)
                    seed[i] = 1.0
                    row = f3.f.getAdjointDerivative(f3.unknowns, f3.knowns, seed,
                                                    len(f3.knowns))
                    np.testing.assert_allclose(row, j3[i], rtol=1e-15, atol=0.0)
                # a combined seed is the matrix product
                w = rng.normal(size=len(f3.knowns))
                got = f3.f.getDirectionalDerivative(f3.unknowns, f3.knowns, list(w),
                                                    len(f3.unknowns))
                np.testing.assert_allclose(got, j3 @ w, rtol=1e-12,
                                           atol=1e-12 * np.abs(j3).max())
    finally:
        f2.close()
        f3.close()


def test_parameter_derivatives(native_fmu):
    """The differentiable parameters of the Var table (m, Ix, Iy, g, castor_angle, and r,
    rho of a standard torus), against central differences of the FMU's own derivatives
    and outputs (Initialization Mode); the other parameters but the initial state, the
    profile's k2, k4 and the Boolean give a zero column or are refused."""
    fmu = InitFMU(native_fmu("RollingTorus", 2))
    rng = np.random.default_rng(5)
    try:
        for _ in range(20):
            params, _ = _random_group(rng)
            params.update(k2=0.0, k4=0.0)
            z = _random_point(rng)
            base = {**params, **{n + "_start": v for n, v in zip(STATE_OUTPUTS, z[:8])},
                    "tau_drive": z[8], "tau_steer": z[9]}
            fmu.set(base)
            for name in _DIFFERENTIABLE_PARAMETERS:
                fmu.set(base)
                dd = fmu.column(fmu.vr[name])
                h = 1e-4 * max(abs(params[name]), 1e-2)
                vals = []
                for d in (h, -h, h / 2, -h / 2):
                    fmu.set({**base, name: params[name] + d})
                    vals.append(np.array(fmu.f.getReal(fmu.unknowns)))
                with np.errstate(invalid="ignore"):  # mu_required = inf - inf where F_n <= 0
                    fd = (4 * (vals[2] - vals[3]) / h - (vals[0] - vals[1]) / (2 * h)) / 3
                ok = np.isfinite(fd)
                scale = max(np.abs(fd[ok]).max(), 1e-300)
                assert np.abs(dd - fd)[ok].max() <= 1e-6 * scale, (name, dd, fd)
            fmu.set(base)
            # the parameters nothing Real depends on: a zero column
            assert not fmu.column(fmu.vr["mu_road"]).any()
    finally:
        fmu.close()


def test_model_structure_is_the_derivatives_sparsity(native_fmu):
    """Every listed dependency is non-zero somewhere, every unlisted one zero everywhere
    (after initialization: the knowns are the states and the inputs); fmpy's validation
    of the structure is clean."""
    from torus_fmu.cosim.linearization import FMULinearizer

    from .helpers import model_structure

    path = native_fmu("RollingTorus", 2)
    root, declared = model_structure(path)
    me = root.find("ModelExchange")
    assert me.get("providesDirectionalDerivative") == "true"
    assert root.find("CoSimulation").get("providesDirectionalDerivative") == "true"
    root3 = ET.fromstring(zipfile.ZipFile(native_fmu("RollingTorus", 3))
                          .read("modelDescription.xml"))
    for tag in ("ModelExchange", "CoSimulation"):
        el = root3.find(tag)
        assert el.get("providesDirectionalDerivatives") == "true"
        assert el.get("providesAdjointDerivatives") == "true"
    rng = np.random.default_rng(11)
    nonzero: dict[str, set] = {}
    # (a castor angle: at 0 the steer torque has no roll component, a numerical zero)
    with FMULinearizer(path, parameters={"castor_angle": 0.3}) as lin:
        assert lin.directional
        for _ in range(50):
            z = _random_point(rng)
            j = lin.linearize(z[:8], z[8:])
            rows = [f"der({s})" for s in lin.states] + list(lin.outputs)
            full = np.block([[j.A, j.B], [j.C, j.D]])
            for i, r in enumerate(rows):
                nonzero.setdefault(r, set()).update(
                    k for k, v in zip((*lin.states, *lin.inputs), full[i]) if v != 0.0)
    for unknown, deps in declared.items():
        if unknown == "no_slip":
            continue
        assert nonzero[unknown] == deps, (unknown, nonzero[unknown], deps)


def test_bad_calls_are_answered(native_fmu):
    fmu = InitFMU(native_fmu("RollingTorus", 2))
    try:
        with pytest.raises(FMICallException):  # not a known
            fmu.column(fmu.vr["no_slip"])
        with pytest.raises(FMICallException):  # not an unknown
            fmu.column(fmu.knowns[0], [fmu.vr["r"]])
        fmu.set({"k2": 0.1})
        with pytest.raises(FMICallException):  # r of a curvature profile: not provided
            fmu.column(fmu.vr["r"])
        fmu.set({"k2": 0.0})
        assert math.isfinite(fmu.column(fmu.vr["r"])[0])
    finally:
        fmu.close()


@pytest.mark.parametrize("version", [2, 3])
def test_co_simulation_and_misuse(native_fmu, version):
    """Co-Simulation provides the same derivatives (after a step too); calls out of place
    or with bad arguments get an error status and a message, never a crash."""
    from ctypes import POINTER, c_double, c_uint, c_void_p, cast

    from . import helpers
    from .helpers import ERROR, OK, Native

    path = native_fmu("RollingTorus", version)
    probe = InitFMU(path)
    unknowns = probe.unknowns
    probe.close()
    with Native(path) as cs, Native(path, "ModelExchange") as me:
        dd = "getDirectionalDerivative"

        def args(f, known, unk=unknowns):
            if f.version == 2:
                return (unk, [known], [1.0])
            return (unk, [known], [1.0], len(unk))

        st, _ = cs.call(dd, *args(cs, cs.vr["phi_dot"]))
        assert st == ERROR and "not before initialization mode" in cs.messages[-1][2]
        start = {"phi_start": 0.3, "theta_dot_start": -3.0, "psi_dot_start": 1.0}
        assert cs.initialize(**start) == OK and me.initialize(**start) == OK
        for known in ("phi", "phi_dot", "theta_dot", "psi_dot", "tau_steer"):
            a = cs.call(dd, *args(cs, cs.vr[known]))
            b = me.call(dd, *args(me, me.vr[known]))
            assert a[0] == b[0] == OK and list(a[1]) == list(b[1]), known
        st, _ = cs.call(dd, *args(cs, cs.vr["no_slip"]))
        assert st == ERROR and "not a known" in cs.messages[-1][2]
        st, _ = cs.call(dd, *args(cs, cs.vr["phi"], unknowns + [cs.vr["r"]]))
        assert st == ERROR and "not an unknown" in cs.messages[-1][2]
        # after a step: the derivatives at the new state (still exact: compare with ME)
        assert cs.call("doStep", 0.0, 0.1)[0] == OK
        y = cs.get("phi", "theta", "psi", "x", "y", "phi_dot", "theta_dot", "psi_dot")
        st, after = cs.call(dd, *args(cs, cs.vr["phi"]))
        if version == 2:
            me.call("enterContinuousTimeMode")
        else:
            me.call("updateDiscreteStates")
            me.call("enterContinuousTimeMode")
        assert me.call("setContinuousStates", (c_double * 8)(*y), 8)[0] == OK
        st2, ref = me.call(dd, *args(me, me.vr["phi"]))
        assert st == st2 == OK and list(after) == list(ref)
        # NULL arrays with non-zero lengths
        comp = cs.f.component

        def raw(name, *a):
            helpers._CURRENT[0] = cs.name  # (FMI 3.0 messages go to the current instance)
            try:
                return getattr(cs.f, name)(comp, *a)
            except FMICallException as exc:
                return exc.status

        null = cast(c_void_p(0), POINTER(c_uint))
        nulld = cast(c_void_p(0), POINTER(c_double))
        if version == 2:
            res = raw("fmi2GetDirectionalDerivative", null, 3, null, 1, nulld, nulld)
        else:
            res = raw("fmi3GetDirectionalDerivative", null, 3, null, 1, nulld, 1, nulld, 3)
        assert res == ERROR and "NULL" in cs.messages[-1][2]
        if version == 3:  # the seed's and the sensitivity's lengths are checked
            vr = (c_uint * 1)(cs.vr["der(phi)"])
            kn = (c_uint * 1)(cs.vr["phi_dot"])
            seed, sens = (c_double * 1)(1.0), (c_double * 2)()
            assert raw("fmi3GetDirectionalDerivative", vr, 1, kn, 1, seed, 1, sens, 2) == ERROR
            assert "nSensitivity" in cs.messages[-1][2]
            assert raw("fmi3GetAdjointDerivative", vr, 1, kn, 1, seed, 1, sens, 1) == OK
            assert sens[0] == 1.0  # der(phi) = phi_dot
