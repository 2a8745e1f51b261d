"""Batched tasks on an embedded cluster: a case that kills its worker, batch sizes,
``--dry-run``, and the ``large`` studies' definitions and statistics."""

from __future__ import annotations

import math
import os
import subprocess
import sys
import time

import numpy as np
import pandas as pd
import pytest

from torus_fmu.cosim.sweep import Sweep, grid, run_sweep
from torus_fmu.cosim.sweep.runner import _Batches
from torus_fmu.cosim.sweep.stats import binned_probability, sensitivity, wilson_interval
from torus_fmu.cosim.sweep.studies import LARGE_PLANT_BOUNDS, LARGE_PLANTS, make_sweep


def poisoned(case, env):
    """A 40 ms case; case ``poison`` kills its worker process outright (as a segfault
    would)."""
    if case["i"] == case["poison"]:
        os._exit(3)
    time.sleep(0.04)
    return {"twice": 2 * case["i"]}


@pytest.mark.parametrize("poison", [0, 23])
def test_a_case_that_kills_its_worker_is_recorded_failed_and_the_rest_run(fmu_dir, tmp_path,
                                                                          poison):
    """Case 23 kills a batch (its company is rerun case by case); case 0 is one of the
    first tasks, a case each: the tasks beside it on its worker (the next one, queued
    there) die with it, and none of them is blamed."""
    run = run_sweep(Sweep("poison", grid(i=list(range(40)), poison=[poison]), poisoned),
                    tmp_path, workers=2, fmu_dir=fmu_dir, progress=False, plot=False,
                    report=lambda m: None)
    t = run.table.set_index("case")
    assert run.complete and run.n_failed == 1
    assert t.loc[poison, "status"] == "failed"
    assert "died running it alone 2 times" in t.loc[poison, "message"]
    rest = t.drop(index=poison)
    assert (rest["status"] == "ok").all() and (rest["twice"] == 2 * rest.index).all()
    if poison == 23:  # the poisoned case had company: its batch was rerun case by case
        assert "rerun one by one after a worker died" in run.notes[0], run.notes


def test_batches_grow_to_about_a_second_and_even_out_at_the_end():
    b = _Batches(range(10_000), n_workers=2, target_s=1.0)
    assert [b.next(), b.next()] == [[0], [1]]          # a timed sample first
    for _ in range(50):
        b.observe({"status": "ok", "wall_s": 0.002})
    assert len(b.next()) == 500                         # 1 s / 2 ms
    while len(b.queue) > 1000:
        b.next()
    left = len(b.queue)                                 # the tail: two batches per worker
    assert 500 < left <= 1000 and len(b.next()) == math.ceil(left / 4)
    sizes = []
    while b.queue:
        sizes.append(len(b.next()))
    assert sizes[-2] == 50 and min(sizes[:-1]) == 50    # ... of at least 1/10 s
    b.split([7, 8])
    assert b.next() == [7] and b.next() == [8]
    assert b.split([7]) and not b.split([7])            # a single case: two attempts


@pytest.mark.parametrize("where, said", [
    ([], "in this process (the workers would save less than a cluster's start)"),
    (["--cluster"], "on 2 worker(s): the cases")])
def test_dry_run_estimates_without_recording(fmu_dir, tmp_path, where, said):
    """8 native cases of ~ms run in the command's process (as the run would), or with
    ``--cluster`` on the workers, the cluster's start counted."""
    proc = subprocess.run([sys.executable, "-m", "torus_fmu.apps.cli.main", "sweep", "basin",
                           "--size",
                           "tiny", "--native", "--dry-run", "--workers", "2", "--dist",
                           str(fmu_dir), "--out", str(tmp_path), *where], capture_output=True,
                          text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr[-2000:]
    out = proc.stdout
    assert "[basin] 8 cases, 8 to run; a timed sample of" in out and said in out, out
    assert "ms per case" in out and "estimate" in out and "table and picture" in out
    assert ("cluster start" in out) == bool(where)
    assert not list(tmp_path.glob("*.parquet*"))


def test_the_large_studies_are_what_they_say():
    rob = make_sweep("robustness", "large")
    assert len(rob.cases) == LARGE_PLANTS == 100_000
    df = pd.DataFrame(rob.cases)
    for name, (lo, hi) in LARGE_PLANT_BOUNDS.items():
        assert lo <= df[name].min() and df[name].max() <= hi and df[name].std() > 0.15 * (hi - lo)
    assert set(LARGE_PLANT_BOUNDS) == {"m_scale", "Ix_scale", "Iy_scale", "rho_scale",
                                       "r_scale", "castor_deg"}
    basin, full = make_sweep("basin", "large"), make_sweep("basin", "full")
    b, f = pd.DataFrame(basin.cases), pd.DataFrame(full.cases)
    for k in ("roll_kick_deg", "roll_rate_kick_deg_s"):
        fine, coarse = np.diff(np.unique(b[k])), np.diff(np.unique(f[k]))
        assert np.allclose(fine, coarse[0] / 4) and b[k].min() == f[k].min() \
            and b[k].max() == f[k].max()
    assert len(basin.cases) == 3 * 65 * 65


def test_wilson_interval_is_scipys():
    from scipy.stats import binomtest

    for k, n in [(88, 100), (0, 50), (50, 50), (61_234, 100_000)]:
        ci = binomtest(k, n).proportion_ci(confidence_level=0.95, method="wilson")
        assert wilson_interval(k, n) == pytest.approx((ci.low, ci.high), abs=1e-12)


def test_sensitivity_ranks_the_input_that_decides_first(tmp_path):
    from torus_fmu.cosim.sweep.pictures import plot_robustness_large, summary_robustness

    rng = np.random.default_rng(1)
    n = 4000
    t = pd.DataFrame({"m_scale": rng.uniform(0.7, 1.3, n), "r_scale": rng.uniform(0.7, 1.3, n),
                      "castor_deg": rng.uniform(-10, 10, n)})
    t["holds_turn"] = (t["r_scale"] > 0.9) & (rng.random(n) < 0.95)
    t["fell"] = False
    t["status"] = "ok"
    ranked = sensitivity(t, ["m_scale", "r_scale", "castor_deg"], "holds_turn")
    assert ranked[0].name == "r_scale" and ranked[0].ks_distance > 0.5
    assert ranked[0].p_low == 0.0 and ranked[0].p_high > 0.9
    assert all(s.ks_distance < 0.1 for s in ranked[1:])
    c, p, lo, hi = binned_probability(t["r_scale"], t["holds_turn"], bins=6)
    assert p[0] == 0.0 and p[-1] > 0.9 and (lo <= p).all() and (p <= hi).all()
    text = summary_robustness(t)
    assert text.startswith(f"holds the turn in {int(t['holds_turn'].sum())} of {n} plants")
    assert "what matters (KS distance" in text and text.index("r ") < text.index("castor")
    [png] = plot_robustness_large(t, tmp_path, "robustness")
    assert png.stat().st_size > 20_000


def test_a_batch_travels_as_one_pickle_whatever_its_size():
    """The rows (and cases) of a batch cross dask as one object: a list of dicts is split
    item by item into frames (its cost grew with the rows: 26 ms per 500), Packed is not."""
    import pickle

    from distributed.protocol import Serialize, dumps

    from torus_fmu.cosim.sweep.runtime import Packed

    rows = [{"case": i, "x": 0.5 * i, "status": "ok"} for i in range(500)]
    frames = [len(dumps({"k": Serialize(Packed(rows[:n]))})) for n in (1, 50, 500)]
    assert frames[0] == frames[1] == frames[2]
    listed = [len(dumps({"k": Serialize(rows[:n])})) for n in (1, 50)]
    assert listed[1] > listed[0]  # what Packed is for (if dask stops splitting lists,
    #                               this fails: Packed is then no longer needed)
    assert pickle.loads(pickle.dumps(Packed(rows))).items == rows
