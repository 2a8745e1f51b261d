"""torus_fmu.plan.atlas: the roll-in's cost into the green turns of Fig. 3's grid -- the
cases, one case through the native FMU, the warm start from a solved neighbour, the
picture with the unconverged turns marked, and the sweep run serially."""

from __future__ import annotations

import math

import pytest

from torus_fmu.plan import atlas
from torus_fmu.plan.atlas import atlas_cases, plot_atlas, roll_in_effort, summary_atlas


class _Env:
    """The sweep's per-process environment, as a scenario sees it: the FMU by name."""

    def __init__(self, fmu):
        self._fmu = fmu

    def fmu(self, name):
        assert name == "RollingTorus"
        return self._fmu


def test_the_cases_are_the_green_turns_of_the_fig3_grid():
    from torus_fmu.cosim.sweep.studies import fig3_cases

    cases = atlas_cases("full")
    grid = [c for c in fig3_cases(range(2, 41, 2), __import__("numpy").linspace(0, 350, 40))
            if c["branch"] == "green"]
    assert len(cases) == len(grid) > 400
    assert {c["phi_deg"] for c in cases} == {float(p) for p in range(2, 41, 2)}
    assert all(set(c) == {"phi_deg", "speed_deg_s"} for c in cases)


def test_a_case_is_the_roll_in_and_a_neighbour_warm_starts_the_next(plan_fmu, me_model):
    me_model(2)  # skips while the FMU refuses the states CasADi sets
    atlas._SOLVED.clear()
    env = _Env(plan_fmu(2))
    a = roll_in_effort({"phi_deg": 18.0, "speed_deg_s": 135.0}, env, intervals=20)
    b = roll_in_effort({"phi_deg": 18.0, "speed_deg_s": 140.0}, env, intervals=20)
    far = roll_in_effort({"phi_deg": 30.0, "speed_deg_s": 250.0}, env, intervals=20)
    assert a["converged"] and b["converged"] and far["converged"]
    assert not a["warm_started"] and b["warm_started"] and not far["warm_started"]
    # the flagship turn's cost is the roll-in problem's at the same N
    from torus_fmu.plan import problem, solve

    model = me_model(2)
    direct = solve(problem("roll-in", model.core), model, intervals=20)
    assert a["cost"] == pytest.approx(direct.cost, rel=1e-8)
    assert b["cost"] < a["cost"]  # faster: the same lean is cheaper (gyroscopic help)


def test_the_picture_marks_what_did_not_converge(tmp_path):
    pd = pytest.importorskip("pandas")
    table = pd.DataFrame([
        {"phi_deg": 18.0, "speed_deg_s": 135.0, "status": "ok", "converged": True,
         "cost": 1.65, "warm_started": False, "ipopt_status": "Solve_Succeeded"},
        {"phi_deg": 20.0, "speed_deg_s": 135.0, "status": "ok", "converged": True,
         "cost": 2.1, "warm_started": True, "ipopt_status": "Solved_To_Acceptable_Level"},
        {"phi_deg": 2.0, "speed_deg_s": 0.0, "status": "ok", "converged": False,
         "cost": math.nan, "warm_started": False, "ipopt_status": "Infeasible_Problem_Detected"},
        {"phi_deg": 4.0, "speed_deg_s": 0.0, "status": "error", "converged": None,
         "cost": math.nan, "warm_started": None, "ipopt_status": None},
    ])
    [png] = plot_atlas(table, tmp_path, "atlas")
    assert png.stat().st_size > 10_000
    text = summary_atlas(table)
    assert text.startswith("4 green turns: 2 roll-ins solved, 1 not converged, 1 failed")
    assert "1 warm-started" in text and "1 only to IPOPT's acceptable level" in text


@pytest.mark.slow
def test_the_sweep_runs_serially(plan_fmu, me_model, tmp_path):
    pytest.importorskip("pyarrow")
    from torus_fmu.cosim.sweep.runner import run_sweep

    me_model(2)
    dist = plan_fmu(2).parent.parent.parent
    run = run_sweep(atlas.atlas_sweep("tiny", intervals=20), tmp_path, serial=True,
                    native=True, fmu_dir=dist, progress=False, report=lambda s: None)
    assert run.complete and run.n_failed == 0
    assert run.table["converged"].all() and run.table["warm_started"].sum() >= 1
    assert run.pictures[0].is_file()
