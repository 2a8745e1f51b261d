"""Scenario 5 -- accelerating through the unstable speed window at a constant roll reference.

At ``phi = 18 deg`` the green-branch steady turns are unstable for pitch rates between
about 118 and 152 deg/s (:func:`torus_fmu.analysis.stability.stability_boundaries`). Closed loop
(RollingTorus + SteeringController, Gauss-Seidel, 5 ms): start in the steady turn at
``thd_start`` (default 110 deg/s, stable), hold ``phi_ref = 18 deg`` and ramp
``speed_ref`` (an input signal) from that turn's speed to the speed of the turn at
``thd_end`` (default 170 deg/s, stable again) between 2 s and ``2 + ramp_time`` s.

Measured: when the pitch rate is inside the window, the largest roll error there and
overall, the speed error against the controller's filtered speed reference (and the lag
behind the raw ramp, which is the reference filter's), the peak torques.
For contrast the same drive-torque history is replayed into the RollingTorus alone with
no steering torque ("open loop"): the roll departs as the wheel enters the window.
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

NAME = "acceleration"
PHI = math.radians(18.0)


def run(out_dir: str | os.PathLike = "results", fmu_dir: str | os.PathLike = "dist",
        duration: float = 26.0, step_size: float = 0.005, ramp_time: float = 20.0,
        thd_start_deg: float = 110.0, thd_end_deg: float = 170.0, open_loop: bool = True,
        quiet: bool = False) -> dict[str, Any]:
    """Run the acceleration; write ``acceleration.csv`` and ``.png``; return the summary."""
    model = paper_wheel()
    lo, hi = analysis.stability_boundaries(model, PHI)[:2]
    thd0 = -math.radians(thd_start_deg)
    psid0, _ = steady.steady_yaw_rates(model, PHI, thd0)
    v0 = model.speed(PHI, thd0, psid0)
    thd1 = -math.radians(thd_end_deg)
    psid1, _ = steady.steady_yaw_rates(model, PHI, thd1)
    v1 = model.speed(PHI, thd1, psid1)
    t_ramp0 = 2.0
    t_ramp1 = t_ramp0 + ramp_time

    def speed_ref(t: float) -> float:
        if t <= t_ramp0:
            return v0
        if t >= t_ramp1:
            return v1
        return v0 + (v1 - v0) * (t - t_ramp0) / ramp_time

    torus_cl = C.torus_unit(fmu_dir, phi_start=PHI, theta_dot_start=thd0, psi_dot_start=psid0)
    ctrl = C.controller_unit(fmu_dir, phi_ref=PHI, speed_ref=v0)
    res = C.run([torus_cl, ctrl], C.closed_loop(torus_cl, ctrl), duration, step_size,
                inputs={"controller.speed_ref": speed_ref})
    end = C.describe_end(res, duration)
    t = res.time
    thd = res["torus.theta_dot"]
    err = np.abs(res["torus.phi"] - PHI)
    in_window = (-thd >= lo) & (-thd <= hi)
    vr = np.array([speed_ref(x) for x in t])
    sp_err = np.abs(res["torus.speed"] - vr) / vr
    summary: dict[str, Any] = {
        "scenario": NAME, "phi_ref_deg": 18.0, "status": end["status"],
        "message": end["message"],
        "t_end_s": float(t[-1]),
        "unstable_window_deg_s": (math.degrees(lo), math.degrees(hi)),
        "speed_ref_from_to_m_s": (v0, v1), "ramp_s": (t_ramp0, t_ramp1),
        "pitch_rate_range_deg_s": (float(np.degrees(-thd).min()), float(np.degrees(-thd).max())),
        "time_in_window_s": float(np.sum(in_window) * step_size),
        "window_entered_exited_s": ((float(t[in_window][0]), float(t[in_window][-1]))
                                    if in_window.any() else (math.nan, math.nan)),
        "max_roll_error_in_window_deg": float(np.degrees(err[in_window].max()))
        if in_window.any() else math.nan,
        "max_roll_error_deg": float(np.degrees(err.max())),
        "max_speed_lag_behind_ramp_rel": float(sp_err.max()),
        "peak_tau_steer_Nm": float(np.abs(res["controller.tau_steer"]).max()),
        "peak_tau_drive_Nm": float(np.abs(res["controller.tau_drive"]).max()),
    }

    if "controller.speed_ref_filtered" in res.names:
        vf = res["controller.speed_ref_filtered"]
        summary["max_speed_error_vs_filtered_ref_rel"] = float(
            np.max(np.abs(res["torus.speed"] - vf) / vf))
    ol = None
    if open_loop:
        tau = res["controller.tau_drive"]
        n = len(tau)

        def tau_drive(tt: float, tau: np.ndarray = tau) -> float:
            k = min(int(round(tt / step_size)), n - 1)
            return float(tau[k])

        torus = C.torus_unit(fmu_dir, phi_start=PHI, theta_dot_start=thd0, psi_dot_start=psid0)
        ol = C.run([torus], [], duration, step_size,
                   inputs={"torus.tau_drive": tau_drive, "torus.tau_steer": 0.0})
        ol_end = C.describe_end(ol, duration)
        ol_units = [torus]
        ol_err = np.abs(ol["torus.phi"] - PHI)
        ol_in = (-ol["torus.theta_dot"] >= lo) & (-ol["torus.theta_dot"] <= hi)
        summary["open_loop"] = {
            "status": ol_end["status"], "message": ol_end["message"],
            "t_end_s": float(ol.time[-1]),
            "max_roll_error_deg": float(np.degrees(ol_err.max())),
            "time_to_2deg_error_s": float(ol.time[np.argmax(ol_err > math.radians(2.0))])
            if (ol_err > math.radians(2.0)).any() else math.nan,
            "window_entered_s": float(ol.time[ol_in][0]) if ol_in.any() else math.nan,
        }

    csvs = [str(C.write_result(res, out_dir, NAME, [torus_cl, ctrl], duration,
                               model="Acceleration",
                               inputs={"controller.speed_ref": "ramp (see the scenario)"}))]
    if ol is not None:
        csvs.append(str(C.write_result(ol, out_dir, NAME + "_open_loop", ol_units, duration,
                                       model="RollingTorus",
                                       inputs={"torus.tau_drive": "closed loop's tau_drive",
                                               "torus.tau_steer": 0.0})))
    fig, ax = C.figure(2, 2, figsize=(12, 8))
    ax[0, 0].plot(t, C.deg(res["torus.phi"]), label="closed loop")
    if ol is not None:
        ax[0, 0].plot(ol.time, C.deg(ol["torus.phi"]), "--", color="gray",
                      label="open loop, same tau_drive, no steering"
                      + (" (fell)" if ol_end["status"] == "ended_early" else ""))
    ax[0, 0].axhline(18.0, color="k", lw=0.6)
    ax[0, 0].set_ylabel("roll phi (deg)")
    ax[0, 0].legend(fontsize=7)
    ax[0, 1].plot(C.deg(-thd), C.deg(res["torus.phi"] - PHI))
    ax[0, 1].axvspan(math.degrees(lo), math.degrees(hi), color="red", alpha=0.15,
                     label="open-loop unstable window")
    ax[0, 1].set_xlabel("|theta_dot| (deg/s)")
    ax[0, 1].set_ylabel("phi - 18 deg (deg)")
    ax[0, 1].set_title(f"max roll error in the window "
                       f"{summary['max_roll_error_in_window_deg']:.2e} deg", fontsize=8)
    ax[0, 1].legend(fontsize=7)
    ax[0, 1].grid(True)
    ax[1, 0].plot(t, res["torus.speed"], lw=2.0, label="speed")
    ax[1, 0].plot(t, vr, "k--", lw=0.8, label="speed_ref")
    if "controller.speed_ref_filtered" in res.names:  # on top: the speed follows it closely
        ax[1, 0].plot(t, res["controller.speed_ref_filtered"], ":", color="tab:red", lw=1.3,
                      label="speed_ref after the controller's reference filter")
    ax[1, 0].set_ylabel("speed (m/s)")
    ax2 = ax[1, 0].twinx()
    ax2.plot(t, C.deg(-thd), color="tab:orange", lw=0.9, label="|theta_dot| (right axis)")
    ax2.axhspan(math.degrees(lo), math.degrees(hi), color="red", alpha=0.1,
                label="unstable window of |theta_dot| (right axis)")
    ax2.set_ylabel("|theta_dot| (deg/s)", color="tab:orange")
    ax2.grid(False)
    h1, l1 = ax[1, 0].get_legend_handles_labels()
    h2, l2 = ax2.get_legend_handles_labels()
    ax[1, 0].legend(h1 + h2, l1 + l2, fontsize=7, loc="upper left")
    C.torque_panel(ax[1, 1], res)
    C.time_axes(ax[0, 0], ax[1, 0], ax[1, 1])
    fig.suptitle(f"Acceleration through the unstable window at phi_ref = 18 deg: speed_ref "
                 f"{v0:.3f} -> {v1:.3f} m/s over {ramp_time:g} s", fontsize=10)
    png = C.save_figure(fig, out_dir, NAME)
    summary["csv"] = csvs
    summary["png"] = [str(png)]
    if not quiet:
        w = summary["window_entered_exited_s"]
        line = (f"[{NAME}] 18 deg, speed_ref {v0:.3f} -> {v1:.3f} m/s: |theta_dot| "
                f"{summary['pitch_rate_range_deg_s'][0]:.1f} -> "
                f"{summary['pitch_rate_range_deg_s'][1]:.1f} deg/s, inside the unstable "
                f"window {math.degrees(lo):.1f}-{math.degrees(hi):.1f} deg/s from {w[0]:.2f} to "
                f"{w[1]:.2f} s; max roll error there {summary['max_roll_error_in_window_deg']:.2e}"
                f" deg; speed within "
                f"{100 * summary.get('max_speed_error_vs_filtered_ref_rel', math.nan):.3f} % of "
                f"the filtered reference (lag behind the raw ramp up to "
                f"{100 * summary['max_speed_lag_behind_ramp_rel']:.1f} %)")
        if ol is not None:
            o = summary["open_loop"]
            line += (f". Open loop (same drive torque, no steering): roll error reaches "
                     f"{o['max_roll_error_deg']:.1f} deg"
                     + (f", 2 deg at {o['time_to_2deg_error_s']:.2f} s" if
                        math.isfinite(o["time_to_2deg_error_s"]) else "")
                     + (f"; that run {ol_end['sentence']}" if o["status"] != "completed"
                        else ""))
        print(line)
        C.say_end(NAME, "the closed-loop run", end)
    return summary


def main(argv: list[str] | None = None, prog: str | None = None) -> int:
    """Command line: ``python -m scenarios.acceleration [--ramp-time S] ...``."""
    p = C.arg_parser(__doc__, duration=26.0, step=0.005, prog=prog)
    p.add_argument("--ramp-time", type=C.positive, default=20.0,
                   help="duration of the speed ramp in s, from t = 2 s (20)")
    p.add_argument("--thd-start", type=C.positive, default=110.0,
                   help="|theta_dot| of the starting turn in deg/s (110)")
    p.add_argument("--thd-end", type=C.positive, default=170.0,
                   help="|theta_dot| of the final turn in deg/s (170)")
    p.add_argument("--no-open-loop", action="store_true",
                   help="skip the open-loop replay of the drive torque")
    a = p.parse_args(argv)
    return C.execute(p, run, args=a, out_dir=a.out, fmu_dir=a.dist, duration=a.duration,
                     step_size=a.step_size, ramp_time=a.ramp_time, thd_start_deg=a.thd_start,
                     thd_end_deg=a.thd_end, open_loop=not a.no_open_loop)


if __name__ == "__main__":
    sys.exit(main())
