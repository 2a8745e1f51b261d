"""Checks that make a plan trustworthy, independent of the solver.

* :func:`replay` -- the planned torques applied to a Co-Simulation FMU (the native one or
  the pythonfmu one) as a master applies them, held over each communication step of the
  plan's grid, from the plan's initial state: the states it reaches at the grid points.
  The FMU's own adaptive integrator (tolerance 1e-10 here) is far more accurate than the
  plan's RK4, so the difference is the transcription's error (and the open-loop growth of
  it through the unstable upright rolling a roll-in passes).
* :func:`energy_balance` -- the work of the torques along the plan (the supplied power
  ``phidot^T Bbar u`` integrated along the planned trajectory) against the change of the
  energy ``E = T + V`` between its ends, in the physics core's plain floats.
* :func:`same_plan_symbolic` -- the same problem solved on the physics core traced as
  CasADi expressions (:func:`torus_fmu.plan.symbolic_model`) at the same transcription and
  the same Hessian option: the optimal costs agree to the solver's tolerance.
* :func:`convergence` -- the optimal cost as the grid is refined.
* :func:`check_plan` -- the checks a plan's record carries (``torus-fmu plan``).
"""

from __future__ import annotations

import os
import time
from collections.abc import Sequence
from typing import Any

import numpy as np

from torus_fmu.core.dynamics import STATE_NAMES

from .transcription import Plan, solve

__all__ = ["check_plan", "convergence", "energy_balance", "replay", "replay_errors",
           "same_plan_symbolic"]

#: the replaying FMU's integrator tolerance (relative)
REPLAY_TOLERANCE = 1e-10


def replay(plan: Plan, fmu: str | os.PathLike, tolerance: float = REPLAY_TOLERANCE
           ) -> np.ndarray:
    """The states ``(N + 1, 8)`` a Co-Simulation FMU reaches at the plan's grid points
    when driven with the plan's torques (zero-order hold); raises ``RuntimeError`` with
    the FMU's messages when a step fails."""
    from torus_fmu.cosim.fmi_driver import OK, Slave

    x0 = dict(zip(STATE_NAMES, plan.states[0].tolist()))
    slave = Slave(fmu, "replay")
    try:
        names = set(slave.vr)
        start = {f"{n}_start": v for n, v in x0.items()}
        params = {n: v for n, v in plan.parameters.items() if n in names}
        if "tolerance" in names:
            params["tolerance"] = tolerance
        slave.initialize(0.0, experiment_tolerance=tolerance, **params, **start)
        out = [slave.state()]
        for k, (tau_dr, tau_st) in enumerate(plan.torques):
            slave.set(tau_drive=tau_dr, tau_steer=tau_st)
            status = slave.step(float(plan.times[k + 1] - plan.times[k]))
            if status != OK:
                raise RuntimeError(f"{fmu}: the replay's step {k} failed: "
                                   + "; ".join(slave.errors() or slave.texts()[-3:]))
            out.append(slave.state())
    finally:
        slave.close()
    return np.array(out)


def energy_balance(plan: Plan, steps: int = 64) -> dict[str, Any]:
    """The torques' work along the plan against the change of energy (J).

    Over each interval the core's right-hand side and the supplied power are integrated
    together (RK4, ``steps`` steps) from the planned state at its start with its torque;
    the work is their sum. Returns ``work``, ``energy_change`` (``E`` at the last grid
    point minus at the first), ``difference`` and ``energy`` along the grid."""
    core = plan_core(plan)
    rhs = core.make_rhs()
    power = core.power
    energy = np.array([core.energy(x[0], x[5], x[6], x[7]) for x in plan.states])

    def aug(y: list, u: tuple[float, float]) -> list:
        f = rhs(y, *u)
        return f + [power(y[0], y[5], y[6], y[7], *u)]

    work = 0.0
    for k, u in enumerate(plan.torques):
        h = (plan.times[k + 1] - plan.times[k]) / steps
        y = list(plan.states[k]) + [0.0]
        uk = (float(u[0]), float(u[1]))
        for _ in range(steps):
            k1 = aug(y[:8], uk)
            k2 = aug([a + 0.5 * h * b for a, b in zip(y, k1)][:8], uk)
            k3 = aug([a + 0.5 * h * b for a, b in zip(y, k2)][:8], uk)
            k4 = aug([a + h * b for a, b in zip(y, k3)][:8], uk)
            y = [a + h / 6.0 * (b1 + 2 * b2 + 2 * b3 + b4)
                 for a, b1, b2, b3, b4 in zip(y, k1, k2, k3, k4)]
        work += y[8]
    change = float(energy[-1] - energy[0])
    return {"work": work, "energy_change": change, "difference": work - change,
            "energy": energy}


def plan_core(plan: Plan):
    """The physics core with the plan's wheel parameters."""
    from .model import core_model

    return core_model(plan.parameters)


def replay_errors(plan: Plan, fmu: str | os.PathLike,
                  tolerance: float = REPLAY_TOLERANCE) -> dict[str, Any]:
    """:func:`replay` against the plan: the largest difference of each state over the grid
    points, the roll's at the end, and how long the replay took (s)."""
    t0 = time.perf_counter()
    states = replay(plan, fmu, tolerance)
    seconds = time.perf_counter() - t0
    diff = np.abs(states - plan.states)
    return {"fmu": str(fmu), "tolerance": tolerance,
            "phi_end_error": float(diff[-1, 0]),
            "max_error": {n: float(diff[:, j].max()) for j, n in enumerate(STATE_NAMES)},
            "seconds": seconds}


def same_plan_symbolic(plan: Plan, hessian: str | None = None,
                       **solve_options: Any) -> dict[str, Any]:
    """The plan's problem solved again on the symbolic model (the core traced with CasADi,
    the same wheel) at the same transcription (intervals, RK4 steps) and ``hessian``
    (default: the plan's): both costs, the relative difference, both solve times."""
    from .symbolic import symbolic_model

    model = symbolic_model(plan.parameters)
    other = solve(plan.problem, model, intervals=plan.intervals, steps=plan.steps,
                  hessian=hessian or plan.hessian, **solve_options)
    return {"cost": other.cost, "plan_cost": plan.cost,
            "relative_difference": abs(other.cost - plan.cost) / max(abs(plan.cost), 1e-300),
            "hessian": other.hessian, "status": other.status, "iterations": other.iterations,
            "solve_time": other.solve_time, "solve_cpu_time": other.solve_cpu_time,
            "plan_solve_time": plan.solve_time, "plan_solve_cpu_time": plan.solve_cpu_time,
            "max_state_difference": float(np.max(np.abs(other.states - plan.states)))}


def convergence(problem: Any, model: Any, intervals: Sequence[int] = (50, 100, 200),
                **solve_options: Any) -> list[dict[str, Any]]:
    """The optimal cost of ``problem`` on ``model`` at each number of ``intervals``, each
    solve warm-started from the previous; with the change from the previous grid."""
    out: list[dict[str, Any]] = []
    previous = None
    for n in intervals:
        p = solve(problem, model, intervals=n, initial=previous, **solve_options)
        row = {"intervals": n, "cost": p.cost, "status": p.status,
               "iterations": p.iterations, "solve_time": p.solve_time}
        if out:
            row["change"] = p.cost - out[-1]["cost"]
        out.append(row)
        previous = p
    return out


def check_plan(plan: Plan, replay_fmus: Sequence[str | os.PathLike] = (),
               symbolic: bool = True) -> dict[str, Any]:
    """The checks of a plan's record: the replays through ``replay_fmus`` (Co-Simulation
    FMUs), the energy balance, ``mu_required`` along the plan, the symbolic model's cost
    at the same transcription and Hessian option (``symbolic``; the standard torus only).
    A check that cannot run says why in its entry."""
    out: dict[str, Any] = {}
    replays = []
    for fmu in replay_fmus:
        try:
            replays.append(replay_errors(plan, fmu))
        except (RuntimeError, OSError, ValueError) as exc:
            replays.append({"fmu": str(fmu), "error": str(exc)})
    out["replay"] = replays
    eb = energy_balance(plan)
    out["energy"] = {"work": eb["work"], "energy_change": eb["energy_change"],
                     "difference": eb["difference"],
                     "relative_difference": abs(eb["difference"]) / max(
                         abs(eb["work"]), abs(eb["energy_change"]), 1e-300)}
    mu = plan.mu_required
    out["mu_required"] = {"max": float(np.max(mu)), "at_time": float(plan.times[int(
        np.argmax(mu))]), "mu_road": plan.parameters.get("mu_road"),
        "values": mu.tolist()}
    if symbolic:
        try:
            out["symbolic"] = same_plan_symbolic(plan)
        except ValueError as exc:
            out["symbolic"] = {"error": str(exc)}
    return out
