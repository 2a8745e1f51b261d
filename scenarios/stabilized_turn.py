"""Scenario 3 (flagship) -- the stabilized unstable turn: open loop against closed loop.

The steady turn at ``phi = 18 deg``, ``|theta_dot| = 135 deg/s`` on the green branch
of (10) is unstable (a real eigenvalue pair of the linearization of (6), about
``+-1.11 1/s``). Starting from that turn with a roll disturbance of ``+1 deg`` and
``-1 deg``:

* **open loop** -- the RollingTorus FMU alone, no torques: the disturbance grows;
* **closed loop** -- RollingTorus + SteeringController (references ``phi_ref = 18 deg``
  and ``speed_ref`` = the turn's speed as start values), coupled by
  :class:`torus_fmu.cosim.Master` (Gauss-Seidel, torus then controller, 5 ms).

Measured (issue 5's requirement: settle within 0.2 deg in 5 s and stay there for 30 s,
speed within 1 % of its reference): the settling time into the 0.2 deg band, the largest
roll error from 5 s to the end, the largest relative speed error, the peak torques; for
the open loop the largest roll excursion and whether the wheel fell (Discard).

With ``engines=True`` (default) the +1 deg closed loop is also written as an SSP
(``stabilized_turn.ssp``) and run by OSP libcosim and by the master in Jacobi ordering
(libcosim's): their largest difference is reported, and the Jacobi-vs-Gauss-Seidel
difference beside it.
"""

from __future__ import annotations

import importlib.util
import math
import os
import sys
from typing import Any

import numpy as np

from torus_fmu.analysis import plotting
from torus_fmu.cosim import (
    compare_results,
    find_fmu,
    run_ssp_libcosim,
    run_ssp_master,
    systems,
    write_ssp,
)
from torus_fmu.cosim.systems import FLAGSHIP_KICK_DEG, FLAGSHIP_TURN, green_turn

from . import _common as C

NAME = "stabilized_turn"
PHI, THETA_DOT = FLAGSHIP_TURN
BAND = math.radians(0.2)
#: the torque panel's axis shows the torques after this time (s); the inset, before it
T_TRANSIENT = 1.0


def operating_point() -> dict[str, float]:
    """The green-branch steady turn at 18 deg, 135 deg/s: yaw rate, speed, eigenvalue."""
    return green_turn(PHI, THETA_DOT)


def write_flagship_ssp(path: str | os.PathLike, fmu_dir: str | os.PathLike,
                       stop_time: float = 35.0, step_size: float = 0.005,
                       disturbance_deg: float = FLAGSHIP_KICK_DEG) -> Any:
    """The closed loop as a self-contained SSP 1.0 file: both FMUs, connections by name,
    the parameter sets (the initial state and the references), the experiment."""
    torus, ctrl = systems.flagship_units(fmu_dir, disturbance_deg)
    return write_ssp(path, [torus, ctrl], C.closed_loop(torus, ctrl), step_size,
                     stop_time=stop_time, system_name="StabilizedTurn",
                     description="RollingTorus + SteeringController: the unstable turn at "
                     f"18 deg, 135 deg/s after a {disturbance_deg:g} deg roll kick")


def closed_loop_metrics(res: Any, speed_ref: float, t_hold: float = 5.0) -> dict[str, float]:
    """Settling time into the 0.2 deg band, largest roll error after ``t_hold``, speed error."""
    t = res.time
    err = np.abs(res["torus.phi"] - PHI)
    outside = np.nonzero(err > BAND)[0]
    if len(outside) == 0:
        settle = 0.0
    elif outside[-1] == len(t) - 1:
        settle = math.inf
    else:
        settle = float(t[outside[-1] + 1])
    after = t >= t_hold - 1e-9
    speed_err = np.abs(res["torus.speed"] - speed_ref) / speed_ref
    return {
        "settling_time_s": settle,
        "max_roll_error_after_5s_deg": float(np.degrees(err[after].max())) if after.any()
        else math.nan,
        "final_roll_error_deg": float(np.degrees(err[-1])),
        "max_speed_error_rel": float(speed_err.max()),
        "speed_error_at_start_rel": float(speed_err[0]),
        "max_speed_error_after_1s_rel": float(speed_err[t >= 1.0].max()) if (t >= 1.0).any()
        else math.nan,
        "peak_tau_steer_Nm": float(np.abs(res["controller.tau_steer"]).max()),
        "peak_tau_drive_Nm": float(np.abs(res["controller.tau_drive"]).max()),
        "t_end_s": float(t[-1]),
    }


def run(out_dir: str | os.PathLike = "results", fmu_dir: str | os.PathLike = "dist",
        duration: float = 35.0, step_size: float = 0.005,
        disturbance_deg: float = FLAGSHIP_KICK_DEG,
        engines: bool = True, engine_duration: float | None = None,
        quiet: bool = False) -> dict[str, Any]:
    """Run open and closed loop for +- the disturbance; write ``stabilized_turn.csv``
    (the +disturbance closed loop), ``stabilized_turn_open_loop.csv``, ``.png`` plots and,
    with ``engines``, ``stabilized_turn.ssp``; return the summary."""
    op = operating_point()
    v_ref = op["speed"]
    runs: dict[str, Any] = {}
    units: dict[str, list] = {}
    for sign in (+1.0, -1.0):
        key = "plus" if sign > 0 else "minus"
        torus, ctrl = systems.flagship_units(fmu_dir, sign * disturbance_deg)
        runs[f"open_{key}"] = C.run([torus], [], duration, step_size, inputs=C.NO_TORQUE)
        units[f"open_{key}"] = [torus]
        runs[f"closed_{key}"] = C.run([torus, ctrl], C.closed_loop(torus, ctrl), duration,
                                      step_size)
        units[f"closed_{key}"] = [torus, ctrl]
    ends = {k: C.describe_end(r, duration, k) for k, r in runs.items()}

    summary: dict[str, Any] = {
        "scenario": NAME, "phi_ref_deg": 18.0, "theta_dot_deg_s": math.degrees(THETA_DOT),
        "psi_dot_deg_s": math.degrees(op["psi_dot"]), "speed_ref_m_s": v_ref,
        "open_loop_eigenvalue_1_s": op["lambda"], "disturbance_deg": disturbance_deg,
        "step_size_s": step_size, "ordering": "gauss-seidel (torus, controller)",
    }
    for key in ("plus", "minus"):
        ol, cl = runs[f"open_{key}"], runs[f"closed_{key}"]
        dev = np.degrees(np.abs(ol["torus.phi"] - PHI))
        summary[f"open_loop_{key}"] = {
            "status": ends[f"open_{key}"]["status"], "message": ends[f"open_{key}"]["message"],
            "t_end_s": float(ol.time[-1]),
            "max_roll_deviation_deg": float(dev.max()),
            "time_to_5deg_deviation_s": float(ol.time[np.argmax(dev > 5.0)]) if (dev > 5.0).any()
            else math.nan,
            "fell": ends[f"open_{key}"]["status"] == "ended_early",
        }
        summary[f"closed_loop_{key}"] = {"status": ends[f"closed_{key}"]["status"],
                                         "message": ends[f"closed_{key}"]["message"],
                                         **closed_loop_metrics(cl, v_ref)}
    # the scenario needs both closed loops to reach the stop time; the open loops falling
    # is what it shows
    summary["status"] = max((ends["closed_plus"]["status"], ends["closed_minus"]["status"]),
                            key=("completed", "ended_early", "failed").index)

    # every run: the flagship (closed loop, + disturbance) as stabilized_turn.csv
    csvs = []
    for key, file in (("closed_plus", NAME), ("closed_minus", NAME + "_closed_minus"),
                      ("open_plus", NAME + "_open_plus"), ("open_minus", NAME + "_open_minus")):
        model = "StabilizedTurn" if key.startswith("closed") else "RollingTorus"
        csvs.append(str(C.write_result(runs[key], out_dir, file, units[key], duration,
                                       model=model,
                                       inputs={} if key.startswith("closed") else C.NO_TORQUE)))

    # ---------------------------------------------------------------- plots
    fig, ax = C.figure(2, 2, figsize=(12, 8))
    colors = {"plus": "tab:blue", "minus": "tab:red"}
    for key in ("plus", "minus"):
        ol, cl = runs[f"open_{key}"], runs[f"closed_{key}"]
        lab = f"{'+' if key == 'plus' else '-'}{disturbance_deg:g} deg"
        ax[0, 0].plot(ol.time, C.deg(ol["torus.phi"]), "--", color=colors[key],
                      label=f"open loop, {lab}"
                      + (" (fell)" if ends[f"open_{key}"]["status"] == "ended_early" else ""))
        ax[0, 0].plot(cl.time, C.deg(cl["torus.phi"]), color=colors[key],
                      label=f"closed loop, {lab}")
        ax[0, 1].semilogy(cl.time, C.deg(np.abs(cl["torus.phi"] - PHI)) + 1e-12,
                          color=colors[key], label=f"closed loop, {lab}")
        ax[1, 0].plot(cl.time, cl["controller.tau_steer"], color=colors[key],
                      label=f"tau_steer, {lab}")
        ax[1, 0].plot(cl.time, cl["controller.tau_drive"], ":", color=colors[key],
                      label=f"tau_drive, {lab}")
    t_shown = min(duration, 10.0)  # the roll and torque panels: the first 10 s
    ax[0, 0].set_ylabel("roll phi (deg)")
    ax[0, 0].set_xlim(0.0, t_shown)
    ax[0, 0].set_title(f"roll, first {t_shown:g} s: open loop diverges, closed loop holds "
                       "the unstable turn", fontsize=9)
    # the 18 +- 0.2 deg band is a hair on the open loop's scale: a zoom on the closed loop
    zoom = ax[0, 0].inset_axes([0.36, 0.36, 0.6, 0.3])
    zoom.axhspan(18.0 - 0.2, 18.0 + 0.2, color="green", alpha=0.25)
    for key in ("plus", "minus"):
        cl = runs[f"closed_{key}"]
        zoom.plot(cl.time, C.deg(cl["torus.phi"]), color=colors[key], lw=1.0)
    zoom.set_xlim(0.0, t_shown)
    zoom.set_ylim(16.8, 19.2)
    zoom.set_title("closed loop, zoomed: green = 18 +- 0.2 deg", fontsize=7, pad=2)
    zoom.tick_params(labelsize=6)
    zoom.grid(True, lw=0.4)
    ax[0, 1].axhline(0.2, color="green", lw=0.8, label="0.2 deg")
    ax[0, 1].set_ylabel("|phi - 18 deg| (deg)")
    ax[0, 1].set_title(f"closed-loop roll error over the whole run ({duration:g} s)",
                       fontsize=9)
    ax[1, 0].set_ylabel("torque (N m)")
    ax[1, 0].set_xlim(0.0, t_shown)
    # the kick's transient (peaks of several N m in the first few tenths of a second)
    # would flatten everything after it: the axis shows the range after T_TRANSIENT, the
    # inset the transient itself
    inset = plotting.clip_transient(ax[1, 0], T_TRANSIENT, bounds=(0.45, 0.06, 0.52, 0.34))
    peak = max(summary[f"closed_loop_{k}"][f"peak_tau_{n}_Nm"] for k in ("plus", "minus")
               for n in ("steer", "drive"))
    ax[1, 0].set_title(f"controller torques, first {t_shown:g} s"
                       + (f": axis cut to the range after {T_TRANSIENT:g} s; inset: the "
                          f"first {T_TRANSIENT:g} s (peak {peak:.1f} N m)"
                          if inset is not None else ""), fontsize=9)
    for a in (ax[0, 0], ax[0, 1], ax[1, 0]):
        a.set_xlabel("time (s)")
        a.grid(True)
    ax[0, 0].legend(fontsize=7, loc="lower right", ncol=2)
    ax[0, 1].legend(fontsize=7)
    ax[1, 0].legend(fontsize=7)
    C.ground_track(ax[1, 1], runs["closed_plus"], "closed loop")
    ol = runs["open_plus"]
    ax[1, 1].plot(ol["torus.y"], ol["torus.x"], lw=0.7, color="gray", label="open loop (+)")
    ax[1, 1].legend(fontsize=7)
    ax[1, 1].set_title("ground track (+ disturbance)", fontsize=9)
    cp = summary["closed_loop_plus"]
    fig.suptitle(f"Stabilized unstable turn: phi = 18 deg, |theta_dot| = 135 deg/s, "
                 f"v = {v_ref:.3f} m/s, open-loop eigenvalue {op['lambda']:.3f} 1/s; closed "
                 f"loop settles in {cp['settling_time_s']:.2f} s", fontsize=10)
    pngs = [str(C.save_figure(fig, out_dir, NAME))]

    # ---------------------------------------------------------------- engines
    if engines and importlib.util.find_spec("libcosimpy") is None:
        # libcosimpy ships wheels for x86-64 Linux and Windows only (see pyproject.toml)
        engines = False
        summary["engines"] = "skipped: libcosimpy (OSP libcosim) is not installed"
    version = C.model_description(find_fmu(fmu_dir, "RollingTorus")).fmiVersion
    if engines and version != "2.0":  # (the master above runs FMI 3.0 too)
        engines = False
        summary["engines"] = (f"skipped: the FMUs are FMI {version}; OSP libcosim and the "
                              "SSP engines run FMI 2.0 (dist/ or dist/native/fmi2/)")
    if engines:
        t_eng = min(duration, engine_duration if engine_duration is not None else duration)
        ssp = write_flagship_ssp(C.out_path(out_dir, NAME + ".ssp"), fmu_dir, t_eng,
                                 step_size, disturbance_deg)
        summary["ssp"] = str(ssp)
        jac = run_ssp_master(ssp, ordering="jacobi")
        lco = run_ssp_libcosim(ssp)
        names = ["torus.phi", "torus.phi_dot", "torus.theta_dot", "torus.psi_dot",
                 "torus.speed", "controller.tau_steer", "controller.tau_drive"]
        d_lc = compare_results(jac, lco, names)
        d_gs = compare_results(runs["closed_plus"], jac, names)
        summary["engines"] = {
            "ssp": str(ssp), "duration_s": t_eng,
            "libcosim_status": lco.status, "libcosim_rows": int(d_lc["_rows"]),
            "max_abs_diff_libcosim_vs_master_jacobi": {n: d_lc[n] for n in names},
            "max_abs_diff_jacobi_vs_gauss_seidel": {n: d_gs[n] for n in names},
            "jacobi_metrics": closed_loop_metrics(jac, v_ref),
            "wall_time_s": {"master_jacobi": jac.wall_time, "libcosim": lco.wall_time},
        }
        fig, ax = C.figure(1, 2, figsize=(12, 4))
        ax[0].plot(jac.time, C.deg(jac["torus.phi"]), label="master, Jacobi")
        ax[0].plot(lco.time, C.deg(lco["torus.phi"]), "--", label="OSP libcosim")
        ax[0].plot(runs["closed_plus"].time, C.deg(runs["closed_plus"]["torus.phi"]), ":",
                   label="master, Gauss-Seidel")
        ax[0].set_xlim(0.0, min(t_eng, 3.0))
        ax[0].set_ylabel("roll phi (deg)")
        n_common = min(len(jac.data) - 1, len(lco.data))
        ax[1].semilogy(lco.time[:n_common], np.maximum(
            C.deg(np.abs(lco["torus.phi"][:n_common] - jac["torus.phi"][1:n_common + 1])),
            1e-18), label="|libcosim - master (Jacobi)|")
        ax[1].set_ylabel("|roll difference| (deg)\n(equal values drawn at 1e-18)")
        for a in ax:
            a.set_xlabel("time (s)")
            a.grid(True)
            a.legend(fontsize=8)
        fig.suptitle(f"The same SSP in OSP libcosim and the project's master (Jacobi), "
                     f"{step_size * 1e3:g} ms steps; the master's Gauss-Seidel run for "
                     "comparison", fontsize=10)
        pngs.append(str(C.save_figure(fig, out_dir, NAME + "_engines")))

    summary["csv"] = csvs
    summary["png"] = pngs
    if not quiet:
        op_, om = summary["open_loop_plus"], summary["open_loop_minus"]
        cp, cm = summary["closed_loop_plus"], summary["closed_loop_minus"]
        line = (f"[{NAME}] 18 deg / 135 deg/s (open-loop eigenvalue {op['lambda']:.3f} 1/s), "
                f"+-{disturbance_deg:g} deg roll disturbance. Open loop: +: roll swings up to "
                f"{op_['max_roll_deviation_deg']:.1f} deg off"
                + (" and the wheel fell" if op_["fell"] else "")
                + f"; -: {om['max_roll_deviation_deg']:.1f} deg off"
                + (f", fell at {om['t_end_s']:.2f} s" if om["fell"] else "")
                + f". Closed loop: settles into 0.2 deg in {cp['settling_time_s']:.2f} s (+) / "
                f"{cm['settling_time_s']:.2f} s (-), max roll error after 5 s "
                f"{cp['max_roll_error_after_5s_deg']:.2e} / {cm['max_roll_error_after_5s_deg']:.2e}"
                f" deg; speed error {100 * cp['speed_error_at_start_rel']:.2f} % at t = 0 (the "
                f"disturbed roll angle itself changes v = psi_dot c2 - theta_dot c4), at most "
                f"{100 * cp['max_speed_error_after_1s_rel']:.4f} % / "
                f"{100 * cm['max_speed_error_after_1s_rel']:.4f} % after 1 s")
        if not engines and "engines" in summary:
            line += f"; engine comparison {summary['engines']}"
        if engines:
            e = summary["engines"]
            line += (f". libcosim vs master (Jacobi): max |dphi| = "
                     f"{e['max_abs_diff_libcosim_vs_master_jacobi']['torus.phi']:.1e} rad; "
                     f"Jacobi vs Gauss-Seidel: "
                     f"{e['max_abs_diff_jacobi_vs_gauss_seidel']['torus.phi']:.1e} rad")
        print(line)
        for key, e in ends.items():
            C.say_end(NAME, f"the {key.replace('_', '-loop ')} run", e)
    return summary


def main(argv: list[str] | None = None, prog: str | None = None) -> int:
    """Command line: ``python -m scenarios.stabilized_turn [--disturbance DEG] ...``."""
    p = C.arg_parser(__doc__, duration=35.0, step=0.005, prog=prog)
    p.add_argument("--disturbance", type=C.number, default=1.0,
                   help="roll disturbance in deg, run with both signs (1)")
    p.add_argument("--no-engines", action="store_true", help="skip the SSP/libcosim run")
    p.add_argument("--engine-duration", type=C.positive, default=None,
                   help="simulated time of the engine comparison in s (the duration)")
    a = p.parse_args(argv)
    return C.execute(p, run, args=a, out_dir=a.out, fmu_dir=a.dist, duration=a.duration,
                     step_size=a.step_size, disturbance_deg=a.disturbance,
                     engines=not a.no_engines, engine_duration=a.engine_duration)


if __name__ == "__main__":
    sys.exit(main())
