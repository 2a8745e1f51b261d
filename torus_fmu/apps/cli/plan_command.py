"""``torus-fmu plan NAME``: an optimal torque trajectory through a Model Exchange FMU.

``torus-fmu plan roll-in --phi 18deg --speed 135deg/s --time 2 --intervals 100`` solves
the built-in problem ``NAME`` (``--list`` names them) with CasADi and IPOPT through the
FMU's derivatives (default: the native FMI 2.0 RollingTorus, built into
``DIST/native/fmi2/`` when absent; ``--fmi 3`` the FMI 3.0 one; ``--fmu`` any other),
checks the plan (the torques replayed through the Co-Simulation FMUs, the energy
balance, the same problem on the symbolic model) and writes ``OUT/NAME.csv`` (with its
sidecar), ``OUT/NAME.json`` and ``OUT/NAME.png`` (:mod:`torus_fmu.plan.record`).
Exit status 0 when IPOPT converged, 3 when it did not (the files are written: the
record says how it ended), 2 for a bad argument.

Kept free of heavy imports: ``torus-fmu --help`` imports this module.
"""

from __future__ import annotations

import argparse
import time
from collections.abc import Callable
from pathlib import Path

from .arguments import (
    CLIError,
    assignment,
    assignments,
    count,
    positive,
    progress,
    require_extra,
    steady_turn_at,
)

__all__ = ["CONSTRAINTS", "add_plan", "cmd_plan"]

#: the sweep of roll-ins (torus_fmu.plan.atlas), run by this command too
ATLAS = "effort-atlas"
#: the path constraints, as ``--without`` names them -> the Problem's switch
CONSTRAINTS = {"no-slip": "no_slip", "contact": "contact", "roll-limit": "roll_limit"}
#: the options each built-in problem reads
_READS = {"roll-in": ("phi", "speed", "time", "tau_max"),
          "turn-reversal": ("phi", "speed", "time", "tau_max"),
          "lane-change": ("speed", "time", "offset", "tau_max"),
          "min-time-roll-in": ("phi", "speed", "time", "tau_max")}


def add_plan(add: Callable[..., argparse.ArgumentParser]) -> argparse.ArgumentParser:
    """Register the ``plan`` subcommand through the CLI's ``add(name, func, help)``."""
    p = add("plan", cmd_plan,
            "plan an optimal torque trajectory (CasADi + IPOPT through a Model Exchange FMU): "
            "a built-in manoeuvre (see --list); CSV, JSON record, figure")
    p.add_argument("name", nargs="?", help="the problem (torus-fmu plan --list)")
    p.add_argument("--list", action="store_true", help="list the problems, one line each")
    p.add_argument("--fmu", help="the Model Exchange FMU (default: DIST/native/fmi2/"
                                 "RollingTorus.fmu, built when absent)")
    p.add_argument("--fmi", type=int, choices=(2, 3), default=2,
                   help="FMI version of the default native FMU (2)")
    p.add_argument("--symbolic", action="store_true",
                   help="plan on the physics core traced as CasADi expressions instead of "
                        "an FMU (exact Hessian allowed)")
    p.add_argument("--phi", help="roll angle of the turn, e.g. 18deg (rad without a unit)")
    p.add_argument("--speed", help="forward speed in m/s (2.5) or the pitch rate's magnitude "
                                   "in deg/s (135deg/s), as torus-fmu linearize reads it")
    p.add_argument("--time", type=positive,
                   help="horizon T in s (min-time-roll-in: the first guess)")
    p.add_argument("--offset", type=float, help="lane-change: the lateral offset in m (2)")
    p.add_argument("--tau-max", type=positive, metavar="N_M",
                   help="bound of both torques in N m (20; min-time-roll-in 5)")
    p.add_argument("--intervals", type=count(2), default=None,
                   help="shooting intervals N, the torque held over each (100; the atlas "
                        "40)")
    p.add_argument("--steps", type=count(1), default=1,
                   help="RK4 steps per interval (1)")
    p.add_argument("--hessian", choices=("limited-memory", "exact"), default="limited-memory",
                   help="IPOPT's Hessian: limited-memory (an FMU gives first derivatives "
                        "only) or exact (--symbolic only)")
    p.add_argument("--without", action="append", default=[], choices=list(CONSTRAINTS),
                   help="drop a path constraint: no-slip (mu_required <= mu_road), contact "
                        "(F_normal > 0), roll-limit (|phi| < phi_max) (repeatable)")
    p.add_argument("--param", action="append", metavar="NAME=VALUE", type=assignment("--param"),
                   help="FMU parameter set before initialization, e.g. mu_road=0.3 "
                        "(repeatable)")
    p.add_argument("--tol", type=positive, default=1e-10, help="IPOPT's tolerance (1e-10)")
    p.add_argument("--no-checks", dest="checks", action="store_false",
                   help="skip the replays through the Co-Simulation FMUs and the symbolic "
                        "cross-check")
    p.add_argument("--verbose", action="store_true", help="print IPOPT's iterations")
    atlas = p.add_argument_group(f"{ATLAS} (a sweep of roll-ins on dask)")
    atlas.add_argument("--size", choices=("tiny", "full"), default="full",
                       help="full: every green turn of the fig3-by-simulation grid; tiny: 6")
    atlas.add_argument("--workers", type=count(1), default=None, metavar="N",
                       help="dask workers (default: one per CPU)")
    atlas.add_argument("--serial", action="store_true", help="no dask: in this process")
    atlas.add_argument("--resume", action="store_true",
                       help="keep the turns already in OUT/effort-atlas.parquet")
    p.add_argument("--out", default=str(Path("results") / "plan"),
                   help="output folder (results/plan)")
    return p


def _default_fmu(dist: Path, version: int) -> Path:
    """The native RollingTorus of ``version`` in ``dist``, built when absent."""
    from torus_fmu.native.make import build_native_fmu, compiler, native_dir

    fmu = native_dir(dist, version) / "RollingTorus.fmu"
    if not fmu.is_file():
        if compiler() is None:
            raise CLIError(f"{fmu} does not exist and no C compiler is found to build it "
                           "(install gcc, or give --fmu)")
        progress(f"building {fmu} ...")
        build_native_fmu("RollingTorus", version, dist, windows=False)
    return fmu


def _pythonfmu(dist: Path, default: bool) -> Path | None:
    """``DIST/RollingTorus.fmu`` (pythonfmu), built when absent and DIST is the default."""
    fmu = dist / "RollingTorus.fmu"
    if fmu.is_file():
        return fmu
    if not default:
        return None
    from torus_fmu.fmu.build import build_fmu, spec_by_name

    progress(f"building {fmu} (for the replay check) ...")
    return build_fmu(spec_by_name("RollingTorus"), dist, cross_check=False).fmu


def _parameters(items, fmu: Path | None) -> dict[str, float]:
    out = {}
    if fmu is not None:
        from fmpy import read_model_description

        from .arguments import value_for

        md = read_model_description(str(fmu))
        by_name = {v.name: v for v in md.modelVariables}
    for name, a in assignments(items, "--param").items():
        if fmu is None:
            try:
                out[name] = float(a.text)
            except ValueError:
                raise CLIError(f"--param '{a.item}': not a number") from None
            continue
        var = by_name.get(name)
        if var is None or var.causality != "parameter":
            raise CLIError(f"--param '{a.item}': {fmu.name} has no parameter {name!r}")
        out[name] = float(value_for("--param", a, var, md))
    return out


def _numbers(args: argparse.Namespace) -> dict[str, object]:
    reads = _READS[args.name]
    given = {"phi": args.phi, "speed": args.speed, "time": args.time,
             "offset": args.offset, "tau_max": args.tau_max}
    wrong = [k for k, v in given.items() if v is not None and k not in reads]
    if wrong:
        raise CLIError(f"{args.name} takes no --{', --'.join(w.replace('_', '-') for w in wrong)}"
                       f" (it reads --{', --'.join(r.replace('_', '-') for r in reads)})")
    out: dict[str, object] = {}
    if args.name == "lane-change":
        if args.speed is not None:
            _, at = steady_turn_at("0", args.speed)
            out.update(at)
    elif args.phi is not None or args.speed is not None:
        phi, at = steady_turn_at(args.phi or "18deg", args.speed or "135deg/s")
        out["phi"] = phi
        out.update({"theta_dot": None, **at} if "speed" in at else at)
    if args.time is not None:
        out["time"] = args.time
    if args.offset is not None:
        out["offset"] = args.offset
    if args.tau_max is not None:
        out["tau_max"] = (args.tau_max, args.tau_max)
    return out


def cmd_plan(args: argparse.Namespace) -> int:
    from torus_fmu.plan.problems import PROBLEMS

    if args.list or not args.name:
        for name, (_, line) in PROBLEMS.items():
            print(f"{name}: {line}")
        print(f"{ATLAS}: the roll-in's cost into every green steady turn of the "
              "fig3-by-simulation grid, a sweep on dask (--size, --workers, --resume)")
        if not args.list:
            print("(give a NAME: torus-fmu plan roll-in)")
        return 0
    if args.name == ATLAS:
        return _atlas(args)
    if args.intervals is None:
        args.intervals = 100
    if args.name not in PROBLEMS:
        raise CLIError(f"no problem {args.name!r}: the problems are {', '.join(PROBLEMS)} "
                       f"and the sweep {ATLAS} (torus-fmu plan --list)")
    require_extra("plan", "planning")
    from torus_fmu.plan import fmu_model, problem, solve, symbolic_model
    from torus_fmu.plan.checks import check_plan
    from torus_fmu.plan.record import write_plan

    t_start = time.perf_counter()
    dist = Path(args.dist)
    if args.symbolic and args.fmu:
        raise CLIError("give --fmu or --symbolic, not both")
    if args.hessian == "exact" and not args.symbolic:
        raise CLIError("--hessian exact needs --symbolic: an FMU gives first derivatives "
                       "only (its directional derivatives), so IPOPT uses limited-memory")
    fmu = None
    if not args.symbolic:
        fmu = Path(args.fmu) if args.fmu else _default_fmu(dist, args.fmi)
        if not fmu.is_file():
            raise CLIError(f"{fmu} does not exist")
    params = _parameters(args.param, fmu)
    numbers = _numbers(args)
    try:
        model = symbolic_model(params) if args.symbolic else fmu_model(fmu, params)
        prob = problem(args.name, model.core, **numbers)
        prob = prob.with_options(**{CONSTRAINTS[c]: False for c in args.without})
        progress(f"solving {args.name} on {model.source}: N = {args.intervals}, "
                 f"{args.hessian} Hessian ...")
        plan = solve(prob, model, intervals=args.intervals, steps=args.steps,
                     hessian=args.hessian, tol=args.tol, verbose=args.verbose)
    except ValueError as exc:
        raise CLIError(str(exc)) from exc
    print(f"{args.name}: {prob.description}")
    print(f"model: {model.source}")
    print(f"IPOPT: {plan.status} after {plan.iterations} iterations, solve {plan.solve_time:.3f} "
          f"s (CPU {plan.solve_cpu_time:.3f} s; building the NLP {plan.build_time:.3f} s), "
          f"{args.hessian} Hessian")
    print(f"cost: {plan.cost:.10g}" + (f" (T = {plan.horizon:.6g} s)" if prob.free_time
                                         else "") +
          f", largest constraint violation {plan.max_violation:.3g}")
    checks = None
    if args.checks:
        from fmpy import read_model_description

        from torus_fmu.native.make import native_dir

        # the FMU planned through when it is a Co-Simulation FMU too (else, with
        # --symbolic, the native one of DIST when built), and the pythonfmu one
        native = fmu if fmu is not None else native_dir(dist, args.fmi) / "RollingTorus.fmu"
        replays = [native] if native.is_file() and read_model_description(
            str(native)).coSimulation is not None else []
        py = _pythonfmu(dist, default=not args.fmu)
        if py is not None:
            replays.append(py)
        checks = check_plan(plan, replays, symbolic=not args.symbolic)
        for r in checks["replay"]:
            if "error" in r:
                print(f"replay through {r['fmu']}: {r['error']}")
            else:
                worst = max(r["max_error"].values())
                print(f"replay through {r['fmu']}: roll at the end off by "
                      f"{r['phi_end_error']:.3g} rad, largest state difference {worst:.3g}")
        e = checks["energy"]
        print(f"energy: work of the torques {e['work']:.10g} J, change of energy "
              f"{e['energy_change']:.10g} J (difference {e['difference']:.3g} J)")
        mu = checks["mu_required"]
        print(f"mu_required: at most {mu['max']:.4g} (t = {mu['at_time']:.3g} s; mu_road "
              f"{mu['mu_road']:g})")
        s = checks.get("symbolic")
        if s is not None:
            print("symbolic model: " + (s["error"] if "error" in s else
                  f"cost {s['cost']:.10g}, relative difference {s['relative_difference']:.2g}"
                  f" ({s['hessian']} Hessian, solve {s['solve_time']:.3f} s, CPU "
                  f"{s['solve_cpu_time']:.3f} s)"))
    paths = write_plan(plan, args.out, args.name, checks)
    print("wrote " + ", ".join(str(p) for k, p in paths.items() if k != "sidecar"))
    print(f"(torus-fmu animate {paths['csv']} draws it; the whole command took "
          f"{time.perf_counter() - t_start:.1f} s)")
    if not plan.success:
        print(f"torus-fmu plan: IPOPT did not converge ({plan.status}); the files record "
              "the last iterate", flush=True)
        return 3
    return 0


def _atlas(args: argparse.Namespace) -> int:
    """``torus-fmu plan effort-atlas``: the sweep of :mod:`torus_fmu.plan.atlas` through the
    native FMI 2.0 FMU of DIST (built when absent)."""
    require_extra("plan", "planning")
    from .arguments import missing_modules

    need = ["pandas", "pyarrow"] + ([] if args.serial else ["distributed"])
    if missing_modules(need):
        require_extra("sweep", "the effort atlas", need)
    if args.fmu or args.symbolic or args.fmi != 2:
        raise CLIError(f"{ATLAS} plans through DIST/native/fmi2/RollingTorus.fmu (no --fmu, "
                       "--symbolic or --fmi)")
    from torus_fmu.cosim.sweep.runner import run_sweep
    from torus_fmu.plan.atlas import atlas_sweep

    dist = Path(args.dist)
    _default_fmu(dist, 2)
    sweep = atlas_sweep(args.size, intervals=args.intervals or 40)
    progress(f"{ATLAS}: {len(sweep.cases)} roll-ins at N = {args.intervals or 40} ...")
    try:
        run = run_sweep(sweep, args.out, workers=args.workers, serial=args.serial,
                        resume=args.resume, native=True, fmu_dir=dist, csv=True,
                        progress=False, report=progress)
    except ValueError as exc:
        raise CLIError(str(exc)) from exc
    print(sweep.summary(run.table))
    print(f"wrote {run.path}" + (f", {run.csv}" if run.csv else "") +
          "".join(f", {p}" for p in run.pictures) + f" in {run.wall_s:.1f} s")
    return 0 if run.complete else 130
