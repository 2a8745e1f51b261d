"""The shared FMI layer (torus_fmu.fmu.base + build) on a tiny slave with Integer/Boolean."""

from __future__ import annotations

import pytest
from fmpy import read_model_description
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import fmi2Error
from fmpy.validation import validate_fmu

from torus_fmu.cosim.fmi_driver import Slave
from torus_fmu.fmu.build import FmuSpec, build_fmu

TINY = '''
"""A counter: every step adds gain * u to x; Integer and Boolean variables."""

from typing import ClassVar

from torus_fmu.fmu.base import FmuSlaveBase, Var, positive


class Tiny(FmuSlaveBase):
    DESCRIPTION: ClassVar[str] = "tiny test slave"
    DEFAULT_EXPERIMENT: ClassVar[dict] = dict(start_time=0.0, stop_time=1.0, step_size=0.1)
    VARIABLES: ClassVar[tuple] = (
        Var("u", "input", "1", "input", 1.0),
        Var("enabled", "input", description="integrate when true", start=True, type="Boolean"),
        Var("gain", "parameter", "1/s", "gain", 2.0, check=positive),
        Var("limit", "parameter", description="step budget", start=3, type="Integer",
            check=lambda v: None if v >= 0 else "must be >= 0"),
        Var("x", "output", "1", "state", 0.0, initial="exact"),
        Var("steps", "output", description="steps taken", start=0, type="Integer"),
        Var("x2", "output", "1", "x squared", 0.0, lazy=True),
    )

    def setup_model(self, start_time, tolerance):
        return [] if self.limit < 100 else ["limit too large"]

    def advance(self, t0, t1):
        if self.enabled:
            self.x += self.gain * self.u * (t1 - t0)
        self.steps += 1
        if self.steps >= self.limit:
            return f"step budget {self.limit} used up at t = {t1!r}"
        return None

    def compute_outputs(self):
        self.x2 = self.x * self.x

    def get_model_state(self):
        return {}
'''


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("tiny")
    src = tmp / "tiny_slave.py"
    src.write_text(TINY)
    return build_fmu(FmuSpec("Tiny", "torus_fmu.fmu.tiny_slave", source=src),
                     tmp / "dist", cross_check=False)


def test_tiny_fmu_validates_with_discrete_integer_and_boolean(tiny):
    assert validate_fmu(str(tiny.fmu)) == []
    md = read_model_description(str(tiny.fmu))
    kinds = {v.name: (v.type, v.variability) for v in md.modelVariables}
    assert kinds["enabled"] == ("Boolean", "discrete")
    assert kinds["limit"] == ("Integer", "fixed")
    assert kinds["steps"] == ("Integer", "discrete")
    units = {v.name: v.unit for v in md.modelVariables}
    assert units["gain"] == "1/s" and units["x"] == "1"


def test_integer_boolean_set_get_validation_and_event(tiny):
    inst = Slave(tiny.fmu)
    s, vr = inst.slave, inst.vr
    try:
        s.setupExperiment(startTime=0.0)
        s.setInteger([vr["limit"]], [-1])
        assert any("limit = -1 refused: must be >= 0" in m
                   for m in inst.texts(status=fmi2Error, category="logStatusError"))
        assert s.getInteger([vr["limit"]]) == [3]
        s.setInteger([vr["limit"]], [4])
        s.setBoolean([vr["enabled"]], [False])
        s.setReal([vr["limit"]], [1.0])  # wrong type: refused, no crash
        assert any("no Real variable" in m for m in inst.texts(status=fmi2Error))
        s.enterInitializationMode()
        s.exitInitializationMode()
        s.doStep(0.0, 0.1)
        assert inst.get("x") == [0.0]
        s.setBoolean([vr["enabled"]], [True])
        s.doStep(0.1, 0.1)
        assert inst.get("x")[0] == pytest.approx(0.2)
        assert inst.get("x2")[0] == pytest.approx(0.04)
        assert s.getInteger([vr["steps"]]) == [2]
        assert s.getBoolean([vr["enabled"]]) == [True]
        state = s.getFMUstate()
        s.doStep(0.2, 0.1)
        with pytest.raises(FMICallException):
            s.doStep(0.3, 0.1)  # the 4th step hits the budget: a terminal event
        assert any("step budget 4" in m for m in inst.texts(category="logEvents"))
        s.setFMUstate(state)
        assert s.getInteger([vr["steps"]]) == [2]
        s.doStep(0.2, 0.1)
        assert inst.get("x")[0] == pytest.approx(0.4)
    finally:
        inst.close()


def test_setup_model_problems_block_stepping(tiny):
    inst = Slave(tiny.fmu)
    try:
        inst.slave.setupExperiment(startTime=0.0)
        inst.slave.setInteger([inst.vr["limit"]], [500])
        inst.slave.enterInitializationMode()
        inst.slave.exitInitializationMode()
        assert any("limit too large" in m for m in inst.texts(status=fmi2Error))
        with pytest.raises(FMICallException):
            inst.slave.doStep(0.0, 0.1)
    finally:
        inst.close()
