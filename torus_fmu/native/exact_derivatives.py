"""The native RollingTorus's exact Jacobian, generated from the Python core by sympy.

The directional derivatives of the native FMU (``fmi2GetDirectionalDerivative``,
``fmi3GetDirectionalDerivative``, ``fmi3GetAdjointDerivative``) are exact to round-off:
this module *traces* the physics core itself -- :meth:`TorusModel.make_rhs` (the
reduced dynamics (6) and the kinematics (7)) and :meth:`TorusModel.outputs` (height,
speed, contact point, contact force, energy, power) -- with sympy symbols in place of
the floats, differentiates the expressions symbolically and writes them as C
(common subexpressions shared), at build time. No formula of the paper is written a
second time: a change to ``dynamics.py`` changes the generated derivatives.

How the trace works: ``dynamics`` calls :mod:`math` at call time, so for the trace its
``math`` is a namespace whose ``sin``/``cos``/``hypot`` are sympy's, the parameters are
symbols, and the profile's ``geometry(phi)`` returns the symbols ``RHO, C2, C3`` (the
profile is a table in C: its derivatives ``(rho', c2', c3')`` are taken in
``jacobian.c`` from the same cubic Hermite pieces the C model evaluates). The generated
function gives the partial derivatives with respect to every argument, the geometry
values included; ``jacobian.c`` applies the chain rule for the roll angle
(``d/dphi = del/del phi + rho' del/del RHO + c2' del/del C2 + c3' del/del C3``) and for
the profile parameters. ``mu_required = |(F_long, F_lat)| / F_normal`` is the one output
not traced (its ``if`` and ``hypot``): ``jacobian.c`` differentiates it from the traced
force rows.

:func:`sparsity` gives which states and inputs each derivative and output depends on
(the structural non-zeros of the same expressions): the model description's
``ModelStructure`` lists exactly those; :func:`parameter_sparsity` which parameters, for
its ``InitialUnknowns`` (where the parameters are knowns too).
"""

from __future__ import annotations

import functools
import hashlib
import json
import types
from importlib import metadata
from pathlib import Path
from unittest import mock

__all__ = ["ARGUMENTS", "ROWS", "generated_sources", "jacobian_c", "parameter_sparsity",
           "sparsity"]

#: the arguments of the generated function, in the order of its ``a[]`` array: the full
#: state, the inputs, the inertial parameters, then the geometry values at phi
ARGUMENTS = ("phi", "theta", "psi", "x", "y", "phi_dot", "theta_dot", "psi_dot",
             "tau_drive", "tau_steer", "m", "Ix", "Iy", "g", "castor_angle",
             "RHO", "C2", "C3")
#: the rows of the Jacobian: der(state) for the 8 states, then the derived outputs
#: (torus_fmu.fmu.rolling_torus.DERIVED_OUTPUTS order; mu_required's row is jacobian.c's)
ROWS = ("der(phi)", "der(theta)", "der(psi)", "der(x)", "der(y)", "der(phi_dot)",
        "der(theta_dot)", "der(psi_dot)", "z", "speed", "x_contact", "y_contact",
        "F_long", "F_lat", "F_normal", "mu_required", "energy", "power")
_UNTRACED = ("mu_required",)


@functools.cache
def _jacobian():
    """(rows x arguments) sympy matrix of the partial derivatives, and the symbols."""
    import sympy as sp

    from torus_fmu.core import dynamics
    from torus_fmu.core.dynamics import TorusModel

    sym = {n: sp.Symbol(n, real=True) for n in ARGUMENTS}
    traced_math = types.SimpleNamespace(sin=sp.sin, cos=sp.cos, inf=sp.oo, pi=sp.pi,
                                        hypot=lambda a, b: sp.sqrt(a * a + b * b))
    geometry = types.SimpleNamespace(
        geometry=lambda phi: (sym["RHO"], sym["C2"], sym["C3"]))
    model = object.__new__(TorusModel)  # the core's own methods on symbolic parameters
    model.params = types.SimpleNamespace(m=sym["m"], Ix=sym["Ix"], Iy=sym["Iy"],
                                         g=sym["g"], castor_angle=sym["castor_angle"],
                                         profile=geometry)
    model._sst = sp.sin(sym["castor_angle"])
    model._cst = sp.cos(sym["castor_angle"])
    y = [sym[n] for n in ARGUMENTS[:8]]
    tau = (sym["tau_drive"], sym["tau_steer"])
    with mock.patch.object(dynamics, "math", traced_math), \
            mock.patch.object(dynamics, "_mu", lambda fl, ft, fn: sp.Integer(0)):
        model.accelerations = TorusModel._make_accelerations(model)
        f = TorusModel.make_rhs(model)(y, *tau)
        out = TorusModel.outputs(model, y, *tau)
    exprs = list(f) + [out[n] for n in ROWS[8:]]
    args = [sym[n] for n in ARGUMENTS]
    jac = sp.Matrix(exprs).jacobian(args)
    return jac, sym


def _sparsity() -> dict[str, tuple[str, ...]]:
    """Which states and inputs each row of :data:`ROWS` depends on (structurally): the
    roll angle through ``sin phi``, ``cos phi`` or the profile's geometry values."""
    jac, _ = _jacobian()
    geometry = {ARGUMENTS.index(n) for n in ("RHO", "C2", "C3")}
    out = {}
    for i, row in enumerate(ROWS):
        nz = {j for j in range(len(ARGUMENTS)) if jac[i, j] != 0}
        if row == "mu_required":  # jacobian.c: from the three force rows
            for k in ("F_long", "F_lat", "F_normal"):
                r = ROWS.index(k)
                nz |= {j for j in range(len(ARGUMENTS)) if jac[r, j] != 0}
        if nz & geometry:
            nz.add(0)
        out[row] = tuple(ARGUMENTS[j] for j in sorted(nz) if j < 10)
    return out


def _parameter_sparsity() -> dict[str, tuple[str, ...]]:
    """Which parameters each row of :data:`ROWS` depends on (structurally): the inertial
    arguments by name, and the profile's parameters (those of
    :func:`torus_fmu.core.profiles.profile_from_parameters`) where a geometry value enters."""
    import inspect

    from torus_fmu.core.profiles import profile_from_parameters

    jac, _ = _jacobian()
    profile = tuple(inspect.signature(profile_from_parameters).parameters)
    inertial = range(ARGUMENTS.index("tau_steer") + 1, ARGUMENTS.index("RHO"))
    geometry = {ARGUMENTS.index(n) for n in ("RHO", "C2", "C3")}
    out = {}
    for i, row in enumerate(ROWS):
        rows = [i]
        if row == "mu_required":  # jacobian.c: from the three force rows
            rows = [ROWS.index(k) for k in ("F_long", "F_lat", "F_normal")]
        nz = {j for r in rows for j in range(len(ARGUMENTS)) if jac[r, j] != 0}
        names = [ARGUMENTS[j] for j in inertial if j in nz]
        out[row] = tuple(names) + (profile if nz & geometry else ())
    return out


def _jacobian_c() -> str:
    """``torus_jacobian.h``: ``torus_jacobian_generated(a, J)``, the partial derivatives
    of :data:`ROWS` with respect to :data:`ARGUMENTS` (row-major ``J``, zeroed first)."""
    import sympy as sp

    jac, sym = _jacobian()
    # sin/cos of the angles are arguments of the C function (computed once there)
    trig = {}
    for name, (s_name, c_name) in {"phi": ("s", "c"), "psi": ("sp", "cp"),
                                   "castor_angle": ("sst", "cst")}.items():
        trig[sp.sin(sym[name])] = sp.Symbol(s_name, real=True)
        trig[sp.cos(sym[name])] = sp.Symbol(c_name, real=True)
    entries = []
    for i in range(jac.rows):
        if ROWS[i] in _UNTRACED:
            continue
        for j in range(jac.cols):
            e = jac[i, j]
            if e != 0:
                entries.append((i, j, e.xreplace(trig)))
    subs, reduced = sp.cse([e for _, _, e in entries])
    nr, nc = len(ROWS), len(ARGUMENTS)
    lines = ["/* GENERATED by torus_fmu.native.exact_derivatives from torus_fmu.core.dynamics "
             "(sympy): do not edit */",
             "#ifndef TORUS_JACOBIAN_H", "#define TORUS_JACOBIAN_H", "",
             f"#define JAC_ROWS {nr}", f"#define JAC_ARGS {nc}", ""]
    lines += [f"#define JAC_ROW_{_c(n)} {i}" for i, n in enumerate(ROWS)]
    lines += [f"#define JAC_ARG_{_c(n)} {j}" for j, n in enumerate(ARGUMENTS)]
    lines += ["",
              "/* a[]: the JAC_ARGS arguments (JAC_ARG_*); t[]: sin and cos of phi, psi and",
              " * the castor angle (s, c, sp, cp, sst, cst); J: JAC_ROWS x JAC_ARGS */",
              "static void torus_jacobian_generated(const double *a, const double *t, "
              "double *J) {"]
    used = set().union(*(e.free_symbols for _, e in subs),
                       *(e.free_symbols for e in reduced))
    used = {str(u) for u in used}
    for j, n in enumerate(ARGUMENTS):
        if _c(n) in used:
            lines.append(f"    const double {_c(n)} = a[{j}];")
    for k, n in enumerate(("s", "c", "sp", "cp", "sst", "cst")):
        if n in used:
            lines.append(f"    const double {n} = t[{k}];")
    lines.append(f"    for (int k = 0; k < {nr * nc}; k++) J[k] = 0.0;")
    for s, e in subs:
        lines.append(f"    const double {s} = {sp.ccode(e)};")
    for (i, j, _), e in zip(entries, reduced):
        lines.append(f"    J[{i * nc + j}] = {sp.ccode(e)};  /* {ROWS[i]} / {ARGUMENTS[j]} */")
    lines += ["}", "", "#endif", ""]
    return "\n".join(lines)


def _c(name: str) -> str:
    return name.replace("(", "_").replace(")", "")


@functools.cache
def _products() -> dict:
    """The generated header and the sparsity, cached on disk (with the native build's
    objects) by the content of ``dynamics.py``, of this module and sympy's version: the
    trace and the simplification take seconds, and change only with those."""
    from torus_fmu.core import dynamics

    from .cache import cached_object, store_object

    key = hashlib.sha256(Path(dynamics.__file__).read_bytes() + Path(__file__).read_bytes()
                         + metadata.version("sympy").encode()).hexdigest()
    key = "jacobian-" + key
    cached = cached_object(key)
    if cached is not None:
        try:
            return json.loads(cached)
        except ValueError:
            pass
    out = {"header": _jacobian_c(), "sparsity": _sparsity(),
           "parameters": _parameter_sparsity()}
    store_object(key, json.dumps(out).encode())
    return out


def jacobian_c() -> str:
    """``torus_jacobian.h``: ``torus_jacobian_generated(a, t, J)``, the partial derivatives
    of :data:`ROWS` with respect to :data:`ARGUMENTS` (row-major ``J``, zeroed first)."""
    return _products()["header"]


def sparsity() -> dict[str, tuple[str, ...]]:
    """Which states and inputs each row of :data:`ROWS` depends on (structurally)."""
    return {k: tuple(v) for k, v in _products()["sparsity"].items()}


def parameter_sparsity() -> dict[str, tuple[str, ...]]:
    """Which parameters each row of :data:`ROWS` depends on (structurally): the model
    description's ``InitialUnknowns`` list them beside the start values and inputs."""
    return {k: tuple(v) for k, v in _products()["parameters"].items()}


def generated_sources() -> dict[str, bytes]:
    """The RollingTorus FMU's generated C file, ``torus_jacobian.h``."""
    return {"torus_jacobian.h": jacobian_c().encode()}
