"""Tracking planned manoeuvres through the FMUs (issue 34, item 3): RollingTorus +
ManoeuvreController through the master at 5 ms steps, with the plant started 1 deg off
the plan's roll, against the plan; the same plan open loop for comparison."""

from __future__ import annotations

import importlib.util
import json

import pytest
from fmpy.util import read_csv

from torus_fmu.apps.cli.arguments import install_line
from torus_fmu.core.tracking_law import STATES
from torus_fmu.cosim.tracking_runs import TRACK_STEP, measure, run_tracking

if importlib.util.find_spec("casadi") is None:  # pragma: no cover
    pytest.skip(f"CasADi is not installed (the 'plan' extra): {install_line('plan')}",
                allow_module_level=True)

#: issue 34: the roll within this of the plan from 1.0 s on (deg)
ROLL_TOL_DEG = 0.2
#: the lane change ends within this of the planned lateral position (m)
LATERAL_TOL = 0.05
DISTURBANCE_DEG = 1.0


@pytest.fixture(scope="module")
def track(built_fmus, tmp_path_factory):
    """``track(name, **options)``: the built-in problem solved (symbolic model, N = 100),
    its tracking law designed, the ManoeuvreController built, both runs to 6 s;
    ``track.files(name)``: its plan file and controller FMU."""
    from torus_fmu.analysis.tracking_design import design_tracking
    from torus_fmu.fmu.build import build_manoeuvre_controller
    from torus_fmu.plan import problem, solve, symbolic_model

    model = symbolic_model()
    fmu_dir = built_fmus["RollingTorus"].fmu.parent
    cache = {}

    def get(name: str, disturbance: float = DISTURBANCE_DEG, params=None):
        key = (name, disturbance, tuple(sorted((params or {}).items())))
        if key not in cache:
            if name not in cache:
                prob = problem(name, model.core)
                plan = solve(prob, model, intervals=100)
                assert plan.success, plan.status
                d = tmp_path_factory.mktemp(name)
                path = d / "tracking_plan.json"
                path.write_text(json.dumps(design_tracking(
                    plan.times, plan.states, plan.torques, plan.parameters,
                    fixed=list(prob.final), tau_max=prob.tau_max, name=name)))
                cache[name] = (path, build_manoeuvre_controller(path, d).fmu)
            path, ctrl = cache[name]
            cache[key] = run_tracking(path, ctrl, fmu_dir, stop_time=6.0,
                                      disturbance=disturbance, params=params)
        return cache[key]

    get.fmu_dir = fmu_dir
    get.files = lambda name: (get(name), cache[name])[1]  # (plan file, controller FMU)
    return get


def test_roll_in_tracks_the_plan_and_holds_the_turn(track):
    res = track("roll-in")
    assert res.closed_run.ok, res.closed_run.message
    m = measure(res.closed, res.plan)
    print("roll-in closed loop:", m)
    start = res.closed["phi"][0] - res.closed["phi_plan"][0]
    assert start == pytest.approx(DISTURBANCE_DEG * 3.141592653589793 / 180.0, rel=1e-12)
    assert m["roll_error_from_deg"] <= ROLL_TOL_DEG
    assert m["end_time"] == pytest.approx(6.0)
    assert m["roll_error_after_plan_deg"] <= ROLL_TOL_DEG  # the turn held to 6 s
    # the step size is the master's 5 ms
    assert res.closed["time"][1] - res.closed["time"][0] == pytest.approx(TRACK_STEP)


def test_roll_in_open_loop_leaves_the_turn(track):
    res = track("roll-in")
    m = measure(res.open, res.plan)
    print("roll-in open loop:", m, res.open_run.message)
    # the plan's torques alone: the unstable motion takes the 1 deg and leaves the plan
    assert m["roll_error_from_deg"] > 10 * ROLL_TOL_DEG
    assert not res.open_run.ok or m["roll_error_after_plan_deg"] > 10 * ROLL_TOL_DEG


def test_turn_reversal_tracks_the_roll(track):
    res = track("turn-reversal")
    assert res.closed_run.ok, res.closed_run.message
    m = measure(res.closed, res.plan)
    print("turn-reversal closed loop:", m)
    assert m["roll_error_from_deg"] <= ROLL_TOL_DEG
    assert measure(res.open, res.plan)["roll_error_from_deg"] > 10 * ROLL_TOL_DEG


def test_lane_change_tracks_the_roll_and_ends_in_its_lane(track):
    res = track("lane-change")
    assert res.closed_run.ok, res.closed_run.message
    m = measure(res.closed, res.plan)
    print("lane-change closed loop:", m)
    assert m["roll_error_from_deg"] <= ROLL_TOL_DEG
    assert abs(m["lateral_error_at_plan_end_m"]) <= LATERAL_TOL
    assert abs(measure(res.open, res.plan)["lateral_error_at_plan_end_m"]) > LATERAL_TOL


def test_the_result_files_carry_the_plan_beside_the_states(track, tmp_path):
    res = track("roll-in")
    closed, opened = res.write(tmp_path, "roll-in")
    for path in (closed, opened):
        data = read_csv(str(path))
        for s in STATES:
            assert f"{s}_plan" in data.dtype.names and s in data.dtype.names
        meta = json.loads(path.with_name(path.stem + ".meta.json").read_text())
        assert meta["units"]["phi_plan"] == "rad"
    data = read_csv(str(closed))
    assert data["phi_plan"][0] == res.plan.states[0][0]
    assert data["phi"][0] == pytest.approx(res.plan.states[0][0] + 1.0 * 3.141592653589793
                                           / 180.0)


@pytest.mark.parametrize("engine", ["master", "master-gs", "fmpy.ssp", "libcosim"])
def test_the_closed_loop_ssp_runs_unchanged_in_every_engine(track, built_fmus, tmp_path,
                                                             engine):
    """The SSP of the roll-in's closed loop: the roll within 0.2 deg from 1.0 s on in each
    engine (Jacobi engines read the measurements a step late: larger, still inside)."""
    import numpy as np

    from torus_fmu.cosim.engines import ENGINES
    from torus_fmu.cosim.tracking_runs import write_tracking_ssp

    if engine == "libcosim":
        pytest.importorskip("libcosimpy", reason="libcosimpy is not installed: "
                            "pip install libcosimpy")
    plan_file, ctrl = track.files("roll-in")
    ssp = write_tracking_ssp(tmp_path / "track.ssp", plan_file, ctrl,
                             built_fmus["RollingTorus"].fmu.parent, stop_time=3.0,
                             disturbance=DISTURBANCE_DEG)
    run = ENGINES[engine]
    res = (run(ssp, record=["torus.phi", "controller.phi_plan"]) if engine == "libcosim"
           else run(ssp, None, None))
    assert res.ok, res.message
    t = res.time
    assert t[-1] == pytest.approx(3.0)
    err = np.degrees(np.abs(res["torus.phi"] - res["controller.phi_plan"]))
    print(engine, "roll error from 1 s (deg):", float(np.max(err[t >= 1.0 - 1e-9])))
    assert np.max(err[t >= 1.0 - 1e-9]) <= ROLL_TOL_DEG


def test_a_plant_study_varies_each_parameter_over_its_strata(track):
    """Four plants of a Latin hypercube (m, Ix, Iy, r, rho x 0.9..1.1), no disturbance:
    one factor per quarter of the range in each parameter; the roll-in tracked on each."""
    import numpy as np

    from torus_fmu.cosim.tracking_runs import PLANT_PARAMETERS, plant_study

    plan_file, ctrl = track.files("roll-in")
    fmu_dir = track.fmu_dir
    study = plant_study(plan_file, ctrl, fmu_dir, 4, seed=3, stop_time=3.0)
    rows = study["rows"]
    assert study["plants"] == len(rows) == 4
    for p in PLANT_PARAMETERS:
        f = np.array([r[f"{p}_factor"] for r in rows])
        assert sorted(np.floor((f - 0.9) / 0.05).astype(int)) == [0, 1, 2, 3], (p, f)
    print({k: v for k, v in study.items() if k != "rows"})
    assert all(r["status"] == "ok" and r["end_time"] == pytest.approx(3.0) for r in rows)
    assert study["tracked"] == sum(r["tracked"] for r in rows)
    assert study["worst"]["roll_error_max_deg"] == max(r["roll_error_max_deg"] for r in rows)
    again = plant_study(plan_file, ctrl, fmu_dir, 4, seed=3, stop_time=3.0)["rows"]
    assert again == rows  # the seed decides the plants, the runs are deterministic
