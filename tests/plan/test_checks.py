"""torus_fmu.plan.checks: the planned torques replayed through the Co-Simulation FMUs
reproduce the plan (the roll at the end within 1e-4 rad at N = 100, and the error is the
transcription's: it falls as h^4), the torques' work equals the change of energy, and a
wrong plan is caught."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from torus_fmu.plan import problem, solve
from torus_fmu.plan.checks import check_plan, energy_balance, replay, replay_errors


@pytest.mark.parametrize("version", [2, None], ids=["native", "pythonfmu"])
def test_the_replay_reproduces_the_plan(roll_in_plan, plan_fmu, version):
    """Through FMI 2.0 Co-Simulation (the native FMU and the pythonfmu one)."""
    r = replay_errors(roll_in_plan, plan_fmu(version))
    assert r["phi_end_error"] < 1e-4
    assert max(r["max_error"].values()) < 1e-4


def test_the_replay_error_is_the_transcriptions(symbolic, plan_fmu):
    """Halving the RK4 step (two steps per interval) cuts the replay's error ~16 times."""
    prob = problem("roll-in", symbolic.core)
    errs = []
    for steps in (1, 2):
        p = solve(prob, symbolic, intervals=40, steps=steps, hessian="exact")
        errs.append(np.max(np.abs(replay(p, plan_fmu(2)) - p.states)))
    assert 8.0 < errs[0] / errs[1] < 32.0, errs


def test_a_wrong_plan_is_caught_by_the_replay(roll_in_plan, plan_fmu):
    wrong = dataclasses.replace(roll_in_plan, torques=roll_in_plan.torques * 1.01)
    assert replay_errors(wrong, plan_fmu(2))["phi_end_error"] > 1e-3


def test_the_torques_work_is_the_change_of_energy(roll_in_plan):
    e = energy_balance(roll_in_plan)
    assert abs(e["energy_change"]) > 1.0  # the check is not 0 == 0
    assert e["difference"] == pytest.approx(0.0, abs=1e-6 * abs(e["energy_change"]))
    wrong = dataclasses.replace(roll_in_plan, torques=roll_in_plan.torques * 1.01)
    assert abs(energy_balance(wrong)["difference"]) > 1e-3 * abs(e["energy_change"])


def test_check_plan_records_every_check(roll_in_plan, plan_fmu):
    c = check_plan(roll_in_plan, [plan_fmu(2), plan_fmu(None)], symbolic=True)
    assert [r["fmu"] for r in c["replay"]] == [str(plan_fmu(2)), str(plan_fmu(None))]
    assert all(r["phi_end_error"] < 1e-4 for r in c["replay"])
    assert c["energy"]["relative_difference"] < 1e-6
    mu = c["mu_required"]
    assert mu["max"] == pytest.approx(float(np.max(roll_in_plan.mu_required)))
    assert mu["max"] <= mu["mu_road"] and len(mu["values"]) == 101
    # the same problem again, at the same transcription and Hessian
    assert c["symbolic"]["relative_difference"] < 1e-6
    assert c["symbolic"]["hessian"] == roll_in_plan.hessian


def test_a_replay_that_cannot_run_says_why(roll_in_plan, tmp_path):
    c = check_plan(roll_in_plan, [tmp_path / "none.fmu"], symbolic=False)
    assert "error" in c["replay"][0] and "symbolic" not in c
