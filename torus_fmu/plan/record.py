"""A plan's files: ``NAME.csv`` with its sidecar, ``NAME.json`` and ``NAME.png``.

* ``NAME.csv`` (:func:`torus_fmu.cosim.results.write_result`, so ``torus-fmu animate``
  and every reader of the project's results read it): one row per grid point, ``time``,
  the eight states with the pose, the torques, the contact force and ``mu_required``.
  The torques are **piecewise constant** (zero-order hold): the value in the row of
  ``t_k`` holds from ``t_k`` to ``t_(k+1)``; the last row repeats the last interval's
  torque (it holds nothing). The states are the plan's at the grid points (between them:
  the model integrated with the held torque, not a straight line). The sidecar
  ``NAME.meta.json`` says so (``inputs``, ``torque_hold``, ``grid``) and carries the
  solve's summary (``cost``, ``ipopt_status``, ``iterations``, ``solve_time`` and
  ``solve_cpu_time`` in s, ``hessian``; the whole record is ``NAME.json``).
* ``NAME.json`` (:func:`plan_record`): the problem, the model, the cost, IPOPT's status,
  iterations, solve time (the solve itself: wall clock and CPU time) and where it went, the
  largest constraint violation, the checks when they were run.
* ``NAME.png`` (:func:`plot_plan`): roll, rates, torques (as held), ``mu_required``
  against ``mu_road``, ``F_normal``, the ground track.
"""

from __future__ import annotations

import json
import math
import os
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from torus_fmu.core.dynamics import STATE_NAMES
from torus_fmu.cosim.results import jsonable

from .model import FORCES, INPUTS
from .transcription import Plan

__all__ = ["TORQUE_HOLD", "plan_record", "plot_plan", "write_plan"]

#: how the torques hold between the grid points (the sidecar's words)
TORQUE_HOLD = ("piecewise constant (zero-order hold): the value in the row of t_k holds "
               "from t_k to t_(k+1); the last row repeats the last interval's value")

#: the units of the plan's columns that are not the FMU's own variables
_UNITS = {"time": "s", "mu_required": "1"}


def _units(plan: Plan) -> dict[str, str]:
    return {**plan.units, **_UNITS}


def plan_table(plan: Plan) -> np.ndarray:
    """The CSV's rows as a structured array (``time`` first)."""
    names = ["time", *STATE_NAMES, *INPUTS, *FORCES, "mu_required"]
    data = np.empty(len(plan.times), dtype=[(n, np.float64) for n in names])
    data["time"] = plan.times
    for j, n in enumerate(STATE_NAMES):
        data[n] = plan.states[:, j]
    held = np.vstack([plan.torques, plan.torques[-1:]])
    for j, n in enumerate(INPUTS):
        data[n] = held[:, j]
    for j, n in enumerate(FORCES):
        data[n] = plan.forces[:, j]
    data["mu_required"] = plan.mu_required
    return data


def plan_record(plan: Plan, checks: Mapping[str, Any] | None = None) -> dict[str, Any]:
    """The plan's JSON record (see the module docstring)."""
    return jsonable({
        "format": "torus_fmu.plan/1",
        "problem": plan.problem.describe(),
        "model": plan.model,
        "source": plan.source,
        "transcription": {
            "method": "direct multiple shooting, fixed-step classical RK4 inside each "
                      "interval, torques held constant over each interval",
            "intervals": plan.intervals, "rk4_steps_per_interval": plan.steps,
            "horizon": plan.horizon, "torque_hold": TORQUE_HOLD,
        },
        "hessian": plan.hessian,
        "cost": plan.cost,
        "ipopt_status": plan.status,
        "success": plan.success,
        "iterations": plan.iterations,
        "solve_time": plan.solve_time,
        "solve_cpu_time": plan.solve_cpu_time,
        "build_time": plan.build_time,
        "timing": plan.timing,
        "max_violation": plan.max_violation,
        "mu_required_max": float(np.max(plan.mu_required)),
        "F_normal_min": float(np.min(plan.forces[:, 2])),
        "phi_abs_max": float(np.max(np.abs(plan.state("phi")))),
        "parameters": plan.parameters,
        "checks": dict(checks or {}),
    })


def plot_plan(plan: Plan, path: str | os.PathLike) -> Path:
    """States and torques against time, ``mu_required`` and ``F_normal``, the ground
    track (north up, east right) as a PNG."""
    from torus_fmu.analysis import plotting

    t = plan.times
    fig, ax = plotting.figure(2, 3, figsize=(13, 6.5))
    deg = math.degrees(1.0)
    ax[0, 0].plot(t, plan.state("phi") * deg, label="phi")
    ax[0, 0].set_ylabel("roll phi (deg)")
    for n in ("phi_dot", "theta_dot", "psi_dot"):
        ax[0, 1].plot(t, plan.state(n) * deg, label=n)
    ax[0, 1].set_ylabel("rates (deg/s)")
    ax[0, 1].legend()
    for j, n in enumerate(INPUTS):
        ax[0, 2].step(t, np.append(plan.torques[:, j], plan.torques[-1, j]), where="post",
                      label=n)
    ax[0, 2].set_ylabel("torque (N m, held per interval)")
    ax[0, 2].legend()
    ax[1, 0].plot(t, plan.mu_required, label="mu_required")
    ax[1, 0].axhline(plan.parameters["mu_road"], color="r", ls="--", label="mu_road")
    ax[1, 0].set_ylabel("friction")
    ax[1, 0].legend()
    ax[1, 1].plot(t, plan.forces[:, 2], label="F_normal")
    ax[1, 1].set_ylabel("normal force (N)")
    for a in (*ax[0], ax[1, 0], ax[1, 1]):
        a.set_xlabel("time (s)")
    ax[1, 2].plot(plan.state("y"), plan.state("x"))
    ax[1, 2].plot(plan.state("y")[:1], plan.state("x")[:1], "go", label="start")
    ax[1, 2].plot(plan.state("y")[-1:], plan.state("x")[-1:], "rs", label="end")
    ax[1, 2].set_xlabel("east y (m)")
    ax[1, 2].set_ylabel("north x (m)")
    ax[1, 2].set_aspect("equal", adjustable="datalim")
    ax[1, 2].legend()
    fig.suptitle(f"{plan.problem.name}: cost {plan.cost:.6g} ({plan.status}, "
                 f"{plan.iterations} iterations, N = {plan.intervals}, {plan.model})",
                 fontsize=10)
    return plotting.save(fig, path)


def write_plan(plan: Plan, out_dir: str | os.PathLike, name: str | None = None,
               checks: Mapping[str, Any] | None = None,
               figure: bool = True) -> dict[str, Path]:
    """Write ``out_dir/NAME.csv`` (+ ``NAME.meta.json``), ``NAME.json`` and ``NAME.png``
    (``name`` defaults to the problem's); returns the paths by kind."""
    from torus_fmu.cosim.results import write_result

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    name = name or plan.problem.name
    data = plan_table(plan)
    units = _units(plan)
    start = dict(zip(STATE_NAMES, plan.states[0].tolist()))
    csv = write_result(
        out / f"{name}.csv", data, model=plan.model, units=units,
        parameters=plan.parameters,
        start_values={f"{n}_start": v for n, v in start.items()},
        inputs={n: TORQUE_HOLD for n in INPUTS},
        status="completed" if plan.success else "failed",
        message="" if plan.success else f"IPOPT: {plan.status}",
        torque_hold="zero-order hold", grid={"intervals": plan.intervals,
                                             "horizon": plan.horizon},
        plan=f"{name}.json", cost=plan.cost, ipopt_status=plan.status,
        iterations=plan.iterations, solve_time=plan.solve_time,
        solve_cpu_time=plan.solve_cpu_time, hessian=plan.hessian)
    paths = {"csv": csv, "sidecar": csv.with_name(f"{name}.meta.json")}
    record = plan_record(plan, checks)
    js = out / f"{name}.json"
    js.write_text(json.dumps(record, indent=1) + "\n")
    paths["json"] = js
    if figure:
        paths["png"] = plot_plan(plan, out / f"{name}.png")
    return paths
