"""What a plan needs of a model, and the Model Exchange FMU as that model (CasADi DaeBuilder).

:class:`PlanModel` holds two :class:`casadi.Function` of the full state ``x`` (the eight
states in :data:`torus_fmu.core.dynamics.STATE_NAMES` order: roll, pitch, heading,
position, the three rates) and the inputs ``u = (tau_drive, tau_steer)``: ``ode(x, u)``,
the derivatives, and ``forces(x, u)``, the contact force ``(F_long, F_lat, F_normal)`` the
path constraints read, and the wheel's parameters.

:func:`fmu_model` builds it from a Model Exchange FMU (FMI 2.0 or 3.0) with
``casadi.DaeBuilder``: CasADi evaluates the FMU's derivatives and outputs through the FMU
(``fmi2SetReal`` / ``fmi3SetFloat64`` of the states, then the getters) and takes their first
derivatives from the FMU's directional derivatives (exact for the native RollingTorus);
the FMU gives no second derivatives, so a plan through it uses a limited-memory Hessian.
"""

from __future__ import annotations

import os
import shutil
import tempfile
import zipfile
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from torus_fmu.core import profiles
from torus_fmu.core.defaults import MU_ROAD, PAPER_WHEEL, PHI_MAX
from torus_fmu.core.dynamics import STATE_NAMES, TorusModel, TorusParameters

__all__ = ["FORCES", "INPUTS", "WHEEL_DEFAULTS", "PlanModel", "core_model", "fmu_model",
           "wheel_parameters"]

#: the inputs of a plan, in the order of ``u``
INPUTS = ("tau_drive", "tau_steer")
#: the outputs the path constraints read, in the order of ``forces``
FORCES = ("F_long", "F_lat", "F_normal")


#: the parameters a plan reads from its model (the FMU's names), with their defaults
WHEEL_DEFAULTS = {**PAPER_WHEEL, "k2": 0.0, "k4": 0.0, "phi_max": PHI_MAX, "mu_road": MU_ROAD}


def wheel_parameters(values: Mapping[str, float] | None = None) -> dict[str, float]:
    """The wheel's parameters: :data:`WHEEL_DEFAULTS` overridden by ``values``."""
    out = dict(WHEEL_DEFAULTS)
    out.update({k: float(v) for k, v in (values or {}).items() if k in WHEEL_DEFAULTS})
    return out


def core_model(parameters: Mapping[str, float]) -> TorusModel:
    """The core's :class:`TorusModel` of these parameters (plain floats)."""
    p = wheel_parameters(parameters)
    profile = profiles.profile_from_parameters(p["r"], p["rho"], p["k2"], p["k4"])
    return TorusModel(TorusParameters(m=p["m"], Ix=p["Ix"], Iy=p["Iy"], g=p["g"],
                                      castor_angle=p["castor_angle"], profile=profile),
                      phi_max=p["phi_max"])


@dataclass
class PlanModel:
    """A model a plan is solved on (see the module docstring)."""

    name: str
    source: str
    ode: Any
    forces: Any
    parameters: dict[str, float]
    #: the physics core with the same parameters (plain floats: steady turns, checks)
    core: TorusModel
    #: the unit of each variable by name (the FMU's, or the RollingTorus interface table's)
    units: dict[str, str] = field(default_factory=dict)
    #: which Hessians the model can give: "exact" (symbolic) or only first derivatives
    second_derivatives: bool = True
    #: keeps what the CasADi functions need alive (the DaeBuilder, the unzipped FMU)
    keep: list = field(default_factory=list, repr=False)

    @property
    def states(self) -> tuple[str, ...]:
        return STATE_NAMES

    @property
    def inputs(self) -> tuple[str, ...]:
        return INPUTS


class _Unzipped:
    """An FMU unzipped into a temporary folder, removed with this object."""

    def __init__(self, fmu: Path):
        self.path = Path(tempfile.mkdtemp(prefix="torus_plan_"))
        with zipfile.ZipFile(fmu) as z:
            z.extractall(self.path)

    def __del__(self) -> None:
        shutil.rmtree(self.path, ignore_errors=True)


def _parameter_values(md: Any) -> dict[str, float]:
    out = {}
    for v in md.modelVariables:
        if v.causality == "parameter" and v.start is not None and v.type in ("Real", "Float64"):
            out[v.name] = float(v.start)
    return out


def _probe(fmu: Path, version: str, ode: Any, forces: Any, p: dict[str, float]) -> None:
    """Evaluate the FMU once through CasADi (upright rolling), its Jacobian too: a FMU that
    refuses the values CasADi sets fails here in one line, not inside IPOPT."""
    import casadi as ca

    x = [0.0] * len(STATE_NAMES)
    x[STATE_NAMES.index("theta_dot")] = -1.0
    setter = "fmi2SetReal" if version.startswith("2") else "fmi3SetFloat64"
    try:
        ode(x, [0.0, 0.0])
        forces(x, [0.0, 0.0])
        xs, us = ca.MX.sym("x", len(STATE_NAMES)), ca.MX.sym("u", len(INPUTS))
        ca.Function("probe_jacobian", [xs, us], [ca.jacobian(ode(xs, us), ca.vertcat(xs, us))])(
            x, [0.0, 0.0])
    except RuntimeError as exc:
        last = str(exc).strip().splitlines()[-1] if str(exc).strip() else type(exc).__name__
        raise ValueError(
            f"{fmu}: CasADi cannot evaluate it ({last}); CasADi sets the continuous states "
            f"with {setter} after initialization, so a plan needs a Model Exchange FMU that "
            "accepts them (as FMI 3.0.2 allows in Continuous-Time and Event Mode; the FMU's "
            "log says what it refused)") from exc


def fmu_model(fmu: str | os.PathLike, parameters: dict[str, float] | None = None) -> PlanModel:
    """The Model Exchange FMU ``fmu`` as a :class:`PlanModel` through ``casadi.DaeBuilder``.

    ``parameters`` override the FMU's start values (set before initialization). Raises
    ``ValueError`` (one line) when the FMU is not a Model Exchange FMU of the rolling torus
    (states and inputs by the names of :data:`STATE_NAMES` and :data:`INPUTS`, outputs
    :data:`FORCES`) or CasADi cannot load it.
    """
    import casadi as ca
    from fmpy import read_model_description

    fmu = Path(fmu)
    if not fmu.is_file():
        raise ValueError(f"{fmu} does not exist")
    md = read_model_description(str(fmu))
    if md.modelExchange is None:
        raise ValueError(f"{fmu} is not a Model Exchange FMU: a plan evaluates the FMU's "
                         "derivatives (give one with <ModelExchange>)")
    names = {v.name for v in md.modelVariables}
    missing = [n for n in (*STATE_NAMES, *INPUTS, *FORCES) if n not in names]
    if missing:
        raise ValueError(f"{fmu}: no variable {', '.join(missing)}: a plan needs the rolling "
                         "torus's states, torques and contact force")
    values = _parameter_values(md)
    values.update(parameters or {})
    unzipped = _Unzipped(fmu)
    try:
        dae = ca.DaeBuilder(md.modelName, str(unzipped.path))
        for name, value in (parameters or {}).items():
            dae.set(name, value)
        x_names = list(dae.x())
        u_names = list(dae.u())
        if sorted(x_names) != sorted(STATE_NAMES) or sorted(u_names) != sorted(INPUTS):
            raise ValueError(f"{fmu}: CasADi reads the states {x_names} and inputs {u_names}; "
                             f"a plan needs {list(STATE_NAMES)} and {list(INPUTS)}")
        f = dae.create("fmu_ode", ["x", "u"], ["ode"])
        # the outputs CasADi evaluates: the contact force only (not the Boolean no_slip,
        # which CasADi would read as a Real)
        missing = [n for n in FORCES if n not in list(dae.y())]
        if missing:
            raise ValueError(f"{fmu}: CasADi reads no output {', '.join(missing)} (its "
                             f"outputs: {', '.join(dae.y())})")
        dae.set_y(list(FORCES))
        g = dae.create("fmu_forces", ["x", "u"], ["y"])
    except RuntimeError as exc:
        raise ValueError(f"{fmu}: CasADi cannot load it: {str(exc).splitlines()[-1]}") from exc
    y_names = list(dae.y())
    x = ca.MX.sym("x", len(STATE_NAMES))
    u = ca.MX.sym("u", len(INPUTS))
    # the FMU's order -> the plan's order
    xf = ca.vertcat(*[x[STATE_NAMES.index(n)] for n in x_names])
    uf = ca.vertcat(*[u[INPUTS.index(n)] for n in u_names])
    ode_f = f(xf, uf)
    ode = ca.vertcat(*[ode_f[x_names.index(n)] for n in STATE_NAMES])
    y = g(xf, uf)
    forces = ca.vertcat(*[y[y_names.index(n)] for n in FORCES])
    p = wheel_parameters(values)
    ode_fn = ca.Function("ode", [x, u], [ode], ["x", "u"], ["ode"])
    forces_fn = ca.Function("forces", [x, u], [forces], ["x", "u"], ["forces"])
    _probe(fmu, md.fmiVersion, ode_fn, forces_fn, p)
    from torus_fmu.cosim.results import fmu_units

    return PlanModel(
        name=md.modelName, source=f"{fmu} (FMI {md.fmiVersion} Model Exchange, CasADi "
        f"{ca.__version__} DaeBuilder)",
        ode=ode_fn, forces=forces_fn, parameters=p, core=core_model(p),
        units=fmu_units(md), second_derivatives=False,
        keep=[dae, f, g, unzipped])
