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
  5 ms -- with ``--native`` (the C loop, :mod:`torus_fmu.cosim.native_loop`) on a warm
  1-worker and a warm 2-worker cluster open side by side, in 4 rounds taking turns of
  5000 cases per worker each (so that this machine's wandering speed shifts both
  alike): the CPU time per case of the client (which hosts the embedded scheduler) and
  the workers together, so scheduling, transfer and recording included; the overhead
  outside the cases while they stream (the once-per-sweep connect, FMU transfer and
  final merge reported apart); the speed-up of the streaming rate over all the rounds
  (each round's beside it); the resident memory of the client and the workers before
  and after (growth per 1000 cases); then **the target run**: 10^5 such cases
  (``tiny``: 200) on a fresh 2-worker cluster, timed from the cluster's start to the
  merged table, whose CPU per case (client, scheduler, workers) is the one the 3 ms
  target is judged on (minutes of work average the machine's speed, which wanders by
  +-30 % from one second to the next; the shorter runs report theirs beside it); the
  projection of 10^5 cases from the 2-worker rate of the rounds is reported too, said
  so;
* ``fig3``: the ``fig3-by-simulation`` sweep of that size on all local cores, from
  cluster start to picture;
* ``fixed_cost``: ``torus-fmu sweep basin --native --workers 2`` (867 cases in
  ``full``, 8 in ``tiny``) as a user runs it, in a new process: its whole wall time, the
  cases' share the command reports, and everything besides them (the process's start
  and imports, the cluster if one starts, the table, the picture; target at most 3 s in
  ``full``), then the same run in this process for the phases
  (:attr:`torus_fmu.cosim.sweep.runner.SweepRun.phases`), and the ``--dry-run``
  estimate of it beside the measured time (with the machine's load: a busy machine
  slows every part).
"""

from __future__ import annotations

import functools
import math
import os
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

__all__ = ["SIZES", "bench_sweep"]

#: ``native``: cases per worker in each round of the 1- and 2-worker runs (``native_rounds``)
SIZES = {"tiny": dict(cases=4, duration=0.5, fig3="tiny", native=10, native_duration=0.5,
                     native_rounds=2, native_target=200),
         "full": dict(cases=64, duration=5.0, fig3="full", native=5000, native_duration=6.0,
                      native_rounds=4, native_target=100_000)}
#: the case count the issue's throughput target is stated for
TARGET_CASES = 100_000


def _kicks(n: int, duration: float) -> Any:
    from torus_fmu.cosim.sweep.cases import grid
    from torus_fmu.cosim.sweep.runner import Sweep
    from torus_fmu.cosim.sweep.studies import turn_recovery

    kicks = [-4.0 + 8.0 * i / max(1, n - 1) for i in range(n)]
    return Sweep("bench-kicks", grid(roll_kick_deg=kicks),
                 functools.partial(turn_recovery, duration=duration))


def _start_cluster(n_workers: int) -> Any:
    import logging

    from torus_fmu.cosim.sweep.runner import local_cluster

    # (CRITICAL: a worker's heartbeat racing its scheduler's close logs an ERROR with a
    # traceback; a failure that matters fails the cases, which raises here)
    return local_cluster(n_workers, silence_logs=logging.CRITICAL)


def _on_cluster(n_workers: int, fn: Callable[[str], Any]) -> tuple[Any, float]:
    t0 = time.perf_counter()
    with _start_cluster(n_workers) as cluster:
        startup = time.perf_counter() - t0
        return fn(cluster.scheduler_address), startup


def _cpu_and_rss() -> tuple[float, float]:
    """This process's CPU time (s, user + system, every thread) and resident memory (MB)."""
    import psutil

    p = psutil.Process()
    t = p.cpu_times()
    return t.user + t.system, p.memory_info().rss / 2**20


def _native_kw(address: str, fmu_dir: Path) -> dict:
    return dict(scheduler=address, fmu_dir=fmu_dir, native=True, progress=False, plot=False)


def _warm_native(address: str, n_workers: int, fmu_dir: Path, out: Path) -> None:
    """Imports, FMUs sent and loaded, instances made: two short cases per worker."""
    from torus_fmu.cosim.sweep.runner import run_sweep

    run_sweep(_kicks(4 * n_workers, 0.05), out, report=lambda m: None,
              **_native_kw(address, fmu_dir))


def _timed_native(address: str, n_workers: int, n: int, duration: float, fmu_dir: Path,
                  out: Path) -> dict:
    """One timed ``--native`` sweep of ``n`` kick cases on a warm cluster: its sums."""
    from distributed import Client

    from torus_fmu.cosim.sweep.runner import run_sweep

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
    run = run_sweep(_kicks(n, duration), out, report=started, on_row=row,
                    **_native_kw(address, fmu_dir))
    wall = time.perf_counter() - t0
    with Client(address) as c:
        after = c.run(_cpu_and_rss)
    if run.n_failed:
        raise RuntimeError(f"{run.n_failed} native benchmark case(s) failed: "
                           f"{run.table['message'].iloc[0]}")
    (cpu0, rss0), (cpu1, rss1) = marks["start"], marks["end"]
    return {"cases": run.n_run, "wall_s": wall, "stream_s": run.stream_s,
            "cpu_s": sum(after[w][0] - before[w][0] for w in after if w in before)
            + cpu1 - cpu0,
            "case_cpu_s": float(run.table["cpu_s"].sum()),
            "case_wall_s": float(run.table["wall_s"].sum()),
            "client_rss_mb": [rss0, rss1],
            "worker_rss_mb": [[before[w][1], after[w][1]] for w in after if w in before],
            "batches": run.notes}


def _summary(n_workers: int, parts: list[dict]) -> dict:
    """The measurements of one cluster over its timed sweeps (sums; the rate per sweep)."""
    total = {k: sum(p[k] for p in parts) for k in ("cases", "wall_s", "stream_s", "cpu_s",
                                                   "case_cpu_s", "case_wall_s")}
    n = total["cases"]
    first, last = parts[0], parts[-1]
    client = [first["client_rss_mb"][0], last["client_rss_mb"][1]]
    workers = [[a[0], b[1]] for a, b in zip(first["worker_rss_mb"], last["worker_rss_mb"])]
    grow = max([client[1] - client[0]] + [b - a for a, b in workers])
    return {"workers": n_workers, "cases": n, "sweeps": len(parts),
            "wall_s": total["wall_s"], "stream_s": total["stream_s"],
            "fixed_s": total["wall_s"] - total["stream_s"],
            "cases_per_s": n / total["stream_s"],
            "rates_per_sweep": [p["cases"] / p["stream_s"] for p in parts],
            "cpu_per_case_s": total["cpu_s"] / n,
            "case_cpu_s": total["case_cpu_s"] / n,
            "mean_case_s": total["case_wall_s"] / n,
            "overhead_fraction": (total["stream_s"] * n_workers - total["case_wall_s"])
            / total["case_wall_s"],
            "client_rss_mb": client, "worker_rss_mb": workers,
            "rss_growth_mb_per_1000_cases": 1000.0 * grow / n,
            "batches": last["batches"]}


def _native_interleaved(per_round: int, rounds: int, duration: float, fmu_dir: Path,
                        tmp: Path) -> dict[int, dict]:
    """Kick cases on a warm 1-worker and a warm 2-worker cluster, open side by side, in
    ``rounds`` sweeps each taking turns (1, 2, then 2, 1, ...), ``per_round`` cases per
    worker in each (so the two take about as long): a change of this machine's speed
    (it wanders by +-30 % over seconds and minutes) then shifts both alike."""
    from contextlib import ExitStack

    with ExitStack() as stack:
        address = {k: stack.enter_context(_start_cluster(k)).scheduler_address for k in (1, 2)}
        for k in (1, 2):
            _warm_native(address[k], k, fmu_dir, tmp / f"nwarm{k}")
        parts: dict[int, list[dict]] = {1: [], 2: []}
        for r in range(rounds):
            for k in ((1, 2) if r % 2 == 0 else (2, 1)):
                parts[k].append(_timed_native(address[k], k, k * per_round, duration,
                                              fmu_dir, tmp / f"native{k}-{r}"))
    runs = {k: _summary(k, v) for k, v in parts.items()}
    runs[2]["speedup_per_round"] = [
        b / a for a, b in zip(runs[1]["rates_per_sweep"], runs[2]["rates_per_sweep"])]
    return runs


def _native_run(n_workers: int, n: int, duration: float, fmu_dir: Path, tmp: Path) -> dict:
    """One timed ``--native`` sweep of ``n`` kick cases on a fresh cluster (warmed up)."""
    def go(address: str) -> dict:
        _warm_native(address, n_workers, fmu_dir, tmp / f"nwarm{n_workers}")
        return _timed_native(address, n_workers, n, duration, fmu_dir,
                             tmp / f"native{n_workers}")

    part, startup = _on_cluster(n_workers, go)
    out = _summary(n_workers, [part])
    out["cluster_start_s"] = startup
    return out


def _native_line(r: dict, dur: float) -> str:
    return (f"--native, {r['cases']} cases of {dur:g} s at 5 ms on {r['workers']} worker(s): "
            f"{r['wall_s']:.2f} s ({r['fixed_s']:.2f} s of it once per sweep: connect, send "
            f"the FMUs, merge the table; then {r['cases_per_s']:.0f} cases/s), "
            f"{1e3 * r['cpu_per_case_s']:.2f} ms of CPU per case, client (and scheduler) and "
            f"workers (the case itself {1e3 * r['case_cpu_s']:.2f} ms), overhead outside the "
            f"cases {100 * r['overhead_fraction']:.1f} %, memory growth "
            f"{r['rss_growth_mb_per_1000_cases']:.2f} MB per 1000 cases; "
            + "; ".join(r["batches"]))


def bench_native_sweep(fmu_dir: Path, size_name: str, report: Callable[[str], None]) -> dict:
    """The ``native`` measurements (see the module docstring) and their targets."""
    size = SIZES[size_name]
    n, dur, n_big = size["native"], size["native_duration"], size["native_target"]
    out: dict[str, Any] = {"cases": n, "case_duration_s": dur, "step_s": 0.005,
                           "load_average_at_start": os.getloadavg()}
    with tempfile.TemporaryDirectory(prefix="bench_native_sweep_") as tmp:
        runs = _native_interleaved(n, size["native_rounds"], dur, fmu_dir, Path(tmp))
        for k in (1, 2):
            report("  " + _native_line(runs[k], dur))
        big = _native_run(2, n_big, dur, fmu_dir, Path(tmp))
    big["total_s"] = big["cluster_start_s"] + big["wall_s"]
    report("  the target run, " + _native_line(big, dur)
           + f"; with the cluster's start ({big['cluster_start_s']:.1f} s): "
           f"{big['total_s']:.1f} s = {big['total_s'] / 60:.2f} min")
    one, two = runs[1], runs[2]
    out["runs"] = [one, two]
    out["target_run"] = big
    # the rates over all the rounds (each cluster's cases / its streaming time): the
    # rounds take turns, so the two totals cover the same stretch of the machine's speed
    out["speedup_2_over_1"] = two["cases_per_s"] / one["cases_per_s"]
    out["projected_1e5_cases_s"] = two["fixed_s"] / two["sweeps"] \
        + TARGET_CASES / two["cases_per_s"]
    report(f"  --native speed-up 2 workers / 1: {out['speedup_2_over_1']:.2f}x over "
           f"{two['sweeps']} rounds taking turns (each round's: "
           + ", ".join(f"{x:.2f}" for x in two["speedup_per_round"]) + "); "
           f"{TARGET_CASES} cases projected from the 2-worker rate over {two['cases']}: "
           f"{out['projected_1e5_cases_s'] / 60:.1f} min; load average at the start "
           f"{out['load_average_at_start'][0]:.1f}")
    grow = max(r["rss_growth_mb_per_1000_cases"] for r in (*runs.values(), big))
    out["targets"] = {
        # the all-included CPU of the longest run: the client, scheduler and workers of
        # the real thing, over minutes (this machine's speed wanders by +-30 % from one
        # second to the next; a run of seconds samples that, one of minutes averages it)
        "sweep_native_case_at_most_3ms_cpu_all_included": big["cpu_per_case_s"] <= 3e-3,
        "sweep_native_overhead_outside_cases_under_5%": one["overhead_fraction"] < 0.05,
        "sweep_native_2_workers_at_least_1.8x_1_worker": out["speedup_2_over_1"] >= 1.8,
        # the measured run (tiny: 200 cases, the same target scaled to them)
        "sweep_native_1e5_cases_under_10_min":
            big["total_s"] < 600.0 * big["cases"] / TARGET_CASES,
        "sweep_memory_growth_under_5MB_per_1000_cases": grow < 5.0,
    }
    return out


def bench_sweep(fmu_dir: Path, size_name: str, report: Callable[[str], None]) -> dict:
    """Run the three measurements (see the module docstring); JSON-able results."""
    from torus_fmu.cosim.sweep.runner import run_sweep
    from torus_fmu.cosim.sweep.studies import make_sweep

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
    out["fixed_cost"] = bench_fixed_cost(fmu_dir, size_name, report)
    out["native"] = bench_native_sweep(fmu_dir, size_name, report)
    out["targets"] = dict(out["native"]["targets"])
    if size_name == "full":
        out["targets"]["sweep_basin_native_fixed_cost_at_most_3s"] = \
            out["fixed_cost"]["besides_cases_s"] <= FIXED_COST_TARGET_S
    return out


#: the issue's goal for everything but the cases of ``sweep basin --native`` on 2 workers
FIXED_COST_TARGET_S = 3.0


def _cli(*args: str) -> tuple[float, str, str]:
    """(wall s, stdout, stderr) of ``torus-fmu ARGS`` in a new process."""
    import subprocess
    import sys

    t0 = time.perf_counter()
    proc = subprocess.run([sys.executable, "-m", "torus_fmu.apps.cli.main", *args],
                          capture_output=True, text=True, timeout=1800)
    wall = time.perf_counter() - t0
    if proc.returncode != 0:
        raise RuntimeError(f"torus-fmu {' '.join(args)} failed: {proc.stderr[-2000:]}")
    return wall, proc.stdout, proc.stderr


def bench_fixed_cost(fmu_dir: Path, size_name: str, report: Callable[[str], None]) -> dict:
    """``fixed_cost`` (see the module docstring): what a native basin sweep costs besides
    its cases, through the command line and in this process, and its estimate."""
    import re

    from torus_fmu.cosim.sweep.runner import cluster_start_estimate, run_sweep
    from torus_fmu.cosim.sweep.studies import make_sweep

    size = "full" if size_name == "full" else "tiny"
    load = os.getloadavg()[0]
    with tempfile.TemporaryDirectory(prefix="bench_fixed_") as tmp:
        args = ["sweep", "basin", "--size", size, "--native", "--workers", "2", "--dist",
                str(fmu_dir), "--out", str(Path(tmp) / "cli"), "--no-progress"]
        wall, _, err = _cli(*args)
        m = re.search(r"in ([0-9.]+) s on (\d+) worker\(s\) \(the cases ([0-9.]+) s", err)
        if m is None:
            raise RuntimeError(f"the sweep's summary line changed: {err[-500:]}")
        cases_s = float(m.group(3))
        _, est_out, _ = _cli(*args, "--dry-run")
        est = re.search(r"estimate ([0-9.]+) s", est_out)
        run = run_sweep(make_sweep("basin", size), Path(tmp) / "here", workers=2,
                        native=True, fmu_dir=fmu_dir, progress=False, report=lambda m: None)
    out = {"size": size, "cases": run.n_run, "load_average": load,
           "cluster_start_estimate_s": cluster_start_estimate(),
           "cli_wall_s": wall, "cli_workers": int(m.group(2)), "cli_cases_s": cases_s,
           "besides_cases_s": wall - cases_s,
           "estimate_s": float(est.group(1)) if est else math.nan,
           "in_process": {"wall_s": run.wall_s, "workers": run.workers,
                          "phases": run.phases}}
    phases = ", ".join(f"{k} {v:.2f} s" for k, v in run.phases.items())
    report(f"  torus-fmu sweep basin --size {size} --native --workers 2: {wall:.1f} s, of "
           f"which the {run.n_run} cases {cases_s:.1f} s and everything besides them "
           f"{wall - cases_s:.1f} s (target <= {FIXED_COST_TARGET_S:g} s in full; load "
           f"{load:.1f}); --dry-run estimated {out['estimate_s']:.0f} s; in this process: "
           f"{phases}")
    return out
