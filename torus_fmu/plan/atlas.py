"""The effort atlas: what it costs to enter each steady turn of Fig. 3.

The roll-in (:func:`torus_fmu.plan.problems.roll_in`: from upright straight rolling at a
pitch rate to the green steady turn (10) at roll ``phi`` with the same pitch rate, in
2 s, least effort ``∫(tau_drive² + tau_steer²) dt``, ``|tau| <= 20 N m``, the path
constraints on) into every green turn of the ``fig3-by-simulation`` sweep's grid -- roll
2 to 40 deg by 2, its 40 speeds from 0 to 350 deg/s -- planned through the native FMI 2.0
Model Exchange RollingTorus, one case per turn, on the sweep machinery
(:func:`torus_fmu.cosim.sweep.runner.run_sweep`: dask workers, the table written as it
grows, ``resume``).

**Warm starts.** A worker keeps the plans it solved; a case starts from the nearest of
them within one grid step in roll and speed (a neighbour: the batches hold neighbouring
cases, in the grid's order), else from the problem's own guess. The row says which
(``warm_started``).

**Nothing is dropped.** A case IPOPT does not solve is a row with ``converged = False``
and IPOPT's status (``Infeasible_Problem_Detected``: no torque within the bounds does
it, e.g. at the lowest speeds, where the steer torque can barely lean the wheel); the
picture marks it.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Mapping
from pathlib import Path
from typing import Any

__all__ = ["ATLAS_SIZES", "atlas_cases", "atlas_sweep", "plot_atlas", "roll_in_effort",
           "summary_atlas"]

#: the grid per size: (roll angles in deg, speeds |theta_dot| in deg/s), and the intervals
ATLAS_SIZES = ("tiny", "full")
#: the solved plans of this process, by (phi_deg, speed_deg_s): the warm starts
_SOLVED: dict[tuple[float, float], Any] = {}
#: the planner's model of each FMU file of this process
_MODELS: dict[str, Any] = {}


def _grid(size: str) -> tuple[list[float], list[float]]:
    import numpy as np

    if size == "tiny":
        return [16.0, 18.0], [float(s) for s in np.linspace(0.0, 350.0, 40)[14:17]]
    return [float(p) for p in range(2, 41, 2)], [float(s) for s in np.linspace(0.0, 350.0, 40)]


def atlas_cases(size: str = "full") -> list[dict[str, Any]]:
    """The green steady turns of the fig3-by-simulation grid (roll 0 excluded: the roll-in
    into upright rolling is no manoeuvre): ``{phi_deg, speed_deg_s}``."""
    from torus_fmu.cosim.sweep.studies import fig3_cases

    phis, speeds = _grid(size)
    return [{"phi_deg": c["phi_deg"], "speed_deg_s": c["speed_deg_s"]}
            for c in fig3_cases(phis, speeds) if c["branch"] == "green"]


def _warm(phi_deg: float, speed: float, dphi: float, dspeed: float) -> Any:
    best, dist = None, math.inf
    for (p, s), plan in _SOLVED.items():
        if abs(p - phi_deg) <= dphi * 1.001 and abs(s - speed) <= dspeed * 1.001:
            d = abs(p - phi_deg) / dphi + abs(s - speed) / dspeed
            if d < dist:
                best, dist = plan, d
    return best


def roll_in_effort(case: Mapping[str, Any], env: Any, intervals: int = 40,
                   time: float = 2.0, dphi_deg: float = 2.0,
                   dspeed_deg_s: float = 350.0 / 39) -> dict[str, Any]:
    """One case of the atlas (a sweep scenario): the roll-in into the green turn at
    ``phi_deg``, ``speed_deg_s`` (|theta_dot|) through the sweep's RollingTorus FMU (a Model
    Exchange one: run the sweep with the native FMUs)."""
    from .model import fmu_model
    from .problems import problem
    from .transcription import solve

    phi_deg, speed = float(case["phi_deg"]), float(case["speed_deg_s"])
    path = str(env.fmu("RollingTorus"))
    if path not in _MODELS:
        _MODELS[path] = fmu_model(path)
    model = _MODELS[path]
    prob = problem("roll-in", model.core, phi=math.radians(phi_deg),
                   theta_dot=-math.radians(speed), time=time)
    warm = _warm(phi_deg, speed, dphi_deg, dspeed_deg_s)
    plan = solve(prob, model, intervals=intervals, initial=warm, max_iter=1000)
    if plan.success:
        _SOLVED[(phi_deg, speed)] = plan
    import numpy as np

    return {
        "converged": plan.success,
        "ipopt_status": plan.status,
        "cost": plan.cost if plan.success else math.nan,
        "iterations": plan.iterations,
        "warm_started": warm is not None,
        "solve_cpu_s": plan.solve_cpu_time,
        "max_violation": plan.max_violation,
        "mu_required_max": float(np.max(plan.mu_required)),
        "tau_steer_max_abs": float(np.max(np.abs(plan.torques[:, 1]))),
        "tau_drive_max_abs": float(np.max(np.abs(plan.torques[:, 0]))),
        "psi_dot": float(prob.final["psi_dot"]),
        "intervals": intervals,
    }


def plot_atlas(table: Any, out_dir: Path, name: str) -> list[Path]:
    """Fig. 3's green branch (the linearization, as in the paper) beside the atlas: the
    roll-in's optimal cost over (|theta_dot|, phi), the unconverged turns marked."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.colors import LogNorm

    from torus_fmu import paper_wheel
    from torus_fmu.analysis import stability as analysis

    phis = sorted(table["phi_deg"].unique())
    chart = analysis.stability_chart(paper_wheel(), phis_deg=phis, n_speeds=400)
    fig, (ax, ax2) = plt.subplots(1, 2, figsize=(14, 5.5))
    cmap = plt.get_cmap("viridis")
    n = len(chart.phis_deg)
    for i in range(n):
        ax.plot(chart.speeds_deg, chart.frequency["green"][i], lw=0.8,
                color=cmap(i / max(n - 1, 1)))
    ax.axhline(0.0, color="k", lw=0.6)
    ax.set_ylim(-5.0, 12.0)
    ax.set_xlim(0.0, 350.0)
    ax.set_xlabel(r"$|\dot\theta|$ (deg/s)")
    ax.set_ylabel("signed natural frequency (rad/s), green branch\n"
                  r"$\omega>0$: stable;  $-|\lambda|$: unstable")
    ax.set_title(f"Fig. 3, green branch (roll {phis[0]:g}..{phis[-1]:g} deg, colour)",
                 fontsize=9)
    ax.grid(True, lw=0.3)
    ran = table[table["status"] == "ok"]
    ok = ran[ran["converged"].astype(bool)]
    bad = ran[~ran["converged"].astype(bool)]
    failed = table[table["status"] != "ok"]
    if len(ok):
        sc = ax2.scatter(ok["speed_deg_s"], ok["phi_deg"], c=ok["cost"], s=40, marker="s",
                         cmap="magma_r", norm=LogNorm(vmin=float(ok["cost"].min()),
                                                      vmax=float(ok["cost"].max())))
        fig.colorbar(sc, ax=ax2, label=r"roll-in cost $\int(\tau_d^2+\tau_s^2)\,dt$ (N² m² s)")
    ax2.plot(bad["speed_deg_s"], bad["phi_deg"], "rx", ms=6,
             label=f"not converged ({len(bad)}: IPOPT's status in the table)")
    ax2.plot(failed["speed_deg_s"], failed["phi_deg"], "k+", ms=7,
             label=f"failed ({len(failed)}: message in the table)")
    ax2.set_xlim(0.0, 350.0)
    ax2.set_xlabel(r"$|\dot\theta|$ (deg/s)")
    ax2.set_ylabel("roll of the turn (deg)")
    ax2.set_title(f"effort atlas: the 2 s roll-in from upright rolling into {len(table)} green "
                  "turns, |tau| <= 20 N m", fontsize=9)
    ax2.legend(fontsize=7, loc="upper right")
    ax2.grid(True, lw=0.3)
    path = Path(out_dir) / f"{name}.png"
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return [path]


def summary_atlas(table: Any) -> str:
    ran = table[table["status"] == "ok"]
    ok = ran[ran["converged"].astype(bool)]
    text = (f"{len(table)} green turns: {len(ok)} roll-ins solved, "
            f"{len(ran) - len(ok)} not converged, {len(table) - len(ran)} failed")
    if len(ok):
        lo, hi = ok.loc[ok["cost"].idxmin()], ok.loc[ok["cost"].idxmax()]
        text += (f"; cost from {lo['cost']:.4g} ({lo['phi_deg']:g} deg, "
                 f"{lo['speed_deg_s']:.1f} deg/s) to {hi['cost']:.4g} ({hi['phi_deg']:g} deg, "
                 f"{hi['speed_deg_s']:.1f} deg/s); {int(ok['warm_started'].sum())} warm-started")
        loose = int((ok["ipopt_status"] != "Solve_Succeeded").sum())
        if loose:
            text += f"; {loose} only to IPOPT's acceptable level (Solved_To_Acceptable_Level)"
    return text


def atlas_sweep(size: str = "full", intervals: int = 40) -> Any:
    """The atlas as a :class:`torus_fmu.cosim.sweep.runner.Sweep` (run it with
    ``run_sweep(..., native=True)``: the planner needs the Model Exchange FMU)."""
    from torus_fmu.cosim.sweep.runner import Sweep

    if size not in ATLAS_SIZES:
        raise ValueError(f"size must be one of {ATLAS_SIZES}, got {size!r}")
    return Sweep("effort-atlas", atlas_cases(size),
                 functools.partial(roll_in_effort, intervals=intervals),
                 fmus=("RollingTorus",), plot=plot_atlas, summary=summary_atlas,
                 description="the roll-in's optimal cost (2 s, least effort, |tau| <= 20 N m) "
                             "from upright rolling into every green steady turn of the "
                             "fig3-by-simulation grid, at the same theta_dot")
