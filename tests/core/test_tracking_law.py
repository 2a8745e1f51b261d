"""The tracking law of the ManoeuvreController (core/tracking_law.py): the plan resource
checked as untrusted input, its interpolation, the law over the plan and the handover."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from torus_fmu.core.control_law import GainSchedule, SteeringLaw, packaged_schedule
from torus_fmu.core.defaults import PAPER_WHEEL, TAU_DRIVE_MAX, TAU_STEER_MAX, TRACKING_BLEND
from torus_fmu.core.tracking_law import (
    MAX_PLAN_BYTES,
    PLAN_FORMAT,
    STATES,
    PlanError,
    TrackingLaw,
    TrackingPlan,
    parse_plan,
)

TRACKED = ["phi", "phi_dot", "theta_dot", "psi_dot", "psi", "y"]


def plan_data(rng, n: int = 11, horizon: float = 1.0) -> dict:
    """A plan of random numbers with the right shapes (straight upright rolling at 3 m/s
    at the end, so the packaged schedule holds it)."""
    times = np.linspace(0.0, horizon, n)
    return {"format": PLAN_FORMAT, "name": "random",
            "times": times.tolist(),
            "states": rng.normal(size=(n, len(STATES))).tolist(),
            "torques": rng.normal(size=(n - 1, 2)).tolist(),
            "tracked": list(TRACKED),
            "gains": rng.normal(size=(n, 2, len(TRACKED))).tolist(),
            "final": {"phi": 0.0, "speed": 3.0},
            "wheel": dict(PAPER_WHEEL), "tau_max": [20.0, 20.0]}


def test_interpolation_is_linear_in_the_states_and_holds_the_torques(rng):
    data = plan_data(rng)
    plan = TrackingPlan(data)
    x = np.array(data["states"])
    for t in rng.uniform(0.0, 1.0, 20):
        k = min(int(t / 0.1), 9)
        w = (t - 0.1 * k) / 0.1
        np.testing.assert_allclose(plan.state_at(t), (1 - w) * x[k] + w * x[k + 1],
                                   rtol=1e-9, atol=1e-12)
        assert plan.torque_at(t) == tuple(data["torques"][k])
    # communication points computed as k h land a rounding error off the grid points
    assert plan.torque_at(3 * 0.1) == tuple(data["torques"][3])  # 0.30000000000000004
    assert plan.torque_at(0.7 - 1e-15) == tuple(data["torques"][7])
    assert plan.state_at(2.0) == data["states"][-1]  # after the end: the final state


def test_the_law_is_the_planned_torque_minus_the_gain_times_the_deviation(rng):
    data = plan_data(rng)
    plan = TrackingPlan(data)
    law = TrackingLaw(plan, 1e9, 1e9, None)
    cols = [STATES.index(s) for s in TRACKED]
    for t in (0.0, 0.25, 0.5, 0.95):
        y = rng.normal(size=len(STATES))
        k = min(int(round(t / 0.1, 9)), 9)
        w = (t - 0.1 * k) / 0.1
        K = (1 - w) * np.array(data["gains"][k]) + w * np.array(data["gains"][k + 1])
        e = (y - np.array(plan.state_at(t)))[cols]
        expected = np.array(data["torques"][k]) - K @ e
        np.testing.assert_allclose(law.output(t, list(y), 3.0), expected, rtol=1e-9, atol=1e-9)


def test_torques_saturate_at_the_limits(rng):
    plan = TrackingPlan(plan_data(rng))
    law = TrackingLaw(plan, 0.5, 0.25, None)
    y = (10.0 * rng.normal(size=len(STATES))).tolist()
    dr, st = law.output(0.3, y, 3.0)
    assert abs(dr) <= 0.5 and abs(st) <= 0.25


def _steady_law() -> SteeringLaw:
    return SteeringLaw(GainSchedule(packaged_schedule()), TAU_STEER_MAX, TAU_DRIVE_MAX)


def test_the_handover_is_bumpless_and_its_difference_decays(rng):
    data = plan_data(rng)
    # the plan ends in straight rolling at 3 m/s (theta_dot = -10 rad/s for the paper's wheel)
    data["states"][-1] = [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, -10.0, 0.0]
    data["gains"] = (0.1 * np.array(data["gains"])).tolist()
    plan = TrackingPlan(data)
    law = TrackingLaw(plan, TAU_DRIVE_MAX, TAU_STEER_MAX, _steady_law())
    y = [0.01, 0.0, 0.0, 0.0, 0.0, 0.02, -10.05, 0.01]
    v = 3.015  # the forward speed of theta_dot = -10.05 rad/s upright
    before = law.output(1.0 - 1e-7, y, v)  # the tracking law an instant before the end
    assert law.on_plan(1.0 - 1e-7) and not law.handed_over
    at = law.output(1.0, y, v)
    assert law.handed_over and law.handover_time == 1.0
    assert at == pytest.approx(before, abs=1e-5)  # no bump (the gains move by 1e-6 of a step)
    # the difference to the steady-turn law decays with the blend time constant
    fresh = _steady_law()
    fresh.reset(plan.final_phi, plan.final_speed)
    st, dr = fresh.output(y[0], y[5], y[7], v)
    later = law.output(1.0 + 3 * TRACKING_BLEND, y, v)
    for a, b, c in zip(at, (dr, st), later):
        assert abs(c - b) == pytest.approx(abs(a - b) * math.exp(-3.0), rel=1e-9, abs=1e-12)
    state = law.get_state()
    law2 = TrackingLaw(plan, TAU_DRIVE_MAX, TAU_STEER_MAX, _steady_law())
    law2.set_state(json.loads(json.dumps(state)))
    assert law2.output(1.0 + 3 * TRACKING_BLEND, y, v) == later


def _broken(rng, change) -> str:
    data = plan_data(rng)
    change(data)
    return json.dumps(data)


BROKEN = {
    "format": (lambda d: d.update(format="torus_fmu.tracking_plan/0"), "format"),
    "non-finite state": (lambda d: d["states"][3].__setitem__(2, float("nan")), "states[3]"),
    "a Boolean as a number": (lambda d: d["torques"][0].__setitem__(0, True), "torques[0]"),
    "times not increasing": (lambda d: d["times"].__setitem__(4, d["times"][3]), "increase"),
    "times not from 0": (lambda d: d.update(times=[t + 1 for t in d["times"]]), "start at 0"),
    "a row short": (lambda d: d["states"].pop(), "states"),
    "a gain too narrow": (lambda d: d["gains"][5][1].pop(), "gains[5][1]"),
    "reduced states missing": (lambda d: d.update(tracked=["phi", "y"]), "tracked"),
    "position without heading": (lambda d: d.update(
        tracked=["phi", "phi_dot", "theta_dot", "psi_dot", "y"]), "heading psi"),
    "unknown state": (lambda d: d.update(
        tracked=["phi", "phi_dot", "theta_dot", "psi_dot", "theta"]), "tracked"),
    "no final turn": (lambda d: d.pop("final"), "final"),
    "negative torque limit": (lambda d: d.update(tau_max=[20.0, -1.0]), "tau_max"),
}


@pytest.mark.parametrize("case", sorted(BROKEN))
def test_a_malformed_plan_is_refused_with_what_is_wrong(rng, case):
    change, words = BROKEN[case]
    with pytest.raises(PlanError, match=words.replace("[", r"\[").replace("]", r"\]")):
        parse_plan(_broken(rng, change))


def test_not_json_and_too_large_are_refused():
    with pytest.raises(PlanError, match="not valid JSON"):
        parse_plan("{\"format\": ")
    with pytest.raises(PlanError, match="more than"):
        parse_plan(" " * (MAX_PLAN_BYTES + 1))
    with pytest.raises(PlanError, match="JSON object"):
        parse_plan("[1, 2]")
