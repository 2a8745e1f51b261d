"""Running a sweep on dask.distributed (or serially in this process).

:func:`run_sweep` sends the cases not yet recorded to a dask cluster in batches (below),
records each finished row as it arrives (:class:`torus_fmu.cosim.sweep.store.ResultStore`),
shows a progress bar, and at the end merges the table and draws the sweep's picture;
:func:`estimate_sweep` times a short sample instead (``--dry-run``).

Which cluster:

* ``scheduler=None`` and no ``DASK_SCHEDULER_ADDRESS``: an embedded
  :class:`distributed.LocalCluster` of ``workers`` processes (default: one per CPU),
  one thread each (pythonfmu FMUs share their host interpreter: one case at a time per
  process), closed at the end;
* ``scheduler="tcp://HOST:PORT"`` (or the environment variable): an existing cluster,
  left running; ``workers=N`` then waits until N workers have joined.
* ``serial=True``: no dask at all, every case in this process, in order (the reference
  the distributed runs are compared with); ``serial=False``: every case on the cluster;
* the default, ``serial=None``: a ``native`` sweep on the embedded cluster runs its first
  cases here (:data:`PILOT_S`) and the rest here too when the workers would save less
  than a cluster costs to start (:func:`cluster_start_estimate`): a small native sweep
  costs little more than its cases.

**Fixed cost.** What a run costs besides its cases (:attr:`SweepRun.phases`, measured by
``torus-fmu bench``, section sweep): the cluster's start, and the table and picture at
the end, whose imports (pandas, pyarrow, matplotlib) load in a thread while this process
waits for its workers (or for a native case's C code), the cluster closing beside them.

**Batches.** A task is a batch of cases (:func:`torus_fmu.cosim.sweep.runtime.run_batch`):
the first tasks hold one case each, then a batch holds as many cases as take about
``batch_seconds`` (1 s) at the median time of the cases recorded so far, so scheduling
costs a few milliseconds per second of work whatever a case costs (a native case takes
~2 ms, a pythonfmu one ~0.1 s). Two tasks per worker are in flight, the one it runs and
the next (so it never waits for a round trip; the client's memory and the scheduler's
queue do not grow with the number of cases), and the rows of each finished batch are
recorded as it returns.

A worker that dies takes its batches with it. On an embedded cluster the
scheduler reports that at once (``allowed-failures = 0``; an existing scheduler retries
by its own setting first) and the client reruns the batches' cases one per task, each
alone on the cluster (a death is then that case's own); a case alone in its task has two
attempts, so a case that kills every worker it meets is
recorded as failed and every other case still runs. An interrupt (Ctrl-C) cancels
what is in flight and keeps every finished row; ``resume=True`` runs only the missing
cases.
"""

from __future__ import annotations

import importlib.util
import logging
import math
import os
import sys
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from .cases import Case, case_key, normalize
from .runtime import FMUSet, Packed, Scenario, run_batch, run_case
from .store import ResultStore

__all__ = ["CLUSTER_START_S", "Estimate", "Sweep", "SweepRun", "cluster_start_estimate",
           "estimate_sweep", "local_cluster", "native_fmu_dir", "run_sweep"]



@dataclass
class Sweep:
    """A sweep: a name, its cases, the scenario function that runs one, its FMUs.

    ``scenario(case, env) -> metrics`` runs one case (a flat mapping of inputs) through
    the FMUs (``env``: :class:`torus_fmu.cosim.sweep.runtime.CaseEnv`) and returns a flat
    record of metrics (numbers, strings, booleans); it must be importable by the
    workers (a module-level function, or a ``functools.partial`` of one). ``plot(table,
    out_dir, name)`` draws the sweep's picture(s) and returns their paths.
    """

    name: str
    cases: Sequence[Case]
    scenario: Scenario
    fmus: tuple[str, ...] = ("RollingTorus", "SteeringController")
    plot: Callable[[Any, Path, str], list[Path]] | None = None
    description: str = ""
    summary: Callable[[Any], str] | None = None


@dataclass
class SweepRun:
    """What :func:`run_sweep` did: the table and where it is, counts and times."""

    table: Any
    path: Path
    csv: Path | None
    pictures: list[Path]
    n_cases: int
    n_previous: int
    n_run: int
    n_failed: int
    wall_s: float
    workers: int
    dashboard: str | None = None
    interrupted: bool = False
    notes: list[str] = field(default_factory=list)
    #: the time spent running the cases and recording their rows (from the first task's
    #: submission to the last row; ``wall_s`` adds the cluster, the merge and the picture)
    stream_s: float = 0.0
    #: seconds by phase: ``prepare`` (FMUs found, cases, the store), ``cluster_start``
    #: (cluster and client), ``scatter`` (the FMUs to the workers), ``stream`` (the cases;
    #: = ``stream_s``), ``shutdown`` (client and cluster closed, beside the picture),
    #: ``table`` (the merged table written), ``picture``; ``wall_s - stream_s`` is the
    #: fixed cost of a run, whatever its cases (``torus-fmu bench``, section sweep)
    phases: dict[str, float] = field(default_factory=dict)

    @property
    def complete(self) -> bool:
        """Every case is in the table."""
        return len(self.table) == self.n_cases


def native_fmu_dir(fmu_dir: str | os.PathLike = "dist") -> Path:
    """``<fmu_dir>/native/fmi2``: the folder of the native FMI 2.0 FMUs."""
    from torus_fmu.native.make import native_dir  # not at import: workers need no FMU build layer

    return native_dir(fmu_dir, 2)


def _fmu_set(sweep: Sweep, fmu_dir: str | os.PathLike, native: bool,
             native_loop: bool = True) -> FMUSet:
    if native:
        d = native_fmu_dir(fmu_dir)
        fmus = FMUSet.from_dir(d, sweep.fmus, hint=(
            f"--native needs the native (C) FMUs in {d}/; build them with the project's "
            f"native build (see the README, section on non-Python tools), or run without "
            f"--native to use the pythonfmu FMUs"))
        if not native_loop:
            return fmus
        from ..native_loop import build_library

        try:
            return fmus.with_loop(build_library(fmu_dir))
        except RuntimeError as err:  # no compiler, not Linux: say what to do
            raise ValueError(str(err)) from None
    return FMUSet.from_dir(fmu_dir, sweep.fmus)


def local_cluster(n_workers: int, dashboard: str | None = None,
                  silence_logs: int = logging.ERROR) -> Any:
    """The embedded :class:`distributed.LocalCluster` of a sweep: ``n_workers`` processes
    of one thread each, with :data:`CLUSTER_CONFIG`; ``dashboard``: its address (None: no
    dashboard, the scheduler's HTTP server on a free port)."""
    import dask
    from distributed import LocalCluster

    with dask.config.set(CLUSTER_CONFIG):
        return LocalCluster(n_workers=n_workers, threads_per_worker=1, processes=True,
                            dashboard_address=dashboard, silence_logs=silence_logs,
                            scheduler_kwargs=None if dashboard else NO_DASHBOARD)


def _connect(scheduler: str | None, workers: int | None,
             report: Callable[[str], None]) -> tuple[Any, Any]:
    """``(client, cluster)``; cluster is None for an existing scheduler."""
    import dask
    from distributed import Client

    address = scheduler or os.environ.get("DASK_SCHEDULER_ADDRESS") or None
    if address:
        client = Client(address, timeout="30s")
        if workers:
            report(f"waiting for {workers} worker(s) at {address} ...")
            client.wait_for_workers(workers, timeout=300)
        return client, None
    dashboard = _dashboard_address() if importlib.util.find_spec("bokeh") is not None else None
    cluster = local_cluster(workers or os.cpu_count() or 1, dashboard)
    with dask.config.set(CLUSTER_CONFIG):  # the client's own event loop too
        return Client(cluster), cluster


#: the dashboard's usual port; taken (another cluster runs), the embedded cluster's
#: dashboard goes on a free one (the report line names it) instead of dask's warning
DASHBOARD_PORT = 8787


def _dashboard_address() -> str:
    """``:8787`` when that port is free here, else ``:0`` (a free port)."""
    import socket

    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as sock:
        try:
            sock.bind(("", DASHBOARD_PORT))
        except OSError:
            return ":0"
    return f":{DASHBOARD_PORT}"


def _preload_picture(sweep: Sweep) -> Any:
    """Import what the table and the picture need (pandas, pyarrow, matplotlib) in a
    thread while the cases run (this process then mostly waits for its workers, or for a
    native case's C code); returns the thread."""
    import threading

    def load() -> None:
        try:
            import pandas  # noqa: F401
            import pyarrow.parquet  # noqa: F401

            if sweep.plot is not None:
                from .pictures import pyplot

                pyplot()
        except Exception:  # noqa: BLE001 - the table or picture will say what is missing
            pass

    thread = threading.Thread(target=load, name="torus-fmu-preload-picture", daemon=True)
    thread.start()
    return thread


class _Phases(dict):
    """Seconds per phase of a run (:attr:`SweepRun.phases`), added up by name."""

    def add(self, name: str, t0: float) -> float:
        now = time.perf_counter()
        self[name] = self.get(name, 0.0) + now - t0
        return now


def _failure(index: int, key: str, inputs: Case, message: str) -> dict[str, Any]:
    return {"case": index, "case_key": key, **inputs, "status": "failed", "message": message,
            "wall_s": math.nan, "cpu_s": math.nan, "worker": ""}


class _Progress:
    """A tqdm bar (cases done, failed, ETA) on stderr, or nothing."""

    def __init__(self, enabled: bool, total: int, initial: int, name: str) -> None:
        self.bar = None
        self.failed = 0
        if enabled:
            from tqdm import tqdm

            self.bar = tqdm(total=total, initial=initial, desc=name, unit="case",
                            file=sys.stderr, dynamic_ncols=True, smoothing=0.05)

    def update(self, failed: bool) -> None:
        self.failed += bool(failed)
        if self.bar is not None:
            self.bar.set_postfix_str(f"failed {self.failed}", refresh=False)
            self.bar.update(1)

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()


#: the embedded cluster's retries of a task whose worker died (dask's default is 3): none,
#: the client decides (a batch is rerun case by case, a single case once more)
ALLOWED_FAILURES = 0
#: how many times a case alone in its task may lose its worker before it is recorded failed
SINGLE_ATTEMPTS = 2
#: tasks kept in flight per worker: two -- the batch it runs and the next, already on the
#: worker, so that it starts at once: with one, the worker waited for every batch's round
#: trip (its result to the client, the next task back through the scheduler), measured
#: 12-24 ms between batches of ~0.75 s, 2-3 % of a native sweep. A worker that dies takes
#: both with it (dask fails every task assigned to a dead worker, queued or not): both are
#: rerun case by case
IN_FLIGHT_PER_WORKER = 2
#: the embedded cluster's settings: a task whose worker dies is reported to the client at
#: once (KilledWorker), which reruns a batch case by case (_run_batches); no statistical
#: profiler sampling the workers' threads 100 times a second while they run cases; and
#: less of dask's own periodic work, which at its defaults costs more CPU than a native
#: case's recording (measured idle, 1 worker: 81 ms of CPU per second over the client,
#: scheduler and worker; 14 ms/s with these): the event loops' tick that watches for a
#: blocked loop every 20 ms (a blocked loop is still reported after 3 s), the system
#: monitor's samples for the dashboard every 0.5 s, the memory monitor that pauses or
#: restarts a worker near its memory limit every 0.1 s, and work stealing, which has
#: nothing to move when each worker holds the one batch it runs
CLUSTER_CONFIG = {"distributed.scheduler.allowed-failures": ALLOWED_FAILURES,
                  "distributed.worker.profile.enabled": False,
                  "distributed.admin.tick.interval": "1s",
                  "distributed.admin.system-monitor.interval": "5s",
                  "distributed.worker.memory.monitor-interval": "1s",
                  "distributed.scheduler.work-stealing": False}
#: the embedded scheduler's options without a dashboard: its HTTP server (health,
#: metrics) on a free port, not on the dashboard's 8787 (which a second cluster finds taken)
NO_DASHBOARD = {"dashboard_address": ":0"}
#: how long a sweep waits for a worker when every worker has died (s)
WORKER_WAIT_S = 300.0
#: the largest batch, whatever the case time
MAX_BATCH = 5000


class _Batches:
    """Which cases the next task runs.

    The first tasks hold one case each (a timed sample); from then on a batch holds as
    many cases as take ``target_s`` at the median time of the cases recorded so far,
    never more than leaves each worker two batches of what remains (an even finish) but
    not under a tenth of that, at most :data:`MAX_BATCH`. Cases of a batch whose
    worker died come back one per task (:meth:`split`), each run alone on the cluster
    (``_run_batches``); a case alone in its task gets :data:`SINGLE_ATTEMPTS`, so a case
    that kills its worker is recorded as failed alone and the others still run.
    """

    def __init__(self, todo: Sequence[int], n_workers: int, target_s: float) -> None:
        from collections import deque

        self.queue = deque(todo)
        self.singles: Any = deque()
        self.n_workers = max(1, n_workers)
        self.target_s = float(target_s)
        self.times: Any = deque(maxlen=256)
        self.sizes: list[int] = []
        self.retried = 0
        self.attempts: dict[int, int] = {}

    def observe(self, row: Mapping[str, Any]) -> None:
        if row.get("status") == "ok" and math.isfinite(float(row.get("wall_s", math.nan))):
            self.times.append(float(row["wall_s"]))

    def size(self) -> int:
        if not self.times:
            return 1
        t = sorted(self.times)[len(self.times) // 2]
        n = int(self.target_s / max(t, 1e-6))
        # near the end: two batches per worker of what remains, but none under a tenth of
        # the target (the workers then finish within ~0.1 s of each other; a task costs
        # ~2 ms with the next one already on the worker)
        tail = max(math.ceil(len(self.queue) / (2 * self.n_workers)), n // 10)
        return max(1, min(n, tail, MAX_BATCH))

    def next(self) -> list[int]:
        if self.singles:
            return [self.singles.popleft()]
        n = min(self.size(), len(self.queue))
        batch = [self.queue.popleft() for _ in range(n)]
        if batch:
            self.sizes.append(len(batch))
        return batch

    def split(self, batch: Sequence[int]) -> bool:
        """Requeue the cases of a task whose worker died, one per task; False when it
        was a single case that has had all its attempts."""
        if len(batch) == 1:
            i = batch[0]
            self.attempts[i] = self.attempts.get(i, 1) + 1
            if self.attempts[i] > SINGLE_ATTEMPTS:
                return False
        self.retried += len(batch) if len(batch) > 1 else 0
        self.singles.extend(batch)
        return True

    def requeue(self, batch: Sequence[int]) -> None:
        """Put back the cases of a task cancelled through no fault of its own."""
        self.queue.extendleft(reversed(batch))

    def __bool__(self) -> bool:
        return bool(self.queue or self.singles)

    def describe(self) -> str:
        if not self.sizes:
            return "no batches"
        big = max(self.sizes)
        return (f"{len(self.sizes)} task(s), batches of up to {big} case(s)"
                + (f"; {self.retried} case(s) rerun one by one after a worker died"
                   if self.retried else ""))


def _run_batches(client: Any, sweep: Sweep, fmus: FMUSet, shared: list[Any],
                 keys: Sequence[str], cases: Sequence[Case], batches: _Batches,
                 futures: set[Any], record: Callable[[Mapping[str, Any]], None]) -> None:
    """Keep :data:`IN_FLIGHT_PER_WORKER` batch tasks per worker in flight; record every
    row as its batch returns; rerun a failed batch case by case (see :class:`_Batches`).
    ``shared``: ``[the FMUs scattered to every worker]``, sent again (in place) when the
    workers that held them died."""
    from distributed import as_completed

    which: dict[str, list[int]] = {}
    done = as_completed()
    serial = 0

    alone: set[str] = set()  # the key of the rerun in flight

    def submit() -> None:
        nonlocal serial
        while batches:
            # a case rerun after its batch's worker died runs alone on the cluster, so that
            # a death is that case's own: queued behind (or beside) another task on a worker
            # that task kills, an innocent case would be blamed with it
            rerun = bool(batches.singles)
            if alone or (rerun and futures):
                return
            if len(futures) >= IN_FLIGHT_PER_WORKER * batches.n_workers:
                return
            batch = batches.next()
            serial += 1
            f = client.submit(run_batch, sweep.scenario, shared[0],
                              Packed([(i, keys[i], cases[i]) for i in batch]),
                              key=f"{sweep.name}-{serial}-{keys[batch[0]]}", pure=False)
            which[f.key] = batch
            futures.add(f)
            done.add(f)
            if rerun:
                alone.add(f.key)

    submit()
    for f in done:
        batch = which.pop(f.key)
        alone.discard(f.key)
        futures.discard(f)
        try:
            rows = f.result().items
        except Exception as err:  # noqa: BLE001 - KilledWorker, a lost connection, ...
            rows = []
            if shared[0].status != "finished":  # the workers that held the FMUs died
                client.wait_for_workers(1, timeout=WORKER_WAIT_S)
                shared[0] = client.scatter(fmus, broadcast=True, hash=False)
            if "lost dependencies" in str(err):  # cancelled for that: not the batch's fault
                batches.requeue(batch)
            elif not batches.split(batch):
                i = batch[0]
                record(_failure(i, keys[i], cases[i], f"its worker died running it alone "
                                f"{SINGLE_ATTEMPTS} times ({type(err).__name__}: {err})"))
        f.release()
        for row in rows:
            batches.observe(row)
        submit()  # the worker's next batch first: recording (a Parquet part) waits, not it
        for row in rows:
            record(row)


def run_sweep(sweep: Sweep, out_dir: str | os.PathLike = "results", *,
              scheduler: str | None = None, workers: int | None = None,
              serial: bool | None = None, resume: bool = False, csv: bool = False,
              native: bool = False, fmu_dir: str | os.PathLike = "dist",
              progress: bool = True, plot: bool = True, flush_every: float = 2.0,
              batch_seconds: float = 1.0, native_loop: bool = True,
              report: Callable[[str], None] | None = None,
              on_row: Callable[[Mapping[str, Any]], None] | None = None) -> SweepRun:
    """Run ``sweep``; write ``out_dir/<name>.parquet`` (and ``.csv`` with ``csv``) and
    its picture; return a :class:`SweepRun`. See the module docstring for the cluster.

    ``report`` receives one-line messages (default: stderr); ``on_row`` is called with
    each newly recorded row (in this process, in completion order). ``batch_seconds``:
    the run time a task aims at (:class:`_Batches`); ``native_loop`` (with ``native``):
    run each case in the C loop (:mod:`torus_fmu.cosim.native_loop`) rather than the Python
    master over the native FMUs. ``serial``: True runs every case in this process, False
    every case on the cluster; None (the default) lets a ``native`` sweep on the embedded
    cluster start in this process and stay there when the cluster would not pay for its
    start (:func:`_start_here`; a case that crashed its process would then end the run --
    the rows recorded until then are kept for ``resume``).
    """
    if report is None:
        def report(msg: str) -> None:
            print(msg, file=sys.stderr, flush=True)
    t0 = time.perf_counter()
    phases = _Phases()
    preload = None  # the picture's imports, in a thread once this process only waits
    fmus = _fmu_set(sweep, fmu_dir, native, native_loop)
    cases = [normalize(c) for c in sweep.cases]
    keys = [case_key(i, c) for i, c in enumerate(cases)]
    out = Path(out_dir)
    store = ResultStore(out / f"{sweep.name}.parquet", resume=resume, csv=csv,
                        flush_every=flush_every)
    known = set(keys)
    stale = store.done - known
    if stale:
        raise ValueError(f"{store.path} holds {len(stale)} case(s) that are not cases of "
                         f"this sweep (a different --size or definition): use another "
                         f"--out or run without --resume")
    todo = [i for i, k in enumerate(keys) if k not in store.done]
    if resume:
        report(f"[{sweep.name}] resuming: {store.n_previous} of {len(cases)} cases already "
               f"recorded, {len(todo)} to run")
    bar = _Progress(False, 0, 0, "")
    n_run = n_failed = 0
    interrupted = False
    dashboard = None
    n_workers = 1
    client = cluster = None
    futures: set[Any] = set()
    notes: list[str] = []
    stream_s = 0.0
    closing = None
    here = None
    t_phase = phases.add("prepare", t0)

    def record(row: Mapping[str, Any]) -> None:
        nonlocal n_run, n_failed
        if store.add(row):
            n_run += 1
            n_failed += row["status"] != "ok"
            bar.update(row["status"] != "ok")
            if on_row is not None:
                on_row(row)

    try:
        if serial:
            bar = _Progress(progress, len(cases), store.n_previous, sweep.name)
            t_stream = time.perf_counter()
            for i in todo:
                record(run_case(sweep.scenario, fmus, i, keys[i], cases[i]))
            stream_s = time.perf_counter() - t_stream
        elif todo:
            embedded = not (scheduler or os.environ.get("DASK_SCHEDULER_ADDRESS"))
            t_stream = time.perf_counter()
            bar = _Progress(progress, len(cases), store.n_previous, sweep.name)
            if native and embedded and serial is None:  # cheap cases: start here first
                todo, here = _start_here(sweep, fmus, keys, cases, todo, record, workers)
                notes.append(here.note)
                if here.here:  # every case here: no cluster; the picture's imports beside
                    preload = _preload_picture(sweep) if plot else None
                    for i in todo:  # (a native case runs in C, the interpreter is free)
                        record(run_case(sweep.scenario, fmus, i, keys[i], cases[i]))
                    todo = []
                stream_s = time.perf_counter() - t_stream
                if not todo:
                    raise _Done
            t_phase = time.perf_counter()
            client, cluster = _connect(scheduler, workers, report)
            t_phase = phases.add("cluster_start", t_phase)
            n_workers = len(client.scheduler_info(n_workers=-1)["workers"])
            try:
                dashboard = client.dashboard_link if importlib.util.find_spec("bokeh") else None
            except Exception:  # noqa: BLE001 - no dashboard is not an error
                dashboard = None
            report(f"[{sweep.name}] {len(todo)} case(s) on {n_workers} worker(s) "
                   f"({client.scheduler.address})"
                   + (f"; dashboard {dashboard}" if dashboard else ""))
            batches = _Batches(todo, n_workers, batch_seconds)
            if here is not None:  # batches sized from the cases timed here at once
                batches.times.extend(here.times)
            t_scatter = time.perf_counter()
            shared = [client.scatter(fmus, broadcast=True, hash=False)]  # once per sweep
            t_cluster = phases.add("scatter", t_scatter)
            if preload is None and plot:  # this process waits for its workers now
                preload = _preload_picture(sweep)
            _run_batches(client, sweep, fmus, shared, keys, cases, batches, futures, record)
            stream_s += time.perf_counter() - t_cluster
            notes.append(batches.describe())
    except _Done:
        pass
    except KeyboardInterrupt:
        interrupted = True
    finally:
        bar.close()
        if client is not None:
            try:
                client.cancel(list(futures))
            except Exception:  # noqa: BLE001 - best effort when shutting down
                pass
        t_end = time.perf_counter()
        if client is not None or cluster is not None:  # closed beside the table and picture
            closing = _Closing(lambda: (client, cluster))
            closing.thread.start()
        t_phase = t_end
        table = store.finalize()
        t_phase = phases.add("table", t_phase)
        if closing is not None and interrupted:
            closing.join()
    pictures: list[Path] = []
    if plot and sweep.plot is not None and (table["status"] == "ok").any() and not interrupted:
        if preload is not None:
            preload.join()
        pictures = sweep.plot(table, out, sweep.name)
        t_phase = phases.add("picture", t_phase)
    if closing is not None:
        closing.join()
        phases["shutdown"] = closing.seconds
    phases["stream"] = stream_s
    run = SweepRun(table=table, path=store.path,
                   csv=store.path.with_suffix(".csv") if csv else None, pictures=pictures,
                   n_cases=len(cases), n_previous=store.n_previous, n_run=n_run,
                   n_failed=n_failed, wall_s=time.perf_counter() - t0,
                   workers=1 if serial else n_workers, dashboard=dashboard,
                   interrupted=interrupted, notes=notes, stream_s=stream_s,
                   phases=dict(phases))
    return run


class _Done(Exception):
    """Every case ran in this process (:func:`_start_here`): no cluster to use."""


#: what an embedded cluster costs before its first case, on the project's quiet 2-core
#: machine: its start, 0.9-1.6 s, and the workers' warm-up (imports, FMUs written and
#: loaded), 1.2-1.8 s (``torus-fmu bench``, section sweep; docs/sweeps.md); measured at a
#: load average of 12 on the same machine: a 2-worker start alone 9.9-13.5 s
#: (:func:`cluster_start_estimate` scales by the load). A native sweep whose workers would
#: save less than this runs in this process, without a cluster (:func:`_start_here`)
CLUSTER_START_S = 3.0
#: the cases a native sweep times in this process before it decides (s of cases)
PILOT_S = 0.3


def cluster_start_estimate() -> float:
    """:data:`CLUSTER_START_S` scaled by this machine's load (the 1-minute load average
    per CPU, when above 1): starting processes slows down as the machine is busier."""
    try:
        load = os.getloadavg()[0] / (os.cpu_count() or 1)
    except (OSError, AttributeError):  # pragma: no cover - no load average (Windows)
        load = 1.0
    return CLUSTER_START_S * max(1.0, load)


@dataclass
class _Here:
    """What :func:`_start_here` did: the cases timed here and a note."""

    times: list[float]
    note: str
    #: the rest runs here too (no cluster)
    here: bool = False


def _start_here(sweep: Sweep, fmus: FMUSet, keys: Sequence[str], cases: Sequence[Case],
                todo: Sequence[int], record: Callable[[Mapping[str, Any]], None],
                workers: int | None) -> tuple[list[int], _Here]:
    """A native sweep on an embedded cluster starts in this process: its first cases for
    :data:`PILOT_S` (the first one loads the FMUs, the others are timed); when what the
    workers would save on the rest is less than a cluster's start
    (:func:`cluster_start_estimate`), the rest runs here too, without a cluster
    (``here``). Returns the cases left and what happened. (Starting the cluster in a thread
    while cases run here was measured slower: its scheduler lives in this process and
    holds the interpreter lock while it starts.)"""
    from collections import deque

    queue = deque(todo)
    times: list[float] = []
    t_first = time.perf_counter()
    i = queue.popleft()  # loads the FMUs in this process
    record(run_case(sweep.scenario, fmus, i, keys[i], cases[i]))
    t0 = time.perf_counter()
    while queue and time.perf_counter() - t0 < PILOT_S:
        i = queue.popleft()
        row = run_case(sweep.scenario, fmus, i, keys[i], cases[i])
        record(row)
        if row["status"] == "ok":
            times.append(float(row["wall_s"]))
    case_s = sorted(times)[len(times) // 2] if times else math.inf
    work = len(queue) * case_s
    n = max(1, workers or os.cpu_count() or 1)
    n_here = len(todo) - len(queue)
    start_s = cluster_start_estimate()
    if work * (1.0 - 1.0 / n) < start_s:  # the cluster would not pay
        estimate = work + time.perf_counter() - t_first
        return list(queue), _Here(times, f"all {len(todo)} case(s) in this process: about "
                                  f"{estimate:.1f} s of cases, of which {n} workers would "
                                  f"save less than a cluster's start (~{start_s:.0f} s on "
                                  "this machine now)", here=True)
    return list(queue), _Here(times, f"the first {n_here} case(s) timed in this process")


class _Closing:
    """Closes a client and its embedded cluster in a thread, ``pair() -> (client,
    cluster)`` called there: the table is merged and the picture drawn meanwhile;
    :func:`run_sweep` joins before it returns."""

    def __init__(self, pair: Callable[[], tuple[Any, Any]]) -> None:
        import threading

        self.pair, self.seconds = pair, 0.0
        self.thread = threading.Thread(target=self._close, name="torus-fmu-close-cluster",
                                       daemon=True)

    def _close(self) -> None:
        t0 = time.perf_counter()
        try:
            client, cluster = self.pair()
        except BaseException:  # noqa: BLE001 - a start that failed has nothing to close
            return
        try:
            if client is not None:
                client.close()
        finally:
            if cluster is not None:
                cluster.close()
            self.seconds = time.perf_counter() - t0

    def join(self) -> None:
        self.thread.join()


@dataclass
class Estimate:
    """What :func:`estimate_sweep` found: cases, batches and the time a run will take,
    its cases' share and the fixed cost beside them (``fixed_s``, by part: what
    :attr:`SweepRun.phases` will measure)."""

    name: str
    n_cases: int
    n_todo: int
    workers: int
    sample_cases: int
    warm_up_s: float
    case_s: float
    batch: int
    tasks: int
    run_s: float
    #: the cases' own share of ``run_s``: on the workers (3 % for scheduling and
    #: recording), or in this process
    cases_s: float = 0.0
    #: the rest of ``run_s`` by part: ``cluster_start``, ``loading`` (each worker loads the
    #: FMUs once, as the sample's first case did here), ``table_and_picture`` (drawn from
    #: the sample's rows here, its imports included)
    fixed_s: dict[str, float] = field(default_factory=dict)
    #: the cases run in this process, without a cluster (see :func:`run_sweep`)
    in_process: bool = False

    def __str__(self) -> str:
        where = ("in this process (the workers would save less than a cluster's start)"
                 if self.in_process else f"on {self.workers} worker(s)")
        parts = ", ".join(f"{k.replace('_', ' ')} {v:.1f} s" for k, v in self.fixed_s.items())
        return (f"[{self.name}] {self.n_cases} cases, {self.n_todo} to run; a timed sample of "
                f"{self.sample_cases} in this process: {1e3 * self.case_s:.1f} ms per case "
                f"(the first {self.warm_up_s:.2f} s: loading); batches of about {self.batch} "
                f"case(s) (~1 s per task), about {self.tasks} task(s); estimate "
                f"{self.run_s:.0f} s {where}: the cases {self.cases_s:.1f} s"
                + (f", besides them {parts}" if parts else ""))


def estimate_sweep(sweep: Sweep, out_dir: str | os.PathLike = "results", *,
                   workers: int | None = None, resume: bool = False, native: bool = False,
                   fmu_dir: str | os.PathLike = "dist", sample_s: float = 2.0,
                   max_sample: int = 50, batch_seconds: float = 1.0,
                   native_loop: bool = True, scheduler: str | None = None,
                   serial: bool | None = None, plot: bool = True) -> Estimate:
    """Time a short sample of the sweep's cases in this process (nothing is recorded) and
    estimate the run: ``--dry-run``. The sample takes cases spread evenly over those to
    run (a case after the first, which pays for loading the FMUs, until ``sample_s`` or
    ``max_sample`` cases). The estimate is what :func:`run_sweep` will spend: the cases
    (x time per case / workers, one worker process per CPU by default, and 3 % for
    scheduling and recording; or all in this process where :func:`run_sweep` would run
    them here), plus the fixed cost: the cluster's start
    (:func:`cluster_start_estimate`), the workers' loading (the sample's first case), the
    table and picture (drawn from the sample's rows, here and now, their imports
    included). ``torus-fmu bench`` (section sweep) compares an estimate with its run."""
    import tempfile

    from .store import read_table, rows_table

    fmus = _fmu_set(sweep, fmu_dir, native, native_loop)
    cases = [normalize(c) for c in sweep.cases]
    keys = [case_key(i, c) for i, c in enumerate(cases)]
    done = set()
    if resume:
        previous = read_table(Path(out_dir) / f"{sweep.name}.parquet")
        done = set(previous["case_key"]) if len(previous) else set()
    todo = [i for i, k in enumerate(keys) if k not in done]
    n_workers = max(1, workers or os.cpu_count() or 1)
    if not todo:
        return Estimate(sweep.name, len(cases), 0, n_workers, 0, 0.0, 0.0, 0, 0, 0.0)
    stride = max(1, len(todo) // max_sample)
    picks = todo[::stride][:max_sample]
    t0 = time.perf_counter()
    rows = [run_case(sweep.scenario, fmus, picks[0], keys[picks[0]], cases[picks[0]])]
    warm = time.perf_counter() - t0
    times: list[float] = []
    t1 = time.perf_counter()
    for i in picks[1:]:
        rows.append(run_case(sweep.scenario, fmus, i, keys[i], cases[i]))
        times.append(rows[-1]["wall_s"])
        if time.perf_counter() - t1 > sample_s:
            break
    case_s = sum(times) / len(times) if times else warm
    batch = max(1, min(MAX_BATCH, int(batch_seconds / max(case_s, 1e-6))))
    embedded = not (scheduler or os.environ.get("DASK_SCHEDULER_ADDRESS"))
    work = len(todo) * case_s
    here = bool(serial) or (serial is None and native and embedded and
                            work * (1.0 - 1.0 / n_workers) < cluster_start_estimate())
    fixed: dict[str, float] = {}
    if here:
        cases_s = warm + work
    else:
        cases_s = work / n_workers * 1.03
        if embedded:
            fixed["cluster_start"] = cluster_start_estimate()
        fixed["loading"] = warm
    if plot and sweep.plot is not None:  # the table and the picture, from the sample
        t2 = time.perf_counter()
        table = rows_table(rows)
        if (table["status"] == "ok").any():
            with tempfile.TemporaryDirectory(prefix="torus_fmu_estimate_") as tmp:
                sweep.plot(table, Path(tmp), sweep.name)
        fixed["table_and_picture"] = time.perf_counter() - t2
    return Estimate(sweep.name, len(cases), len(todo), 1 if here else n_workers,
                    1 + len(times), warm, case_s, batch, math.ceil(len(todo) / batch),
                    cases_s + sum(fixed.values()), cases_s, fixed, here)
