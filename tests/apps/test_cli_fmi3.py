"""FMI 3.0 through every ``torus-fmu`` command that takes an FMU, as FMI 2.0 goes: the
FMU's messages, the ending in words, the exit status and the result files (issue 32).

Runs the command line in a subprocess from a scratch folder holding the FMUs of one
``torus-fmu build`` (the session build of ``tests/conftest.py``, copied).
"""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from torus_fmu.native import compiler

NATIVE = ("native/fmi2/RollingTorus.fmu", "native/fmi3/RollingTorus.fmu")


def cli(*args: str, cwd: Path, timeout: float = 300) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "torus_fmu.apps.cli.main", *args], cwd=cwd,
                          capture_output=True, text=True, timeout=timeout)


@pytest.fixture(scope="module")
def work(built_fmus, tmp_path_factory):
    """A scratch folder whose ``dist/`` is a copy of the session's ``torus-fmu build``."""
    if compiler() is None:
        pytest.skip("no C compiler found (set CC or install gcc): native FMUs not built")
    d = tmp_path_factory.mktemp("fmi3")
    shutil.copytree(built_fmus["RollingTorus"].fmu.parent, d / "dist")
    return d


@pytest.mark.parametrize("fmu", NATIVE)
def test_a_fall_is_said_and_exits_3_in_fmi2_and_fmi3(work, fmu):
    res = cli("simulate", "--fmu", f"dist/{fmu}", "--start", "theta_dot_start=-1",
              "--start", "phi_start=0.05", "--stop-time", "3", "--out", "fall", "--log",
              cwd=work)
    assert res.returncode == 3, res.stderr
    assert "TypeError" not in res.stderr and "Exception ignored" not in res.stderr
    last = res.stderr.strip().splitlines()[-1]
    assert "ended early at t = 0.979437 s (stop time 3 s)" in last, last
    assert "the wheel fell over" in last
    # --log prints the FMU's own messages (the FMI 3 logger has another signature)
    assert "RollingTorus: [OK] " in res.stderr


def test_fmi3_writes_the_rows_fmi2_writes(work):
    from torus_fmu.cosim.results import read_result

    tables = {}
    for fmu in NATIVE:
        out = fmu.split("/")[1]
        res = cli("simulate", "--fmu", f"dist/{fmu}", "--start", "theta_dot_start=-1",
                  "--start", "phi_start=0.05", "--stop-time", "3", "--out", out, cwd=work)
        assert res.returncode == 3, res.stderr
        tables[out] = read_result(work / out / "RollingTorus_simulate.csv")
    (d2, m2), (d3, m3) = tables["fmi2"], tables["fmi3"]
    assert d2.dtype.names == d3.dtype.names
    for name in d2.dtype.names:
        np.testing.assert_array_equal(d3[name], d2[name], err_msg=name)
    assert m3["status"] == m2["status"] == "ended_early"
    # the sidecar's parameters in their types (FMI 3.0's Float64 too), the same values
    assert m3["parameters"] == m2["parameters"]
    assert m3["parameters"]["r"] == 0.2 and m3["parameters"]["slip_ends_run"] is False
    assert m3["end_time"] == m2["end_time"] == d3["time"][-1]


@pytest.mark.parametrize("fmu", NATIVE)
def test_a_refused_set_up_says_why_and_leaves_no_earlier_result(work, fmu):
    out = "refused_" + fmu.split("/")[1]
    ok = cli("simulate", "--fmu", f"dist/{fmu}", "--stop-time", "0.1", "--out", out, cwd=work)
    assert ok.returncode == 0, ok.stderr
    assert (work / out / "RollingTorus_simulate.csv").is_file()
    res = cli("simulate", "--fmu", f"dist/{fmu}", "--start", "r=-0.2", "--stop-time", "0.1",
              "--out", out, cwd=work)
    assert res.returncode == 2, res.stderr
    last = res.stderr.strip().splitlines()[-1]
    assert last.startswith("torus-fmu simulate: error: invalid set-up, nothing was simulated")
    assert "r = -0.2" in last and "must be >= 0" in last, last
    # the earlier run's result is gone: nothing in results/ poses as this run's
    assert not list((work / out).glob("RollingTorus_simulate*")), list((work / out).iterdir())


def test_build_lists_and_counts_every_fmu_it_built(tmp_path):
    """``torus-fmu build``: stdout lists every FMU written (the native FMI 2.0 and 3.0 ones
    included), and the last line counts exactly those (it said "built 2" after six)."""
    res = cli("build", "--dist", "dist", cwd=tmp_path)
    assert res.returncode == 0, res.stderr
    listed = [Path(line) for line in res.stdout.splitlines()]
    dist = tmp_path / "dist"  # (dist/RollingTorus/ is the cross-check set, with a copy)
    on_disk = sorted([*dist.glob("*.fmu"), *dist.glob("native/fmi*/*.fmu")])
    assert sorted(p if p.is_absolute() else tmp_path / p for p in listed) == on_disk
    expected = 6 if compiler() is not None else 2  # 2 pythonfmu + 2 models x FMI 2.0, 3.0
    assert len(on_disk) == expected
    last = res.stderr.strip().splitlines()[-1]
    assert last.startswith(f"built {expected} FMU(s) in "), last


def test_a_scenario_runs_on_the_fmi3_fmus_as_on_the_fmi2_ones(work):
    """``torus-fmu scenario NAME --dist dist/native/fmi3``: the master runs FMI 3.0, the
    result files are those of the FMI 2.0 build, byte for byte."""
    for v in (2, 3):
        res = cli("scenario", "free_rolling", "--dist", f"dist/native/fmi{v}", "--out",
                  f"scenario{v}", cwd=work)
        assert res.returncode == 0, res.stderr[-2000:]
    csvs = sorted(p.name for p in (work / "scenario2").glob("*.csv"))
    assert csvs and csvs == sorted(p.name for p in (work / "scenario3").glob("*.csv"))
    for name in csvs:
        assert (work / "scenario3" / name).read_bytes() == \
            (work / "scenario2" / name).read_bytes(), name
