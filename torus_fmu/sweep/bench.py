"""Sweep benchmarks for ``torus-fmu bench`` (section ``sweep``), ratios in one run.

* ``scaling``: the same closed-loop cases (flagship turn, roll kicks, 5 s at 5 ms in
  ``full``) on an embedded ``LocalCluster`` of 1 and of 2 worker processes, each
  cluster started and warmed up (two short cases per worker: imports, FMUs written and
  loaded, instances made) before the clock starts, both reported apart; throughput in
  cases/s and the speed-up 2 workers / 1 worker;
* ``overhead``: on the 1-worker run, the time per case spent outside the case itself
  (scheduling, transfer, recording the row, the table), ``(wall - sum of the cases'
  own times) / n``, as a fraction of a case's own time;
* ``native``: the same kind of case as the issue's target -- the closed loop, 6 s at
  5 ms (``full``: 2000 cases) -- with ``--native`` (the C loop,
  :mod:`torus_fmu.native.runner`) on 1 and 2 warm workers: the CPU time per case of the
  client (which hosts the embedded scheduler) and the workers together, so scheduling,
  transfer and recording included; the overhead outside the cases while they stream
  (the once-per-sweep connect, FMU transfer and final merge reported apart); the
  speed-up of the streaming rate; the
  time 10^5 such cases take at the 2-worker rate (a projection from the measured rate,
  said so); the resident memory of the client and the workers before and after (growth
  per 1000 cases);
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

SIZES = {"tiny": dict(cases=4, duration=0.5, fig3="tiny", native=20, native_duration=0.5),
         "full": dict(cases=64, duration=5.0, fig3="full", native=2000, native_duration=6.0)}
#: the case count the issue's throughput target is stated for
TARGET_CASES = 100_000


def _kicks(n: int, duration: float) -> Any:
    from .cases import grid
    from .runner import Sweep
    from .studies import turn_recovery

    kicks = [-4.0 + 8.0 * i / max(1, n - 1) for i in range(n)]
    return Sweep("bench-kicks", grid(roll_kick_deg=kicks),
                 functools.partial(turn_recovery, duration=duration))


def _on_cluster(n_workers: int, fn: Callable[[str], Any]) -> tuple[Any, float]:
    import logging

    import dask
    from distributed import LocalCluster

    from .runner import CLUSTER_CONFIG

    t0 = time.perf_counter()
    with dask.config.set(CLUSTER_CONFIG), LocalCluster(
            n_workers=n_workers, threads_per_worker=1, processes=True, dashboard_address=None,
            silence_logs=logging.ERROR) as cluster:
        startup = time.perf_counter() - t0
        return fn(cluster.scheduler_address), startup


def _cpu_and_rss() -> tuple[float, float]:
    """This process's CPU time (s, user + system, every thread) and resident memory (MB)."""
    import psutil

    p = psutil.Process()
    t = p.cpu_times()
    return t.user + t.system, p.memory_info().rss / 2**20


def _native_run(n_workers: int, n: int, duration: float, fmu_dir: Path, tmp: Path) -> dict:
    """One timed ``--native`` sweep of ``n`` kick cases on a warm embedded cluster."""
    from distributed import Client

    from .runner import run_sweep

    def go(address: str) -> dict:
        kw = dict(scheduler=address, fmu_dir=fmu_dir, native=True, progress=False,
                  plot=False)
        run_sweep(_kicks(4 * n_workers, 0.05), tmp / f"nwarm{n_workers}", report=lambda m: None,
                  **kw)
        marks: dict[str, tuple[float, float]] = {}

        def started(msg: str) -> None:  # the cases start streaming after this message
            marks.setdefault("start", _cpu_and_rss())

        seen = [0]

        def row(r: Any) -> None:  # the last row's arrival ends the stream
            seen[0] += 1
            if seen[0] == n:
                marks["end"] = _cpu_and_rss()

        with Client(address) as c:  # closed during the run: one client, as a user has
            before = c.run(_cpu_and_rss)
        t0 = time.perf_counter()
        run = run_sweep(_kicks(n, duration), tmp / f"native{n_workers}", report=started,
                        on_row=row, **kw)
        wall = time.perf_counter() - t0
        with Client(address) as c:
            after = c.run(_cpu_and_rss)
        (cpu0, rss0), (cpu1, rss1) = marks["start"], marks["end"]
        if run.n_failed:
            raise RuntimeError(f"{run.n_failed} native benchmark case(s) failed: "
                               f"{run.table['message'].iloc[0]}")
        workers_cpu = sum(after[w][0] - before[w][0] for w in after if w in before)
        own = float(run.table["wall_s"].sum())
        return {"workers": n_workers, "cases": run.n_run, "wall_s": wall,
                "stream_s": run.stream_s, "fixed_s": wall - run.stream_s,
                "cases_per_s": run.n_run / run.stream_s,
                "cpu_per_case_s": (workers_cpu + cpu1 - cpu0) / run.n_run,
                "case_cpu_s": float(run.table["cpu_s"].median()),
                "mean_case_s": own / run.n_run,
                "overhead_fraction": (run.stream_s * n_workers - own) / own,
                "client_rss_mb": [rss0, rss1],
                "worker_rss_mb": [[before[w][1], after[w][1]] for w in after if w in before],
                "batches": run.notes}

    return _on_cluster(n_workers, go)[0]


def bench_native_sweep(fmu_dir: Path, size_name: str, report: Callable[[str], None]) -> dict:
    """The ``native`` measurements (see the module docstring) and their targets."""
    size = SIZES[size_name]
    n, dur = size["native"], size["native_duration"]
    out: dict[str, Any] = {"cases": n, "case_duration_s": dur, "step_s": 0.005,
                           "load_average_at_start": os.getloadavg()}
    with tempfile.TemporaryDirectory(prefix="bench_native_sweep_") as tmp:
        runs = {k: _native_run(k, n, dur, fmu_dir, Path(tmp)) for k in (1, 2)}
    for k, r in runs.items():
        grow = max([r["client_rss_mb"][1] - r["client_rss_mb"][0]]
                   + [b - a for a, b in r["worker_rss_mb"]])
        r["rss_growth_mb_per_1000_cases"] = 1000.0 * grow / r["cases"]
        report(f"  --native, {r['cases']} cases of {dur:g} s at 5 ms on {k} worker(s): "
               f"{r['wall_s']:.2f} s ({r['fixed_s']:.2f} s of it once per sweep: connect, "
               f"send the FMUs, merge the table; then {r['cases_per_s']:.0f} cases/s), "
               f"{1e3 * r['cpu_per_case_s']:.2f} ms of CPU per case, client (and scheduler) "
               f"and workers (the case itself {1e3 * r['case_cpu_s']:.2f} ms), overhead "
               f"outside the cases {100 * r['overhead_fraction']:.1f} %, memory growth "
               f"{r['rss_growth_mb_per_1000_cases']:.1f} MB per 1000 cases; "
               + "; ".join(r["batches"]))
    one, two = runs[1], runs[2]
    out["runs"] = [one, two]
    out["speedup_2_over_1"] = two["cases_per_s"] / one["cases_per_s"]
    out["projected_1e5_cases_s"] = two["fixed_s"] + TARGET_CASES / two["cases_per_s"]
    report(f"  --native speed-up 2 workers / 1: {out['speedup_2_over_1']:.2f}x; 10^5 such "
           f"cases at the measured 2-worker rate (a projection): "
           f"{out['projected_1e5_cases_s'] / 60:.1f} min; load average at the start "
           f"{out['load_average_at_start'][0]:.1f}")
    out["targets"] = {
        "sweep_native_case_at_most_3ms_cpu_all_included": one["cpu_per_case_s"] <= 3e-3,
        "sweep_native_overhead_outside_cases_under_5%": one["overhead_fraction"] < 0.05,
        "sweep_native_2_workers_at_least_1.8x_1_worker": out["speedup_2_over_1"] >= 1.8,
        "sweep_native_1e5_cases_under_10_min": out["projected_1e5_cases_s"] < 600.0,
        "sweep_memory_growth_under_5MB_per_1000_cases": max(
            r["rss_growth_mb_per_1000_cases"] for r in runs.values()) < 5.0,
    }
    return out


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
    out["native"] = bench_native_sweep(fmu_dir, size_name, report)
    out["targets"] = out["native"]["targets"]
    return out
