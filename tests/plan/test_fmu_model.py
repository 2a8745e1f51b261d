"""torus_fmu.plan.fmu_model: the native Model Exchange FMUs (FMI 2.0 and 3.0) as the
planner's model through CasADi's DaeBuilder -- f(x, u), the contact force and their
Jacobians equal the symbolic model's; the roll-in through the FMU has the symbolic
model's optimal cost at the same transcription and Hessian (limited-memory: the FMU gives
first derivatives only); what cannot be planned through is refused in one line."""

from __future__ import annotations

import math

import numpy as np
import pytest
from by_name import assert_close_by_name

from torus_fmu.core.dynamics import STATE_NAMES
from torus_fmu.plan import FORCES, INPUTS, fmu_model, problem, solve


@pytest.mark.parametrize("version", [2, 3])
def test_the_fmu_is_the_symbolic_model(me_model, symbolic, rng, seed, version):
    import casadi as ca

    fmu = me_model(version)
    assert not fmu.second_derivatives and f"FMI {version}.0 Model Exchange" in fmu.source
    assert fmu.parameters == symbolic.parameters
    xs, us = ca.MX.sym("x", 8), ca.MX.sym("u", 2)

    def jac(m):
        out = ca.vertcat(m.ode(xs, us), m.forces(xs, us))
        return ca.Function("values_and_jacobian", [xs, us],
                           [out, ca.jacobian(out, ca.vertcat(xs, us))])

    jf, js = jac(fmu), jac(symbolic)
    rows = [f"der({n})" for n in STATE_NAMES] + list(FORCES)
    names = rows + [f"d {r} / d {c}" for c in (*STATE_NAMES, *INPUTS) for r in rows]
    got, want = [], []
    for _ in range(30):
        x = rng.uniform(-1.0, 1.0, 8)
        x[STATE_NAMES.index("theta_dot")] = rng.uniform(-15.0, -0.5)
        u = rng.uniform(-5.0, 5.0, 2)
        a, b = jf(x, u), js(x, u)
        got.append(np.concatenate([a[0].full().ravel(), a[1].full().ravel(order="F")]))
        want.append(np.concatenate([b[0].full().ravel(), b[1].full().ravel(order="F")]))
    assert_close_by_name(got, want, names, rtol=1e-9, atol=1e-9, seed=seed)


@pytest.mark.parametrize("version", [2, 3])
def test_the_roll_in_through_the_fmu_has_the_symbolic_cost(me_model, symbolic, version):
    """The same transcription (N = 40, one RK4 step per interval) and Hessian option
    (limited-memory on both sides): the same optimum."""
    fmu = me_model(version)
    prob = problem("roll-in", fmu.core)
    a = solve(prob, fmu, intervals=40)
    b = solve(prob, symbolic, intervals=40)
    assert a.success and b.success
    assert a.hessian == b.hessian == "limited-memory"
    assert a.cost == pytest.approx(b.cost, rel=1e-6)
    assert np.max(np.abs(a.torques - b.torques)) < 1e-5


def test_the_fmus_parameters_are_the_plans(plan_fmu):
    m = fmu_model(plan_fmu(2), {"mu_road": 0.5})
    assert m.parameters["mu_road"] == 0.5
    assert m.units["tau_steer"] == "N.m"


def test_a_co_simulation_only_fmu_is_refused(plan_fmu):
    with pytest.raises(ValueError, match="not a Model Exchange FMU"):
        fmu_model(plan_fmu(None))


def test_a_missing_fmu_is_refused(tmp_path):
    with pytest.raises(ValueError, match="does not exist"):
        fmu_model(tmp_path / "nothing.fmu")


def test_an_fmu_of_another_model_is_refused(built_fmus):
    from torus_fmu.native.make import compiler

    if compiler() is None:
        pytest.skip("no C compiler found (set CC or install gcc): native FMUs not built")
    other = built_fmus["SteeringController"].fmu.parent / "native" / "fmi2" / \
        "SteeringController.fmu"
    with pytest.raises(ValueError, match="a plan needs the rolling torus"):
        fmu_model(other)


def test_the_docs_own_problem_runs_as_written(docs_block, plan_fmu, me_model, tmp_path,
                                              monkeypatch, capsys):
    """docs/plan.md's block of a user's own problem, verbatim, from a folder holding
    dist/native/fmi2/RollingTorus.fmu."""
    import shutil

    me_model(2)  # skips while the FMU refuses the states CasADi sets
    target = tmp_path / "dist" / "native" / "fmi2"
    target.mkdir(parents=True)
    shutil.copy(plan_fmu(2), target / "RollingTorus.fmu")
    monkeypatch.chdir(tmp_path)
    exec(compile(docs_block("plan.md", "plan-own-problem"), "docs/plan.md", "exec"), {})
    status, cost, phi_end = capsys.readouterr().out.split()
    assert status == "Solve_Succeeded" and float(cost) > 0.0
    assert float(phi_end) == pytest.approx(math.radians(10.0), abs=1e-9)
