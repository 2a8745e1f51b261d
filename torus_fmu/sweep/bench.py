"""Sweep benchmarks for ``torus-fmu bench`` (section ``sweep``), ratios in one run.

* ``scaling``: the same closed-loop cases (flagship turn, roll kicks, 5 s at 5 ms in
  ``full``) on an embedded ``LocalCluster`` of 1 and of 2 worker processes, each
  cluster started and warmed up (two short cases per worker: imports, FMUs written and
  loaded, instances made) before the clock starts, both reported apart; throughput in
  cases/s and the speed-up 2 workers / 1 worker;
* ``overhead``: on the 1-worker run, the time per case spent outside the case itself
  (scheduling, transfer, recording the row, the table), ``(wall - sum of the cases'
  own times) / n``, as a fraction of a case's own time;
* ``fig3``: the ``fig3-by-simulation`` sweep of that size on all local cores, from
  cluster start to picture.
"""

from __future__ import annotations

import functools
import os
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

__all__ = ["SIZES", "bench_sweep"]

SIZES = {"tiny": dict(cases=4, duration=0.5, fig3="tiny"),
         "full": dict(cases=64, duration=5.0, fig3="full")}


def _kicks(n: int, duration: float) -> Any:
    from .cases import grid
    from .runner import Sweep
    from .studies import turn_recovery

    kicks = [-4.0 + 8.0 * i / max(1, n - 1) for i in range(n)]
    return Sweep("bench-kicks", grid(roll_kick_deg=kicks),
                 functools.partial(turn_recovery, duration=duration))


def _on_cluster(n_workers: int, fn: Callable[[str], Any]) -> tuple[Any, float]:
    import logging

    from distributed import LocalCluster

    t0 = time.perf_counter()
    with LocalCluster(n_workers=n_workers, threads_per_worker=1, processes=True,
                      dashboard_address=None, silence_logs=logging.ERROR) as cluster:
        startup = time.perf_counter() - t0
        return fn(cluster.scheduler_address), startup


def bench_sweep(fmu_dir: Path, size_name: str, report: Callable[[str], None]) -> dict:
    """Run the three measurements (see the module docstring); JSON-able results."""
    from .runner import run_sweep
    from .studies import make_sweep

    size = SIZES[size_name]
    out: dict[str, Any] = {"cases": size["cases"], "case_duration_s": size["duration"],
                           "cpus": os.cpu_count(), "load_average_at_start": os.getloadavg()}
    runs = {}
    with tempfile.TemporaryDirectory(prefix="bench_sweep_") as tmp:
        for n in (1, 2):
            def go(address: str, n: int = n) -> Any:
                kw = dict(scheduler=address, fmu_dir=fmu_dir, progress=False, plot=False,
                          report=lambda m: None)
                t0 = time.perf_counter()   # warm-up: imports, FMUs loaded, instances made
                run_sweep(_kicks(2 * n, 0.05), Path(tmp) / f"warm{n}", **kw)
                warm = time.perf_counter() - t0
                return run_sweep(_kicks(size["cases"], size["duration"]), Path(tmp) / str(n),
                                 **kw), warm
            (run, warm), startup = _on_cluster(n, go)
            if run.n_failed:
                raise RuntimeError(f"{run.n_failed} benchmark case(s) failed: "
                                   f"{run.table['message'].iloc[0]}")
            own = float(run.table["wall_s"].sum())
            runs[n] = {"workers": n, "wall_s": run.wall_s, "cluster_startup_s": startup,
                       "warm_up_s": warm,
                       "cases_per_s": run.n_run / run.wall_s,
                       "mean_case_s": own / run.n_run,
                       "overhead_per_case_s": (run.wall_s * n - own) / run.n_run}
            report(f"  {run.n_run} closed-loop cases of {size['duration']:g} s on {n} "
                   f"worker(s): {run.wall_s:.2f} s ({runs[n]['cases_per_s']:.2f} cases/s; "
                   f"cluster start {startup:.1f} s and warm-up {warm:.1f} s apart)")
        out["runs"] = list(runs.values())
        out["speedup_2_over_1"] = runs[1]["wall_s"] / runs[2]["wall_s"]
        one = runs[1]
        out["overhead_fraction"] = one["overhead_per_case_s"] / one["mean_case_s"]
        report(f"  speed-up 2 workers / 1: {out['speedup_2_over_1']:.2f}x; overhead per case "
               f"{one['overhead_per_case_s'] * 1e3:.1f} ms = "
               f"{100 * out['overhead_fraction']:.1f} % of a case's "
               f"{one['mean_case_s'] * 1e3:.0f} ms")
        t0 = time.perf_counter()
        fig3 = run_sweep(make_sweep("fig3-by-simulation", size["fig3"]), Path(tmp) / "fig3",
                         fmu_dir=fmu_dir, progress=False, report=lambda m: None)
        wall = time.perf_counter() - t0
        out["fig3"] = {"size": size["fig3"], "cases": fig3.n_run, "failed": fig3.n_failed,
                       "wall_s": wall, "workers": fig3.workers}
        report(f"  fig3-by-simulation ({size['fig3']}): {fig3.n_run} cases on {fig3.workers} "
               f"worker(s) in {wall:.1f} s")
    return out
