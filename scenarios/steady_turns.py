"""Scenario 2 -- steady turns at the paper's Fig. 3 points, through the RollingTorus FMU.

At roll ``phi = 18 deg`` and pitch rates ``|theta_dot| = 112, 135, 200 deg/s`` (forward
running: ``theta_dot < 0``) the green-branch yaw rate solves (10)
(:func:`torus_fmu.core.steady.steady_yaw_rates`). The linearization of (6) there
(:func:`torus_fmu.analysis.stability.equilibrium_eigenvalues`) has two zero eigenvalues and a
pair ``+-i omega`` (stable: 112 and 200 deg/s) or ``+-lambda`` (unstable: 135 deg/s).

Each turn is simulated undriven from the steady state with a tiny roll perturbation
``delta_phi`` (default 1e-7 rad; FMU tolerance 1e-10). The roll *rate* carries only the
non-zero modes (the zero modes are neighbouring steady turns with ``phi_dot = 0``), so it
is what is measured: the angular frequency from its zero crossings (stable), or the growth
rate from a fit of ``A exp(lambda t) + B exp(-lambda t)`` to ``phi_dot`` while
``|phi_dot| < fit_limit`` (default 1e-5 rad/s, the linear regime) (unstable), set beside
the linearized prediction. The unstable turn is then followed into its large excursion.
"""

from __future__ import annotations

import math
import os
import sys
from typing import Any

import numpy as np

from torus_fmu import paper_wheel
from torus_fmu.analysis import stability as analysis
from torus_fmu.core import steady

from . import _common as C

NAME = "steady_turns"

#: (|theta_dot| in deg/s) at the paper's Fig. 3 points, phi = 18 deg
POINTS_DEG_S = (112.0, 135.0, 200.0)
PHI = math.radians(18.0)


def prediction(model: Any, phi: float, theta_dot: float) -> dict[str, float]:
    """Green-branch yaw rate and the linearized non-zero eigenvalue pair at (phi, theta_dot)."""
    green, _ = steady.steady_yaw_rates(model, phi, theta_dot)
    ev = analysis.equilibrium_eigenvalues(model, phi, theta_dot, green)
    lam = ev[np.argmax(np.abs(ev))]
    unstable = abs(lam.real) > abs(lam.imag)
    return {"psi_dot": float(green), "speed": float(model.speed(phi, theta_dot, green)),
            "unstable": bool(unstable),
            "growth_rate": float(abs(lam.real)) if unstable else 0.0,
            "omega": 0.0 if unstable else float(abs(lam.imag))}


def run(out_dir: str | os.PathLike = "results", fmu_dir: str | os.PathLike = "dist",
        duration: float = 12.0, step_size: float = 0.01, delta_phi: float = 1e-7,
        fit_limit: float = 1e-5,
        points_deg_s: tuple[float, ...] = POINTS_DEG_S, quiet: bool = False) -> dict[str, Any]:
    """Run the three turns; write ``steady_turns.csv`` (all runs side by side, prefixed
    ``torus112.`` etc. on the common time grid) and ``steady_turns.png``; return the summary."""
    model = paper_wheel()
    runs = []
    for d in points_deg_s:
        thd = -math.radians(d)
        pred = prediction(model, PHI, thd)
        torus = C.torus_unit(fmu_dir, phi_start=PHI + delta_phi, theta_dot_start=thd,
                             psi_dot_start=pred["psi_dot"], tolerance=1e-10, max_step=0.01)
        res = C.run([torus], [], duration, step_size, inputs=C.NO_TORQUE,
                    record=[f"torus.{n}" for n in ("phi", "phi_dot", "theta_dot", "psi_dot",
                                                   "x", "y", "speed", "energy")])
        t, phid = res.time, res["torus.phi_dot"]
        end = C.describe_end(res, duration)
        entry: dict[str, Any] = {"theta_dot_deg_s": -d,
                                 "psi_dot_deg_s": math.degrees(pred["psi_dot"]),
                                 "speed_m_s": pred["speed"], "status": end["status"],
                                 "message": end["message"], "t_end": float(t[-1]),
                                 "end": end, "unit": torus}
        if pred["unstable"]:
            rate, t_fit = C.measure_growth_rate(t, phid, hi=fit_limit)
            entry.update(prediction="unstable", growth_rate_pred=pred["growth_rate"],
                         growth_rate_meas=rate, fit_window_s=(float(t[0]), t_fit),
                         rel_error=abs(rate - pred["growth_rate"]) / pred["growth_rate"])
        else:
            omega, n = C.measure_frequency(t, phid)
            entry.update(prediction="stable", omega_pred=pred["omega"], omega_meas=omega,
                         n_crossings=n,
                         rel_error=abs(omega - pred["omega"]) / pred["omega"],
                         max_roll_dev_deg=float(np.degrees(np.max(np.abs(res["torus.phi"] - PHI)))))
        entry["result"] = res
        runs.append(entry)

    # one CSV: the common time grid (the longest run), every run's columns prefixed
    n_max = max(len(e["result"].data) for e in runs)
    longest = max(runs, key=lambda e: len(e["result"].data))["result"]
    cols = [("time", np.float64)]
    for e in runs:
        tag = f"torus{abs(e['theta_dot_deg_s']):.0f}"
        cols += [(tag + n[5:], np.float64) for n in e["result"].names if n != "time"]
    data = np.full(n_max, np.nan, dtype=cols)
    data["time"] = longest.time
    for e in runs:
        tag = f"torus{abs(e['theta_dot_deg_s']):.0f}"
        r = e["result"]
        for n in r.names:
            if n != "time":
                data[tag + n[5:]][: len(r.data)] = r[n]
    from torus_fmu.cosim import results

    units: dict[str, str] = {}
    params: dict[str, Any] = {}
    start: dict[str, Any] = {}
    for e in runs:
        tag = f"torus{abs(e['theta_dot_deg_s']):.0f}"
        md = C.model_description(e["unit"].fmu)
        units.update(results.fmu_units(md, prefix=tag + "."))
        params[tag] = results.fmu_parameters(md, e["unit"].start_values)
        start[tag] = dict(e["unit"].start_values)
    worst = max(runs, key=lambda e: results.STATUSES.index(e["status"]))
    csv = results.write_result(
        C.out_path(out_dir, NAME + ".csv"), data, model="SteadyTurns (3 RollingTorus runs)",
        units={n: units.get(n, "") for n in data.dtype.names}, parameters=params,
        start_values=start, inputs={"tau_drive": 0.0, "tau_steer": 0.0},
        status=worst["status"],
        message="; ".join(f"torus{abs(e['theta_dot_deg_s']):.0f}: {e['message']}"
                          for e in runs if e["message"]),
        end_time=float(data["time"][-1]))

    # one unit per quantity in every row: roll rate in rad/s, roll deviation in deg
    fig, ax = C.figure(len(runs), 2, figsize=(12, 3.4 * len(runs)), squeeze=False)
    for i, e in enumerate(runs):
        r = e["result"]
        t = r.time
        point = (f"|theta_dot| = {abs(e['theta_dot_deg_s']):.0f} deg/s, psi_dot = "
                 f"{e['psi_dot_deg_s']:.1f} deg/s, v = {e['speed_m_s']:.3f} m/s")
        if e["prediction"] == "unstable":
            measured = (f"growth rate {e['growth_rate_meas']:.4f} 1/s measured, "
                        f"{e['growth_rate_pred']:.4f} 1/s linearized")
            ax[i, 0].semilogy(t[1:], np.abs(r["torus.phi_dot"][1:]), label="|phi_dot|")
            t2 = e["fit_window_s"][1]
            if math.isfinite(t2):
                a2 = np.interp(t2, t, np.abs(r["torus.phi_dot"]))
                tt = np.linspace(max(0.5, t2 - 3.0), min(t[-1], t2 + 3.0), 50)
                ax[i, 0].semilogy(tt, a2 * np.exp(e["growth_rate_pred"] * (tt - t2)), "k--",
                                  lw=0.9, label="exp(lambda t), lambda linearized")
                ax[i, 0].axvline(t2, color="gray", lw=0.9, ls="-.",
                                 label=f"end of the fit (|phi_dot| = {fit_limit:g} rad/s)")
            ax[i, 0].set_ylabel("|roll rate phi_dot| (rad/s)")
            ax[i, 0].legend(loc="lower right")
        else:
            measured = (f"omega {e['omega_meas']:.4f} rad/s measured, "
                        f"{e['omega_pred']:.4f} rad/s linearized")
            ax[i, 0].plot(t, r["torus.phi_dot"])
            ax[i, 0].set_ylabel("roll rate phi_dot (rad/s)")
        ax[i, 0].set_title(f"{point}\n{e['prediction']}: {measured}", fontsize=8)
        ax[i, 1].plot(t, C.deg(r["torus.phi"] - PHI))
        ax[i, 1].set_ylabel("roll phi - 18 deg (deg)")
        ax[i, 1].set_title(f"roll deviation from the steady turn ({e['prediction']})"
                           + (f"\nrun {e['end']['sentence']}" if e["status"] != "completed"
                              else ""), fontsize=8)
        C.time_axes(*ax[i])
    fig.suptitle(f"Steady turns at phi = 18 deg from a {delta_phi:g} rad roll perturbation "
                 "(RollingTorus FMU, undriven)", fontsize=10)
    png = C.save_figure(fig, out_dir, NAME)

    summary: dict[str, Any] = {"scenario": NAME, "phi_deg": 18.0, "delta_phi_rad": delta_phi}
    for e in runs:
        key = f"turn_{abs(e['theta_dot_deg_s']):.0f}"
        summary[key] = {k: v for k, v in e.items() if k not in ("result", "end", "unit")}
    summary["status"] = worst["status"]
    summary["csv"] = str(csv)
    summary["png"] = [str(png)]
    if not quiet:
        parts = []
        for e in runs:
            d = abs(e["theta_dot_deg_s"])
            if e["prediction"] == "unstable":
                parts.append(f"{d:.0f} deg/s diverges: growth {e['growth_rate_meas']:.4f} 1/s "
                             f"(linearized {e['growth_rate_pred']:.4f})")
            else:
                parts.append(f"{d:.0f} deg/s stable: omega {e['omega_meas']:.4f} rad/s "
                             f"(linearized {e['omega_pred']:.4f})")
        print(f"[{NAME}] phi = 18 deg, perturbation {delta_phi:g} rad: " + "; ".join(parts))
        for e in runs:
            C.say_end(NAME, f"the run at {abs(e['theta_dot_deg_s']):.0f} deg/s", e["end"])
    return summary


def main(argv: list[str] | None = None, prog: str | None = None) -> int:
    """Command line: ``python -m scenarios.steady_turns [--points 112 135 200] ...``."""
    p = C.arg_parser(__doc__, duration=12.0, step=0.01, prog=prog)
    p.add_argument("--points", type=C.positive, nargs="+", default=list(POINTS_DEG_S),
                   metavar="DEG_S", help="pitch rates |theta_dot| in deg/s (112 135 200)")
    p.add_argument("--delta-phi", type=C.number, default=1e-7,
                   help="roll perturbation in rad (1e-7)")
    p.add_argument("--fit-limit", type=C.positive, default=1e-5,
                   help="|phi_dot| in rad/s up to which the growth rate is fitted (1e-5)")
    a = p.parse_args(argv)
    return C.execute(p, run, args=a, out_dir=a.out, fmu_dir=a.dist, duration=a.duration,
                     step_size=a.step_size, delta_phi=a.delta_phi, fit_limit=a.fit_limit,
                     points_deg_s=tuple(a.points))


if __name__ == "__main__":
    sys.exit(main())
