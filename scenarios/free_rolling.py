"""Scenario 1 -- free rolling: the undriven torus released leaned, through the RollingTorus FMU.

Start: roll ``phi0`` (default 20 deg), rolling forward at ``theta_dot0`` (default
-6 rad/s, about 1.7 m/s), no roll or yaw rate, no torques. The motion is the paper's
integrable undriven case: the roll angle oscillates periodically, the yaw rate follows
the roll (``w(phi)``, section "Integrability"), the wheel traces a wavy path, and the
energy stays constant (u = 0). Measured from the FMU run: the roll range, the roll
period (mean time between roll maxima) beside the period from the energy integral
(:func:`torus_fmu.analysis.stability.period_by_energy`), the mean yaw rate and the energy drift.
"""

from __future__ import annotations

import math
import os
import sys
from typing import Any

import numpy as np

from torus_fmu import paper_wheel
from torus_fmu.analysis import stability as analysis
from torus_fmu.cosim import CoSimResult

from . import _common as C

NAME = "free_rolling"


def _roll_maxima(t: np.ndarray, phid: np.ndarray) -> np.ndarray:
    """Times of the roll maxima: downward zero crossings of phi_dot (interpolated)."""
    idx = np.nonzero((phid[:-1] > 0.0) & (phid[1:] <= 0.0))[0]
    return t[idx] - phid[idx] * (t[idx + 1] - t[idx]) / (phid[idx + 1] - phid[idx])


def run(out_dir: str | os.PathLike = "results", fmu_dir: str | os.PathLike = "dist",
        duration: float = 10.0, step_size: float = 0.01, phi0: float = math.radians(20.0),
        theta_dot0: float = -6.0, quiet: bool = False) -> dict[str, Any]:
    """Run the scenario, write ``free_rolling.csv`` and ``free_rolling.png``; return the summary."""
    torus = C.torus_unit(fmu_dir, phi_start=phi0, theta_dot_start=theta_dot0, tolerance=1e-10)
    res: CoSimResult = C.run([torus], [], duration, step_size, inputs=C.NO_TORQUE)
    t = res.time
    phi, phid = res["torus.phi"], res["torus.phi_dot"]
    psid, energy = res["torus.psi_dot"], res["torus.energy"]
    maxima = _roll_maxima(t, phid)
    period = float(np.mean(np.diff(maxima))) if len(maxima) >= 2 else math.nan
    model = paper_wheel()
    x0 = (phi0, 0.0, theta_dot0, 0.0)
    try:
        period_pred = analysis.period_by_energy(model, x0)
    except Exception:  # noqa: BLE001 - the prediction is a side note
        period_pred = math.nan
    e0 = float(energy[0])
    drift = float(np.max(np.abs(energy - e0)) / abs(e0))

    end = C.describe_end(res, duration)
    csv = C.write_result(res, out_dir, NAME, [torus], duration, model="RollingTorus",
                         inputs=C.NO_TORQUE)
    fig, ax = C.figure(2, 2, figsize=(11, 7.5))
    ax[0, 0].plot(t, C.deg(phi))
    ax[0, 0].set_ylabel("roll phi (deg)")
    ax[0, 0].set_title(f"roll oscillation: period {period:.3f} s measured, "
                       f"{period_pred:.3f} s from the energy integral", fontsize=9)
    ax[1, 0].plot(t, C.deg(psid))
    ax[1, 0].set_ylabel("yaw rate psi_dot (deg/s)")
    ax2 = ax[1, 0].twinx()
    ax2.plot(t, C.deg(res["torus.theta_dot"]), color="tab:orange")
    ax2.set_ylabel("pitch rate theta_dot (deg/s)", color="tab:orange")
    ax2.grid(False)
    ax[1, 0].set_title("yaw rate (blue, left axis) and pitch rate (orange, right axis) "
                       "follow the roll", fontsize=9)
    ax[0, 1].plot(t, (energy - e0) * 1e9)
    ax[0, 1].set_ylabel("energy drift E - E(0) (nJ)")
    ax[0, 1].set_title(f"E(0) = {e0:.4f} J, max |E - E(0)| / E(0) = {drift:.1e}", fontsize=9)
    C.time_axes(ax[0, 0], ax[1, 0], ax[0, 1])
    C.ground_track(ax[1, 1], res)
    ax[1, 1].set_title("ground track", fontsize=9)
    fig.suptitle(f"Free rolling (undriven): phi0 = {math.degrees(phi0):.1f} deg, "
                 f"theta_dot0 = {theta_dot0:.2f} rad/s", fontsize=10)
    png = C.save_figure(fig, out_dir, NAME)

    summary = {
        "scenario": NAME,
        "status": end["status"],
        "message": end["message"],
        "end_time_s": end["end_time"],
        "duration_s": float(t[-1]),
        "roll_min_deg": float(np.degrees(phi.min())),
        "roll_max_deg": float(np.degrees(phi.max())),
        "roll_period_s": period,
        "roll_period_energy_integral_s": period_pred,
        "n_roll_maxima": int(len(maxima)),
        "mean_yaw_rate_deg_s": float(np.degrees(np.mean(psid))),
        "mean_speed_m_s": float(np.mean(res["torus.speed"])),
        "energy_J": e0,
        "energy_rel_drift": drift,
        "wall_time_s": res.wall_time,
        "csv": str(csv),
        "png": [str(png)],
    }
    if not quiet:
        print(f"[{NAME}] undriven, released at phi = {math.degrees(phi0):.1f} deg: roll "
              f"oscillates between {summary['roll_min_deg']:.2f} and "
              f"{summary['roll_max_deg']:.2f} deg, period {period:.4f} s (energy integral "
              f"{period_pred:.4f} s); mean yaw rate {summary['mean_yaw_rate_deg_s']:.2f} deg/s;"
              f" energy {e0:.4f} J flat to {drift:.1e} (relative)")
        C.say_end(NAME, "the run", end)
    return summary


def main(argv: list[str] | None = None, prog: str | None = None) -> int:
    """Command line: ``python -m scenarios.free_rolling [--phi0 DEG] [--theta-dot0 RAD_S] ...``."""
    p = C.arg_parser(__doc__, duration=10.0, step=0.01, prog=prog)
    p.add_argument("--phi0", type=C.number, default=20.0,
                   help="initial roll angle in deg (20)")
    p.add_argument("--theta-dot0", type=C.number, default=-6.0,
                   help="initial pitch rate in rad/s, negative = forward (-6)")
    a = p.parse_args(argv)
    return C.execute(p, run, args=a, out_dir=a.out, fmu_dir=a.dist, duration=a.duration,
                     step_size=a.step_size, phi0=math.radians(a.phi0), theta_dot0=a.theta_dot0)


if __name__ == "__main__":
    sys.exit(main())
