"""FMU state get/set/serialize and fmi2Reset: a rolled-back step reproduces bit for bit."""

from __future__ import annotations

import pytest
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import fmi2Terminated

from torus_fmu.cosim.fmi_driver import Slave

from .reference import run_steps as _run

H = 0.01



@pytest.fixture
def running(torus_fmu):
    inst = Slave(torus_fmu)
    inst.initialize(phi_start=0.05)
    _run(inst, 0, 95)  # stop mid-segment: the solver has looked ahead past t
    yield inst
    inst.close()


def test_rollback_reproduces_bit_for_bit(running):
    inst = running
    state = inst.slave.getFMUstate()
    first = _run(inst, 95, 30)  # crosses input changes at 1.0 and 1.1
    inst.slave.setFMUstate(state)
    again = _run(inst, 95, 30)
    assert again == first
    # a different continuation after the rollback really is different
    inst.slave.setFMUstate(state)
    other = _run(inst, 95, 30, inputs=lambda t: (0.0, 0.0))
    assert other != first
    inst.slave.freeFMUstate(state)


def test_serialized_state_restores_into_a_fresh_instance(torus_fmu, running):
    state = running.slave.getFMUstate()
    blob = running.slave.serializeFMUstate(state)
    assert isinstance(blob, bytes) and len(blob) > 100
    first = _run(running, 95, 30)
    fresh = Slave(torus_fmu, "fresh")
    try:
        fresh.initialize()  # default start values: the state must bring everything
        restored = fresh.slave.deSerializeFMUstate(blob)
        fresh.slave.setFMUstate(restored)
        fresh.slave.freeFMUstate(restored)
        assert _run(fresh, 95, 30) == first
    finally:
        fresh.close()
    running.slave.freeFMUstate(state)


def test_state_restores_parameters_too(torus_fmu):
    a = Slave(torus_fmu, "a")
    b = Slave(torus_fmu, "b")
    try:
        a.initialize(m=10.0, k2=0.3, phi_start=0.1)
        _run(a, 0, 10)
        blob = a.slave.serializeFMUstate(a.slave.getFMUstate())
        first = _run(a, 10, 20)
        b.initialize()
        b.slave.setFMUstate(b.slave.deSerializeFMUstate(blob))
        assert b.get("m", "k2") == [10.0, 0.3]
        assert _run(b, 10, 20) == first
    finally:
        a.close()
        b.close()


def test_state_before_a_fall_undoes_the_termination(torus_fmu):
    inst = Slave(torus_fmu)
    try:
        inst.initialize(phi_start=0.1, theta_dot_start=-1.0)
        state = inst.slave.getFMUstate()
        with pytest.raises(FMICallException):
            for k in range(1000):
                inst.slave.doStep(k * H, H)
        fell_at = inst.state()
        inst.slave.setFMUstate(state)
        assert inst.state()[0] == 0.1
        inst.slave.doStep(0.0, H)  # steps again (no exception)
        with pytest.raises(FMICallException):
            for k in range(1, 1000):
                inst.slave.doStep(k * H, H)
        assert inst.state() == fell_at
        assert inst.slave.getBooleanStatus(fmi2Terminated)
    finally:
        inst.close()


def test_reset_gives_a_fresh_instance(torus_fmu):
    inst = Slave(torus_fmu)
    try:
        inst.initialize(phi_start=0.05)
        first = _run(inst, 0, 50)
        inst.slave.reset()
        # back to the default start values
        assert inst.get("phi", "theta", "tau_drive") == [0.0, 0.0, 0.0]
        inst.initialize(phi_start=0.05)
        assert _run(inst, 0, 50) == first
    finally:
        inst.close()


def test_garbage_state_bytes_are_refused_without_losing_state(running):
    inst = running
    before = inst.state()
    state = inst.slave.deSerializeFMUstate(b"this is not a state")
    inst.slave.setFMUstate(state)
    assert inst.state() == before
    assert any("fmi2SetFMUstate" in m for m in inst.texts(status=3, category="logStatusError"))
    inst.slave.doStep(0.95, H)  # still running
