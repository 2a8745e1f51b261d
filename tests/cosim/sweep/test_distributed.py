"""Sweeps on a real dask cluster (a `dask scheduler` and two `dask worker` processes).

The same sweep through ``torus-fmu sweep --scheduler`` and serially in this process gives
identical rows; a worker killed in the middle of a sweep loses no case and duplicates
none; a sweep interrupted (Ctrl-C, or killed outright) resumes and runs only what is
missing.
"""

from __future__ import annotations

import functools
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pandas as pd
import pytest

from torus_fmu.cosim.sweep import Sweep, grid, read_table, run_sweep
from torus_fmu.cosim.sweep.studies import make_sweep, turn_recovery

#: columns that say where and how long a case ran, not what it gave
RUN_COLUMNS = ["wall_s", "cpu_s", "worker"]


def _results(table: pd.DataFrame) -> pd.DataFrame:
    return table.drop(columns=RUN_COLUMNS).reset_index(drop=True)


def _kick_sweep(name: str, n: int, duration: float) -> Sweep:
    return Sweep(name, grid(roll_kick_deg=[-6.0 + 12.0 * i / (n - 1) for i in range(n)]),
                 functools.partial(turn_recovery, duration=duration))


@pytest.fixture(scope="module")
def serial_basin(fmu_dir, tmp_path_factory):
    """The tiny basin sweep run serially in this process (pythonfmu FMUs)."""
    run = run_sweep(make_sweep("basin", "tiny"), tmp_path_factory.mktemp("serial"),
                    serial=True, fmu_dir=fmu_dir, progress=False, plot=False)
    assert run.complete and run.n_failed == 0
    return run.table


def _cli_sweep(dask_cluster, fmu_dir, out, *extra):
    proc = subprocess.run(
        [sys.executable, "-m", "torus_fmu.apps.cli.main", "sweep", "basin", "--size", "tiny",
         "--scheduler", dask_cluster["address"], "--out", str(out), "--dist", str(fmu_dir),
         "--no-progress", *extra], capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert "8 of 8 cases in the table" in proc.stderr
    assert "size tiny is a smoke run" in proc.stdout  # its findings are not the study's
    return pd.read_parquet(out / "basin.parquet")


def test_cli_on_a_cluster_equals_serial_run(dask_cluster, fmu_dir, serial_basin, tmp_path):
    out = tmp_path / "cluster"
    cluster = _cli_sweep(dask_cluster, fmu_dir, out, "--csv")
    assert (out / "basin.png").is_file() and (out / "basin.csv").is_file()
    csv = pd.read_csv(out / "basin.csv")
    assert list(csv.columns) == list(cluster.columns) and len(csv) == len(cluster)
    assert list(csv["case_key"]) == list(cluster["case_key"])
    # the cases ran in the cluster's worker processes, not here
    pids = {int(w.rsplit(":", 1)[1]) for w in cluster["worker"]}
    assert pids <= set(dask_cluster["pids"]) and os.getpid() not in pids
    assert list(cluster.columns) == list(serial_basin.columns)
    pd.testing.assert_frame_equal(_results(cluster), _results(serial_basin))
    assert (cluster["status"] == "ok").all()


def test_native_fmus_on_a_cluster_give_the_pythonfmu_metrics(dask_cluster, fmu_dir,
                                                              serial_basin, tmp_path):
    """``--native``: the C FMUs of ``torus-fmu build`` (DIST/native/fmi2) through the same
    cluster give the pythonfmu FMUs' metrics: booleans and statuses equal, numbers to
    1e-9 relative (the C core is the same algorithm; measured: bit-identical)."""
    assert (fmu_dir / "native" / "fmi2" / "RollingTorus.fmu").is_file()
    native = _results(_cli_sweep(dask_cluster, fmu_dir, tmp_path / "native", "--native"))
    python = _results(serial_basin)
    assert list(native.columns) == list(python.columns)
    for col in native.columns:
        if native[col].dtype.kind == "f":
            pd.testing.assert_series_equal(native[col], python[col], rtol=1e-9, atol=1e-12)
        else:
            assert list(native[col]) == list(python[col]), col


@pytest.mark.parametrize("how", ["interrupt", "kill"])
def test_interrupted_sweep_resumes(dask_cluster, fmu_dir, tmp_path, how):
    """Ctrl-C (SIGINT) or SIGKILL of the client in mid-sweep; --resume completes it."""
    n = 16
    script = tmp_path / "run.py"
    # Ctrl-C as in a terminal: Python keeps SIGINT ignored when its parent ignored it (a CI
    # job started in the background, or a library of an earlier test in this process), and
    # then no KeyboardInterrupt ever comes
    script.write_text(
        "import signal\n"
        "signal.signal(signal.SIGINT, signal.default_int_handler)\n"
        "import sys\n"
        "from tests.cosim.sweep.test_distributed import _kick_sweep\n"
        "from torus_fmu.cosim.sweep import run_sweep\n"
        f"run = run_sweep(_kick_sweep('kicks', {n}, 2.0), sys.argv[1], "
        "scheduler=sys.argv[2], fmu_dir=sys.argv[3], progress=False, plot=False, "
        "flush_every=0.0)\n"
        "print('interrupted' if run.interrupted else 'finished', len(run.table))\n")
    out = tmp_path / "out"
    parts = out / "kicks.parquet.parts"
    env = dict(os.environ, PYTHONPATH=str(Path(__file__).parents[3]))
    proc = subprocess.Popen([sys.executable, str(script), str(out), dask_cluster["address"],
                             str(fmu_dir)], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True, env=env)
    try:
        deadline = time.monotonic() + 240.0
        while not (parts.is_dir() and len(list(parts.glob("part-*.parquet"))) >= 4):
            assert proc.poll() is None, proc.communicate()
            assert time.monotonic() < deadline, "no rows recorded in time"
            time.sleep(0.02)
        proc.send_signal(signal.SIGINT if how == "interrupt" else signal.SIGKILL)
        stdout, stderr = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
    before = read_table(out / "kicks.parquet")
    if how == "interrupt":
        assert stdout.startswith("interrupted"), (stdout, stderr[-2000:])
        assert not parts.exists()            # merged into kicks.parquet on the way out
    else:
        assert proc.returncode == -signal.SIGKILL
    k = len(before)
    assert 4 <= k < n, k
    assert before["case"].is_unique

    run = run_sweep(_kick_sweep("kicks", n, 2.0), out, scheduler=dask_cluster["address"],
                    fmu_dir=fmu_dir, resume=True, progress=False, plot=False)
    assert run.n_previous == k and run.n_run == n - k
    table = run.table
    assert sorted(table["case"]) == list(range(n)) and table["case_key"].is_unique
    assert (table["status"] == "ok").all()
    # the rows recorded before the interruption were kept, not run again
    kept = table.set_index("case").loc[before["case"], RUN_COLUMNS].reset_index(drop=True)
    pd.testing.assert_frame_equal(kept, before[RUN_COLUMNS].reset_index(drop=True))


def test_killed_worker_loses_no_case(dask_cluster, fmu_dir, tmp_path):
    """Runs last in this module: it leaves the cluster with one worker."""
    n = 10
    victim = dask_cluster["workers"][0]
    killed: list[int] = []

    def kill_after_first_row(row):
        if not killed:
            victim.send_signal(signal.SIGKILL)
            victim.wait(timeout=30)
            killed.append(victim.pid)

    run = run_sweep(_kick_sweep("kill", n, 1.5), tmp_path, scheduler=dask_cluster["address"],
                    fmu_dir=fmu_dir, progress=False, plot=False, on_row=kill_after_first_row)
    assert killed and victim.poll() is not None
    table = run.table
    assert run.complete and run.n_run == n
    assert sorted(table["case"]) == list(range(n)) and table["case_key"].is_unique
    assert (table["status"] == "ok").all(), table[["case", "status", "message"]]
    survivor = f":{dask_cluster['workers'][1].pid}"
    assert table["worker"].str.endswith(survivor).sum() >= n // 2
    # and the rows are what a serial run gives
    serial = run_sweep(_kick_sweep("kill", n, 1.5), tmp_path / "serial", serial=True,
                       fmu_dir=fmu_dir, progress=False, plot=False)
    pd.testing.assert_frame_equal(_results(table), _results(serial.table))
