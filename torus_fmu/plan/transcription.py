"""Direct multiple shooting over a fixed-step RK4 integration of the model, solved by IPOPT.

The transcription (docs/plan.md says why this one): the horizon is cut into ``N`` equal
intervals; the torques are held constant over each (zero-order hold, the way a
co-simulation master applies them at its communication points); the state at every grid
point is a variable; over each interval the model's derivatives are integrated by
``steps`` classical Runge-Kutta steps and the end must meet the next grid point (the
shooting gaps, equality constraints). The model enters only through ``ode(x, u)`` and
``forces(x, u)`` and their first derivatives (from the FMU's directional derivatives,
or CasADi's AD of the symbolic model): the symbolic model's intervals as one mapped call
(``Function.map``), an FMU's one call per interval (CasADi 3.8.2's map of a DaeBuilder
function gives a wrong Jacobian; see ``solve``). The path constraints hold at both ends
of every interval with that interval's torque; the cost ``effort`` is exact for the held
torques, ``h sum |u_k|^2``.

IPOPT's Hessian: ``limited-memory`` (L-BFGS: what an FMU with first derivatives only
allows; the default) or ``exact`` (CasADi's second derivatives: the symbolic model only).
"""

from __future__ import annotations

import math
import time as _time
from dataclasses import dataclass, field

import numpy as np

from torus_fmu.core.dynamics import STATE_NAMES

from .model import INPUTS, PlanModel
from .problems import Problem

__all__ = ["HESSIANS", "Plan", "solve"]

#: IPOPT's Hessian options
HESSIANS = ("limited-memory", "exact")
#: the normal load the contact constraint keeps (the FMU's validity monitor's bound)
CONTACT_FRACTION = 0.01


@dataclass
class Plan:
    """A solved problem: the grid, the states at its points, the torques held over each
    interval, and how the solve went."""

    problem: Problem
    model: str
    source: str
    times: np.ndarray          # (N + 1,)
    states: np.ndarray         # (N + 1, 8), STATE_NAMES order
    torques: np.ndarray        # (N, 2), held from times[k] to times[k + 1]
    cost: float
    status: str
    success: bool
    iterations: int
    solve_time: float          # s, the solve itself (wall clock)
    solve_cpu_time: float      # s, the solve's CPU time (this process)
    build_time: float          # s, building the NLP
    max_violation: float       # the largest violation of a constraint or bound
    hessian: str
    intervals: int
    steps: int
    forces: np.ndarray         # (N + 1, 3) F_long, F_lat, F_normal at the grid points
    parameters: dict[str, float] = field(default_factory=dict)
    units: dict[str, str] = field(default_factory=dict)
    timing: dict[str, float] = field(default_factory=dict)

    @property
    def horizon(self) -> float:
        return float(self.times[-1])

    def state(self, name: str) -> np.ndarray:
        return self.states[:, STATE_NAMES.index(name)]

    @property
    def mu_required(self) -> np.ndarray:
        """``|(F_long, F_lat)| / F_normal`` at the grid points (with the torque of the
        interval that starts there; the last point with the last torque)."""
        f = self.forces
        with np.errstate(divide="ignore", invalid="ignore"):
            mu = np.hypot(f[:, 0], f[:, 1]) / f[:, 2]
        return np.where(f[:, 2] > 0.0, mu, np.inf)


def _rk4(ode, x, u, h, steps: int):
    for _ in range(steps):
        k1 = ode(x, u)
        k2 = ode(x + 0.5 * h * k1, u)
        k3 = ode(x + 0.5 * h * k2, u)
        k4 = ode(x + h * k3, u)
        x = x + h / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
    return x


def _guess(problem: Problem, model: PlanModel, times: np.ndarray) -> np.ndarray:
    """A first guess: the rates and roll interpolated from start to end, the pose
    integrated from them and bent onto the fixed final pose."""
    n = len(times)
    T = times[-1]
    if problem.guess is not None:
        return np.array([[problem.guess(t).get(s, 0.0) for s in STATE_NAMES] for t in times])
    x0 = np.array([problem.initial.get(s, 0.0) for s in STATE_NAMES])
    out = np.tile(x0, (n, 1))
    w = times / T
    for name in ("phi", "phi_dot", "theta_dot", "psi_dot"):
        j = STATE_NAMES.index(name)
        out[:, j] = x0[j] + w * (problem.final.get(name, x0[j]) - x0[j])
    core = model.core
    dt = np.diff(times)
    for k in range(n - 1):
        phi, thd, psid, psi = out[k, 0], out[k, 6], out[k, 7], out[k, 2]
        v = core.speed(phi, thd, psid)
        out[k + 1, 1] = out[k, 1] + dt[k] * thd
        out[k + 1, 2] = psi + dt[k] * psid
        out[k + 1, 3] = out[k, 3] + dt[k] * v * math.cos(psi)
        out[k + 1, 4] = out[k, 4] + dt[k] * v * math.sin(psi)
    for name in ("theta", "psi", "x", "y"):
        if name in problem.final:
            j = STATE_NAMES.index(name)
            out[:, j] += w * (problem.final[name] - out[-1, j])
    return out


def solve(problem: Problem, model: PlanModel, intervals: int = 100, steps: int = 1,
          hessian: str = "limited-memory", tol: float = 1e-10, max_iter: int = 3000,
          initial: Plan | None = None, verbose: bool = False) -> Plan:
    """Solve ``problem`` on ``model`` (:func:`torus_fmu.plan.fmu_model` or
    :func:`torus_fmu.plan.symbolic_model`) by multiple shooting over ``intervals``
    intervals of ``steps`` RK4 steps each, IPOPT with the ``hessian`` option; ``initial``:
    a plan to start from (its grid interpolated). Returns the :class:`Plan` whether or not
    IPOPT converged (``success``, ``status`` say)."""
    import casadi as ca

    found = problem.problems()
    if intervals < 2:
        found.append(f"intervals = {intervals}: at least 2")
    if steps < 1:
        found.append(f"steps = {steps}: at least 1")
    if hessian not in HESSIANS:
        found.append(f"hessian {hessian!r}: one of {', '.join(HESSIANS)}")
    if hessian == "exact" and not model.second_derivatives:
        found.append(f"{model.name}: the model gives first derivatives only (an FMU): "
                     "use the limited-memory Hessian")
    if found:
        raise ValueError("; ".join(found))
    t_build = _time.perf_counter()
    N, nx, nu = intervals, len(STATE_NAMES), len(INPUTS)
    p = model.parameters
    mg = p["m"] * p["g"]
    X = ca.MX.sym("X", nx, N + 1)
    U = ca.MX.sym("U", nu, N)
    free = problem.free_time is not None
    T = ca.MX.sym("T") if free else problem.time
    h = T / N

    # one RK4 interval as a function, mapped over the grid
    xs, us, hs = ca.MX.sym("x", nx), ca.MX.sym("u", nu), ca.MX.sym("h")
    step = ca.Function("interval", [xs, us, hs], [_rk4(model.ode, xs, us, hs / steps, steps)])
    forces = model.forces
    if model.second_derivatives:  # all SX inside: one flat expression graph
        step = step.expand()

    def each(f, n: int, *args):
        """``f`` over the columns of ``args``: one mapped call (symbolic model) or one
        call per column (an FMU: CasADi 3.8.2's Map of a DaeBuilder function gives a wrong
        Jacobian, its columns mixed by ~1e-3; the calls one by one give the exact one)."""
        if model.second_derivatives:
            return f.map(n)(*args)
        return ca.horzcat(*[f(*[a[:, k] for a in args]) for k in range(n)])

    Xend = each(step, N, X[:, :-1], U, ca.repmat(h, 1, N))
    gaps = ca.vec(X[:, 1:] - Xend)
    g = [gaps]
    lbg = [np.zeros(nx * N)]
    ubg = [np.zeros(nx * N)]
    if problem.no_slip or problem.contact:
        # both ends of every interval, with its torque
        F = each(forces, 2 * N, ca.horzcat(X[:, :-1], X[:, 1:]), ca.horzcat(U, U)) / mg
        fl, ft, fn = F[0, :], F[1, :], F[2, :]
        if problem.no_slip:
            mu = p["mu_road"]
            g += [ca.vec(fl * fl + ft * ft - mu * mu * fn * fn), ca.vec(fn)]
            lbg += [np.full(2 * N, -np.inf), np.zeros(2 * N)]
            ubg += [np.zeros(2 * N), np.full(2 * N, np.inf)]
        if problem.contact:
            g += [ca.vec(fn)]
            lbg += [np.full(2 * N, CONTACT_FRACTION)]
            ubg += [np.full(2 * N, np.inf)]
    if problem.cost == "effort":
        J = h * ca.sumsqr(U)
    elif problem.cost == "time":
        J = T
    else:
        stage = ca.Function("stage", [xs, us], [problem.cost(xs, us)])
        J = h * ca.sum2(stage.map(N)(X[:, :-1], U))

    w = [ca.vec(X), ca.vec(U)] + ([T] if free else [])
    lbx_x = np.full((nx, N + 1), -np.inf)
    ubx_x = np.full((nx, N + 1), np.inf)
    x0 = np.array([problem.initial.get(s, 0.0) for s in STATE_NAMES])
    lbx_x[:, 0] = ubx_x[:, 0] = x0
    for name, value in problem.final.items():
        j = STATE_NAMES.index(name)
        lbx_x[j, -1] = ubx_x[j, -1] = value
    if problem.roll_limit:
        lim = p["phi_max"]
        lbx_x[0, 1:] = np.maximum(lbx_x[0, 1:], -lim)
        ubx_x[0, 1:] = np.minimum(ubx_x[0, 1:], lim)
    tau = np.array(problem.tau_max, dtype=float)[:, None]
    lbx = [lbx_x.ravel(order="F"), np.tile(-tau, (1, N)).ravel(order="F")]
    ubx = [ubx_x.ravel(order="F"), np.tile(tau, (1, N)).ravel(order="F")]
    if free:
        lbx.append([problem.free_time[0]])
        ubx.append([problem.free_time[1]])

    T0 = problem.time if initial is None else initial.horizon
    times0 = np.linspace(0.0, T0, N + 1)
    if initial is not None:
        Xg = np.column_stack([np.interp(times0, initial.times, initial.states[:, j])
                              for j in range(nx)])
        mid = 0.5 * (initial.times[:-1] + initial.times[1:])
        Ug = np.column_stack([np.interp(0.5 * (times0[:-1] + times0[1:]), mid,
                                        initial.torques[:, j]) for j in range(nu)])
    else:
        Xg = _guess(problem, model, times0)
        Ug = np.zeros((N, nu))
    w0 = [Xg.T.ravel(order="F"), Ug.T.ravel(order="F")] + ([[T0]] if free else [])

    nlp = {"x": ca.vertcat(*w), "f": J, "g": ca.vertcat(*g)}
    opts = {"ipopt.hessian_approximation": hessian, "ipopt.tol": tol,
            "ipopt.max_iter": max_iter, "ipopt.print_level": 5 if verbose else 0,
            "print_time": bool(verbose), "ipopt.sb": "yes",
            # IPOPT relaxes the bounds by 1e-8 inside; the answer is put back within them
            # (a torque of 20.0000001 N m would exceed an FMU's limit)
            "ipopt.honor_original_bounds": "yes"}
    solver = ca.nlpsol("plan", "ipopt", nlp, opts)
    lbx, ubx = np.concatenate([np.ravel(a) for a in lbx]), np.concatenate(
        [np.ravel(a) for a in ubx])
    lbg, ubg = np.concatenate(lbg), np.concatenate(ubg)
    build_time = _time.perf_counter() - t_build
    t0, c0 = _time.perf_counter(), _time.process_time()
    sol = solver(x0=np.concatenate([np.ravel(a) for a in w0]), lbx=lbx, ubx=ubx,
                 lbg=lbg, ubg=ubg)
    wall, cpu = _time.perf_counter() - t0, _time.process_time() - c0
    stats = solver.stats()
    wopt = np.asarray(sol["x"]).ravel()
    gopt = np.asarray(sol["g"]).ravel()
    violation = max(0.0, float(np.max(np.maximum(lbg - gopt, gopt - ubg), initial=0.0)),
                    float(np.max(np.maximum(lbx - wopt, wopt - ubx), initial=0.0)))
    Xo = wopt[:nx * (N + 1)].reshape((N + 1, nx))
    Uo = wopt[nx * (N + 1):nx * (N + 1) + nu * N].reshape((N, nu))
    To = float(wopt[-1]) if free else float(problem.time)
    Fo = np.asarray(forces.map(N + 1)(Xo.T, np.vstack([Uo, Uo[-1:]]).T)).T
    timing = {k: float(v) for k, v in stats.items()
              if k.startswith(("t_wall_", "t_proc_")) and isinstance(v, (int, float))}
    timing.update(t_wall_total=wall, t_proc_total=cpu)
    return Plan(problem=problem, model=model.name, source=model.source,
                times=np.linspace(0.0, To, N + 1), states=Xo, torques=Uo,
                cost=float(sol["f"]), status=str(stats.get("return_status")),
                success=bool(stats.get("success")), iterations=int(stats.get("iter_count", -1)),
                solve_time=wall, solve_cpu_time=cpu, build_time=build_time,
                max_violation=violation, hessian=hessian, intervals=N, steps=steps,
                forces=Fo, parameters=dict(p), units=dict(model.units), timing=timing)
