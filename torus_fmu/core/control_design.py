"""LQR design of the steering/drive controller from the physics core (standard library only).

The plant is the paper's reduced 4-state system (6) (Hauser & Saccon 2007),
``x = (phi, phi_dot, theta_dot, psi_dot)``, ``u = (tau_drive, tau_steer)``.

Operating points. A steady motion of (6) has ``phi_dot = 0``, constant rates and ``u = 0``;
its yaw rate solves the quadratic (10). For a roll reference ``phi_ref`` and a forward
speed reference ``v_ref`` the design picks the steady turn on the usual ("green", smaller
|psi_dot|) branch of (10) whose speed ``v = psi_dot c2 - theta_dot c4`` (7) equals
``v_ref`` (:func:`torus_fmu.core.steady.steady_turn_at_speed`; upright: straight running).

Linear model. :func:`torus_fmu.core.steady.jacobians` gives ``(A, B)`` of (6) at that point.
``A`` has two zero eigenvalues (the equilibria of (6) form a two-parameter family) and
``+-lambda``; on the green branch between about 118 and 152 deg/s at 18 deg ``lambda`` is
real: unstable. To make the roll angle and the speed exact in steady state despite
interpolation and model errors, the model is augmented with ``z_phi = int (phi - phi_ref)``
and ``z_v = int (v - v_ref)`` (``dv = C_v dx``, :func:`torus_fmu.core.steady.speed_gradient`)::

    A_a = [[A, 0], [e1^T, 0], [C_v, 0]],   B_a = [[B], [0], [0]]     (6 states, 2 inputs)

Gains. Continuous LQR on ``(A_a, B_a)`` (:func:`lqr_problem`) with Bryson-style weights
(:class:`DesignWeights`): ``Q = diag(1/e_max^2)`` on roll, roll rate, the two integrals,
plus ``C_v^T C_v / v_err_max^2`` for the speed error and a small weight on the yaw rate;
``R = diag(1/tau_max^2)``. (At run time the law measures the pitch rate error through
the speed: :class:`torus_fmu.core.control_law.SteeringLaw`.) The Riccati equation is
solved by :func:`care` (matrix sign
function); :func:`torus_fmu.analysis.controller_check.scipy_riccati` is its numpy/scipy
cross-check (PBH
test, scipy's solver, closed loop eigenvalues), pluggable as ``riccati=``. That one lives
in :mod:`torus_fmu.analysis.controller_check` because this module is carried by the
SteeringController FMU,
whose core must import only the standard library (the build checks every import).

Feedforward. Along a smooth reference path (the run-time law filters ``phi_ref`` and
``v_ref``) :func:`feedforward` gives, from the same linearization, the rate offsets that
produce the reference roll acceleration at constant speed (row 1 of (6)) and the torques
that move the rates along the path (rows 2-3 of (6)). Measured with the default filters:
without it the 0 -> 15 -> -15 deg roll steps at 0.54 m/s cost about 1.8 % of speed, with
it about 0.2 %.

Schedule. :func:`design_schedule` repeats this on a grid of ``(v_ref, phi_ref)`` and
returns a JSON-safe table (equilibria, gains, feedforward maps, per-speed roll limit) that
:class:`torus_fmu.core.control_law.GainSchedule` interpolates at run time. The packaged
schedule (:func:`default_schedule`: the paper's wheel on :func:`default_grids`) is the data
file ``torus_fmu/core/gain_schedule.json`` (``python -m torus_fmu.analysis.controller_check``
regenerates it);
for other wheel parameters the FMU runs :func:`design_schedule` at initialization.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import Any

from .control_law import SCHEDULE_FORMAT
from .defaults import (
    PHI_GRID_DEG,
    SPEED_GRID_POINTS,
    SPEED_GRID_RANGE,
    TAU_DRIVE_MAX,
    TAU_STEER_MAX,
)
from .dynamics import TorusModel, TorusParameters, paper_wheel
from .profiles import StandardTorus
from .steady import jacobians, slowest_turn, speed_gradient, steady_turn_at_speed

__all__ = ["DesignWeights", "Riccati", "care", "default_grids", "default_schedule",
           "design_for_wheel", "design_point", "design_schedule", "feedforward", "lqr_problem",
           "wheel_parameters"]


@dataclass(frozen=True)
class DesignWeights:
    """Bryson-rule LQR weights: the error size that costs as much as the torque limit.

    ``phi`` (rad), ``phi_dot`` (rad/s), ``psi_dot`` (rad/s, yaw rate error),
    ``speed`` (m/s), ``int_phi`` (rad s), ``int_speed`` (m); torque scales (N m).
    """

    phi: float = math.radians(2.0)
    phi_dot: float = math.radians(20.0)
    psi_dot: float = 5.0
    speed: float = 0.02
    int_phi: float = math.radians(2.0)
    int_speed: float = 0.05
    tau_drive: float = TAU_DRIVE_MAX
    tau_steer: float = TAU_STEER_MAX


def wheel_parameters(model: TorusModel) -> dict[str, float]:
    """The wheel parameters of a standard-torus model, as the FMU names them."""
    p = model.params
    r = getattr(p.profile, "r", None)
    rho = getattr(p.profile, "rho", None)
    if r is None or rho is None:
        raise ValueError("the controller FMU's parameters describe a standard torus only")
    return {"r": float(r), "rho": float(rho), "m": p.m, "Ix": p.Ix, "Iy": p.Iy, "g": p.g,
            "castor_angle": p.castor_angle}


def default_grids() -> tuple[list[float], list[float]]:
    """The grids of :mod:`torus_fmu.core.defaults`: roll -30..30 deg every 2 deg (31 values),
    speed 0.2..4 m/s (geometric, 17 values)."""
    lo, hi = SPEED_GRID_RANGE
    n = SPEED_GRID_POINTS - 1
    speed = [lo * (hi / lo) ** (k / n) for k in range(n)] + [hi]
    return [math.radians(d) for d in PHI_GRID_DEG], speed


Matrix = list[list[float]]


def _zeros(n: int, m: int) -> Matrix:
    return [[0.0] * m for _ in range(n)]


def _matmul(a: Matrix, b: Matrix) -> Matrix:
    bt = list(zip(*b))
    return [[sum(x * y for x, y in zip(row, col)) for col in bt] for row in a]


def _transpose(a: Matrix) -> Matrix:
    return [list(r) for r in zip(*a)]


def _inverse(a: Matrix) -> Matrix:
    """Gauss-Jordan inverse with partial pivoting; raises ValueError if singular."""
    n = len(a)
    m = [list(row) + [1.0 if i == j else 0.0 for j in range(n)] for i, row in enumerate(a)]
    for col in range(n):
        piv = max(range(col, n), key=lambda r: abs(m[r][col]))
        if m[piv][col] == 0.0 or not math.isfinite(m[piv][col]):
            raise ValueError("singular matrix")
        m[col], m[piv] = m[piv], m[col]
        p = m[col]
        inv_p = 1.0 / p[col]
        for k in range(2 * n):
            p[k] *= inv_p
        for r in range(n):
            if r != col:
                row = m[r]
                f = row[col]
                if f != 0.0:
                    for k in range(col, 2 * n):
                        row[k] -= f * p[k]
    return [row[n:] for row in m]


def _det_abs_log(a: Matrix) -> float:
    """log |det a| by LU with partial pivoting."""
    n = len(a)
    m = [list(r) for r in a]
    acc = 0.0
    for col in range(n):
        piv = max(range(col, n), key=lambda r: abs(m[r][col]))
        if m[piv][col] == 0.0:
            return -math.inf
        m[col], m[piv] = m[piv], m[col]
        p = m[col]
        acc += math.log(abs(p[col]))
        for r in range(col + 1, n):
            f = m[r][col] / p[col]
            if f != 0.0:
                row = m[r]
                for k in range(col, n):
                    row[k] -= f * p[k]
    return acc


def _solve2(a11: float, a12: float, a21: float, a22: float, b1: float,
            b2: float) -> tuple[float, float]:
    det = a11 * a22 - a12 * a21
    if det == 0.0 or not math.isfinite(det):
        raise ValueError("singular 2x2 system")
    return (a22 * b1 - a12 * b2) / det, (a11 * b2 - a21 * b1) / det


def care(A: Matrix, B: Matrix, Q: Matrix, R: Matrix, tol: float = 1e-13,
         max_iter: int = 100) -> Matrix:
    """Stabilizing solution X of ``A^T X + X A - X B R^-1 B^T X + Q = 0``.

    Matrix sign function of the Hamiltonian ``H = [[A, -G], [-Q, -A^T]]``,
    ``G = B R^-1 B^T``, by the scaled Newton iteration ``Z <- (Z / c + c Z^-1) / 2``,
    ``c = |det Z|^(1/2n)``; then ``[W12; W22 + I] X = -[W11 + I; W21]`` (least squares).
    Raises ValueError when it does not converge (e.g. not stabilizable).
    """
    n = len(A)
    G = _matmul(_matmul(B, _inverse(R)), _transpose(B))
    Z = [A[i] + [-g for g in G[i]] for i in range(n)]
    Z += [[-q for q in Q[i]] + [-A[j][i] for j in range(n)] for i in range(n)]
    N = 2 * n
    for _ in range(max_iter):
        Zi = _inverse(Z)
        c = math.exp(_det_abs_log(Z) / N)
        Zn = [[0.5 * (Z[i][j] / c + c * Zi[i][j]) for j in range(N)] for i in range(N)]
        diff = math.sqrt(sum((Zn[i][j] - Z[i][j]) ** 2 for i in range(N) for j in range(N)))
        norm = math.sqrt(sum(v * v for row in Zn for v in row))
        Z = Zn
        if diff <= tol * norm:
            break
    else:
        raise ValueError("CARE: the sign iteration did not converge")
    M = [Z[i][n:] for i in range(n)] + [[Z[n + i][n + j] + (1.0 if i == j else 0.0)
                                         for j in range(n)] for i in range(n)]
    Nm = [[-(Z[i][j] + (1.0 if i == j else 0.0)) for j in range(n)] for i in range(n)]
    Nm += [[-Z[n + i][j] for j in range(n)] for i in range(n)]
    Mt = _transpose(M)
    X = _matmul(_inverse(_matmul(Mt, M)), _matmul(Mt, Nm))
    X = [[0.5 * (X[i][j] + X[j][i]) for j in range(n)] for i in range(n)]
    if not all(math.isfinite(v) for row in X for v in row):
        raise ValueError("CARE: non-finite solution")
    return X


def lqr_problem(model: Any, x4: tuple[float, float, float, float],
                weights: dict[str, float]) -> tuple[Matrix, Matrix, Matrix, Matrix]:
    """``(A_a 6x6, B_a 6x2, Q, R)``: (6) linearized at ``x4`` plus the roll and speed
    error integrators, and the Bryson weights (see the module docstring)."""
    A, B = jacobians(model, x4)
    cv = speed_gradient(model, x4)
    Aa = _zeros(6, 6)
    for i in range(4):
        Aa[i][:4] = A[i]
    Aa[4][0] = 1.0
    Aa[5][:4] = cv
    Ba = [list(B[i]) for i in range(4)] + [[0.0, 0.0], [0.0, 0.0]]
    w = weights
    diag = [1 / w["phi"] ** 2, 1 / w["phi_dot"] ** 2, 0.0, 1 / w["psi_dot"] ** 2,
            1 / w["int_phi"] ** 2, 1 / w["int_speed"] ** 2]
    cva = cv + [0.0, 0.0]
    Q = [[(diag[i] if i == j else 0.0) + cva[i] * cva[j] / w["speed"] ** 2 for j in range(6)]
         for i in range(6)]
    R = [[1 / w["tau_drive"] ** 2, 0.0], [0.0, 1 / w["tau_steer"] ** 2]]
    return Aa, Ba, Q, R


def feedforward(model: Any, phi: float, v: float, Aa: Matrix, Ba: Matrix) -> Matrix:
    """Linear feedforward along a smooth reference path, from the linearization of (6).

    Maps ``d = (phi_dot_r, phi_ddot_r, phi_dddot_r, v_dot_r)`` to
    ``(dtheta_dot, dpsi_dot, tau_drive, tau_steer)``: the rate offsets from the steady
    turn that give the roll acceleration ``phi_ddot_r`` at constant speed (row 1 of (6)
    with ``C_v dx = 0``), and the torques that move the rates along the path: rows 2-3 of
    (6), ``(theta_ddot, psi_ddot) = A[2:4, 1] phi_dot + B[2:4] u``, must equal the time
    derivative of the rate reference ``(theta_dot*, psi_dot*)(phi_r, v_r) + offsets``.
    ``Aa, Ba`` are the augmented matrices of :func:`lqr_problem` (rows 0-3 are (6), row 5
    of ``Aa`` is the speed gradient).
    """
    A, B, cv = Aa, Ba, Aa[5]
    g_t, g_p = _solve2(A[1][2], A[1][3], cv[2], cv[3], 1.0, 0.0)
    h = 1e-5
    tp, pp = steady_turn_at_speed(model, phi + h, v)
    tm, pm = steady_turn_at_speed(model, phi - h, v)
    thd_phi, psid_phi = (tp - tm) / (2 * h), (pp - pm) / (2 * h)
    hv = 1e-6 * max(1.0, v)
    tp, pp = steady_turn_at_speed(model, phi, v + hv)
    tm, pm = steady_turn_at_speed(model, phi, v - hv)
    thd_v, psid_v = (tp - tm) / (2 * hv), (pp - pm) / (2 * hv)
    need = [[thd_phi - A[2][1], 0.0, g_t, thd_v], [psid_phi - A[3][1], 0.0, g_p, psid_v]]
    F = _zeros(4, 4)
    F[0][1], F[1][1] = g_t, g_p
    for c in range(4):
        F[2][c], F[3][c] = _solve2(B[2][0], B[2][1], B[3][0], B[3][1], need[0][c], need[1][c])
    return F


# (A, B, Q, R) -> X, lists of lists: care or torus_fmu.analysis.controller_check.scipy_riccati
Riccati = Any


def design_point(model: TorusModel, phi: float, v: float, weights: dict[str, float],
                 riccati: Riccati = care) -> tuple[float, float, Matrix, Matrix]:
    """``(theta_dot*, psi_dot*, K 2x6, F 4x4)`` at (phi, v): the green steady turn, LQR on
    :func:`lqr_problem` (``K = R^-1 B_a^T X``, ``X = riccati(A_a, B_a, Q, R)``) and
    :func:`feedforward`. Raises ValueError where no design exists."""
    thd, psid = steady_turn_at_speed(model, phi, v)
    Aa, Ba, Q, R = lqr_problem(model, (phi, 0.0, thd, psid), weights)
    X = [[float(x) for x in row] for row in riccati(Aa, Ba, Q, R)]
    K = _matmul(_matmul(_inverse(R), _transpose(Ba)), X)
    return thd, psid, K, feedforward(model, phi, v, Aa, Ba)


def design_schedule(model: TorusModel, phi_grid: list[float], speed_grid: list[float],
                    weights: DesignWeights | dict[str, float] | None = None,
                    margin: float = 1.15, riccati: Riccati = care,
                    description: str | None = None) -> dict[str, Any]:
    """The gain schedule over ``speed_grid x phi_grid`` as a JSON-safe dict.

    At speeds too slow for a steady turn at a grid roll angle (or within the factor
    ``margin`` of the slowest one), the entry repeats the nearest feasible roll angle's
    design and that speed row's ``phi_max`` stops short of it; the run-time law clamps
    ``|phi_ref|`` to ``phi_max`` (interpolated in speed). Raises ValueError if the design
    fails at a grid point (e.g. not stabilizable).
    """
    if weights is None:
        weights = DesignWeights()
    w = dict(weights) if isinstance(weights, dict) else asdict(weights)
    phi_grid = [float(p) for p in phi_grid]
    speed_grid = [float(v) for v in speed_grid]
    if 0.0 not in phi_grid:
        raise ValueError("the roll grid must contain 0 (straight running)")
    j0 = phi_grid.index(0.0)
    out: dict[str, Any] = {
        "format": SCHEDULE_FORMAT,
        "description": description or (
            "LQR gain schedule of the rolling-torus steering controller, designed by "
            "torus_fmu.core.control_design on the linearization of (6) at green-branch steady "
            "turns (10); K rows (tau_drive, tau_steer), columns (phi - phi_ref, phi_dot, "
            "theta_dot - theta_dot*, psi_dot - psi_dot*, int(phi - phi_ref), int(v - v_ref)); "
            "F rows (d theta_dot, d psi_dot, tau_drive, tau_steer), columns (phi_dot_r, "
            "phi_ddot_r, phi_dddot_r, v_dot_r)"),
        "params": wheel_parameters(model), "weights": w, "phi_grid": phi_grid,
        "speed_grid": speed_grid, "phi_max": [], "theta_dot": [], "psi_dot": [], "K": [],
        "F": []}
    for v in speed_grid:
        row: dict[int, tuple] = {}
        for j, phi in enumerate(phi_grid):
            if phi != 0.0 and slowest_turn(model, phi) * margin >= v:
                continue
            row[j] = design_point(model, phi, v, w, riccati)
        lo = hi = j0  # the contiguous feasible band around 0
        while lo - 1 in row:
            lo -= 1
        while hi + 1 in row:
            hi += 1
        out["phi_max"].append(min(-phi_grid[lo], phi_grid[hi]))
        pts = [row[min(max(j, lo), hi)] for j in range(len(phi_grid))]
        for key, k in (("theta_dot", 0), ("psi_dot", 1), ("K", 2), ("F", 3)):
            out[key].append([p[k] for p in pts])
    return out


def design_for_wheel(wheel: dict[str, float], phi_grid: list[float],
                     speed_grid: list[float], weights: DesignWeights | dict[str, float],
                     description: str) -> dict[str, Any]:
    """The packaged design (its grids and weights) redone for a standard torus ``wheel``
    (``m, Ix, Iy, g, castor_angle, r, rho``): what a controller FMU does at initialization
    when its wheel parameters differ from the packaged schedule's. Raises ValueError with
    the parameters' problems, or when the design fails."""
    params = TorusParameters(m=wheel["m"], Ix=wheel["Ix"], Iy=wheel["Iy"], g=wheel["g"],
                             castor_angle=wheel["castor_angle"],
                             profile=StandardTorus(wheel["r"], wheel["rho"]))
    problems = params.problems()
    if problems:
        raise ValueError("; ".join(problems))
    return design_schedule(TorusModel(params), phi_grid, speed_grid, weights,
                           description=description)


def default_schedule(model: TorusModel | None = None,
                     riccati: Riccati = care) -> dict[str, Any]:
    """The packaged schedule: :func:`default_grids` on the given (the paper's) wheel."""
    return design_schedule(model or paper_wheel(), *default_grids(), riccati=riccati)
