"""CasADi as a host of the Model Exchange FMUs, the way optimal-control users drive it.

``casadi.DaeBuilder`` loads the unzipped FMU; ``DaeBuilder.create("f", ["x", "u"],
["ode"])`` is an ``FmuFunction`` that sets the continuous states and the inputs through
``fmi2SetReal`` / ``fmi3SetFloat64`` after initialization and reads the derivatives; its
Jacobian (``jac:ode:x``, ``jac:ode:u``) comes from the FMU's directional derivatives.
:func:`check_me` evaluates both at random states and torques of the paper's wheel (the
FMU's default parameters) and measures them against the physics core: ``f`` against
:meth:`TorusModel.make_rhs` ((6) and (7)), the Jacobian against the core's own Jacobians
of (6) (:func:`torus_fmu.analysis.stability.jacobians`, Richardson differences) and
against central differences of CasADi's ``f`` over all 8 states and 2 inputs.
"""

from __future__ import annotations

import shutil
from dataclasses import dataclass
from pathlib import Path

import numpy as np

#: the 4-state system (6) inside the 8 states (rows and columns of the full Jacobian)
RATE_STATES = (0, 5, 6, 7)  # phi, phi_dot, theta_dot, psi_dot
N_POINTS = 20


def why_no_casadi() -> str | None:
    """None when casadi can be imported, else what to install."""
    try:
        import casadi  # noqa: F401
    except ImportError:
        return ("casadi is not installed: pip install 'torus_fmu[plan]' (casadi >= 3.8.2, "
                "its wheels carry IPOPT)")
    return None


@dataclass
class CasadiCheck:
    """What CasADi saw and how far it is from the core (each the worst over the points,
    relative to the largest entry of the reference at that point)."""

    states: list[str]
    inputs: list[str]
    f_error: float       # f(x, u) vs TorusModel.make_rhs
    jac_core: float      # the directional-derivative Jacobian vs the core's (6)
    jac_fd: float        # ... vs central differences of CasADi's f (8 x 10)
    n: int


def _points(rng: np.random.Generator, n: int) -> list[tuple[list[float], list[float]]]:
    out = []
    for _ in range(n):
        x = [float(rng.uniform(-1.0, 1.0)), *rng.uniform(-10, 10, 4), *rng.uniform(-3, 3, 3)]
        out.append(([float(v) for v in x], [float(v) for v in rng.uniform(-5, 5, 2)]))
    return out


def check_me(fmu: Path, work: Path, n: int = N_POINTS, seed: int = 33) -> CasadiCheck:
    """Load ``fmu`` (a native RollingTorus, FMI 2.0 or 3.0) with ``casadi.DaeBuilder`` and
    measure ``f`` and its Jacobian at ``n`` random points against the core."""
    import casadi as ca

    from torus_fmu import paper_wheel
    from torus_fmu.analysis.stability import jacobians

    target = work / f"casadi_{fmu.parent.name}_{fmu.stem}"
    if not target.exists():
        shutil.unpack_archive(str(fmu), target, "zip")
    dae = ca.DaeBuilder("torus", str(target))
    f = dae.create("f", ["x", "u"], ["ode"])
    jac = f.factory("J", ["x", "u"], ["jac:ode:x", "jac:ode:u"])
    model = paper_wheel()
    rhs = model.make_rhs()
    f_err = jac_core = jac_fd = 0.0
    for x, u in _points(np.random.default_rng(seed), n):
        got = np.array(f(x, u)).ravel()
        want = np.array(rhs(x, *u))
        f_err = max(f_err, float(np.abs(got - want).max() / np.abs(want).max()))
        jx, ju = jac(x, u)
        full = np.hstack([np.array(jx), np.array(ju)])  # 8 x 10
        a, b = jacobians(model, tuple(x[i] for i in RATE_STATES), tuple(u))
        ref = np.hstack([a, b])
        mine = full[np.ix_(RATE_STATES, [*RATE_STATES, 8, 9])]
        jac_core = max(jac_core, float(np.abs(mine - ref).max() / np.abs(ref).max()))
        z = np.array(x + u)
        cols = []
        for j in range(10):
            h = 1e-6 * max(1.0, abs(z[j]))
            zp, zm = z.copy(), z.copy()
            zp[j] += h
            zm[j] -= h
            cols.append((np.array(f(zp[:8], zp[8:])).ravel()
                         - np.array(f(zm[:8], zm[8:])).ravel()) / (2 * h))
        fd = np.array(cols).T
        jac_fd = max(jac_fd, float(np.abs(full - fd).max() / np.abs(fd).max()))
    return CasadiCheck([str(s) for s in dae.x()], [str(s) for s in dae.u()], f_err,
                       jac_core, jac_fd, n)
