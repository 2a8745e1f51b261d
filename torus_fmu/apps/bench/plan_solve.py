"""Planning benchmark for ``torus-fmu bench`` (section ``plan``), ratios in one run.

The flagship roll-in (18 deg at 135 deg/s in 2 s, ``N = 100`` shooting intervals of one
RK4 step; ``tiny``: ``N = 20``) solved by IPOPT with the limited-memory Hessian (what an
FMU with first derivatives allows) through the native FMI 2.0 Model Exchange RollingTorus
(CasADi's DaeBuilder, the FMU's directional derivatives) and through the physics core
traced as CasADi expressions, taking turns (``rounds`` each), the median of each:

* the solve's wall time and CPU time, the iterations and the cost (the two costs agree:
  the same NLP);
* where the (CPU) time goes: the constraint Jacobians (``nlp_jac_g``: the FMU's directional
  derivatives through RK4), the constraints (``nlp_g``), the cost and its gradient, and
  the rest (IPOPT itself: the linear solves, the L-BFGS update);
* the ratio FMU / symbolic of the solve time (the target: at most 2) and the FMU's solve
  under 1 s (the target, at ``N = 100``), both judged on the CPU time: this machine is
  shared by several sessions, whose load stretches the wall clock (by 2-7x at a load
  average of 10 on 2 cores) but not the CPU time a solve takes; the wall times are
  reported beside.
"""

from __future__ import annotations

import statistics
from collections.abc import Callable
from pathlib import Path
from typing import Any

__all__ = ["SIZES", "bench_plan"]

#: intervals and rounds per size
SIZES = {"tiny": dict(intervals=20, rounds=1), "full": dict(intervals=100, rounds=5)}
#: IPOPT's timers reported, by what they time
PARTS = {"nlp_jac_g": "constraint Jacobian", "nlp_g": "constraints",
         "nlp_grad_f": "cost gradient", "nlp_f": "cost"}


def _one(problem: Any, model: Any, intervals: int) -> dict[str, Any]:
    from torus_fmu.plan import solve

    p = solve(problem, model, intervals=intervals, hessian="limited-memory")
    parts = {k: p.timing.get(f"t_proc_{k}", 0.0) for k in PARTS}  # CPU time
    return {"wall_s": p.solve_time, "cpu_s": p.solve_cpu_time,
            "iterations": p.iterations, "cost": p.cost, "status": p.status,
            "parts_s": parts, "ipopt_s": p.solve_cpu_time - sum(parts.values())}


def _median(rows: list[dict[str, Any]]) -> dict[str, Any]:
    out = dict(rows[len(rows) // 2])
    for key in ("wall_s", "cpu_s", "ipopt_s"):
        out[key] = statistics.median(r[key] for r in rows)
    out["parts_s"] = {k: statistics.median(r["parts_s"][k] for r in rows) for k in PARTS}
    return out


def bench_plan(fmu_dir: Path, size_name: str, report: Callable[[str], None]) -> dict:
    """Run the section (see the module docstring); ``{}`` with a line when the native
    FMU is not built."""
    from torus_fmu.native.make import native_dir
    from torus_fmu.plan import fmu_model, problem, symbolic_model

    size = SIZES[size_name]
    fmu = native_dir(fmu_dir, 2) / "RollingTorus.fmu"
    if not fmu.is_file():
        report(f"  {fmu} not built (no C compiler when 'torus-fmu build' ran): skipped")
        return {}
    through = fmu_model(fmu)
    symbolic = symbolic_model(through.parameters)
    prob = problem("roll-in", through.core)
    n = size["intervals"]
    runs: dict[str, list] = {"fmu": [], "symbolic": []}
    for _ in range(size["rounds"]):  # taking turns: the machine's speed shifts both alike
        runs["fmu"].append(_one(prob, through, n))
        runs["symbolic"].append(_one(prob, symbolic, n))
    res = {k: _median(v) for k, v in runs.items()}
    ratio = res["fmu"]["wall_s"] / res["symbolic"]["wall_s"]
    out = {"intervals": n, "rounds": size["rounds"], "hessian": "limited-memory",
           **res, "ratio_fmu_to_symbolic": ratio,
           "ratio_fmu_to_symbolic_cpu": res["fmu"]["cpu_s"] / res["symbolic"]["cpu_s"],
           "cost_relative_difference": abs(res["fmu"]["cost"] - res["symbolic"]["cost"])
           / abs(res["symbolic"]["cost"])}
    for name in ("fmu", "symbolic"):
        r = res[name]
        parts = ", ".join(f"{PARTS[k]} {v * 1e3:.0f} ms" for k, v in r["parts_s"].items()
                          if v > 0.0005)
        report(f"  roll-in N = {n} through the {'FMU' if name == 'fmu' else 'symbolic model'}:"
               f" {r['wall_s']:.3f} s (CPU {r['cpu_s']:.3f} s), {r['iterations']} iterations,"
               f" cost {r['cost']:.12g}; CPU: {parts}, IPOPT itself {r['ipopt_s'] * 1e3:.0f} ms")
    report(f"  FMU / symbolic: {ratio:.2f}x wall, {out['ratio_fmu_to_symbolic_cpu']:.2f}x CPU;"
           f" costs differ by {out['cost_relative_difference']:.1e} (relative)")
    if size_name == "full":
        out["targets"] = {
            "plan_roll_in_N100_fmu_solve_under_1s_cpu": res["fmu"]["cpu_s"] < 1.0,
            "plan_fmu_solve_at_most_2x_symbolic_cpu": out["ratio_fmu_to_symbolic_cpu"] <= 2.0}
    return out
