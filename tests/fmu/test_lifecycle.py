"""RollingTorus through fmpy as a user drives it: simulate_fmu, FMU2Slave, events."""

from __future__ import annotations

import math

import fmpy
import numpy as np
import pytest
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import fmi2Discard, fmi2LastSuccessfulTime, fmi2Terminated
from hypothesis import given, settings
from hypothesis import strategies as st

from torus_fmu import paper_wheel
from torus_fmu.core.defaults import PAPER_WHEEL, THETA_DOT_START
from torus_fmu.cosim.fmi_driver import STATE_NAMES, Slave


def _signal(rows):
    return np.array(rows, dtype=[("time", float), ("tau_drive", float), ("tau_steer", float)])


# steps at 0.5 s and 1.0 s (a step input is two rows at the same time)
INPUT = _signal([(0.0, 1.0, 0.3), (0.5, 1.0, 0.3), (0.5, -1.0, -0.2), (1.0, -1.0, -0.2),
                 (1.0, 0.0, 0.0), (2.0, 0.0, 0.0)])


def _input_at(t):
    if t < 0.5 - 1e-12:
        return 1.0, 0.3
    if t < 1.0 - 1e-12:
        return -1.0, -0.2
    return 0.0, 0.0


def test_simulate_fmu_with_input_signal_equals_a_manual_run(torus_fmu):
    res = fmpy.simulate_fmu(str(torus_fmu), stop_time=2.0, output_interval=0.01, input=INPUT,
                            start_values={"phi_start": 0.05}, output=list(STATE_NAMES) + ["speed"])
    assert res["time"][-1] == pytest.approx(2.0)
    assert len(res) == 201
    quiet = fmpy.simulate_fmu(str(torus_fmu), stop_time=2.0, output_interval=0.01,
                              start_values={"phi_start": 0.05}, output=list(STATE_NAMES))
    # the input acts: drive torque changes the pitch rate, steer torque the heading
    assert abs(res["theta_dot"][50] - quiet["theta_dot"][50]) > 1e-2
    assert abs(res["psi"][-1] - quiet["psi"][-1]) > 1e-3
    # the same inputs set by hand at each communication point give the same numbers
    inst = Slave(torus_fmu)
    try:
        # fmpy applies the inputs before initialization too (the initial step size follows)
        inst.initialize(phi_start=0.05, tau_drive=1.0, tau_steer=0.3)
        rows = [inst.state()]
        for k in range(200):
            t = k * 0.01
            tau_dr, tau_st = _input_at(t)
            inst.set(tau_drive=tau_dr, tau_steer=tau_st)
            inst.slave.doStep(t, 0.01)
            rows.append(inst.state())
    finally:
        inst.close()
    manual = np.array(rows)
    fm = np.array([res[n] for n in STATE_NAMES]).T
    assert np.max(np.abs(fm - manual)) <= 1e-12  # fmpy computes step sizes as differences
    assert res["speed"][0] == pytest.approx(paper_wheel().speed(0.05, -10.0, 0.0), rel=1e-12)


def test_low_level_api_start_values_parameters_and_outputs(torus_fmu):
    inst = Slave(torus_fmu)
    try:
        # defaults readable before initialization: the paper's wheel, upright at 3 m/s
        wheel = ("r", "rho", "m", "Ix", "Iy", "g", "castor_angle")
        assert inst.get(*wheel) == [PAPER_WHEEL[n] for n in wheel]
        assert inst.get("theta_dot", "phi", "tau_drive") == [THETA_DOT_START, 0.0, 0.0]
        inst.initialize(phi_start=0.1, psi_dot_start=0.3, x_start=1.0, m=10.0)
        assert inst.get("phi", "psi_dot", "x", "m") == [0.1, 0.3, 1.0, 10.0]
        model = paper_wheel(m=10.0)
        y = [inst.get(n)[0] for n in STATE_NAMES]
        want = model.outputs(y, 0.0, 0.0)
        got = dict(zip(want, inst.get(*want)))
        for name, value in want.items():
            assert got[name] == pytest.approx(value, rel=1e-12, abs=1e-12), name
        inst.set(tau_drive=0.7, tau_steer=-0.2)
        inst.slave.doStep(0.0, 0.05)
        inst.slave.doStep(0.05, 0.02)  # variable communication step
        assert inst.slave.getRealStatus(fmi2LastSuccessfulTime) == pytest.approx(0.07)
        assert not inst.slave.getBooleanStatus(fmi2Terminated)
        y = inst.state()
        assert y[0] != 0.1
        # derived outputs follow the current state and inputs (direct feedthrough)
        fl, ft, fn = model.contact_force(y[0], y[5], y[6], y[7], 0.7, -0.2)
        assert inst.get("F_long", "F_lat", "F_normal") == pytest.approx([fl, ft, fn], rel=1e-12)
        inst.set(tau_drive=0.0)
        fl0 = model.contact_force(y[0], y[5], y[6], y[7], 0.0, -0.2)[0]
        assert inst.get("F_long")[0] == pytest.approx(fl0, rel=1e-12)
        assert inst.get("power")[0] == pytest.approx(
            model.power(y[0], y[5], y[6], y[7], 0.0, -0.2), rel=1e-12, abs=1e-12)
    finally:
        inst.close()


def test_calculated_outputs_follow_start_values_during_initialization(torus_fmu):
    inst = Slave(torus_fmu)
    try:
        inst.slave.setupExperiment(startTime=0.0)
        inst.set(m=10.0, phi_start=0.2, phi_dot_start=0.5)
        inst.slave.enterInitializationMode()
        assert inst.get("phi", "phi_dot", "theta_dot") == [0.2, 0.5, -10.0]  # = *_start
        model = paper_wheel(m=10.0)
        want = model.outputs([0.2, 0.0, 0.0, 0.0, 0.0, 0.5, -10.0, 0.0])
        assert inst.get("F_normal", "energy", "speed") == pytest.approx(
            [want["F_normal"], want["energy"], want["speed"]], rel=1e-12)
        inst.slave.exitInitializationMode()
        assert inst.get("F_normal")[0] == pytest.approx(want["F_normal"], rel=1e-12)
    finally:
        inst.close()


def test_default_start_is_stable_upright_rolling(torus_fmu):
    """Above the threshold theta_dot^2 > m g r Ix / (Iy (Iy + m R^2)) a lean perturbation stays
    small; well below it the same perturbation makes the wheel fall."""
    m, g, r, rho, Ix, Iy = 14.7, 9.81, 0.2, 0.1, 0.38, 0.64
    threshold = math.sqrt(m * g * r * Ix / (Iy * (Iy + m * (r + rho) ** 2)))
    assert 10.0 > 3 * threshold
    fast = fmpy.simulate_fmu(str(torus_fmu), stop_time=10.0, output_interval=0.01,
                             start_values={"phi_start": 0.02}, output=["phi", "speed"])
    assert fast["time"][-1] == pytest.approx(10.0)
    assert np.max(np.abs(fast["phi"])) < 0.05
    assert np.min(fast["speed"]) > 2.9
    slow = fmpy.simulate_fmu(str(torus_fmu), stop_time=10.0, output_interval=0.01,
                             start_values={"phi_start": 0.02, "theta_dot_start": -0.3 * threshold},
                             output=["phi"])
    assert slow["time"][-1] < 10.0
    assert abs(slow["phi"][-1]) == pytest.approx(1.2, abs=1e-6)


@pytest.mark.parametrize("phi_max", [1.2, 0.6])
def test_falling_over_discards_at_the_last_valid_state(torus_fmu, phi_max):
    inst = Slave(torus_fmu)
    try:
        inst.initialize(phi_start=0.1, theta_dot_start=-1.0, phi_max=phi_max)
        t, h, status = 0.0, 0.01, None
        for _ in range(1000):
            try:
                inst.slave.doStep(t, h)
            except FMICallException as exc:
                status = exc.status
                break
            t += h
        assert status == fmi2Discard
        assert inst.slave.getBooleanStatus(fmi2Terminated)
        assert inst.slave.getRealStatus(fmi2LastSuccessfulTime) == pytest.approx(t)
        state = inst.state()
        assert abs(state[0]) == pytest.approx(phi_max, abs=1e-6)
        assert abs(state[0]) <= phi_max
        outputs = inst.get("F_normal", "energy", "z")
        # the outputs are those of the state at the event, and stay there
        model = paper_wheel()
        assert outputs[0] == pytest.approx(model.contact_force(state[0], *state[5:])[2], rel=1e-12)
        assert outputs[2] == pytest.approx(model.height(state[0]), rel=1e-12)
        with pytest.raises(FMICallException):
            inst.slave.doStep(t, h)
        assert inst.state() == state
        assert inst.get("F_normal", "energy", "z") == outputs
        events = inst.texts(category="logEvents")
        assert any("fell over" in m and f"phi_max = {phi_max!r}" in m and "at t = " in m
                   for m in events), events
        assert inst.texts(status=fmi2Discard, category="logStatusDiscard")
    finally:
        inst.close()


def test_losing_contact_discards_with_zero_normal_load(torus_fmu):
    # rolling the wheel over fast sideways: F_normal = m (g - r cos(phi) phi_dot^2 + ...) -> 0
    res = fmpy.simulate_fmu(str(torus_fmu), stop_time=1.0, output_interval=0.001,
                            start_values={"theta_dot_start": 0.0, "phi_dot_start": 6.9},
                            output=["phi", "F_normal"])
    assert res["time"][-1] < 0.1
    assert abs(res["F_normal"][-1]) < 1e-6 * 14.7 * 9.81
    assert np.all(res["F_normal"][:-1] > 0.0)
    inst = Slave(torus_fmu)
    try:
        inst.initialize(theta_dot_start=0.0, phi_dot_start=6.9)
        with pytest.raises(FMICallException) as info:
            for k in range(100):
                inst.slave.doStep(k * 0.01, 0.01)
        assert info.value.status == fmi2Discard
        assert any("leaves the road" in m for m in inst.texts(category="logEvents"))
    finally:
        inst.close()


@pytest.fixture(scope="module")
def slave_class():
    """The slave source class from the repository (host torus_fmu), for the event formula."""
    from torus_fmu.fmu.rolling_torus import RollingTorus

    return RollingTorus


@settings(max_examples=60, deadline=None)
@given(phi=st.floats(-1.1, 1.1), phid=st.floats(-8, 8), thd=st.floats(-20, 20),
       psid=st.floats(-3, 3), tau_dr=st.floats(-5, 5), tau_st=st.floats(-5, 5),
       k2=st.sampled_from([0.0, 0.3]))
def test_normal_load_event_equals_contact_force(slave_class, phi, phid, thd, psid, tau_dr,
                                                tau_st, k2):
    slave = slave_class(instance_name="event-check")
    slave.k2 = k2
    assert slave.setup_model(0.0, None) == []  # the default start is valid
    model = slave.model
    y = [phi, 0.0, 0.0, 0.0, 0.0, phid, thd, psid]
    f = model.make_rhs()(y, tau_dr, tau_st)
    want = model.contact_force(phi, phid, thd, psid, tau_dr, tau_st)[2]
    assert slave.normal_load(y, f) == pytest.approx(want, rel=1e-9, abs=1e-9)
