"""Design-time tools of the steering controller (numpy/scipy): the cross-check of the
stdlib Riccati solver, the packaged schedule file, closed-loop verification.

The design itself -- operating points, linearization, LQR, feedforward, the schedule -- is
:mod:`torus_fmu.core.control_design` (standard library, carried by the SteeringController FMU);
the run-time law is :mod:`torus_fmu.core.control_law`.

* :func:`scipy_riccati` -- the numpy/scipy cross-check of :func:`torus_fmu.core.control_design.care`
  (the PBH test at every unstable or marginal mode, scipy's ``solve_continuous_are``, and a
  stable closed loop), a drop-in ``riccati=`` of the design. The packaged schedule is
  designed with it; tests/core/test_control.py checks that the stdlib design gives the same one.
* :func:`write_schedule_file` -- ``python -m torus_fmu.analysis.controller_check`` regenerates
  the data file
  :data:`torus_fmu.core.control_law.SCHEDULE_FILE` (``torus_fmu/core/gain_schedule.json``), one
  innermost row per line so that a regeneration diffs line by line.
* :func:`make_law`, :func:`simulate_closed_loop`, :func:`step_metrics` -- the run-time law
  driving the physics core through :mod:`torus_fmu.core.integrator` at a fixed communication
  step (the zero-order-hold loop a co-simulation master runs), and step-response metrics.
"""

from __future__ import annotations

import json
import math
import re
from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np
import scipy.linalg

from torus_fmu.core.control_design import default_schedule
from torus_fmu.core.control_law import SCHEDULE_FILE, GainSchedule, SteeringLaw, packaged_schedule
from torus_fmu.core.defaults import ROLL_OMEGA, SPEED_OMEGA, TAU_DRIVE_MAX, TAU_STEER_MAX
from torus_fmu.core.dynamics import TorusModel
from torus_fmu.core.integrator import DormandPrince45, Stepper

__all__ = ["make_law", "schedule_text", "scipy_riccati", "simulate_closed_loop",
           "stabilizability_margin",
           "step_metrics", "write_schedule_file"]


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


def scipy_riccati(A, B, Q, R) -> list[list[float]]:
    """The stabilizing solution of the CARE by scipy, with the checks the stdlib solver
    cannot make cheaply: raises ValueError when ``(A, B)`` is not stabilizable (PBH) or the
    LQR closed loop is not stable."""
    A, B, Q, R = (np.asarray(m, dtype=float) for m in (A, B, Q, R))
    margin = stabilizability_margin(A, B)
    if not margin > 1e-10:
        raise ValueError(f"not stabilizable (PBH margin {margin:.3g})")
    X = scipy.linalg.solve_continuous_are(A, B, Q, R)
    K = np.linalg.solve(R, B.T @ X)
    if not np.all(np.linalg.eigvals(A - B @ K).real < 0.0):
        raise ValueError("LQR closed loop not stable")
    return X.tolist()


def _round(obj, digits: int = 12):
    if isinstance(obj, float):
        return float(f"{obj:.{digits}g}")
    if isinstance(obj, list):
        return [_round(v, digits) for v in obj]
    if isinstance(obj, dict):
        return {k: _round(v, digits) for k, v in obj.items()}
    return obj


_ROW = re.compile(r"\[\s*([-+0-9.eE,\s]+?)\s*\]")


def schedule_text(schedule: dict) -> str:
    """The schedule as the JSON text of the data file (12 significant digits, one
    innermost list per line)."""
    text = json.dumps(_round(schedule), indent=1)
    return _ROW.sub(lambda m: "[" + ", ".join(m.group(1).replace(",", " ").split()) + "]",
                    text) + "\n"


def write_schedule_file(path: str | Path = SCHEDULE_FILE, schedule: dict | None = None) -> Path:
    """(Re)write the packaged schedule data file (default: a fresh design, scipy-checked)."""
    path = Path(path)
    if schedule is None:
        schedule = default_schedule(riccati=scipy_riccati)
    path.write_text(schedule_text(schedule), encoding="utf-8")
    return path


def make_law(schedule: dict | None = None, tau_steer_max: float = TAU_STEER_MAX,
             tau_drive_max: float = TAU_DRIVE_MAX, roll_omega: float = ROLL_OMEGA,
             speed_omega: float = SPEED_OMEGA) -> SteeringLaw:
    """The run-time law on a schedule (default: the packaged one)."""
    return SteeringLaw(GainSchedule(schedule if schedule is not None else packaged_schedule()),
                       tau_steer_max, tau_drive_max, roll_omega, speed_omega)


# ----------------------------------------------------------------- verification
RefFun = Callable[[float], tuple[float, float]]


def simulate_closed_loop(model: TorusModel, law: SteeringLaw | None, y0: Sequence[float],
                         t_end: float, dt: float, refs: RefFun,
                         rtol: float = 1e-9, atol: float = 1e-11) -> dict[str, np.ndarray]:
    """Run the law on the physics core at a fixed communication step (zero-order hold).

    ``y0`` is the 8-state :data:`torus_fmu.core.dynamics.STATE_NAMES` vector; ``refs(t)``
    gives ``(phi_ref, v_ref)``; ``law = None`` runs open loop (zero torques). At each
    communication point ``t_k``: measure, compute the torques (direct feedthrough),
    hold them over ``[t_k, t_k + dt]`` for the plant, and advance the law's state. The
    law is first :meth:`~torus_fmu.core.control_law.SteeringLaw.reset` at ``refs(0)``.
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
            tau_st, tau_dr = law.output(phi, phid, psid, v)
        for key, val in zip(keys, (t, phi, phid, thd, psid, v, y[3], y[4], tau_st, tau_dr,
                                   phi_r, v_r)):
            out[key].append(val)
        if k == n or abs(phi) > math.radians(80.0):
            break
        if law is not None:
            law.advance(dt, phi, phid, psid, v)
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
    """``python -m torus_fmu.analysis.controller_check``: regenerate the packaged gain schedule
    file."""
    path = write_schedule_file()
    sch = GainSchedule(packaged_schedule())
    print(f"wrote {path} ({len(sch.phi_grid)} roll x {len(sch.speed_grid)} speed points)")


if __name__ == "__main__":
    main()
