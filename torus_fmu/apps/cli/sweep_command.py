"""The ``torus-fmu sweep NAME`` subcommand (its options and what it runs).

``torus-fmu sweep NAME [--size tiny|full|large] [--scheduler ADDRESS] [--workers N]
[--out DIR] [--resume] [--csv] [--native] [--serial | --cluster] [--dry-run]``; ``torus-fmu sweep
--list`` lists the built-in sweeps. Exit status 0 when every case is in the table
(failed cases included: a failure is a recorded result), 130 when interrupted (rerun
with ``--resume``); ``--dry-run`` runs nothing but a timed sample and prints the
estimate.
"""

from __future__ import annotations

import argparse
import sys

__all__ = ["add_arguments", "run_command"]


def add_arguments(p: argparse.ArgumentParser) -> None:
    """The subcommand's options (the parent adds ``--dist``)."""
    from torus_fmu.cosim.sweep.studies import SIZES, SWEEPS

    p.add_argument("name", nargs="?", choices=list(SWEEPS), metavar="NAME",
                   help=f"the sweep: {', '.join(SWEEPS)}")
    p.add_argument("--list", action="store_true", help="list the built-in sweeps")
    p.add_argument("--size", choices=SIZES, default="full",
                   help="full (the default): the study; tiny: a handful of short cases "
                        "(a smoke test); large: the study at the C loop's scale (use with "
                        "--native): robustness over 1e5 plants, basin at 4x resolution")
    p.add_argument("--scheduler", metavar="ADDRESS", default=None,
                   help="an existing dask scheduler, e.g. tcp://HOST:8786 (default: "
                        "$DASK_SCHEDULER_ADDRESS, else an embedded LocalCluster)")
    p.add_argument("--workers", type=int, default=None, metavar="N",
                   help="LocalCluster size (default: one per CPU); with --scheduler: wait "
                        "until N workers have joined")
    how = p.add_mutually_exclusive_group()
    how.add_argument("--serial", action="store_const", const=True, default=None,
                     help="no dask: run every case in this process, in order (default: "
                          "a --native sweep that would not pay for a cluster's start "
                          "runs here, any other on the cluster)")
    how.add_argument("--cluster", dest="serial", action="store_const", const=False,
                     help="every case on the cluster, however few")
    p.add_argument("--out", default="results", help="output folder (results)")
    p.add_argument("--resume", action="store_true",
                   help="keep the cases already in OUT/NAME.parquet and run the rest")
    p.add_argument("--csv", action="store_true", help="also write OUT/NAME.csv")
    p.add_argument("--native", action="store_true",
                   help="use the native FMUs in DIST/native/fmi2/ instead of the pythonfmu ones")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument("--dry-run", action="store_true",
                   help="run nothing: print the cases, the batches and an estimate of the "
                        "time from a short timed sample of cases in this process")


def run_command(args: argparse.Namespace, error: type[Exception]) -> int:
    """Run the sweep ``args`` describe; user errors are raised as ``error``."""
    from torus_fmu.cosim import FMUNotFoundError
    from torus_fmu.cosim.sweep.runner import run_sweep
    from torus_fmu.cosim.sweep.studies import SWEEPS, make_sweep

    from .arguments import install_line

    if args.list or not args.name:
        for name in SWEEPS:
            print(f"{name}: {make_sweep(name, 'tiny').description}")
        return 0
    import importlib.util

    need = ["pandas", "pyarrow"] + ([] if args.serial or args.dry_run else ["distributed"]) + (
        [] if args.no_progress else ["tqdm"])
    missing = [m for m in need if importlib.util.find_spec(m) is None]
    if missing:
        raise error(f"sweeps need {', '.join(missing)} (the 'sweep' extra): "
                    f"{install_line('sweep')}")
    if args.workers is not None and args.workers < 1:
        raise error("--workers must be >= 1")
    sweep = make_sweep(args.name, args.size)
    if args.dry_run:
        from torus_fmu.cosim.sweep.runner import estimate_sweep

        try:
            print(estimate_sweep(sweep, args.out, workers=args.workers, resume=args.resume,
                                 native=args.native, fmu_dir=args.dist,
                                 scheduler=args.scheduler, serial=args.serial))
        except (FMUNotFoundError, ValueError) as err:
            raise error(str(err)) from None
        return 0
    try:
        run = run_sweep(sweep, args.out, scheduler=args.scheduler, workers=args.workers,
                        serial=args.serial, resume=args.resume, csv=args.csv,
                        native=args.native, fmu_dir=args.dist,
                        progress=not args.no_progress)
    except (FMUNotFoundError, ValueError) as err:
        raise error(str(err)) from None
    rate = run.n_run / run.wall_s if run.wall_s > 0 else float("nan")
    print(f"[{sweep.name}] {len(run.table)} of {run.n_cases} cases in the table "
          f"({run.n_previous} from before, {run.n_run} run now, {run.n_failed} failed) "
          f"in {run.wall_s:.1f} s on {run.workers} worker(s) (the cases {run.stream_s:.1f} s, "
          f"besides them {run.wall_s - run.stream_s:.1f} s): {rate:.2f} cases/s"
          + "".join(f"; {n}" for n in run.notes), file=sys.stderr)
    if run.interrupted:
        print(f"[{sweep.name}] interrupted: rerun with --resume to run the "
              f"{run.n_cases - len(run.table)} missing case(s)", file=sys.stderr)
        print(run.path)
        return 130
    if sweep.summary is not None and len(run.table):
        print(f"[{sweep.name}] {sweep.summary(run.table)}")
        if args.size == "tiny":
            print(f"[{sweep.name}] size tiny is a smoke run (a handful of short cases): its "
                  "findings say that the sweep works, not what the study finds (--size full)")
    for p in [run.path, run.csv, *run.pictures]:
        if p is not None:
            print(p)
    return 0
