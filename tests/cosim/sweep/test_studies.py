"""Every built-in study (``torus_fmu.cosim.sweep.studies.SWEEPS``) is whole: it is made at
its ``tiny`` and ``full`` sizes (``large``: tests/cosim/sweep/test_batches.py), its
``tiny`` size runs serially through the built FMUs with every case ``ok``, and the sweeps
page documents it (a row of its table). A new study added to ``SWEEPS`` without its
documentation, or whose case function fails, fails here by name."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from torus_fmu.cosim.sweep import run_sweep
from torus_fmu.cosim.sweep.studies import SWEEPS, make_sweep

DOCS = Path(__file__).resolve().parents[3] / "docs"


@pytest.mark.parametrize("name", SWEEPS)
def test_every_study_is_made_and_documented(name):
    for size in ("tiny", "full"):
        sweep = make_sweep(name, size)
        assert sweep.cases and sweep.description, (name, size)
    rows = re.findall(r"^\| `([\w-]+)` \|", (DOCS / "sweeps.md").read_text(), re.M)
    assert name in rows, f"docs/sweeps.md has no row | `{name}` | in its table of studies"


@pytest.mark.parametrize("name", SWEEPS)
def test_every_study_runs_tiny(name, fmu_dir, tmp_path):
    """What ``torus-fmu sweep NAME --size tiny`` runs, serially in this process."""
    run = run_sweep(make_sweep(name, "tiny"), tmp_path, serial=True, fmu_dir=fmu_dir,
                    progress=False, plot=False)
    assert run.complete and run.n_failed == 0, run.table[run.table["status"] != "ok"]
