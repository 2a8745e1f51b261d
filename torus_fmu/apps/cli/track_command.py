"""``torus-fmu track PLAN``: a planned manoeuvre tracked in co-simulation.

``torus-fmu track results/plan/roll-in.csv --disturbance 1`` reads a plan written by
``torus-fmu plan`` (the CSV, its sidecar and ``NAME.json`` beside it), or solves the
built-in problem ``PLAN`` (``roll-in``, ...) on the symbolic model with its default
numbers; designs the time-varying LQR along it
(:func:`torus_fmu.analysis.tracking_design.design_tracking`); builds the
ManoeuvreController FMU that carries it (``OUT/NAME/ManoeuvreController.fmu``, with the
resource ``OUT/NAME/tracking_plan.json``); and, unless ``--no-run``, runs RollingTorus +
ManoeuvreController through the master at 5 ms steps and the same plan open loop
(:mod:`torus_fmu.cosim.tracking_runs`): ``OUT/NAME/track_closed.csv`` and
``track_open.csv`` (sidecars, the plan beside the states as ``<state>_plan`` columns),
``track.json`` (what each run holds), ``track.png``, ``track.ssp`` (the closed loop as an
SSP); with ``--plants N`` the plan tracked on N plants of other parameters too
(``plants.csv``); it prints the ``torus-fmu animate`` command that draws both runs in one
scene, and ``--animate`` / ``--html`` write that video / viewer (``track.mp4``,
``track.html``). Exit status 0 when the closed loop reached the stop time, 3 when it did
not, 2 for a bad argument.

Kept free of heavy imports: ``torus-fmu --help`` imports this module.
"""

from __future__ import annotations

import argparse
import csv
import json
import math
from collections.abc import Callable
from pathlib import Path
from typing import Any

from .arguments import CLIError, assignment, assignments, count, finite, positive, progress

__all__ = ["add_track", "animate_command", "cmd_track", "load_plan_file", "plot_track"]


def add_track(add: Callable[..., argparse.ArgumentParser]) -> argparse.ArgumentParser:
    """Register the ``track`` subcommand through the CLI's ``add(name, func, help)``."""
    p = add("track", cmd_track,
            "track a planned manoeuvre: build the ManoeuvreController FMU (time-varying LQR "
            "along the plan) and run it closed loop and the plan open loop")
    p.add_argument("plan", help="a plan CSV written by torus-fmu plan (NAME.json beside it), "
                                "or a built-in problem name (solved now: roll-in, "
                                "turn-reversal, lane-change, min-time-roll-in)")
    p.add_argument("--disturbance", type=finite, default=0.0, metavar="DEG",
                   help="roll offset of the plant's start state in degrees (0)")
    p.add_argument("--param", action="append", metavar="NAME=VALUE", type=assignment("--param"),
                   help="RollingTorus parameter of the plant, e.g. m=16 (repeatable; the "
                        "controller keeps the plan's design)")
    p.add_argument("--stop-time", type=positive, default=6.0, help="end of the runs in s (6)")
    p.add_argument("--step", type=positive, default=0.005,
                   help="communication step in s (0.005)")
    p.add_argument("--weight", action="append", metavar="NAME=DEV",
                   type=assignment("--weight"),
                   help="Bryson weight: the largest acceptable deviation of a tracked state "
                        "(rad, rad/s, m) or torque (N m), e.g. phi=0.01 (repeatable; the "
                        "defaults are core.defaults.TRACKING_WEIGHTS)")
    p.add_argument("--plants", type=count(1), metavar="N",
                   help="also track the plan, without the disturbance, on N plants whose m, "
                        "Ix, Iy, r, rho each differ by a factor in 0.9..1.1 from the plan's "
                        "wheel (a Latin hypercube): OUT/NAME/plants.csv, P(tracked) and the "
                        "worst plant in track.json")
    p.add_argument("--seed", type=int, default=0, help="the Latin hypercube's seed (0)")
    p.add_argument("--no-run", dest="run", action="store_false",
                   help="only design the law and build the FMU")
    p.add_argument("--animate", action="store_true",
                   help="also write OUT/NAME/track.mp4: the closed and the open loop side by "
                        "side in one 3-D scene (torus-fmu animate of the pair)")
    p.add_argument("--html", action="store_true",
                   help="also write OUT/NAME/track.html: the pair in the interactive viewer")
    p.add_argument("--out", default=str(Path("results") / "track"),
                   help="output folder (results/track); the files go to OUT/NAME/")
    return p


def load_plan_file(path: Path) -> dict[str, Any]:
    """A plan of ``torus-fmu plan``: the CSV with its sidecar and ``NAME.json``:
    ``times``, ``states``, ``torques``, ``wheel``, ``fixed``, ``tau_max``, ``name``."""
    import numpy as np

    from torus_fmu.core.dynamics import STATE_NAMES
    from torus_fmu.cosim.results import read_result

    try:
        data, meta = read_result(path)
    except (OSError, ValueError, KeyError) as exc:
        raise CLIError(f"{path}: not a plan of torus-fmu plan ({exc})") from None
    missing = [c for c in ("time", *STATE_NAMES, "tau_drive", "tau_steer")
               if c not in (data.dtype.names or ())]
    if missing:
        raise CLIError(f"{path}: not a plan of torus-fmu plan (no column {', '.join(missing)})")
    record_path = path.with_suffix(".json")
    try:
        record = json.loads(record_path.read_text())
        problem = record["problem"]
        fixed = list(problem["final"])
        tau = problem["tau_max"]
        tau_max = (float(tau["tau_drive"]), float(tau["tau_steer"]))
    except (OSError, ValueError, KeyError, TypeError) as exc:
        raise CLIError(f"{record_path}: the plan's record is needed beside its CSV "
                       f"(torus-fmu plan writes both): {exc}") from None
    times = np.asarray(data["time"], dtype=float)
    return {"name": path.stem, "times": times - times[0],
            "states": np.column_stack([data[s] for s in STATE_NAMES]),
            "torques": np.column_stack([data["tau_drive"], data["tau_steer"]])[:-1],
            "wheel": dict(meta.get("parameters") or record.get("parameters") or {}),
            "fixed": fixed, "tau_max": tau_max,
            "record": {"plan_csv": str(path), "problem": problem,
                       "ipopt_status": record.get("ipopt_status"),
                       "cost": record.get("cost")}}


def _solve_builtin(name: str) -> dict[str, Any]:
    from .arguments import require_extra

    require_extra("plan", "planning")
    from torus_fmu.plan import problem, solve, symbolic_model

    model = symbolic_model()
    prob = problem(name, model.core)
    progress(f"solving {name} on the symbolic model (N = 100) ...")
    plan = solve(prob, model, intervals=100)
    if not plan.success:
        raise CLIError(f"{name}: IPOPT did not converge ({plan.status})")
    d = prob.describe()
    return {"name": name, "times": plan.times, "states": plan.states, "torques": plan.torques,
            "wheel": dict(plan.parameters), "fixed": list(prob.final),
            "tau_max": tuple(prob.tau_max),
            "record": {"problem": d, "ipopt_status": plan.status, "cost": plan.cost,
                       "model": plan.source}}


def _plant_parameters(items, fmu: Path) -> dict[str, float]:
    from fmpy import read_model_description

    from .arguments import value_for

    md = read_model_description(str(fmu))
    by_name = {v.name: v for v in md.modelVariables}
    out = {}
    for name, a in assignments(items, "--param").items():
        var = by_name.get(name)
        if var is None or var.causality != "parameter" or name.endswith("_start"):
            raise CLIError(f"--param '{a.item}': RollingTorus has no parameter {name!r} "
                           "(the start state is the plan's)")
        out[name] = float(value_for("--param", a, var, md))
    return out


def plot_track(closed, opened, path: Path, title: str) -> Path:
    """Roll against the plan, the roll error, the torques and the ground track of both
    runs as a PNG."""
    import numpy as np

    from torus_fmu.analysis import plotting

    fig, ax = plotting.figure(2, 2, figsize=(12, 7.5))
    deg = math.degrees(1.0)
    ax[0, 0].plot(closed["time"], closed["phi_plan"] * deg, "k--", label="plan")
    ax[0, 0].plot(closed["time"], closed["phi"] * deg, label="closed loop")
    ax[0, 0].plot(opened["time"], opened["phi"] * deg, label="open loop (plan torques)")
    ax[0, 0].set_ylabel("roll phi (deg)")
    ax[0, 0].legend()
    for data, label in ((closed, "closed loop"), (opened, "open loop")):
        err = np.abs(data["phi"] - data["phi_plan"]) * deg
        ax[0, 1].semilogy(data["time"], np.maximum(err, 1e-6), label=label)
    ax[0, 1].axhline(0.2, color="r", ls=":", label="0.2 deg")
    ax[0, 1].set_ylabel("|phi - phi_plan| (deg)")
    ax[0, 1].legend()
    for n in ("tau_drive", "tau_steer"):
        ax[1, 0].plot(closed["time"], closed[n], label=f"{n} closed")
        ax[1, 0].plot(opened["time"], opened[n], ls="--", label=f"{n} open")
    ax[1, 0].set_ylabel("torque (N m)")
    ax[1, 0].legend(fontsize=8)
    for a in (ax[0, 0], ax[0, 1], ax[1, 0]):
        a.set_xlabel("time (s)")
    ax[1, 1].plot(closed["y_plan"], closed["x_plan"], "k--", label="plan")
    ax[1, 1].plot(closed["y"], closed["x"], label="closed loop")
    ax[1, 1].plot(opened["y"], opened["x"], label="open loop")
    ax[1, 1].set_xlabel("east y (m)")
    ax[1, 1].set_ylabel("north x (m)")
    ax[1, 1].set_aspect("equal", adjustable="datalim")
    ax[1, 1].legend()
    fig.suptitle(title)
    return plotting.save(fig, path)


def _weights(items) -> dict[str, float]:
    from torus_fmu.core.defaults import TRACKING_WEIGHTS

    out = {}
    for name, a in assignments(items, "--weight").items():
        if name not in TRACKING_WEIGHTS:
            raise CLIError(f"--weight '{a.item}': no weight {name!r} (the weights: "
                           f"{', '.join(TRACKING_WEIGHTS)})")
        try:
            v = float(a.text)
        except ValueError:
            raise CLIError(f"--weight '{a.item}': not a number") from None
        if not (math.isfinite(v) and v > 0.0):
            raise CLIError(f"--weight '{a.item}': must be finite and > 0")
        out[name] = v
    return out


def cmd_track(args: argparse.Namespace) -> int:
    from torus_fmu.plan.problems import PROBLEMS

    given = Path(args.plan)
    weights = _weights(args.weight)
    if not given.is_file() and args.plan not in PROBLEMS:
        raise CLIError(f"{args.plan}: no such file, and not a problem ({', '.join(PROBLEMS)})")
    ratio = args.stop_time / args.step
    if abs(ratio - round(ratio)) > 1e-9 * max(1.0, ratio):
        raise CLIError(f"--stop-time {args.stop_time:g} is not a whole number of --step "
                       f"{args.step:g}")
    params: dict[str, float] = {}
    dist = Path(args.dist)
    if args.run:  # the plant's parameters checked before any work
        from torus_fmu.fmu.build import build_fmu, spec_by_name

        torus = dist / "RollingTorus.fmu"
        if not torus.is_file():
            progress(f"building {torus} ...")
            build_fmu(spec_by_name("RollingTorus"), dist, cross_check=False)
        params = _plant_parameters(args.param, torus)
    elif args.param or args.plants:
        raise CLIError(f"{'--param' if args.param else '--plants'} sets the plants of the runs:"
                       " it does nothing with --no-run")
    elif args.animate or args.html:
        raise CLIError(f"{'--animate' if args.animate else '--html'} draws the runs: there are "
                       "none with --no-run")
    if args.animate or args.html:
        from .animate_command import require_views

        require_views(video=args.animate, html=args.html)
    plan = load_plan_file(given) if given.is_file() else _solve_builtin(args.plan)
    from torus_fmu.analysis.tracking_design import design_tracking
    from torus_fmu.fmu.build import build_manoeuvre_controller

    name = plan["name"]
    out = Path(args.out) / name
    out.mkdir(parents=True, exist_ok=True)
    progress(f"designing the time-varying LQR along {name} ...")
    try:
        design = design_tracking(plan["times"], plan["states"], plan["torques"], plan["wheel"],
                                 fixed=plan["fixed"], weights=weights,
                                 tau_max=plan["tau_max"], name=name, record=plan["record"])
    except ValueError as exc:
        raise CLIError(f"{name}: {exc}") from None
    plan_json = out / "tracking_plan.json"
    plan_json.write_text(json.dumps(design))
    ctrl = build_manoeuvre_controller(plan_json, out, log=progress).fmu
    print(f"{name}: tracking {', '.join(design['tracked'])} over {design['times'][-1]:g} s "
          f"({len(design['times'])} points), then the turn at phi = "
          f"{math.degrees(design['final']['phi']):.4g} deg, speed "
          f"{design['final']['speed']:.4g} m/s; P(T): {design['terminal']}")
    print(f"wrote {ctrl} (carrying {plan_json})")
    if not args.run:
        return 0

    from torus_fmu.cosim.tracking_runs import measure, run_tracking

    progress(f"closed loop and open loop to {args.stop_time:g} s at {args.step:g} s steps ...")
    res = run_tracking(plan_json, ctrl, dist, stop_time=args.stop_time,
                       disturbance=args.disturbance, params=params, step_size=args.step)
    summary = {"plan": name, "disturbance_deg": args.disturbance, "plant_parameters": params,
               "step_size": args.step, "stop_time": args.stop_time,
               "closed": {**measure(res.closed, res.plan), "status": res.closed_run.status,
                          "message": res.closed_run.message},
               "open": {**measure(res.open, res.plan), "status": res.open_run.status,
                        "message": res.open_run.message}}
    closed_csv, open_csv = res.write(out, "track")
    from torus_fmu.cosim.tracking_runs import write_tracking_ssp

    ssp = write_tracking_ssp(out / "track.ssp", plan_json, ctrl, dist, stop_time=args.stop_time,
                             disturbance=args.disturbance, params=params,
                             step_size=args.step)
    (out / "track.json").write_text(json.dumps(summary, indent=1) + "\n")
    png = plot_track(res.closed, res.open, out / "track.png",
                     f"{name}: disturbance {args.disturbance:g} deg")
    for kind in ("closed", "open"):
        s = summary[kind]
        frm = s["roll_error_from_deg"]
        aft = s["roll_error_after_plan_deg"]
        print(f"{kind:6s} loop: ran to {s['end_time']:g} s ({s['status']}); |phi - phi_plan| "
              f"at most {s['roll_error_max_deg']:.4g} deg, from {s['roll_from_s']:g} s on "
              + ("-" if frm is None else f"{frm:.4g}") + " deg, after the plan "
              + ("-" if aft is None else f"{aft:.4g}") + " deg; lateral error at the plan's "
              f"end {s['lateral_error_at_plan_end_m']:.4g} m")
    if args.plants:
        from torus_fmu.cosim.tracking_runs import PLANT_TOL_DEG, plant_study

        progress(f"{args.plants} plants (m, Ix, Iy, r, rho x 0.9..1.1), no disturbance ...")
        study = plant_study(plan_json, ctrl, dist, args.plants, seed=args.seed,
                            stop_time=args.stop_time, step_size=args.step)
        rows = study.pop("rows")
        with open(out / "plants.csv", "w", newline="") as fh:  # one row per plant
            writer = csv.DictWriter(fh, fieldnames=list(rows[0]))
            writer.writeheader()
            writer.writerows(rows)
        summary["plants"] = study
        (out / "track.json").write_text(json.dumps(summary, indent=1) + "\n")
        w = study["worst"]
        print(f"plants: {study['tracked']} of {study['plants']} tracked (roll within "
              f"{PLANT_TOL_DEG:g} deg of the plan throughout, to {args.stop_time:g} s): "
              f"P = {study['p_tracked']:.4g}; the worst {w['roll_error_max_deg']:.4g} deg at "
              + ", ".join(f"{p} x {w[p + '_factor']:.4f}" for p in study["parameters"])
              + f" ({study['wall_time_s']:.1f} s)")
    print(f"wrote {closed_csv}, {open_csv}, {out / 'track.json'}, {png}, {ssp} (the closed "
          "loop as an SSP: libcosim, fmpy.ssp)")
    for path in _views(closed_csv, open_csv, out, args.animate, args.html):
        print(f"wrote {path}")
    print("both runs in one 3-D scene: " + animate_command(closed_csv, open_csv))
    return 0 if res.closed_run.ok else 3


#: the names of the two runs when they are drawn together
PAIR_LABELS = ("closed loop", "open loop")


def animate_command(closed_csv: Path, open_csv: Path, *extra: str) -> str:
    """The ``torus-fmu animate`` command line that draws the closed and the open loop side
    by side (quoted for a POSIX shell)."""
    import shlex

    return shlex.join(["torus-fmu", "animate", str(closed_csv), str(open_csv),
                       "--label", PAIR_LABELS[0], "--label", PAIR_LABELS[1], *extra])


def _views(closed_csv: Path, open_csv: Path, out: Path, video: bool, html: bool) -> list[Path]:
    """``OUT/NAME/track.mp4`` and/or ``track.html``: the pair in one scene."""
    if not (video or html):
        return []
    from ..viewer.data import ResultError, load_run
    from .animate_command import render

    try:
        runs = [load_run(closed_csv), load_run(open_csv)]
    except ResultError as err:
        raise CLIError(str(err)) from None
    for run, label in zip(runs, PAIR_LABELS):
        run.name = label
    done = []
    for kind in (["mp4"] if video else []) + (["html"] if html else []):
        done.append(render(runs, argparse.Namespace(html=kind == "html"),
                           out=str(out / f"track.{kind}")))
    return done
