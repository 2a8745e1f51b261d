"""``torus-fmu track`` as a user runs it (a subprocess from a scratch folder): a plan of
``torus-fmu plan`` tracked closed loop and replayed open loop, the files it writes, and
its one-line errors."""

from __future__ import annotations

import csv
import importlib.util
import json
import shlex
import shutil

import pytest
from fmpy.util import read_csv

from torus_fmu.apps.cli.arguments import install_line

from .test_cli import cli

needs_casadi = pytest.mark.skipif(importlib.util.find_spec("casadi") is None,
                                  reason="CasADi is not installed (the 'plan' extra): "
                                         + install_line("plan"))


@pytest.fixture(scope="module")
def work(built_fmus, tmp_path_factory):
    """A scratch folder with dist/RollingTorus.fmu (the session's build)."""
    d = tmp_path_factory.mktemp("track")
    (d / "dist").mkdir()
    shutil.copy(built_fmus["RollingTorus"].fmu, d / "dist" / "RollingTorus.fmu")
    return d


@pytest.fixture(scope="module")
def plan_csv(work):
    """The roll-in written as ``torus-fmu plan`` writes it (CSV, sidecar, record)."""
    pytest.importorskip("casadi", reason=install_line("plan"))
    from torus_fmu.plan import problem, solve, symbolic_model
    from torus_fmu.plan.record import write_plan

    model = symbolic_model()
    plan = solve(problem("roll-in", model.core), model, intervals=100)
    assert plan.success
    return write_plan(plan, work / "plans", figure=False)["csv"]


@needs_casadi
def test_track_a_plan_file_closed_and_open_loop(work, plan_csv):
    res = cli("track", str(plan_csv), "--disturbance", "1", "--stop-time", "3",
              "--plants", "2", "--html", "--out", "res", cwd=work)
    assert res.returncode == 0, res.stderr
    out = work / "res" / "roll-in"
    for name in ("ManoeuvreController.fmu", "tracking_plan.json", "track_closed.csv",
                 "track_closed.meta.json", "track_open.csv", "track.json", "track.png",
                 "track.ssp", "plants.csv"):
        assert (out / name).is_file(), name
    summary = json.loads((out / "track.json").read_text())
    assert summary["disturbance_deg"] == 1.0
    assert summary["closed"]["end_time"] == 3.0
    assert summary["closed"]["roll_error_from_deg"] <= 0.2
    assert summary["open"]["roll_error_from_deg"] > 2.0
    closed = read_csv(str(out / "track_closed.csv"))
    assert {"phi", "phi_plan", "tau_steer", "y_plan"} <= set(closed.dtype.names)
    assert "closed loop: ran to 3 s (ok)" in res.stdout
    assert "open   loop:" in res.stdout
    assert summary["plants"]["plants"] == 2 and "rows" not in summary["plants"]
    with open(out / "plants.csv") as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) == 2 and {"m_factor", "roll_error_max_deg", "tracked"} <= set(rows[0])
    assert "plants: " in res.stdout and " of 2 tracked" in res.stdout
    # the pair in one viewer (--html), and the animate command of the pair, printed, runs
    page = (out / "track.html").read_text()
    assert "closed loop vs open loop" in page and '"wheels"' in page
    line = [ln for ln in res.stdout.splitlines() if ln.startswith("both runs in one 3-D")]
    assert len(line) == 1, res.stdout
    words = shlex.split(line[0].split(": ", 1)[1])
    assert words[:2] == ["torus-fmu", "animate"] and words[4:] == [
        "--label", "closed loop", "--label", "open loop"]
    shown = cli(*words[1:], "--gif", "--fps", "2", "--size", "160x90", "--out", "pair.gif",
                cwd=work)
    assert shown.returncode == 0, shown.stderr
    assert "rendering closed loop and open loop: 7 frames" in shown.stderr  # 3 s at 2/s


@needs_casadi
def test_no_run_builds_the_controller_only(work, plan_csv):
    res = cli("track", str(plan_csv), "--no-run", "--weight", "phi=0.01", "--out", "only",
              cwd=work)
    assert res.returncode == 0, res.stderr
    out = work / "only" / "roll-in"
    assert (out / "ManoeuvreController.fmu").is_file()
    assert not (out / "track.json").exists()
    plan = json.loads((out / "tracking_plan.json").read_text())
    assert plan["weights"]["phi"] == 0.01 and plan["tracked"][:4] == [
        "phi", "phi_dot", "theta_dot", "psi_dot"]


@pytest.mark.parametrize("args, words", [
    (("no-such-plan",), "no such file, and not a problem"),
    (("roll-in", "--weight", "bogus=1"), "no weight 'bogus'"),
    (("roll-in", "--weight", "phi=-1"), "must be finite and > 0"),
    (("roll-in", "--param", "bogus=1"), "RollingTorus has no parameter 'bogus'"),
    (("roll-in", "--param", "phi_start=0.1"), "the start state is the plan's"),
    (("roll-in", "--stop-time", "1.0025", "--step", "0.005"), "whole number"),
    (("roll-in", "--no-run", "--animate"), "there are none with --no-run"),
])
def test_bad_arguments_are_one_line_errors(work, args, words):
    res = cli("track", *args, "--out", "bad", cwd=work)
    assert res.returncode == 2, res.stdout + res.stderr
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and words in lines[0], res.stderr
    assert not (work / "bad").exists()  # nothing was done
