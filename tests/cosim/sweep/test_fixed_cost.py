"""What a sweep costs besides its cases (issue 32): a small ``--native`` sweep runs in this
process when a cluster would not pay for its start, ``--cluster`` forces one, the
``--dry-run`` estimate names its parts, the phases add up, and a taken dashboard port is
no warning. (The time itself is measured by ``torus-fmu bench``, section sweep,
``fixed_cost``; these tests check what the run did, not how fast.)"""

from __future__ import annotations

import re
import socket
import subprocess
import sys
import warnings

import pandas as pd
import pytest

from torus_fmu.cosim.sweep import run_sweep
from torus_fmu.cosim.sweep import runner as sweep_runner
from torus_fmu.cosim.sweep.studies import make_sweep

RUN_COLUMNS = ["wall_s", "cpu_s", "worker"]


def _cli(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "torus_fmu.apps.cli.main", *args],
                          capture_output=True, text=True, timeout=600)


@pytest.fixture(scope="module")
def serial_native(fmu_dir, tmp_path_factory):
    run = run_sweep(make_sweep("basin", "tiny"), tmp_path_factory.mktemp("serial"),
                    serial=True, native=True, fmu_dir=fmu_dir, progress=False, plot=False)
    assert run.complete and run.n_failed == 0
    return run.table.drop(columns=RUN_COLUMNS)


def test_a_small_native_sweep_runs_here_without_a_cluster(fmu_dir, tmp_path, serial_native,
                                                          monkeypatch):
    """8 cases of ~ms: two workers would save far less than a cluster's start."""
    monkeypatch.setattr(sweep_runner, "_connect", lambda *a: pytest.fail("a cluster started"))
    run = run_sweep(make_sweep("basin", "tiny"), tmp_path, workers=2, native=True,
                    fmu_dir=fmu_dir, progress=False, report=lambda m: None)
    assert run.complete and run.workers == 1
    assert run.notes[0].startswith("all 8 case(s) in this process: about "), run.notes
    pd.testing.assert_frame_equal(run.table.drop(columns=RUN_COLUMNS), serial_native)
    # the phases: no cluster; the cases' share is stream_s, the rest is the fixed cost
    assert set(run.phases) == {"prepare", "stream", "table", "picture"}, run.phases
    assert run.phases["stream"] == run.stream_s
    assert sum(run.phases.values()) <= run.wall_s
    assert run.pictures and run.pictures[0].is_file()


def test_cluster_forces_the_cluster_and_gives_the_same_table(fmu_dir, tmp_path, serial_native):
    proc = _cli("sweep", "basin", "--size", "tiny", "--native", "--cluster", "--workers", "2",
                "--dist", str(fmu_dir), "--out", str(tmp_path), "--no-progress")
    assert proc.returncode == 0, proc.stderr[-3000:]
    line = next(ln for ln in proc.stderr.splitlines() if "cases in the table" in ln)
    assert re.search(r"on 2 worker\(s\) \(the cases [0-9.]+ s, besides them [0-9.]+ s\)",
                     line), line
    table = pd.read_parquet(tmp_path / "basin.parquet").drop(columns=RUN_COLUMNS)
    pd.testing.assert_frame_equal(table, serial_native)


def test_the_serial_and_cluster_flags_exclude_each_other(tmp_path):
    proc = _cli("sweep", "basin", "--serial", "--cluster", "--out", str(tmp_path))
    assert proc.returncode == 2 and "not allowed with argument" in proc.stderr


def test_dry_run_names_the_fixed_cost_and_adds_it_up(fmu_dir):
    sweep = make_sweep("basin", "tiny")
    here = sweep_runner.estimate_sweep(sweep, workers=2, native=True, fmu_dir=fmu_dir)
    assert here.in_process and set(here.fixed_s) == {"table_and_picture"}
    cluster = sweep_runner.estimate_sweep(sweep, workers=2, native=True, fmu_dir=fmu_dir,
                                          serial=False)
    assert not cluster.in_process
    assert set(cluster.fixed_s) == {"cluster_start", "loading", "table_and_picture"}
    assert cluster.fixed_s["cluster_start"] >= sweep_runner.CLUSTER_START_S
    for est in (here, cluster):
        assert est.run_s == pytest.approx(est.cases_s + sum(est.fixed_s.values()))
        assert est.fixed_s["table_and_picture"] > 0.0
    text = str(cluster)
    assert "on 2 worker(s): the cases" in text and "besides them cluster start" in text
    assert "loading" in text and "table and picture" in text


def test_a_taken_dashboard_port_is_no_warning(fmu_dir, tmp_path):
    """Another dask cluster holds 8787: this sweep's dashboard goes elsewhere, no
    ``UserWarning: Port 8787 is already in use`` (issue 32)."""
    pytest.importorskip("bokeh", reason="no dashboard without bokeh (the sweep extra)")
    with socket.socket() as busy:
        try:
            busy.bind(("", sweep_runner.DASHBOARD_PORT))
            busy.listen()
        except OSError:
            pass  # already taken by another program: the case under test
        assert sweep_runner._dashboard_address() == ":0"
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            run = run_sweep(make_sweep("basin", "tiny"), tmp_path, workers=1, serial=False,
                            native=True, fmu_dir=fmu_dir, progress=False, plot=False,
                            report=lambda m: None)
    assert run.complete and run.workers == 1
    assert not [w for w in caught if "already in use" in str(w.message)], \
        [str(w.message) for w in caught]
    assert run.dashboard and ":8787/" not in run.dashboard
