"""``torus-fmu plan`` as a user runs it: the list, a plan through the default native FMU
(built when absent) with its files and checks, ``torus-fmu animate`` of its CSV, the
options, and one-line errors."""

from __future__ import annotations

import importlib.util
import json
import math
import shutil
import subprocess
import sys

import numpy as np
import pytest

from torus_fmu.apps.cli.main import main
from torus_fmu.cosim.results import read_result
from torus_fmu.native.make import compiler

pytestmark = pytest.mark.skipif(importlib.util.find_spec("casadi") is None,
                                reason="CasADi is not installed: pip install -e '.[plan]'")


def cli(*args: str, cwd, timeout: float = 300) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "torus_fmu.apps.cli.main", *args], cwd=cwd,
                          capture_output=True, text=True, timeout=timeout)


@pytest.fixture(scope="module")
def dist(built_fmus, tmp_path_factory):
    if compiler() is None:
        pytest.skip("no C compiler found (set CC or install gcc): native FMUs not built")
    return built_fmus["RollingTorus"].fmu.parent


def test_list_names_every_problem(tmp_path):
    res = cli("plan", "--list", cwd=tmp_path)
    assert res.returncode == 0, res.stderr
    names = [line.split(":")[0] for line in res.stdout.splitlines()]
    assert names == ["roll-in", "turn-reversal", "lane-change", "min-time-roll-in",
                     "effort-atlas"]


def test_roll_in_through_the_default_fmu_writes_and_checks_the_plan(dist, tmp_path):
    res = cli("plan", "roll-in", "--phi", "18deg", "--speed", "135deg/s", "--intervals", "100",
              "--dist", str(dist), "--out", "out", cwd=tmp_path)
    assert res.returncode == 0, res.stdout + res.stderr
    assert "FMI 2.0 Model Exchange" in res.stdout
    rec = json.loads((tmp_path / "out" / "roll-in.json").read_text())
    assert rec["ipopt_status"] == "Solve_Succeeded" and rec["hessian"] == "limited-memory"
    assert rec["problem"]["settings"]["phi"] == pytest.approx(math.radians(18.0))
    assert rec["problem"]["settings"]["theta_dot"] == pytest.approx(-math.radians(135.0))
    assert rec["transcription"]["intervals"] == 100
    assert rec["max_violation"] < 1e-8 and rec["solve_time"] > 0.0
    checks = rec["checks"]
    # the native FMU planned through (its Co-Simulation interface) and the pythonfmu one
    fmus = [r["fmu"] for r in checks["replay"]]
    assert len(fmus) == 2 and "native/fmi2" in fmus[0] and "native" not in fmus[1]
    assert all(r["phi_end_error"] < 1e-4 for r in checks["replay"])
    assert checks["symbolic"]["relative_difference"] < 1e-6
    assert checks["energy"]["relative_difference"] < 1e-6
    data, meta = read_result(tmp_path / "out" / "roll-in.csv")
    assert data["phi"][-1] == pytest.approx(math.radians(18.0), abs=1e-9)
    assert "piecewise constant" in meta["inputs"]["tau_steer"]
    assert (tmp_path / "out" / "roll-in.png").is_file()
    # torus-fmu animate draws it
    if importlib.util.find_spec("plotly") is not None:
        res = cli("animate", "out/roll-in.csv", "--html", cwd=tmp_path)
        assert res.returncode == 0, res.stderr
        assert (tmp_path / "out" / "roll-in.html").stat().st_size > 10_000


def test_the_default_fmu_is_built_when_absent(tmp_path):
    if compiler() is None:
        pytest.skip("no C compiler found (set CC or install gcc)")
    assert main(["plan", "lane-change", "--speed", "3", "--intervals", "12", "--no-checks",
                 "--out", str(tmp_path / "out"), "--dist", str(tmp_path / "dist")]) == 0
    assert (tmp_path / "dist" / "native" / "fmi2" / "RollingTorus.fmu").is_file()
    rec = json.loads((tmp_path / "out" / "lane-change.json").read_text())
    assert rec["problem"]["final"]["y"] == 2.0 and rec["checks"] == {}


def test_fmi3_and_the_options_reach_the_problem(dist, tmp_path):
    out = tmp_path / "out"
    assert main(["plan", "roll-in", "--fmi", "3", "--phi", "0.2", "--speed", "2.5",
                 "--time", "1.5", "--intervals", "16", "--without", "no-slip",
                 "--param", "mu_road=0.7", "--no-checks", "--out", str(out),
                 "--dist", str(dist)]) == 0
    rec = json.loads((out / "roll-in.json").read_text())
    assert "FMI 3.0" in rec["source"]
    assert rec["problem"]["settings"]["phi"] == 0.2 and rec["problem"]["time"] == 1.5
    assert rec["problem"]["path_constraints"]["no_slip"] is False
    assert rec["parameters"]["mu_road"] == 0.7
    data, _ = read_result(out / "roll-in.csv")
    from torus_fmu.plan.model import core_model

    core = core_model(rec["parameters"])
    assert core.speed(data["phi"][-1], data["theta_dot"][-1], data["psi_dot"][-1]) == \
        pytest.approx(2.5, rel=1e-7)


def test_symbolic_with_the_exact_hessian(dist, tmp_path):
    out = tmp_path / "out"
    assert main(["plan", "min-time-roll-in", "--symbolic", "--hessian", "exact",
                 "--intervals", "20", "--tau-max", "6", "--no-checks", "--out", str(out),
                 "--dist", str(dist)]) == 0
    rec = json.loads((out / "min-time-roll-in.json").read_text())
    assert rec["model"] == "symbolic" and rec["hessian"] == "exact"
    assert rec["problem"]["tau_max"] == {"tau_drive": 6.0, "tau_steer": 6.0}
    data, _ = read_result(out / "min-time-roll-in.csv")
    assert np.max(np.abs(data["tau_steer"])) <= 6.0
    assert data["time"][-1] == pytest.approx(rec["cost"], rel=1e-12)


@pytest.mark.parametrize("args, message", [
    (["loop"], "no problem 'loop': the problems are roll-in"),
    (["roll-in", "--hessian", "exact"], "--hessian exact needs --symbolic"),
    (["lane-change", "--phi", "5deg"], "lane-change takes no --phi"),
    (["roll-in", "--speed", "3furlongs"], "m/s, deg/s or rad/s"),
    (["roll-in", "--phi", "18grad"], "give rad or deg"),
    (["roll-in", "--fmu", "missing.fmu"], "missing.fmu does not exist"),
    (["roll-in", "--param", "wheels=2"], "has no parameter 'wheels'"),
    (["roll-in", "--symbolic", "--fmu", "x.fmu"], "not both"),
    (["effort-atlas", "--symbolic"], "plans through DIST/native/fmi2/RollingTorus.fmu"),
])
def test_errors_are_one_line(dist, tmp_path, capsys, args, message):
    assert main(["plan", *args, "--dist", str(dist), "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and message in err[0], err


def test_a_co_simulation_only_fmu_is_refused(dist, tmp_path, capsys):
    py = tmp_path / "RollingTorus.fmu"
    shutil.copy(dist / "RollingTorus.fmu", py)
    assert main(["plan", "roll-in", "--fmu", str(py), "--out", str(tmp_path)]) == 2
    assert "not a Model Exchange FMU" in capsys.readouterr().err


def test_a_plan_ipopt_cannot_find_exits_3_with_its_record(tmp_path, capsys):
    """Torques bounded at 1 mN m cannot lean the wheel 18 deg in 2 s: IPOPT reports the
    problem infeasible; the files record the last iterate and say so."""
    out = tmp_path / "out"
    assert main(["plan", "roll-in", "--symbolic", "--tau-max", "0.001", "--intervals", "10",
                 "--no-checks", "--out", str(out)]) == 3
    assert "IPOPT did not converge" in capsys.readouterr().out
    rec = json.loads((out / "roll-in.json").read_text())
    assert rec["success"] is False and rec["ipopt_status"] != "Solve_Succeeded"
    _, meta = read_result(out / "roll-in.csv")
    assert meta["status"] == "failed" and rec["ipopt_status"] in meta["message"]
