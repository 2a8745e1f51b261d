"""torus_fmu.plan.record: the plan's CSV (with its sidecar) reads back through the
project's reader and the viewer's loader, the JSON record holds what the issue asks, the
figure is written."""

from __future__ import annotations

import json

import numpy as np
import pytest

from torus_fmu.apps.viewer.data import load_run
from torus_fmu.core.dynamics import STATE_NAMES
from torus_fmu.cosim.results import read_result
from torus_fmu.plan.record import write_plan


@pytest.fixture(scope="module")
def written(roll_in_plan, tmp_path_factory):
    out = tmp_path_factory.mktemp("plan")
    return roll_in_plan, write_plan(roll_in_plan, out, checks={"note": "x"})


def test_the_csv_holds_the_plan(written):
    plan, paths = written
    data, meta = read_result(paths["csv"])
    assert data.dtype.names[:9] == ("time", *STATE_NAMES)
    np.testing.assert_array_equal(data["time"], plan.times)
    for j, n in enumerate(STATE_NAMES):
        np.testing.assert_array_equal(data[n], plan.states[:, j])
    # the torques as held: row k holds over [t_k, t_k+1); the last row repeats the last
    np.testing.assert_array_equal(data["tau_steer"][:-1], plan.torques[:, 1])
    assert data["tau_steer"][-1] == plan.torques[-1, 1]
    np.testing.assert_array_equal(data["mu_required"], plan.mu_required)
    assert meta["torque_hold"] == "zero-order hold"
    assert meta["solve_time"] == plan.solve_time and meta["cost"] == plan.cost
    assert meta["ipopt_status"] == plan.status and meta["plan"] == "roll-in.json"
    assert "piecewise constant" in meta["inputs"]["tau_drive"]
    assert meta["units"]["phi"] == "rad" and meta["units"]["tau_drive"] == "N.m"
    assert meta["status"] == "completed" and meta["parameters"]["r"] == plan.parameters["r"]


def test_the_viewer_reads_the_csv(written):
    plan, paths = written
    run = load_run(paths["csv"])
    np.testing.assert_array_equal(run.t, plan.times)


def test_the_json_record(written):
    plan, paths = written
    rec = json.loads(paths["json"].read_text())
    assert rec["problem"]["name"] == "roll-in"
    assert rec["cost"] == plan.cost and rec["ipopt_status"] == "Solve_Succeeded"
    assert rec["iterations"] == plan.iterations > 0
    assert rec["solve_time"] == plan.solve_time > 0.0
    assert rec["solve_cpu_time"] == plan.solve_cpu_time > 0.0
    assert rec["max_violation"] == plan.max_violation
    assert rec["hessian"] == "exact"
    assert rec["transcription"]["intervals"] == 100
    assert rec["checks"] == {"note": "x"}
    assert paths["png"].stat().st_size > 10_000
