"""The pythonfmu FMUs under hostile input (issue 23; the native FMUs': tests/native/
test_hostile.py): the work budget counts every right-hand side; a mutated, truncated or
oversized JSON state is refused with fmi2Error in the log and the instance is unchanged
(the next step is bit for bit the one it would have taken); a step to an infinite time is
refused."""

from __future__ import annotations

import copy
import json
import math

import pytest

from torus_fmu.fmu.base import MAX_STATE_BYTES
from torus_fmu.fmu.rolling_torus import STATE_OUTPUTS, RollingTorus


def _started(cls=RollingTorus, start_time: float = 0.0, **values):
    """An initialized slave (called directly, no wrapper) and the list of its messages."""
    msgs: list[str] = []
    s = cls(instance_name="hostile", resources=None)
    s.log = lambda msg, *a, **k: msgs.append(msg)
    for k, v in values.items():
        setattr(s, k, v)
    s.setup_experiment(start_time)
    s.enter_initialization_mode()
    s.exit_initialization_mode()
    return s, msgs


def _running():
    s, msgs = _started(phi_start=0.05)
    assert s.do_step(0.0, 0.1)
    return s, msgs


def _set(d: dict, path: tuple, value):
    for k in path[:-1]:
        d = d[k]
    d[path[-1]] = value


MUTATIONS = [
    (("model", "stepper", "solver", "h_max"), math.nan),   # the native FMU's endless loop
    (("model", "stepper", "solver", "h"), -1.0),
    (("model", "stepper", "solver", "rtol"), 0.5),         # not the parameters' tolerance
    (("model", "stepper", "solver", "y"), [0.0] * 3),
    (("model", "stepper", "solver", "K"), [[math.inf] * 8] * 7),
    (("model", "stepper", "solver", "n_evals"), -5),
    (("model", "stepper", "t_comm"), "0.1"),
    (("model", "stepper", "y_comm"), [math.nan] * 8),
    (("model", "stepper", "event_pending"), [99, 0.1, [0.0] * 8]),
    (("model", "stepper", "lookahead"), 2),
    (("model", "slipping"), "yes"),
    (("vars", "mu_road"), math.nan),                       # the 4.2 s step of the issue
    (("vars", "tau_drive"), math.inf),
    (("vars", "r"), -1.0),
    (("phase",), 0),                                       # the instance that refused all
    (("time",), math.nan),
    (("stop_time",), "never"),
    (("outputs_dirty",), "no"),
    (("refused",), []),
]


@pytest.mark.parametrize("path, value", MUTATIONS, ids=[".".join(p) for p, _ in MUTATIONS])
def test_a_mutated_state_is_refused_and_the_instance_unchanged(path, value):
    s, msgs = _running()
    control, _ = _running()
    state = copy.deepcopy(s._get_fmu_state())
    _set(state, path, value)
    blob = s._fmu_state_to_bytes(state)
    n = len(msgs)
    s._set_fmu_state(s._fmu_state_from_bytes(blob))
    assert any("fmi2SetFMUstate" in m for m in msgs[n:]), msgs[n:]
    assert s.do_step(0.1, 0.1) and control.do_step(0.1, 0.1)
    assert [getattr(s, v) for v in STATE_OUTPUTS] == [getattr(control, v) for v in STATE_OUTPUTS]


@pytest.mark.parametrize("cut", [1, 10, 100, 1000])
def test_a_truncated_state_is_refused(cut):
    s, msgs = _running()
    blob = s._fmu_state_to_bytes(s._get_fmu_state())
    n = len(msgs)
    s._set_fmu_state(s._fmu_state_from_bytes(blob[:-cut]))
    assert any("unreadable" in m for m in msgs[n:])
    assert s.do_step(0.1, 0.1)


def test_an_oversized_state_is_refused_unread():
    s, msgs = _running()
    state = s._get_fmu_state()
    state["padding"] = "x" * MAX_STATE_BYTES
    blob = json.dumps(state).encode()
    assert s._fmu_state_from_bytes(blob) == {}
    assert s._fmu_state_from_bytes(s._fmu_state_to_bytes(s._get_fmu_state()))  # a real one


def test_an_unchanged_state_restores():
    s, _ = _running()
    blob = s._fmu_state_to_bytes(s._get_fmu_state())
    assert s.do_step(0.1, 0.1)
    after = [getattr(s, v) for v in STATE_OUTPUTS]
    s._set_fmu_state(s._fmu_state_from_bytes(blob))
    assert s.do_step(0.1, 0.1)
    assert [getattr(s, v) for v in STATE_OUTPUTS] == after


def test_a_step_to_an_infinite_time_is_refused():
    """As the native FMUs: DoStep(1e308, 1e308) would make the time infinite."""
    from torus_fmu.fmu.steering_controller import SteeringController

    s, msgs = _started(SteeringController, 1e308)
    assert not s.do_step(1e308, 1e308)
    assert "is not finite; step refused, state kept" in msgs[-1]
    assert s.time == 1e308


@pytest.mark.parametrize("model", ["RollingTorus", "SteeringController"])
def test_a_step_that_cannot_advance_time_is_refused(model):
    """Issue 32: DoStep(1e308, 0.1) answered OK though t + h == t in floating point (time
    stood still). Refused with its reason, fmi2Discard (pythonfmu 0.7.0's wrapper maps a
    False do_step to fmi2Discard and an exception to fmi2Fatal; it has no fmi2Error), the
    time kept, as the native FMUs (which answer fmi2Error)."""
    from torus_fmu.fmu.steering_controller import SteeringController

    s, msgs = _started(RollingTorus if model == "RollingTorus" else SteeringController,
                       1e308)
    assert not s.do_step(1e308, 0.1)
    assert "step size 0.1 does not advance the time (t + h = 1e+308 s" in msgs[-1]
    assert s.time == 1e308


def test_a_hostile_measurement_leaves_the_law_finite_and_restorable():
    """As the native FMU (issue 32): the finite measurement speed = 1e308 over a 100 s step
    used to take the speed integrator to inf while do_step answered True (the law fed
    back the pitch rate, so the speed entered only the integrator). Since the speed loop
    reads the pitch-rate error through the measured speed (issue 34) such a speed
    saturates the torques, which freezes the integrators: the step answers, the law's
    state stays finite, and its FMU state round-trips. (The law's not-finite check
    stays as a guard: a step whose state is not finite fails and is undone.)"""
    from torus_fmu.fmu.steering_controller import SteeringController

    s, msgs = _started(SteeringController)
    s.speed = 1e308
    ok = s.do_step(0.0, 100.0)
    state = s.law.get_state()
    assert all(math.isfinite(v) for v in state.values()), state
    if not ok:
        assert "the law's state is not finite" in msgs[-1]
    assert s._fmu_state_from_bytes(s._fmu_state_to_bytes(s._get_fmu_state()))

def test_pythonfmu_counts_every_right_hand_side(monkeypatch):
    """The pythonfmu RollingTorus counts every right-hand side of a doStep (event location
    included) against the same budget as the native FMU, and fails with its message."""
    from torus_fmu.fmu import rolling_torus as rt

    s, msgs = _started(phi_start=0.3, theta_dot_start=0.0)  # falls: an event is located
    calls = [0]
    plain = s.stepper.solver.fun

    def counting(*a):
        calls[0] += 1
        return plain(*a)

    s.stepper.solver.fun = s.stepper.extrapolation.fun = counting
    t, ok = 0.0, True
    while ok:
        calls[0] = 0
        ok = s.do_step(t, 0.25)
        # every evaluation of the doStep: steps, extrapolation, the event's bisection
        assert s._work[0] == calls[0] > 0
        t += 0.25
    assert "fell over" in msgs[-1]
    monkeypatch.setattr(rt, "MAX_RHS_PER_DOSTEP", 50)
    s2, msgs = _started()
    assert not s2.do_step(0.0, 1.0)
    assert "more than 50 right-hand sides in one communication step" in msgs[-1]
