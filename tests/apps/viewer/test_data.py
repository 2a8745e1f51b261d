"""Reading result CSVs: bare and qualified columns, the sidecar, clear errors."""

from __future__ import annotations

import json
import shutil

import numpy as np
import pytest

from torus_fmu.apps.cli import main as cli
from torus_fmu.apps.viewer.data import ResultError, frame_times, load_run


def test_bare_and_qualified_columns(straight_csv, turn_csv):
    a = load_run(straight_csv)
    assert a.unit == "" and a.t[0] == 0.0 and a.t[-1] == pytest.approx(2.0)
    b = load_run(turn_csv)
    # controller.phi (an input copy) exists too, but only torus has the whole pose
    assert b.unit == "torus"
    assert np.degrees(b.phi).min() > 15.0 and b.has("speed", "F_normal", "x_contact")


def test_sidecar_parameters_and_overrides(turn_csv, tmp_path):
    csv = tmp_path / "run.csv"
    shutil.copy(turn_csv, csv)
    assert load_run(csv).model.params.profile.h0 == pytest.approx(0.3)  # paper's wheel
    meta = {"format": "torus_fmu.result/1", "model": "StabilizedTurn",
            "parameters": {"torus": {"r": 0.25, "rho": 0.05, "m": 10.0},
                           "controller": {"r": 0.9}},
            "status": "ended_early", "message": "roll limit", "end_time": 3.0}
    (tmp_path / "run.meta.json").write_text(json.dumps(meta))
    run = load_run(csv)
    prof = run.model.params.profile
    assert (prof.r, prof.rho, run.model.params.m) == (0.25, 0.05, 10.0)
    assert run.status == "ended_early" and run.param_source == "sidecar"
    run = load_run(csv, params={"rho": 0.08})
    assert run.model.params.profile.rho == 0.08 and run.model.params.profile.r == 0.25


def test_missing_columns_are_a_clear_error(tmp_path, capsys):
    csv = tmp_path / "bad.csv"
    csv.write_text('"time","torus.phi","torus.theta"\n0,0,0\n1,0,0\n')
    with pytest.raises(ResultError, match="needs the columns phi, theta, psi, x, y"):
        load_run(csv)
    assert cli.main(["animate", str(csv)]) == 2
    err = capsys.readouterr().err
    assert "torus-fmu animate: error:" in err and "phi, theta, psi, x, y" in err
    with pytest.raises(ResultError, match="lacks the pose columns torus.psi"):
        load_run(csv, unit="torus")


def test_several_wheels_need_unit(turn_csv, tmp_path):
    head, *rows = turn_csv.read_text().splitlines()
    names = head.split(",")
    wheel = [i for i, n in enumerate(names) if n.startswith('"torus.')]
    dup = [names[i].replace('"torus.', '"other.') for i in wheel]
    text = "\n".join([",".join(names + dup)] + [
        r + "," + ",".join(r.split(",")[i] for i in wheel) for r in rows[:50]])
    csv = tmp_path / "two.csv"
    csv.write_text(text + "\n")
    with pytest.raises(ResultError, match="holds 2 wheels .torus, other.: choose one"):
        load_run(csv)
    assert load_run(csv, unit="other").unit == "other"


def test_frame_times_subsample_to_the_frame_rate():
    t = frame_times(0.0, 35.0, 30.0, 1.0)
    assert len(t) == 1051 and t[-1] == pytest.approx(35.0)
    assert len(frame_times(0.0, 35.0, 30.0, 2.0)) == 526
