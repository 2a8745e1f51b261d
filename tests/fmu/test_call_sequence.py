"""FMI call sequence: calls made in the wrong state are refused with a message.

pythonfmu 0.7.0's wrapper returns fmi2OK from every call except doStep (Discard) and an
escaping exception (Fatal, which must never happen), so "refused" means: the call
changes nothing, an fmi2Error message in logStatusError says why, and a following doStep
is refused (fmi2Discard) when the instance cannot step. Both FMUs share the layer
(torus_fmu.fmu.base), so every test runs on both.
"""

from __future__ import annotations

import pytest

from torus_fmu.cosim.fmi_driver import DISCARD, ERROR, FATAL, OK, Slave

MODELS = ["RollingTorus", "SteeringController"]
# a fixed parameter and an input of each FMU (name, a valid new value)
PARAM = {"RollingTorus": ("m", 20.0), "SteeringController": ("tau_steer_max", 5.0)}
INPUT = {"RollingTorus": ("tau_drive", 0.1), "SteeringController": ("phi", 0.01)}
H = 0.01


@pytest.fixture(params=MODELS)
def model(request, built_fmus):
    if request.param not in built_fmus:
        pytest.skip(f"{request.param} is not built")
    return request.param


@pytest.fixture
def inst(model, built_fmus):
    s = Slave(built_fmus[model].fmu, model)
    yield s
    s.close()


def _errors_since(inst, n):
    return [m for st, c, m in inst.messages[n:] if st == ERROR and c == "logStatusError"]


def _snapshot(inst):
    names = [n for n, v in inst.variables.items() if v.type == "Real"]
    return dict(zip(names, inst.get(*names)))


def test_fixed_parameter_after_initialization_is_refused(inst, model):
    name, value = PARAM[model]
    inst.initialize()
    old = inst.get(name)
    n = len(inst.messages)
    inst.set(**{name: value})
    errs = _errors_since(inst, n)
    assert any(f"{name} can only be set before fmi2ExitInitializationMode" in m
               for m in errs), inst.messages
    assert inst.get(name) == old
    assert inst.call("doStep", 0.0, H)[0] == OK  # refusing did not break the instance


def test_fixed_parameter_is_settable_until_initialization_ends(inst, model):
    name, value = PARAM[model]
    inst.slave.setupExperiment(startTime=0.0)
    inst.slave.enterInitializationMode()
    inst.set(**{name: value})
    assert inst.get(name) == [value]
    inst.slave.exitInitializationMode()
    assert not inst.errors(), inst.messages
    assert inst.call("doStep", 0.0, H)[0] == OK


def test_do_step_before_initialization_is_refused(inst):
    n = len(inst.messages)
    assert inst.call("doStep", 0.0, H)[0] == DISCARD  # instantiated
    inst.slave.setupExperiment(startTime=0.0)
    inst.slave.enterInitializationMode()
    assert inst.call("doStep", 0.0, H)[0] == DISCARD  # in initialization mode
    errs = _errors_since(inst, n)
    assert len([m for m in errs if "initialization mode has not been exited" in m]) == 2, errs
    inst.slave.exitInitializationMode()
    assert inst.call("doStep", 0.0, H)[0] == OK


@pytest.mark.parametrize("t", [0.0, 0.005, 0.03, -0.01, 1e9])
def test_step_from_a_time_other_than_the_last_communication_point_is_refused(inst, t):
    inst.initialize()
    assert inst.call("doStep", 0.0, H)[0] == OK
    before = _snapshot(inst)
    n = len(inst.messages)
    assert inst.call("doStep", t, H)[0] == DISCARD
    assert any("is not the last communication point 0.01" in m
               for m in _errors_since(inst, n)), inst.messages
    assert _snapshot(inst) == before
    assert inst.call("doStep", H, H)[0] == OK  # the right time continues


def test_do_step_after_terminate_is_refused(inst):
    inst.initialize()
    assert inst.call("doStep", 0.0, H)[0] == OK
    assert inst.call("terminate")[0] == OK
    n = len(inst.messages)
    assert inst.call("doStep", H, H)[0] == DISCARD
    assert any("the FMU has terminated" in m for m in _errors_since(inst, n))
    assert inst.call("terminate")[0] == OK  # a second terminate is harmless


def test_exit_initialization_without_enter_is_refused(inst):
    inst.slave.setupExperiment(startTime=0.0)
    n = len(inst.messages)
    assert inst.call("exitInitializationMode")[0] == OK  # wrapper: always OK
    assert any("fmi2ExitInitializationMode: refused, not in initialization mode" in m
               for m in _errors_since(inst, n)), inst.messages
    assert inst.call("doStep", 0.0, H)[0] == DISCARD  # still not initialized
    inst.slave.enterInitializationMode()  # the right sequence still works
    inst.slave.exitInitializationMode()
    assert inst.call("doStep", 0.0, H)[0] == OK


def test_entering_initialization_again_is_refused_and_changes_nothing(inst):
    inst.initialize()
    for k in range(3):
        assert inst.call("doStep", k * H, H)[0] == OK
    before = _snapshot(inst)
    n = len(inst.messages)
    inst.slave.enterInitializationMode()
    inst.slave.exitInitializationMode()
    errs = _errors_since(inst, n)
    assert any("fmi2EnterInitializationMode: refused" in m for m in errs), errs
    assert any("fmi2ExitInitializationMode: refused" in m for m in errs), errs
    assert _snapshot(inst) == before
    assert inst.call("doStep", 3 * H, H)[0] == OK  # time was not reset


def test_setup_experiment_after_initialization_is_refused(inst):
    inst.initialize()
    assert inst.call("doStep", 0.0, H)[0] == OK
    n = len(inst.messages)
    inst.slave.setupExperiment(startTime=5.0)
    assert any("fmi2SetupExperiment(startTime = 5.0): refused" in m
               for m in _errors_since(inst, n)), inst.messages
    assert inst.call("doStep", 5.0, H)[0] == DISCARD  # the time did not jump to 5
    assert inst.call("doStep", H, H)[0] == OK


@pytest.mark.parametrize("vr", [9999, 2**31, 2**32 - 1])
def test_unknown_value_references_are_refused(inst, vr):
    """2^31 and above arrive in Python as negative ints (the wrapper's "i" format): they
    must not silently read the last variables."""
    inst.initialize()
    n = len(inst.messages)
    assert [v != v for v in inst.slave.getReal([vr])] == [True]  # NaN placeholder
    inst.slave.setReal([vr], [1.0])
    assert inst.slave.getInteger([vr]) == [0]
    errs = _errors_since(inst, n)
    assert len(errs) == 3 and all("no Real variable" in m or "no Integer variable" in m
                                  for m in errs), errs
    assert inst.call("doStep", 0.0, H)[0] == OK


def test_calculated_output_cannot_be_set(inst, model):
    out = "F_normal" if model == "RollingTorus" else "tau_steer"
    inst.initialize()
    n = len(inst.messages)
    inst.set(**{out: 1.0})
    assert any(f"{out} is a calculated output" in m for m in _errors_since(inst, n))


def test_reset_restarts_the_whole_sequence(inst, model):
    name, value = INPUT[model]
    inst.initialize()
    inst.set(**{name: value})
    first = [inst.call("doStep", k * H, H)[0] for k in range(5)]
    out1 = _snapshot(inst)
    assert inst.call("reset")[0] == OK
    assert inst.call("doStep", 0.0, H)[0] == DISCARD  # back to instantiated
    inst.initialize()
    inst.set(**{name: value})
    again = [inst.call("doStep", k * H, H)[0] for k in range(5)]
    assert first == again == [OK] * 5
    assert _snapshot(inst) == out1


def test_no_wrong_sequence_is_ever_fatal(inst, model):
    """Every call in every phase, including the odd ones; none may return fmi2Fatal."""
    name, value = INPUT[model]
    pname, pvalue = PARAM[model]
    calls = [("doStep", 0.0, H), ("exitInitializationMode",), ("terminate",),
             ("getFMUstate",), ("reset",), ("setupExperiment", None, 0.0),
             ("enterInitializationMode",), ("doStep", 0.0, H), ("enterInitializationMode",),
             ("exitInitializationMode",), ("setupExperiment", None, 1.0), ("doStep", 0.0, H),
             ("doStep", 0.0, H), ("exitInitializationMode",), ("terminate",),
             ("doStep", 0.02, H), ("exitInitializationMode",), ("reset",), ("terminate",),
             ("reset",), ("setupExperiment", None, 0.0), ("enterInitializationMode",),
             ("exitInitializationMode",), ("doStep", 0.0, H)]
    statuses = []
    for c in calls:
        statuses.append(inst.call(*c)[0])
        inst.set(**{name: value, pname: pvalue})
        inst.get(*inst.vr)
    assert FATAL not in statuses
    assert statuses[-1] == OK


def test_a_master_repeating_a_refused_call_cannot_grow_the_log_for_ever(inst):
    """pythonfmu 0.7.0's wrapper keeps every logged text alive, so repeated messages of
    one kind are capped (the last one says so); the instance still answers."""
    inst.initialize()
    inst.call("terminate")
    statuses = {inst.call("doStep", 0.0, H)[0] for _ in range(300)}
    assert statuses == {DISCARD}
    refused = [m for m in inst.errors() if "the FMU has terminated" in m]
    assert len(refused) == 100
    assert "further ones are suppressed until fmi2Reset" in refused[-1]
    assert inst.call("reset")[0] == OK  # a reset starts counting afresh
    inst.initialize()
    inst.call("terminate")
    inst.call("doStep", 0.0, H)
    assert len([m for m in inst.errors() if "the FMU has terminated" in m]) == 101
