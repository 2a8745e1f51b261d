"""FMI 3.0's independent variable ``time`` (the value reference after the model's
variables): fmi3GetFloat64 answers the instance's current time wherever getting is allowed,
alone or among other variables; setting it is refused with a message that says why."""

from __future__ import annotations

import pytest

from .helpers import ERROR, OK, Native

START = {"phi_start": 0.3, "psi_dot_start": 1.0}


def _time_vr(f: Native) -> int:
    time = [v for v in f.md.modelVariables if v.causality == "independent"]
    assert [v.name for v in time] == ["time"]
    return time[0].valueReference


@pytest.mark.parametrize("name", ["RollingTorus", "SteeringController"])
def test_get_time_in_every_state_where_getting_is_allowed(native_fmu, name):
    with Native(native_fmu(name, 3)) as f:
        vr = _time_vr(f)
        assert list(f.f.getFloat64([vr])) == [0.0]                 # instantiated
        f.f.enterInitializationMode(startTime=0.25)
        assert list(f.f.getFloat64([vr])) == [0.25]                # initialization mode
        assert f.call("exitInitializationMode")[0] == OK
        st, _ = f.do_step(0.25, 0.125)
        assert st == OK
        assert list(f.f.getFloat64([vr])) == [0.375]               # step mode
        first = f.md.modelVariables[0].valueReference
        both = list(f.f.getFloat64([first, vr, first]))            # mixed with others
        assert both[1] == 0.375 and both[0] == both[2] == f.f.getFloat64([first])[0]
        assert f.call("getFloat64", [vr, 10**6])[0] == ERROR       # an unknown one still fails
        assert any("no Real variable with value reference 1000000" in m for m in f.texts())


def test_get_time_in_model_exchange_follows_set_time(native_fmu):
    with Native(native_fmu("RollingTorus", 3), kind="ModelExchange") as f:
        vr = _time_vr(f)
        assert f.initialize(**START) == OK
        f.f.setTime(0.7)
        assert list(f.f.getFloat64([vr])) == [0.7]


def test_set_time_is_refused_with_a_reason(native_fmu):
    with Native(native_fmu("RollingTorus", 3)) as f:
        vr = _time_vr(f)
        phi = f.vr["phi_start"]
        assert f.call("setFloat64", [phi, vr], [0.2, 1.0])[0] == ERROR
        assert any("time (value reference 53) is the independent variable: it cannot be set"
                   in m for m in f.texts(ERROR))
        assert f.get("phi_start") == [0.0]                        # nothing of the call was set
        f.f.freeInstance()
        f.freed = True
