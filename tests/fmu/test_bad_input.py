"""Bad input is refused at the call that brings it, logged, and never loses state or crashes.

Statuses (pythonfmu's wrapper returns fmi2OK from every set call; see torus_fmu.fmu.base):
a refused set is logged with fmi2Error in logStatusError and the old value kept; doStep
then returns fmi2Discard until the value is corrected (inputs) or for good (parameters).
"""

from __future__ import annotations

import math

import pytest
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import fmi2Discard, fmi2Error

from torus_fmu.core.defaults import PAPER_WHEEL
from torus_fmu.cosim.fmi_driver import Slave

from .reference import run_steps as _run


def _undisturbed(torus_fmu, n=40):
    inst = Slave(torus_fmu)
    try:
        inst.initialize(phi_start=0.05)
        return _run(inst, 0, n)
    finally:
        inst.close()


def _errors(inst):
    return inst.texts(status=fmi2Error, category="logStatusError")


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
@pytest.mark.parametrize("name", ["tau_drive", "tau_steer"])
def test_non_finite_torque_is_refused_and_the_run_continues(torus_fmu, name, bad):
    ref = _undisturbed(torus_fmu)
    inst = Slave(torus_fmu)
    try:
        inst.initialize(phi_start=0.05)
        rows = _run(inst, 0, 20)
        before = inst.state()
        old = inst.get(name)[0]
        inst.set(**{name: bad})
        assert any(name in m and "finite" in m for m in _errors(inst)), inst.messages
        assert inst.get(name) == [old]  # refused: the old value is kept
        with pytest.raises(FMICallException) as info:
            inst.slave.doStep(0.2, 0.01)
        assert info.value.status == fmi2Discard
        assert any("fmi2DoStep" in m and name in m for m in _errors(inst))
        assert inst.state() == before  # no lost state
        rows += _run(inst, 20, 20)  # valid inputs again: continues as if nothing happened
        assert rows == ref
    finally:
        inst.close()


# (doStep arguments after 20 steps of 10 ms, i.e. at t = 0.2 s; word of the logged error)
BAD_STEPS = [((0.2, h), "step size") for h in (0.0, -0.01, math.nan, math.inf)] + [
    ((t, 0.01), "last communication point") for t in (0.1, 0.3, 0.2 + 1e-6)] + [
    ((0.2, 1e-18), "does not advance the time")]  # 0.2 + 1e-18 == 0.2 (issue 32)


@pytest.mark.parametrize("call,word", BAD_STEPS)
def test_bad_step_is_refused_without_losing_state(torus_fmu, call, word):
    """A non-positive/non-finite step size, or a step from another time than the last
    communication point: fmi2Discard, logged, state kept, and the run continues."""
    ref = _undisturbed(torus_fmu)
    inst = Slave(torus_fmu)
    try:
        inst.initialize(phi_start=0.05)
        rows = _run(inst, 0, 20)
        before = inst.state()
        with pytest.raises(FMICallException) as info:
            inst.slave.doStep(*call)
        assert info.value.status == fmi2Discard
        assert any(word in m for m in _errors(inst)), inst.messages
        assert inst.state() == before
        rows += _run(inst, 20, 20)
        assert rows == ref
    finally:
        inst.close()


# (variables to set before initialization, word the logged error must contain)
INVALID = [
    ({"m": 0.0}, "m"), ({"m": -1.0}, "m"), ({"Ix": 0.0}, "Ix"), ({"Iy": -0.5}, "Iy"),
    ({"rho": -0.01}, "rho"), ({"r": -0.1}, "r"), ({"r": 0.0, "rho": 0.0}, "no size"),
    ({"m": math.nan}, "m"), ({"g": -9.81}, "g"), ({"castor_angle": 2.0}, "castor_angle"),
    ({"phi_start": 1.2}, "phi_max"), ({"phi_start": -1.3}, "phi_max"),
    ({"phi_max": 0.5, "phi_start": 0.5}, "phi"), ({"phi_start": 1.6}, "phi_start"),
    ({"phi": 0.1}, "set phi_start"), ({"theta_dot": -3.0}, "set theta_dot_start"),
    ({"phi_max": 2.0}, "phi_max"), ({"k2": -3.0}, "rho"), ({"tolerance": 0.0}, "tolerance"),
    ({"max_step": 0.0}, "max_step"), ({"phi_start": math.inf}, "phi"),
]


@pytest.mark.parametrize("values,word", INVALID)
def test_invalid_parameters_are_refused(torus_fmu, values, word):
    inst = Slave(torus_fmu)
    try:
        inst.initialize(**values)
        errors = _errors(inst)
        assert any("fmi2ExitInitializationMode" in m and word in m for m in errors), errors
        state = inst.state()
        for _ in range(2):
            with pytest.raises(FMICallException) as info:
                inst.slave.doStep(0.0, 0.01)
            assert info.value.status == fmi2Discard
        assert inst.state() == state
        assert any("configuration is invalid" in m for m in _errors(inst))
    finally:
        inst.close()  # no crash on terminate/free


def test_a_refused_parameter_can_be_corrected_before_initialization(torus_fmu):
    ref = _undisturbed(torus_fmu, 10)
    inst = Slave(torus_fmu)
    try:
        inst.slave.setupExperiment(startTime=0.0)
        inst.set(m=-1.0)
        assert any("m = -1.0 refused" in m for m in _errors(inst)), inst.messages
        assert inst.get("m") == [PAPER_WHEEL["m"]]
        inst.set(m=PAPER_WHEEL["m"], phi_start=0.05)
        inst.slave.enterInitializationMode()
        inst.slave.exitInitializationMode()
        assert _run(inst, 0, 10) == ref
    finally:
        inst.close()


def test_fixed_parameters_and_calculated_outputs_cannot_be_set_while_running(torus_fmu):
    ref = _undisturbed(torus_fmu)
    inst = Slave(torus_fmu)
    try:
        inst.initialize(phi_start=0.05)
        rows = _run(inst, 0, 20)
        inst.set(m=20.0)
        inst.set(phi_start=0.3)
        inst.set(phi=0.3)
        inst.set(F_normal=1.0)
        errors = _errors(inst)
        assert any("m can only be set before" in m for m in errors), errors
        assert any("phi_start can only be set before" in m for m in errors), errors
        assert any("phi is a calculated output" in m for m in errors), errors
        assert any("F_normal is a calculated output" in m for m in errors), errors
        assert inst.get("m")[0] == PAPER_WHEEL["m"]
        inst.slave.setReal([9999], [1.0])  # no such variable
        assert any("9999" in m for m in _errors(inst))
        rows += _run(inst, 20, 20)
        assert rows == ref
    finally:
        inst.close()


def test_step_before_initialization_and_after_terminate_is_refused(torus_fmu):
    inst = Slave(torus_fmu)
    try:
        inst.slave.setupExperiment(startTime=0.0)
        inst.slave.enterInitializationMode()
        with pytest.raises(FMICallException):
            inst.slave.doStep(0.0, 0.01)
        inst.slave.exitInitializationMode()
        inst.slave.doStep(0.0, 0.01)
        inst.slave.terminate()
        with pytest.raises(FMICallException):
            inst.slave.doStep(0.01, 0.01)
        assert any("terminated" in m for m in _errors(inst))
    finally:
        inst.close(terminate=False)
