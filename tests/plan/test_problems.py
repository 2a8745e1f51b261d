"""torus_fmu.plan.problems: the built-in manoeuvres state what the issue asks, and a bad
statement is refused with what is wrong."""

from __future__ import annotations

import math

import pytest

from torus_fmu.core.dynamics import STATE_NAMES, paper_wheel
from torus_fmu.plan import PROBLEMS, Problem, problem, steady_turn
from torus_fmu.plan.problems import PHI_TURN, THETA_DOT_TURN


@pytest.fixture(scope="module")
def core():
    return paper_wheel()


def _steady(core, turn) -> float:
    """der(phi_dot) of (6) at the turn with zero torques (0 for a steady turn)."""
    x4 = [turn["phi"], turn["phi_dot"], turn["theta_dot"], turn["psi_dot"]]
    return core.rhs4(x4, 0.0, 0.0)[1]


def test_every_problem_builds_and_is_well_stated(core):
    assert list(PROBLEMS) == ["roll-in", "turn-reversal", "lane-change", "min-time-roll-in"]
    for name in PROBLEMS:
        p = problem(name, core)
        assert p.name == name and p.problems() == []
        assert set(p.initial) == set(STATE_NAMES)
        assert p.no_slip and p.contact and p.roll_limit  # on by default


def test_roll_in_goes_from_upright_rolling_into_the_green_turn(core):
    p = problem("roll-in", core)
    assert p.time == 2.0 and p.tau_max == (20.0, 20.0) and p.cost == "effort"
    assert p.initial == {n: 0.0 for n in STATE_NAMES} | {"theta_dot": THETA_DOT_TURN}
    assert p.final["phi"] == PHI_TURN and p.final["theta_dot"] == THETA_DOT_TURN
    assert abs(_steady(core, p.final)) < 1e-9
    assert p.final["psi_dot"] > 0.0  # leaned right, turning right
    assert set(p.final) == {"phi", "phi_dot", "theta_dot", "psi_dot"}  # the pose is free


def test_a_speed_in_m_per_s_gives_a_turn_at_that_speed(core):
    p = problem("roll-in", core, phi=math.radians(10.0), speed=2.0)
    f = p.final
    assert core.speed(f["phi"], f["theta_dot"], f["psi_dot"]) == pytest.approx(2.0, rel=1e-9)
    assert abs(_steady(core, f)) < 1e-9


def test_turn_reversal_ends_in_the_mirrored_turn(core):
    p = problem("turn-reversal", core)
    assert p.time == 3.0
    for n in ("phi", "psi_dot"):
        assert p.final[n] == -p.initial[n] != 0.0
    assert p.final["theta_dot"] == p.initial["theta_dot"]
    assert abs(_steady(core, p.final)) < 1e-9


def test_lane_change_fixes_the_pose_at_the_end(core):
    p = problem("lane-change", core, offset=1.5)
    assert p.time == 4.0 and p.final["y"] == 1.5 and p.final["psi"] == 0.0
    v = core.speed(0.0, p.initial["theta_dot"], 0.0)
    assert v == pytest.approx(3.0, rel=1e-12)
    assert p.final["theta_dot"] == p.initial["theta_dot"]
    p2 = problem("lane-change", core, theta_dot=p.initial["theta_dot"])
    assert p2.initial == p.initial


def test_min_time_roll_in_frees_the_horizon_and_bounds_the_torques(core):
    p = problem("min-time-roll-in", core)
    assert p.cost == "time" and p.free_time is not None and p.tau_max == (5.0, 5.0)
    assert p.final == problem("roll-in", core).final


@pytest.mark.parametrize("changes, message", [
    ({"initial": {"phi": 0.0, "speed": 1.0}}, "unknown states"),
    ({"time": -1.0}, "must be > 0"),
    ({"tau_max": (0.0, 1.0)}, "torque bounds"),
    ({"cost": "time"}, "needs free_time"),
    ({"cost": "fuel"}, "'effort', 'time' or a function"),
    ({"final": {"phi": math.inf}}, "finite"),
])
def test_a_bad_statement_says_what_is_wrong(core, changes, message):
    p = problem("roll-in", core).with_options(**changes)
    assert any(message in line for line in p.problems()), p.problems()


def test_an_unknown_problem_lists_the_problems(core):
    with pytest.raises(ValueError, match="roll-in, turn-reversal, lane-change"):
        problem("loop", core)


def test_steady_turn_needs_one_speed(core):
    with pytest.raises(ValueError, match="theta_dot or its speed"):
        steady_turn(core, 0.1)


def test_a_users_problem_records_its_statement():
    p = Problem("mine", "a user's problem", {"theta_dot": -2.0}, {"phi": 0.1}, 1.5,
                cost=lambda x, u: u[1] ** 2)
    d = p.describe()
    assert d["cost"] == "<lambda>" and d["final"] == {"phi": 0.1}
    assert d["path_constraints"] == {"no_slip": True, "contact": True, "roll_limit": True}
