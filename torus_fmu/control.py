"""Design of the steering/drive controller from the physics core (numpy/scipy at design time).

The plant is the paper's reduced 4-state system (6) (Hauser & Saccon 2007),
``x = (phi, phi_dot, theta_dot, psi_dot)``, ``u = (tau_drive, tau_steer)``.

Operating points. A steady motion of (6) has ``phi_dot = 0``, constant rates and ``u = 0``;
its yaw rate solves the quadratic (10). For a roll reference ``phi_ref`` and a forward
speed reference ``v_ref`` the design picks the steady turn on the usual ("green", smaller
|psi_dot|) branch of (10) whose speed ``v = psi_dot c2 - theta_dot c4`` (7) equals
``v_ref`` (:func:`steady_turn_at_speed`; upright: straight running,
``theta_dot = -v / c4(0)``). Along the green branch the speed grows monotonically with
|theta_dot| from the critical pitch rate (below (10)), so the point is unique when it exists.

Linear model. :func:`torus_fmu.steady.jacobians` gives ``(A, B)`` of (6) at that point.
``A`` has two zero eigenvalues (the equilibria of (6) form a two-parameter family) and
``+-lambda``; on the green branch between about 118 and 152 deg/s at 18 deg ``lambda`` is
real: unstable. Regulating ``(phi, phi_dot)`` and the speed picks one equilibrium of the
family; to make the roll angle and the speed exact in steady state despite interpolation
and model errors, the model is augmented with ``z_phi = int (phi - phi_ref)`` and
``z_v = int (v - v_ref)`` (``dv = C_v dx``, ``C_v`` the gradient of
:meth:`TorusModel.speed`):

    A_a = [[A, 0], [e1^T, 0], [C_v, 0]],   B_a = [[B], [0], [0]]     (6 states, 2 inputs)

Gains. Continuous LQR (``scipy.linalg.solve_continuous_are``) on ``(A_a, B_a)`` with
Bryson-style weights (:class:`DesignWeights`): ``Q = diag(1/e_max^2)`` on roll, roll rate,
the two integrals, plus ``C_v^T C_v / v_err_max^2`` for the speed error and a small
weight on the yaw rate; ``R = diag(1/tau_max^2)``. The PBH test is checked at every
point (:func:`stabilizability_margin`); the closed loop eigenvalues are stored.

Feedforward. Along a smooth reference path (the run-time law filters ``phi_ref`` and
``v_ref`` with third-order filters) :func:`feedforward_map` gives, from the same
linearization, the rate offsets that produce the reference roll acceleration at constant
speed (row 1 of (6)) and the torques that move the rates along the path (rows 2-3 of (6)).
Measured with the default filters: without it the 0 -> 15 -> -15 deg roll steps at
0.54 m/s cost about 1.8 % of speed, with it about 0.2 %.

Schedule. :func:`design_schedule` repeats this on a grid of ``(v_ref, phi_ref)`` and
returns a JSON-safe table (equilibria, gains, feedforward maps, closed loop spectral
abscissa, per-speed roll limit) that :class:`torus_fmu.control_law.GainSchedule`
interpolates at run time. :func:`default_schedule` (the paper's wheel, :func:`default_grids`)
is written by ``python -m torus_fmu.control`` into the generated module
``torus_fmu/control_schedule.py``, which the SteeringController FMU carries; for other
wheel parameters the FMU redesigns at initialization with
:func:`torus_fmu.control_law.design_schedule_stdlib`, the same design in plain floats
(tests/test_control.py checks that the two agree and that the module is not stale).

Verification helpers: :func:`simulate_closed_loop` (the run-time law driving the physics
core through :mod:`torus_fmu.integrator` at a fixed communication step, the same
zero-order-hold loop a co-simulation master runs) and :func:`step_metrics`.
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np
import scipy.linalg

from . import control_law, defaults, steady
from .control_law import SCHEDULE_FORMAT, GainSchedule, SteeringLaw
from .dynamics import TorusModel, paper_wheel
from .integrator import DormandPrince45, Stepper
from .steady import slowest_turn, steady_turn_at_speed

__all__ = [
    "DesignPoint",
    "DesignWeights",
    "SCHEDULE_MODULE",
    "augmented_model",
    "default_grids",
    "default_schedule",
    "design_point",
    "design_schedule",
    "feedforward_map",
    "lqr_weights",
    "make_law",
    "model_from_parameters",
    "schedule_module_source",
    "simulate_closed_loop",
    "slowest_turn",
    "speed_gradient",
    "stabilizability_margin",
    "steady_turn_at_speed",
    "step_metrics",
    "wheel_parameters",
    "write_schedule",
    "write_schedule_module",
]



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
    tau_drive: float = defaults.TAU_DRIVE_MAX
    tau_steer: float = defaults.TAU_STEER_MAX


@dataclass
class DesignPoint:
    """The LQR design at one operating point (SI units)."""

    phi_ref: float
    v_ref: float
    theta_dot: float
    psi_dot: float
    A: np.ndarray
    B: np.ndarray
    K: np.ndarray  # 2 x 6, rows (tau_drive, tau_steer)
    open_loop_eigs: np.ndarray
    closed_loop_eigs: np.ndarray
    F: np.ndarray  # 4 x 4 feedforward map, see feedforward_map
    extra: dict = field(default_factory=dict)


def wheel_parameters(model: TorusModel) -> dict[str, float]:
    """The wheel parameters of a standard-torus model, as the FMU names them."""
    p = model.params
    prof = p.profile
    r = getattr(prof, "r", None)
    rho = getattr(prof, "rho", None)
    if r is None or rho is None:
        raise ValueError("the controller FMU's parameters describe a standard torus only")
    return {"r": float(r), "rho": float(rho), "m": p.m, "Ix": p.Ix, "Iy": p.Iy, "g": p.g,
            "castor_angle": p.castor_angle}


def model_from_parameters(params: dict[str, float]) -> TorusModel:
    """A standard-torus :class:`TorusModel` from the FMU's parameter names."""
    return paper_wheel(r=params["r"], rho=params["rho"], m=params["m"], Ix=params["Ix"],
                       Iy=params["Iy"], g=params["g"], castor_angle=params["castor_angle"])


def speed_gradient(model: TorusModel, x4: Sequence[float]) -> np.ndarray:
    """``C_v = d v / d x`` of ``v = psi_dot c2 - theta_dot c4`` (7): the array of
    :func:`torus_fmu.steady.speed_gradient`."""
    return np.array(steady.speed_gradient(model, tuple(x4)))


def augmented_model(model: TorusModel, x4: Sequence[float]) -> tuple[np.ndarray, np.ndarray]:
    """``(A_a, B_a)``: (6) linearized at ``x4`` plus the roll and speed error integrators
    (arrays of :func:`torus_fmu.control_law.lqr_problem`)."""
    Aa, Ba, _, _ = control_law.lqr_problem(model, tuple(x4), asdict(DesignWeights()))
    return np.array(Aa), np.array(Ba)


def stabilizability_margin(A: np.ndarray, B: np.ndarray) -> float:
    """Smallest singular value of ``[A - lambda I, B]`` over eigenvalues with Re >= 0.

    Zero means an uncontrollable unstable or marginal mode (PBH test), normalized by
    the norm of ``[A, B]``.
    """
    n = A.shape[0]
    scale = np.linalg.norm(np.hstack([A, B]))
    margins = []
    for lam in np.linalg.eigvals(A):
        if lam.real >= -1e-9:
            M = np.hstack([A - lam * np.eye(n), B])
            margins.append(np.linalg.svd(M, compute_uv=False)[-1] / scale)
    return min(margins) if margins else math.inf


def lqr_weights(model: TorusModel, x4: Sequence[float],
                w: DesignWeights) -> tuple[np.ndarray, np.ndarray]:
    """``(Q, R)`` of the LQR problem on the augmented model (see module docstring)."""
    _, _, Q, R = control_law.lqr_problem(model, tuple(x4), asdict(w))
    return np.array(Q), np.array(R)


def feedforward_map(model: TorusModel, phi: float, v: float, Aa: np.ndarray,
                    Ba: np.ndarray) -> np.ndarray:
    """The feedforward map of :func:`torus_fmu.control_law.feedforward` (see there), as
    an array; ``Aa, Ba`` are the augmented matrices of :func:`augmented_model`."""
    return np.array(control_law.feedforward(model, phi, v, np.asarray(Aa).tolist(),
                                            np.asarray(Ba).tolist()))


def design_point(model: TorusModel, phi_ref: float, v_ref: float,
                 weights: DesignWeights | None = None) -> DesignPoint:
    """LQR gains at the green steady turn with roll ``phi_ref`` and speed ``v_ref``.

    Raises ``ValueError`` if the turn does not exist or the augmented model is not
    stabilizable there.
    """
    w = weights or DesignWeights()
    thd, psid = steady_turn_at_speed(model, phi_ref, v_ref)
    x4 = (phi_ref, 0.0, thd, psid)
    Aa, Ba, Q, R = (np.array(m) for m in control_law.lqr_problem(model, x4, asdict(w)))
    margin = stabilizability_margin(Aa, Ba)
    if not margin > 1e-10:
        raise ValueError(f"not stabilizable at phi = {phi_ref!r}, v = {v_ref!r} "
                         f"(PBH margin {margin:.3g})")
    # scipy's Riccati solver: independent of control_law.care (the FMU's redesign)
    P = scipy.linalg.solve_continuous_are(Aa, Ba, Q, R)
    K = np.linalg.solve(R, Ba.T @ P)
    cl = np.linalg.eigvals(Aa - Ba @ K)
    if not np.all(cl.real < 0.0):
        raise ValueError(f"LQR closed loop not stable at phi = {phi_ref!r}, v = {v_ref!r}")
    F = feedforward_map(model, phi_ref, v_ref, Aa, Ba)
    return DesignPoint(phi_ref, v_ref, thd, psid, Aa[:4, :4], Ba[:4], K,
                       np.linalg.eigvals(Aa[:4, :4]), cl, F, {"pbh_margin": margin})


def design_schedule(model: TorusModel, phi_grid: Sequence[float], speed_grid: Sequence[float],
                    weights: DesignWeights | None = None,
                    margin: float = 1.15) -> dict:
    """The gain schedule over ``speed_grid x phi_grid`` as a JSON-safe dict.

    At speeds too slow for a steady turn at a grid roll angle (or within the factor
    ``margin`` of the slowest one), the entry repeats the nearest feasible roll angle's
    design and that speed row's ``phi_max`` stops short of it; the run-time law clamps
    ``|phi_ref|`` to ``phi_max`` (interpolated in speed).
    """
    w = weights or DesignWeights()
    phi_grid = [float(p) for p in phi_grid]
    speed_grid = [float(v) for v in speed_grid]
    if 0.0 not in phi_grid:
        raise ValueError("the roll grid must contain 0 (straight running)")
    thd_t, psid_t, k_t, f_t, abscissa, phi_max = [], [], [], [], [], []
    for v in speed_grid:
        row: dict[int, DesignPoint] = {}
        for j, phi in enumerate(phi_grid):
            if phi != 0.0 and slowest_turn(model, phi) * margin >= v:
                continue
            row[j] = design_point(model, phi, v, w)
        feasible = sorted(row)
        j0 = phi_grid.index(0.0)
        # contiguous feasible band around 0
        lo = hi = j0
        while lo - 1 in row:
            lo -= 1
        while hi + 1 in row:
            hi += 1
        phi_max.append(min(-phi_grid[lo], phi_grid[hi]) if feasible else 0.0)
        pts = [row[min(max(j, lo), hi)] for j in range(len(phi_grid))]
        thd_t.append([p.theta_dot for p in pts])
        psid_t.append([p.psi_dot for p in pts])
        k_t.append([p.K.tolist() for p in pts])
        f_t.append([p.F.tolist() for p in pts])
        abscissa.append([float(np.max(p.closed_loop_eigs.real)) for p in pts])
    return {
        "format": SCHEDULE_FORMAT,
        "description": "LQR gain schedule of the rolling-torus steering controller, "
                       "designed by torus_fmu.control on the linearization of (6) at "
                       "green-branch steady turns (10); K rows (tau_drive, tau_steer), "
                       "columns (phi - phi_ref, phi_dot, theta_dot - theta_dot*, "
                       "psi_dot - psi_dot*, int(phi - phi_ref), int(v - v_ref)); F rows "
                       "(d theta_dot, d psi_dot, tau_drive, tau_steer), columns (phi_dot_r, "
                       "phi_ddot_r, phi_dddot_r, v_dot_r)",
        "params": wheel_parameters(model),
        "weights": asdict(w),
        "phi_grid": phi_grid,
        "speed_grid": speed_grid,
        "phi_max": phi_max,
        "theta_dot": thd_t,
        "psi_dot": psid_t,
        "K": k_t,
        "F": f_t,
        "closed_loop_abscissa": abscissa,
    }


def default_grids() -> tuple[list[float], list[float]]:
    """The grids of :mod:`torus_fmu.defaults`: roll -30..30 deg every 2 deg (31 values),
    speed 0.2..4 m/s (geometric, 17 values)."""
    phi = [math.radians(d) for d in defaults.PHI_GRID_DEG]
    speed = [float(v) for v in np.geomspace(*defaults.SPEED_GRID_RANGE,
                                            defaults.SPEED_GRID_POINTS)]
    return phi, speed


def default_schedule(model: TorusModel | None = None,
                     weights: DesignWeights | None = None) -> dict:
    """The schedule shipped in the FMU: :func:`default_grids` on the given (paper's) wheel."""
    phi, speed = default_grids()
    return design_schedule(model or paper_wheel(), phi, speed, weights)


def write_schedule(path: str | Path, schedule: dict) -> Path:
    """Write a schedule as JSON."""
    path = Path(path)
    path.write_text(json.dumps(schedule, indent=1))
    return path


#: the generated module the SteeringController FMU carries (vendored by the build)
SCHEDULE_MODULE = Path(__file__).resolve().parent / "control_schedule.py"


def _round(obj, digits: int = 12):
    if isinstance(obj, float):
        return float(f"{obj:.{digits}g}")
    if isinstance(obj, list):
        return [_round(v, digits) for v in obj]
    if isinstance(obj, dict):
        return {k: _round(v, digits) for k, v in obj.items()}
    return obj


def schedule_module_source(schedule: dict) -> str:
    """Source of :data:`SCHEDULE_MODULE`: the schedule as a JSON string (stdlib only)."""
    text = json.dumps(_round(schedule), separators=(",", ":"))
    lines = [text[i:i + 88] for i in range(0, len(text), 88)]
    body = "\n".join(f"    {chunk!r}" for chunk in lines)
    return (
        '"""Gain schedule of the SteeringController FMU -- GENERATED, do not edit.\n\n'
        "Written by ``python -m torus_fmu.control`` from :func:`torus_fmu.control."
        "default_schedule`\n(LQR on the linearization of (6) at green steady turns (10), "
        "paper's wheel).\n"
        "tests/test_control.py checks that it matches a fresh design.\n"
        '"""\n\n'
        "import json\n\n"
        "SCHEDULE_JSON = (\n" + body + "\n)\n\n\n"
        "def schedule() -> dict:\n"
        '    """The schedule as a dict (see torus_fmu.control_law.GainSchedule)."""\n'
        "    return json.loads(SCHEDULE_JSON)\n"
    )


def write_schedule_module(path: str | Path = SCHEDULE_MODULE,
                          schedule: dict | None = None) -> Path:
    """(Re)generate the schedule module the FMU carries."""
    path = Path(path)
    path.write_text(schedule_module_source(schedule if schedule is not None
                                           else default_schedule()), encoding="utf-8")
    return path


def make_law(schedule: dict | None = None, tau_steer_max: float = defaults.TAU_STEER_MAX,
             tau_drive_max: float = defaults.TAU_DRIVE_MAX,
             roll_omega: float = defaults.ROLL_OMEGA,
             speed_omega: float = defaults.SPEED_OMEGA) -> SteeringLaw:
    """The run-time law on a schedule (default: :func:`default_schedule` of the paper's wheel)."""
    return SteeringLaw(GainSchedule(schedule if schedule is not None else default_schedule()),
                       tau_steer_max, tau_drive_max, roll_omega, speed_omega)


# ----------------------------------------------------------------- verification
RefFun = Callable[[float], tuple[float, float]]


def simulate_closed_loop(model: TorusModel, law: SteeringLaw | None, y0: Sequence[float],
                         t_end: float, dt: float, refs: RefFun,
                         rtol: float = 1e-9, atol: float = 1e-11) -> dict[str, np.ndarray]:
    """Run the law on the physics core at a fixed communication step (zero-order hold).

    ``y0`` is the 8-state :data:`torus_fmu.dynamics.STATE_NAMES` vector; ``refs(t)``
    gives ``(phi_ref, v_ref)``; ``law = None`` runs open loop (zero torques). At each
    communication point ``t_k``: measure, compute the torques (direct feedthrough),
    hold them over ``[t_k, t_k + dt]`` for the plant, and advance the law's state. The
    law is first :meth:`~torus_fmu.control_law.SteeringLaw.reset` at ``refs(0)``.
    Returns arrays ``t, phi, phi_dot, theta_dot, psi_dot, speed, x, y, tau_steer,
    tau_drive, phi_ref, speed_ref`` (SI). Stops early if the wheel falls (|phi| > 80 deg).
    """
    rhs = model.make_rhs()
    solver = DormandPrince45(rhs, 0.0, list(y0), rtol=rtol, atol=atol, args=(0.0, 0.0))
    stepper = Stepper(solver)
    n = int(round(t_end / dt))
    keys = ("t", "phi", "phi_dot", "theta_dot", "psi_dot", "speed", "x", "y", "tau_steer",
            "tau_drive", "phi_ref", "speed_ref")
    out: dict[str, list[float]] = {k: [] for k in keys}
    y = list(y0)
    if law is not None:
        law.reset(*refs(0.0))
    for k in range(n + 1):
        t = k * dt
        phi, phid, thd, psid = y[0], y[5], y[6], y[7]
        v = model.speed(phi, thd, psid)
        phi_r, v_r = refs(t)
        if law is None:
            tau_st = tau_dr = 0.0
        else:
            law.set_references(phi_r, v_r)
            tau_st, tau_dr = law.output(phi, phid, thd, psid)
        for key, val in zip(keys, (t, phi, phid, thd, psid, v, y[3], y[4], tau_st, tau_dr,
                                   phi_r, v_r)):
            out[key].append(val)
        if k == n or abs(phi) > math.radians(80.0):
            break
        if law is not None:
            law.advance(dt, phi, phid, thd, psid, v)
        stepper.advance((k + 1) * dt, (tau_dr, tau_st))
        y = list(stepper.y_comm)
    return {key: np.asarray(val) for key, val in out.items()}


def step_metrics(t: np.ndarray, y: np.ndarray, t0: float, t1: float, y_from: float,
                 y_to: float, band: float) -> dict[str, float]:
    """Settling time, overshoot and final error of a step of ``y`` from ``y_from`` to ``y_to``
    applied at ``t0``, observed until ``t1``.

    ``settling_time``: time after ``t0`` from which ``|y - y_to| <= band`` until ``t1``
    (``inf`` if it never settles); ``overshoot``: largest excursion beyond ``y_to`` in the
    step direction, as a fraction of ``|y_to - y_from|``; ``final_error``: ``|y(t1) - y_to|``.
    """
    sel = (t >= t0) & (t <= t1)
    ts, ys = t[sel], y[sel]
    if len(ts) == 0 or ts[-1] < t1 - 1e-9:  # the run stopped early (the wheel fell)
        return {"settling_time": math.inf, "overshoot": math.inf, "final_error": math.inf,
                "max_error_after_settling": math.inf}
    err = np.abs(ys - y_to)
    outside = np.nonzero(err > band)[0]
    if len(outside) == 0:
        settle = 0.0
    elif outside[-1] == len(ts) - 1:
        settle = math.inf
    else:
        settle = float(ts[outside[-1] + 1] - t0)
    step = y_to - y_from
    overshoot = float(max(0.0, np.max(np.sign(step) * (ys - y_to))) / abs(step)) if step else 0.0
    return {"settling_time": settle, "overshoot": overshoot, "final_error": float(err[-1]),
            "max_error_after_settling": float(np.max(err[ts >= t0 + min(settle, t1 - t0)]))}


def main() -> None:
    """``python -m torus_fmu.control``: regenerate the FMU's gain schedule module."""
    path = write_schedule_module()
    sch = GainSchedule(json.loads(json.dumps(default_schedule())))
    print(f"wrote {path} ({len(sch.phi_grid)} roll x {len(sch.speed_grid)} speed points)")


if __name__ == "__main__":
    main()
