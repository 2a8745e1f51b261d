"""torus_fmu.plan.solve on the symbolic model: the plan meets its boundary conditions,
bounds and path constraints, each switch changes the answer, the Hessian options agree,
minimum time and a user's own cost work, the cost converges as the grid is refined."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from torus_fmu.core.dynamics import STATE_NAMES
from torus_fmu.plan import Problem, problem, solve, symbolic_model
from torus_fmu.plan.checks import convergence


def test_the_roll_in_meets_its_ends_and_bounds(roll_in_plan):
    p = roll_in_plan
    prob = p.problem
    for name, value in {**prob.final}.items():
        assert p.state(name)[-1] == pytest.approx(value, abs=1e-9), name
    np.testing.assert_allclose(p.states[0], [prob.initial[n] for n in STATE_NAMES], atol=1e-12)
    assert np.all(np.abs(p.torques) <= 20.0 + 1e-9)
    assert p.max_violation < 1e-8
    # the cost is the held torques' integral
    assert p.cost == pytest.approx(p.horizon / p.intervals * np.sum(p.torques ** 2), rel=1e-12)
    assert p.times[-1] == 2.0 and len(p.times) == 101 and p.torques.shape == (100, 2)


def test_no_slip_binds_when_the_road_is_slippery(symbolic):
    """mu_road below what the free lane change needs (it starts and ends upright, needing
    next to nothing there): the constrained plan stays under it, the free one does not."""
    N = 30
    free = solve(problem("lane-change", symbolic.core, no_slip=False), symbolic, intervals=N,
                 hessian="exact")
    need = float(np.max(free.mu_required))
    model = symbolic_model({"mu_road": 0.8 * need})
    held = solve(problem("lane-change", model.core), model, intervals=N, hessian="exact")
    assert held.success, held.status
    # IPOPT relaxes every bound by 1e-8 (its bound_relax_factor): mu^2 by 1e-8 here
    assert np.max(held.mu_required) <= 0.8 * need * (1 + 1e-5)
    assert held.max_violation <= 1e-7
    assert held.cost > free.cost
    assert free.success and need > 0.0


def test_the_roll_limit_binds(symbolic):
    """phi_max below the free lane change's largest lean: the plan stays within it."""
    free = solve(problem("lane-change", symbolic.core, roll_limit=False), symbolic,
                 intervals=30, hessian="exact")
    lean = float(np.max(np.abs(free.state("phi"))))
    model = symbolic_model({"phi_max": 0.8 * lean})
    p = solve(problem("lane-change", model.core), model, intervals=30, hessian="exact")
    assert p.success, p.status
    assert np.max(np.abs(p.state("phi"))) <= 0.8 * lean
    assert p.cost > free.cost


def test_both_hessian_options_reach_the_same_cost(symbolic):
    prob = problem("turn-reversal", symbolic.core)
    a = solve(prob, symbolic, intervals=30, hessian="exact")
    b = solve(prob, symbolic, intervals=30, hessian="limited-memory")
    assert a.success and b.success
    assert b.cost == pytest.approx(a.cost, rel=1e-8)
    assert a.iterations < b.iterations  # Newton against L-BFGS


def test_a_model_without_second_derivatives_refuses_the_exact_hessian(symbolic):
    fmu_like = dataclasses.replace(symbolic, second_derivatives=False, name="an FMU")
    with pytest.raises(ValueError, match="first derivatives only.*limited-memory"):
        solve(problem("roll-in", symbolic.core), fmu_like, intervals=10, hessian="exact")


def test_minimum_time_is_bang_bang_within_its_bounds(symbolic):
    prob = problem("min-time-roll-in", symbolic.core)
    p = solve(prob, symbolic, intervals=40, hessian="exact")
    assert p.success, p.status
    lo, hi = prob.free_time
    assert lo < p.horizon < hi and p.cost == pytest.approx(p.horizon, rel=1e-12)
    assert np.all(np.abs(p.torques) <= 5.0 + 1e-8)
    # least time: some torque is on its bound most of the time
    assert np.mean(np.abs(p.torques).max(axis=1) > 5.0 - 1e-3) > 0.5
    # and faster than the 2 s roll-in whose torques stay within 5 N m
    slow = solve(problem("roll-in", symbolic.core), symbolic, intervals=40, hessian="exact")
    assert np.abs(slow.torques).max() < 5.0 and p.horizon < slow.horizon


def test_a_users_problem_with_its_own_cost(symbolic):
    """Steer only: a cost on tau_steer alone with the drive torque fixed at 0 by its
    bound's tiny width -- the cost the solver reports is the integral of tau_steer^2."""
    thd = -2.0
    prob = Problem("lean", "lean to 0.1 rad in 1.5 s", {"theta_dot": thd},
                   {"phi": 0.1, "phi_dot": 0.0}, 1.5, cost=lambda x, u: u[1] ** 2,
                   tau_max=(1e-6, 20.0))
    p = solve(prob, symbolic, intervals=30, hessian="exact")
    assert p.success, p.status
    assert p.state("phi")[-1] == pytest.approx(0.1, abs=1e-9)
    h = p.horizon / p.intervals
    assert p.cost == pytest.approx(h * np.sum(p.torques[:, 1] ** 2), rel=1e-10)


def test_the_cost_converges_as_the_grid_is_refined(symbolic):
    rows = convergence(problem("roll-in", symbolic.core), symbolic, (25, 50, 100),
                       hessian="exact")
    assert all(r["status"] == "Solve_Succeeded" for r in rows)
    d1, d2 = abs(rows[1]["change"]), abs(rows[2]["change"])
    assert d2 < 0.5 * d1  # at least first order: the held torques' O(h^2) shows as ~1/4


def test_bad_options_are_refused(symbolic):
    prob = problem("roll-in", symbolic.core)
    with pytest.raises(ValueError, match="intervals = 1"):
        solve(prob, symbolic, intervals=1)
    with pytest.raises(ValueError, match="hessian 'newton'"):
        solve(prob, symbolic, intervals=10, hessian="newton")
